//! The GRU-D family (MODELS.md 2.1-2.2): GRU-D itself, its fused CPU kernel, and the
//! GRU imputation baselines (GRU-Mean, GRU-Forward, GRU-Simple) that share one GRU body.

// The family is named after its main model, which has its own file.
#[allow(clippy::module_inception)]
pub mod grud;
pub mod grud_front_fused;
pub mod grud_fused;
pub mod gru;
pub mod gru_forward;
pub mod gru_mean;
pub mod gru_simple;
