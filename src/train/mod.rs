//! Training: experiment configs, the trainer loop, metrics and checkpoints.

pub mod checkpoint;
pub mod config;
pub mod loss;
pub mod metrics;
pub mod optim;
pub mod plot;
