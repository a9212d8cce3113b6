//! GRU-Mean: missing values replaced by the training mean (paper eq. x_mean).

use candle_core::{Result, Tensor};

use crate::data::batch::Batch;
use super::gru::Imputation;

/// In z-scored space the training mean is 0 and x is 0 where unobserved, so x
/// itself is m x + (1 - m) x_mean.
#[derive(Debug, Clone, Copy)]
pub struct MeanImputation;

impl Imputation for MeanImputation {
    fn input_width(&self, channels: usize) -> usize {
        channels
    }

    fn input(&self, batch: &Batch, t: usize) -> Result<Tensor> {
        Ok(batch.x[t].clone())
    }

    fn reads_carried(&self) -> bool {
        false
    }
}
