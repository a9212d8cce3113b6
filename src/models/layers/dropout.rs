//! Seeded (inverted) dropout: masks come from [`Rng`], not candle's unseedable RNG.

use candle_core::{Result, Tensor};

use crate::util::rng::Rng;

/// Zeroes each element with probability `p` and scales the rest by 1/(1-p).
/// Identity when `p == 0` or when not training.
///
/// `xs`: any shape; the mask has the same shape.
pub fn dropout(xs: &Tensor, p: f64, train: bool, rng: &mut Rng) -> Result<Tensor> {
    if !train || p <= 0.0 {
        return Ok(xs.clone());
    }
    let scale = 1.0 / (1.0 - p);
    let mask: Vec<f32> = (0..xs.elem_count())
        .map(|_| if rng.uniform() < p { 0.0 } else { scale as f32 })
        .collect();
    let mask = Tensor::from_vec(mask, xs.shape(), xs.device())?.to_dtype(xs.dtype())?;
    xs * mask
}
