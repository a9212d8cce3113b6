//! The neural-ODE family (MODELS.md 2.3-2.6): ODE-GRU-D, Extended ODE-GRU-D, ODE-RNN
//! and the Latent ODE. They integrate with [`crate::ode`].

pub mod decay_rate_adjoint;
pub mod decay_rate_fused;
pub mod ext_ode_grud;
pub mod gaussian_loglik_fused;
pub mod latent_ode;
pub mod ode_grud;
pub mod ode_rnn;
pub mod poisson_adjoint;
