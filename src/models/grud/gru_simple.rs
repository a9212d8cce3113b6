//! GRU-Simple: the GRU sees [forward-filled x; m; delta] (paper eq. x_simple).

use candle_core::{Result, Tensor};

use crate::data::batch::Batch;
use super::gru::{forward_fill, Imputation};

/// Hours over which delta is expressed: delta / 48 keeps the input O(1) over the
/// 48-hour window, as the z-scored values are (raw hours would saturate the gates).
pub const DELTA_SCALE_HOURS: f64 = 48.0;

#[derive(Debug, Clone, Copy)]
pub struct SimpleImputation;

impl Imputation for SimpleImputation {
    fn input_width(&self, channels: usize) -> usize {
        3 * channels
    }

    fn input(&self, batch: &Batch, t: usize) -> Result<Tensor> {
        let delta = batch.delta[t].affine(1.0 / DELTA_SCALE_HOURS, 0.0)?;
        Tensor::cat(&[&forward_fill(batch, t)?, &batch.m[t], &delta], 1)
    }
}
