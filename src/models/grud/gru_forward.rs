//! GRU-Forward: missing values replaced by the last observation (paper eq. x_forward),
//! or the training mean before the first one.

use candle_core::{Result, Tensor};

use crate::data::batch::Batch;
use super::gru::{forward_fill, Imputation};

#[derive(Debug, Clone, Copy)]
pub struct ForwardImputation;

impl Imputation for ForwardImputation {
    fn input_width(&self, channels: usize) -> usize {
        channels
    }

    fn input(&self, batch: &Batch, t: usize) -> Result<Tensor> {
        forward_fill(batch, t)
    }
}
