//! The GRU cell's velocity `z (h_tilde - h)` as an [`AdjointRhs`], so that the
//! hidden-state solves of ODE-GRU-D and Extended ODE-GRU-D can take adjoint
//! gradients ([`crate::ode::solve_rows_adjoint`]).
//!
//! The velocity depends on the step's input part `pre` (B, 3H) (itself on the
//! model's tape: the decayed inputs, the masks and the input weights) and on the
//! recurrent weights; those are the solve's parameters. The vector-Jacobian
//! products come from the fused op's hand-written backward where it runs (f32 on the
//! CPU), else from candle's autograd through the op-by-op velocity.

use std::sync::Arc;

use candle_core::{Result, Tensor};

use super::activation::tanh;
use super::fused_host::RowScale;
use super::gru_velocity_fused::fused_gru_velocity;
use crate::ode::AdjointRhs;

/// `d_b * factor_b * z * (h_tilde - h)` for row b of h (B, H), with durations d (B,)
/// in model time units.
///
/// Parameters, fused: [pre (B, 3H), U (3H, H) = [U_rz; U_n]]; taped:
/// [pre (B, 3H), U_rz (2H, H), U_n (H, H)] (see [`super::gru_cell::GruCell::params`]).
#[derive(Debug, Clone)]
pub struct GruVelocityAdjoint {
    pub hidden: usize,
    pub durations: Vec<f64>,
    pub fused: bool,
}

impl GruVelocityAdjoint {
    pub fn shared(self) -> Arc<dyn AdjointRhs> {
        Arc::new(self)
    }

    /// The op-by-op velocity from explicit weights (as [`super::gru_cell::GruCell::velocity`]).
    fn taped(&self, pre: &Tensor, u_rz: &Tensor, u_n: &Tensor, h: &Tensor) -> Result<Tensor> {
        let hd = self.hidden;
        let rz = candle_nn::ops::sigmoid(&(pre.narrow(1, 0, 2 * hd)? + h.matmul(&u_rz.t()?)?)?)?;
        let r = rz.narrow(1, 0, hd)?;
        let z = rz.narrow(1, hd, hd)?;
        let h_tilde = tanh(&(pre.narrow(1, 2 * hd, hd)? + (r * h)?.matmul(&u_n.t()?)?)?)?;
        z * (h_tilde - h)?
    }
}

impl AdjointRhs for GruVelocityAdjoint {
    fn eval_rows(&self, params: &[Tensor], _tau: &[f64], factor: &[f64], h: &Tensor) -> Result<Tensor> {
        if self.fused {
            return fused_gru_velocity(h, &params[0], &params[1], RowScale::product(&self.durations, factor));
        }
        let scale: Vec<f64> = self.durations.iter().zip(factor).map(|(d, f)| d * f).collect();
        let scale = Tensor::from_vec(scale, (h.dim(0)?, 1), h.device())?.to_dtype(h.dtype())?;
        self.taped(&params[0], &params[1], &params[2], h)?.broadcast_mul(&scale)
    }
}
