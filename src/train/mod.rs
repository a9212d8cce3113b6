//! Training: experiment configs, the trainer loop, metrics and checkpoints.

pub mod metrics;
pub mod plot;
