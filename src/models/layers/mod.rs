//! The layers the models share (the candle-nn of this crate): the GRU cell, GRU-D's
//! decays, FilterLinear, the tanh MLP, the classification head and its readout (with the
//! window's summary statistics), seeded dropout and initialisation, the gather of an
//! online batch's label states, and the fast tanh / exp the cells and fused kernels use.

pub mod activation;
pub mod decay;
pub mod dropout;
pub mod fast_math;
pub mod filter_linear;
pub mod fused_host;
pub mod gru_cell;
pub mod gru_scan_fused;
pub mod gru_velocity_adjoint;
pub mod gru_velocity_fused;
pub mod head;
pub mod init;
pub mod label_gather;
pub mod mlp;
pub mod mlp_adjoint;
pub mod mlp_fused;
pub mod readout;
pub mod softplus_linear_fused;
pub mod window_summary;
