//! GRU-D's trainable decays (Che et al. 2018, eq. 5-7).
//!
//! gamma_x = exp(-relu(w_x * delta + b_x)) with a diagonal w_x, and
//! gamma_h = exp(-relu(W_h delta + b_h)) with a full W_h (H x D).

use candle_core::{Result, Tensor};
use candle_nn::{linear, Init, Linear, Module, VarBuilder};

/// Input decay with one weight and one bias per channel.
///
/// Parameters: `weight` (D), `bias` (D).
#[derive(Debug, Clone)]
pub struct InputDecay {
    weight: Tensor,
    bias: Tensor,
}

impl InputDecay {
    pub fn new(channels: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / (channels as f64).sqrt();
        let init = Init::Uniform { lo: -bound, up: bound };
        Ok(Self {
            weight: vb.get_with_hints(channels, "weight", init)?,
            bias: vb.get_with_hints(channels, "bias", init)?,
        })
    }

    /// `delta` (B, D) hours -> gamma_x (B, D) in (0, 1].
    pub fn gamma(&self, delta: &Tensor) -> Result<Tensor> {
        decay_from_rate(&delta.broadcast_mul(&self.weight)?.broadcast_add(&self.bias)?)
    }

    /// Per-channel weight w_x (D) and bias b_x (D).
    pub fn params(&self) -> (&Tensor, &Tensor) {
        (&self.weight, &self.bias)
    }
}

/// Hidden decay: a linear map from the D deltas to H rates.
///
/// Parameters: `weight` (H, D), `bias` (H).
#[derive(Debug, Clone)]
pub struct HiddenDecay {
    linear: Linear,
}

impl HiddenDecay {
    pub fn new(channels: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self { linear: linear(channels, hidden, vb)? })
    }

    /// `delta` (B, D) -> gamma_h (B, H) in (0, 1].
    pub fn gamma(&self, delta: &Tensor) -> Result<Tensor> {
        decay_from_rate(&self.linear.forward(delta)?)
    }

    /// Weight W_h (H, D) and bias b_h (H).
    pub fn params(&self) -> (&Tensor, &Tensor) {
        (self.linear.weight(), self.linear.bias().expect("HiddenDecay is built with a bias"))
    }
}

/// exp(-relu(rate)): a decay factor in (0, 1] from any rate.
pub fn decay_from_rate(rate: &Tensor) -> Result<Tensor> {
    rate.relu()?.neg()?.exp()
}

/// GRU-D's input imputation in z-scored space, where the empirical mean is 0:
/// x_hat = m x + (1 - m) (gamma_x x_last + (1 - gamma_x) 0) = x + gamma_x ((1 - m) x_last),
/// since x is 0 where unobserved. `x`, `x_last_missing` = (1 - m) x_last and `gamma_x`: (B, D).
pub fn impute_with_decay(x: &Tensor, x_last_missing: &Tensor, gamma_x: &Tensor) -> Result<Tensor> {
    x + (gamma_x * x_last_missing)?
}
