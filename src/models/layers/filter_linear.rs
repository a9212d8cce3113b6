//! FilterLinear: a linear layer whose weight is masked to its diagonal, so each
//! variable sees only itself (Extended ODE-GRU-D, MODELS.md 2.4).
//!
//! On the input [a; s] (two values per variable) it is
//! out_d = w_a[d] * a_d + w_s[d] * s_d + b[d]: the masked (D x 2D) weight keeps
//! exactly these two diagonals, stored as two D-vectors.

use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// Parameters: `weight_a` (D), `weight_s` (D), `bias` (D).
#[derive(Debug, Clone)]
pub struct FilterLinear {
    pub weight_a: Tensor,
    pub weight_s: Tensor,
    pub bias: Tensor,
}

impl FilterLinear {
    pub fn new(width: usize, vb: VarBuilder) -> Result<Self> {
        // fan-in of each output is 2 (its own a and s).
        let bound = 1.0 / 2f64.sqrt();
        let init = Init::Uniform { lo: -bound, up: bound };
        Ok(Self {
            weight_a: vb.get_with_hints(width, "weight_a", init)?,
            weight_s: vb.get_with_hints(width, "weight_s", init)?,
            bias: vb.get_with_hints(width, "bias", init)?,
        })
    }

    /// `a`, `s`: (B, D) -> (B, D).
    pub fn forward(&self, a: &Tensor, s: &Tensor) -> Result<Tensor> {
        let wa = a.broadcast_mul(&self.weight_a)?;
        let ws = s.broadcast_mul(&self.weight_s)?;
        (wa + ws)?.broadcast_add(&self.bias)
    }
}
