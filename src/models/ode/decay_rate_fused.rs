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
use crate::models::layers::fused_host::{add_column_sums, f32_operand, host_f32, tensor_f32, SavedForward};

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
    fn elapsed(&self, data: &[f32], i: usize) -> f32 {
        let n = self.batch * self.width;
        data[i] + self.tau[i / self.width] * data[n + i]
    }

    fn forward(&self, a: &[f32], params: &[f32], data: &[f32]) -> (Vec<f32>, Saved) {
        let (w, n) = (self.width, self.batch * self.width);
        let (w_a, rest) = params.split_at(w);
        let (w_s, b) = rest.split_at(w);
        let dur = &data[n..];
        let mut p = vec![0f32; n];
        let mut out = vec![0f32; n];
        for i in 0..n {
            let j = i % w;
            p[i] = w_a[j] * a[i] + w_s[j] * self.elapsed(data, i) + b[j];
            out[i] = softplus(p[i]) * dur[i] * self.factor[i / w];
        }
        (out, Saved { a: a.to_vec(), p })
    }

    /// (d a, d params) from d out.
    fn backward(&self, saved: &Saved, params: &[f32], data: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (w, n) = (self.width, self.batch * self.width);
        let w_a = &params[..w];
        let dur = &data[n..];
        let mut d_a = vec![0f32; n];
        let mut d_p = vec![0f32; n];
        let (mut by_a, mut by_s) = (vec![0f32; n], vec![0f32; n]);
        for i in 0..n {
            let g = grad[i] * dur[i] * self.factor[i / w] * sigmoid(saved.p[i]);
            d_p[i] = g;
            d_a[i] = g * w_a[i % w];
            by_a[i] = g * saved.a[i];
            by_s[i] = g * self.elapsed(data, i);
        }
        let mut d_params = vec![0f32; 3 * w];
        let (d_wa, rest) = d_params.split_at_mut(w);
        let (d_ws, d_b) = rest.split_at_mut(w);
        add_column_sums(d_wa, &by_a);
        add_column_sums(d_ws, &by_s);
        add_column_sums(d_b, &d_p);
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
        let (d_a, d_params) = self.backward(saved, &host_f32(params)?, &host_f32(data)?, &host_f32(grad)?);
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
