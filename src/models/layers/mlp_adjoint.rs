//! A [`super::mlp::TanhMlp`] right-hand side as an [`AdjointRhs`], so that the
//! solves of ODE-RNN and the Latent ODE can take adjoint gradients
//! ([`crate::ode::solve_rows_adjoint`]).
//!
//! Its parameters are the MLP's weights; the vector-Jacobian products come from the
//! fused op's hand-written backward where it runs (f32 on the CPU), else from
//! candle's autograd through the two linear layers.

use std::sync::Arc;

use candle_core::{Result, Tensor};

use super::activation::tanh;
use super::fused_host::RowScale;
use super::mlp_fused::{fused_tanh_mlp, MlpDims};
use crate::ode::AdjointRhs;

/// `d_b * factor_b * (tanh(x W0^T + b0) W1^T + b1)` for row b of x (B, I), with
/// durations d (B,) in model time units.
///
/// Parameters, fused: [packed (P,)] from [`super::fused_host::pack`] of `[W0, b0, W1, b1]`; taped:
/// [W0 (U, I), b0 (U), W1 (O, U), b1 (O)].
#[derive(Debug, Clone)]
pub struct MlpAdjoint {
    pub dims: MlpDims,
    pub durations: Vec<f64>,
    pub fused: bool,
}

impl MlpAdjoint {
    pub fn shared(self) -> Arc<dyn AdjointRhs> {
        Arc::new(self)
    }
}

impl AdjointRhs for MlpAdjoint {
    fn eval_rows(&self, params: &[Tensor], _tau: &[f64], factor: &[f64], x: &Tensor) -> Result<Tensor> {
        if self.fused {
            return fused_tanh_mlp(x, &params[0], self.dims, RowScale::product(&self.durations, factor));
        }
        let scale: Vec<f64> = self.durations.iter().zip(factor).map(|(d, f)| d * f).collect();
        let scale = Tensor::from_vec(scale, (x.dim(0)?, 1), x.device())?.to_dtype(x.dtype())?;
        let hidden = tanh(&x.matmul(&params[0].t()?)?.broadcast_add(&params[1])?)?;
        hidden.matmul(&params[2].t()?)?.broadcast_add(&params[3])?.broadcast_mul(&scale)
    }
}
