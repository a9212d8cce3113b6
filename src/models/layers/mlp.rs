//! Small tanh MLPs: the ODE right-hand sides of ODE-RNN and the Latent ODE, and
//! the Latent ODE's classifier.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};

use super::activation::tanh;

/// in -> units -> out with tanh between. Parameters: `l0.*`, `l1.*`.
#[derive(Debug, Clone)]
pub struct TanhMlp {
    l0: Linear,
    l1: Linear,
}

impl TanhMlp {
    pub fn new(input: usize, units: usize, output: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self { l0: linear(input, units, vb.pp("l0"))?, l1: linear(units, output, vb.pp("l1"))? })
    }

    /// (B, in) -> (B, out).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.l1.forward(&tanh(&self.l0.forward(x)?)?)
    }
}
