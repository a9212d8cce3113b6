//! The right-hand side of Extended ODE-GRU-D's decay-rate ODEs as one candle op with
//! a hand-derived backward pass (MODELS.md 2.4).
//!
//! Per variable j (the D input rates and then the D hidden rates, W = 2D columns),
//! solved over each row's own tau_b in [0, 1] from elapsed time `s0` to `s0 + dur`,
//! with the row's step factor f_b ([`crate::ode::RowwiseRhs`]):
//!
//! ```text
//! s = s0 + tau_b dur,   p = w_a a + w_s s + b,   da/dtau = f_b softplus(p) dur
//! ```
//!
//! The taped form records about 15 nodes per evaluation; this is one. `s0` and `dur`
//! are data (not differentiated). Backward, from g = dL/d(da/dtau), with
//! g' = g f_b dur sigmoid(p): d a = g' w_a, d w_a = sum_b g' a, d w_s = sum_b g' s,
//! d b = sum_b g'.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use crate::models::layers::fast_math::{sigmoid, softplus};
use crate::models::layers::fused_host::{f32_operand, tensor_f32, with_host_f32, SavedForward};

const OP: &str = "fused-decay-rate";

struct Saved {
    a: Vec<f32>,
    /// (B, W) the pre-activation p.
    p: Vec<f32>,
}

/// The op on (a (B, W), params (3, W) = [w_a; w_s; b], data (2, B, W) = [s0; dur]).
struct DecayRateOp {
    batch: usize,
    width: usize,
    /// Each row's time tau_b and step factor f_b.
    tau: Vec<f32>,
    factor: Vec<f32>,
    saved: SavedForward<Saved>,
}

impl DecayRateOp {
    /// Row `row`'s slice of a (B, W) array.
    fn row<'a>(&self, values: &'a [f32], row: usize) -> &'a [f32] {
        &values[row * self.width..(row + 1) * self.width]
    }

    fn forward(&self, a: &[f32], params: &[f32], data: &[f32]) -> (Vec<f32>, Saved) {
        let (w, n) = (self.width, self.batch * self.width);
        let (w_a, rest) = params.split_at(w);
        let (w_s, bias) = rest.split_at(w);
        let (s0, dur) = data.split_at(n);
        let mut p = vec![0f32; n];
        let mut out = vec![0f32; n];
        for row in 0..self.batch {
            let (tau, factor) = (self.tau[row], self.factor[row]);
            // A finished row (factor 0) has zero derivative; skip its arithmetic.
            if factor == 0.0 {
                continue;
            }
            let (a_r, s0_r, dur_r) = (self.row(a, row), self.row(s0, row), self.row(dur, row));
            let p_r = &mut p[row * w..(row + 1) * w];
            for j in 0..w {
                p_r[j] = w_a[j] * a_r[j] + w_s[j] * (s0_r[j] + tau * dur_r[j]) + bias[j];
            }
            let out_r = &mut out[row * w..(row + 1) * w];
            for j in 0..w {
                out_r[j] = softplus(p_r[j]) * dur_r[j] * factor;
            }
        }
        (out, Saved { a: a.to_vec(), p })
    }

    /// (d a, d params) from d out.
    fn backward(&self, saved: &Saved, params: &[f32], data: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (w, n) = (self.width, self.batch * self.width);
        let w_a = &params[..w];
        let (s0, dur) = data.split_at(n);
        let mut d_a = vec![0f32; n];
        let mut d_params = vec![0f32; 3 * w];
        let mut g = vec![0f32; w];
        for row in 0..self.batch {
            let (tau, factor) = (self.tau[row], self.factor[row]);
            if factor == 0.0 {
                continue;
            }
            let (a_r, s0_r, dur_r, p_r, grad_r) =
                (self.row(&saved.a, row), self.row(s0, row), self.row(dur, row), self.row(&saved.p, row), self.row(grad, row));
            for j in 0..w {
                g[j] = grad_r[j] * dur_r[j] * factor * sigmoid(p_r[j]);
            }
            let d_a_r = &mut d_a[row * w..(row + 1) * w];
            let (d_wa, rest) = d_params.split_at_mut(w);
            let (d_ws, d_b) = rest.split_at_mut(w);
            for j in 0..w {
                d_a_r[j] = g[j] * w_a[j];
                d_wa[j] += g[j] * a_r[j];
                d_ws[j] += g[j] * (s0_r[j] + tau * dur_r[j]);
                d_b[j] += g[j];
            }
        }
        (d_a, d_params)
    }
}

impl CustomOp3 for DecayRateOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let n = self.batch * self.width;
        let a = f32_operand(OP, "the rate state", s1, l1, n)?;
        let params = f32_operand(OP, "the parameters", s2, l2, 3 * self.width)?;
        let data = f32_operand(OP, "the elapsed times", s3, l3, 2 * n)?;
        let (out, saved) = self.forward(a, params, data);
        self.saved.store(OP, saved)?;
        Ok((CpuStorage::F32(out), Shape::from((self.batch, self.width))))
    }

    fn bwd(
        &self,
        _a: &Tensor,
        params: &Tensor,
        data: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let guard = self.saved.lock(OP)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let (d_a, d_params) = with_host_f32(params, |params| {
            with_host_f32(data, |data| with_host_f32(grad, |grad| self.backward(saved, params, data, grad)))
        })???;
        Ok((Some(tensor_f32(d_a, &[self.batch, self.width])?), Some(tensor_f32(d_params, params.dims())?), None))
    }
}

/// `f_b softplus(w_a a + w_s (s0 + tau_b dur) + b) dur` for the rate state `a` (B, W),
/// `params` (3, W) = [w_a; w_s; b], `data` (2, B, W) = [s0; dur] and each row's
/// `tau` and `factor` (B values). f32 on the CPU; differentiable with respect to `a`
/// and `params`.
pub fn fused_decay_rate(a: &Tensor, params: &Tensor, data: &Tensor, tau: &[f64], factor: &[f64]) -> Result<Tensor> {
    let (batch, width) = a.dims2()?;
    if params.dims() != [3, width] || data.dims() != [2, batch, width] || tau.len() != batch || factor.len() != batch {
        candle_core::bail!(
            "{OP}: a {:?}, params {:?}, data {:?}, {} times, {} factors do not fit (B, W), (3, W), (2, B, W), B, B",
            a.dims(), params.dims(), data.dims(), tau.len(), factor.len()
        );
    }
    let to_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect();
    let op = DecayRateOp { batch, width, tau: to_f32(tau), factor: to_f32(factor), saved: SavedForward::empty() };
    a.contiguous()?.apply_op3(&params.contiguous()?, &data.contiguous()?, op)
}
