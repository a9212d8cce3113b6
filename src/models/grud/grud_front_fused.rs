//! One step of GRU-D's decay-and-impute front (MODELS.md 2.1, shared by ODE-GRU-D)
//! as one candle op with a hand-derived backward pass.
//!
//! The taped front ([`super::grud::GrudFront::prepare_step`]) records about 18 graph
//! nodes per step; this op is one. For step t with data x, (1 - m) x_last, m and
//! delta (B, D) held in the op:
//!
//! ```text
//! s = w_x * delta + b_x,   g_x = exp(-relu(s)),   x_hat = x + g_x * x_last_missing
//! q = delta W_h^T + b_h,   g_h = exp(-relu(q)),   h_hat = g_h * h
//! pre = [x_hat, m] W_i^T + b_i                    (B, 3H): the gates' input part
//! out = [h_hat, pre]                              (B, 4H)
//! ```
//!
//! Backward, from [d h_hat, d pre]: d h = d h_hat g_h; d q = d h_hat h g_h' ;
//! d W_h = d q^T delta; d W_i = d pre^T u; d u = d pre W_i; d s = d u[:, :D]
//! x_last_missing g_x'; d w_x = sum_b d s delta, with g' = -g where the rate is
//! >= 0 and 0 elsewhere (candle's relu passes the gradient at 0).

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use crate::models::layers::fast_math::{decay, decay_slope};
use crate::models::layers::fused_host::{add_column_sums, f32_operand, host_f32, repeat_rows, tensor_f32, with_host_f32, SavedForward};
use crate::data::batch::Batch;
use crate::util::gemm::{matmul, MatRef};

const OP: &str = "fused-grud-front";


/// Sizes: batch B, channels D, hidden H.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrontDims {
    pub batch: usize,
    pub channels: usize,
    pub hidden: usize,
}

impl FrontDims {
    /// Lengths of w_x, b_x, w_h, b_h, w_i, b_i in the packed parameters.
    fn lens(&self) -> [usize; 6] {
        let (d, h) = (self.channels, self.hidden);
        [d, d, h * d, h, 3 * h * 2 * d, 3 * h]
    }

    pub fn param_count(&self) -> usize {
        self.lens().iter().sum()
    }

    fn split<'a>(&self, packed: &'a [f32]) -> [&'a [f32]; 6] {
        let mut rest = packed;
        self.lens().map(|len| {
            let (head, tail) = rest.split_at(len);
            rest = tail;
            head
        })
    }
}

/// One step's data, (B, D) each, row-major f32.
#[derive(Debug, Clone)]
pub struct FrontStep {
    x: Vec<f32>,
    x_last_missing: Vec<f32>,
    m: Vec<f32>,
    delta: Vec<f32>,
}

impl FrontStep {
    /// Step `t` of an f32 batch.
    pub fn of(batch: &Batch, t: usize) -> Result<Self> {
        Ok(Self {
            x: host_f32(&batch.x[t])?,
            x_last_missing: host_f32(&batch.x_last_missing[t])?,
            m: host_f32(&batch.m[t])?,
            delta: host_f32(&batch.delta[t])?,
        })
    }
}

struct Saved {
    h: Vec<f32>,
    s: Vec<f32>,
    g_x: Vec<f32>,
    /// (B, 2D) [x_hat, m].
    u: Vec<f32>,
    q: Vec<f32>,
    g_h: Vec<f32>,
}

/// The op on (h (B, H), packed parameters (P,)) -> [h_hat, pre] (B, 4H).
struct GrudFrontOp {
    dims: FrontDims,
    step: Arc<FrontStep>,
    saved: SavedForward<Saved>,
}

impl GrudFrontOp {
    fn forward(&self, h: &[f32], packed: &[f32]) -> (Vec<f32>, Saved) {
        let FrontDims { batch: b, channels: d, hidden: hd } = self.dims;
        let [w_x, b_x, w_h, b_h, w_i, b_i] = self.dims.split(packed);
        let st = &*self.step;
        let mut s = vec![0f32; b * d];
        for row in 0..b {
            for j in 0..d {
                let i = row * d + j;
                s[i] = w_x[j] * st.delta[i] + b_x[j];
            }
        }
        let mut q: Vec<f32> = repeat_rows(b_h, b);
        matmul(&mut q, hd, true, MatRef::new(&st.delta, b, d), MatRef::transpose_of(w_h, d, hd), 1);
        front_from_rates(self.dims, st, h, s, q, w_i, b_i)
    }

    /// (d h, d packed) from d out.
    fn backward(&self, saved: &Saved, packed: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let FrontDims { batch: b, channels: d, hidden: hd } = self.dims;
        let [_, _, _, _, w_i, _] = self.dims.split(packed);
        let st = &*self.step;
        let mut d_packed = vec![0f32; self.dims.param_count()];
        let mut rest = d_packed.as_mut_slice();
        let [gw_x, gb_x, gw_h, gb_h, gw_i, gb_i] = self.dims.lens().map(|len| {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
            rest = tail;
            head
        });
        let (d_h, d_s, d_q) = front_backward(self.dims, st, saved, w_i, grad, gw_i, gb_i);
        matmul(gw_h, d, false, MatRef::transpose_of(&d_q, hd, b), MatRef::new(&st.delta, b, d), 1);
        add_column_sums(gb_h, &d_q);
        for i in 0..b * d {
            gw_x[i % d] += d_s[i] * st.delta[i];
            gb_x[i % d] += d_s[i];
        }
        (d_h, d_packed)
    }
}

impl CustomOp2 for GrudFrontOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let FrontDims { batch, hidden, .. } = self.dims;
        let h = f32_operand(OP, "h", s1, l1, batch * hidden)?;
        let packed = f32_operand(OP, "the packed parameters", s2, l2, self.dims.param_count())?;
        let (out, saved) = self.forward(h, packed);
        self.saved.store(OP, saved)?;
        Ok((CpuStorage::F32(out), Shape::from((batch, 4 * hidden))))
    }

    fn bwd(&self, _h: &Tensor, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let guard = self.saved.lock(OP)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let (d_h, d_packed) = with_host_f32(packed, |packed| with_host_f32(grad, |grad| self.backward(saved, packed, grad)))??;
        Ok((
            Some(tensor_f32(d_h, &[self.dims.batch, self.dims.hidden])?),
            Some(tensor_f32(d_packed, &[self.dims.param_count()])?),
        ))
    }
}


/// `[h_hat, pre]` (B, 4H) for step data `step`, state `h` (B, H) and `packed` from
/// [`pack`](crate::models::layers::fused_host::pack) of `[w_x, b_x, w_h, b_h, w_i, b_i]`. f32 on the CPU; differentiable with respect to `h` and `packed`.
pub fn fused_grud_front(h: &Tensor, packed: &Tensor, step: Arc<FrontStep>, dims: FrontDims) -> Result<Tensor> {
    if h.dims() != [dims.batch, dims.hidden] || packed.elem_count() != dims.param_count() || step.x.len() != dims.batch * dims.channels {
        candle_core::bail!("{OP}: h {:?} and {} parameters do not fit {dims:?}", h.dims(), packed.elem_count());
    }
    let op = GrudFrontOp { dims, step, saved: SavedForward::empty() };
    h.contiguous()?.apply_op2(&packed.contiguous()?, op)
}

/// Extended ODE-GRU-D's step front (MODELS.md 2.4): the same imputation and decay of
/// h, with rates that come from the decay ODEs instead of affine maps of delta:
/// `s = a_x`, `q = a_h W_m^T + b_m` for `rates` = [a_x, a_h] (B, 2D). One op on
/// (h (B, H), rates (B, 2D), packed [W_m (H, D), b_m (H), w_i (3H, 2D), b_i (3H)]) ->
/// [h_hat, pre] (B, 4H), differentiable with respect to all three.
struct RateFrontOp {
    dims: FrontDims,
    step: Arc<FrontStep>,
    saved: SavedForward<(Saved, Vec<f32>)>,
}

impl RateFrontOp {
    fn lens(&self) -> [usize; 4] {
        let (d, h) = (self.dims.channels, self.dims.hidden);
        [h * d, h, 3 * h * 2 * d, 3 * h]
    }

    fn param_count(&self) -> usize {
        self.lens().iter().sum()
    }

    fn forward(&self, h: &[f32], rates: &[f32], packed: &[f32]) -> (Vec<f32>, Saved, Vec<f32>) {
        let FrontDims { batch: b, channels: d, hidden: hd } = self.dims;
        let (w_m, rest) = packed.split_at(hd * d);
        let (b_m, rest) = rest.split_at(hd);
        let (w_i, b_i) = rest.split_at(3 * hd * 2 * d);
        let st = &*self.step;
        let (mut s, mut a_h) = (vec![0f32; b * d], vec![0f32; b * d]);
        for row in 0..b {
            s[row * d..(row + 1) * d].copy_from_slice(&rates[row * 2 * d..row * 2 * d + d]);
            a_h[row * d..(row + 1) * d].copy_from_slice(&rates[row * 2 * d + d..(row + 1) * 2 * d]);
        }
        let mut q: Vec<f32> = repeat_rows(b_m, b);
        matmul(&mut q, hd, true, MatRef::new(&a_h, b, d), MatRef::transpose_of(w_m, d, hd), 1);
        let (out, saved) = front_from_rates(self.dims, st, h, s, q, w_i, b_i);
        (out, saved, a_h)
    }
}

/// The shared part of both fronts: decays from the rates s (B, D) and q (B, H),
/// imputation, h_hat and the input projection.
fn front_from_rates(dims: FrontDims, st: &FrontStep, h: &[f32], s: Vec<f32>, q: Vec<f32>, w_i: &[f32], b_i: &[f32]) -> (Vec<f32>, Saved) {
    let FrontDims { batch: b, channels: d, hidden: hd } = dims;
    let g_x: Vec<f32> = s.iter().map(|&v| decay(v)).collect();
    let mut u = vec![0f32; b * 2 * d];
    for row in 0..b {
        for j in 0..d {
            let i = row * d + j;
            u[row * 2 * d + j] = st.x[i] + g_x[i] * st.x_last_missing[i];
            u[row * 2 * d + d + j] = st.m[i];
        }
    }
    let g_h: Vec<f32> = q.iter().map(|&v| decay(v)).collect();
    let mut out = vec![0f32; b * 4 * hd];
    for row in 0..b {
        let o = &mut out[row * 4 * hd..row * 4 * hd + hd];
        for j in 0..hd {
            o[j] = g_h[row * hd + j] * h[row * hd + j];
        }
        out[row * 4 * hd + hd..(row + 1) * 4 * hd].copy_from_slice(b_i);
    }
    matmul(&mut out[hd..], 4 * hd, true, MatRef::new(&u, b, 2 * d), MatRef::transpose_of(w_i, 2 * d, 3 * hd), 1);
    (out, Saved { h: h.to_vec(), s, g_x, u, q, g_h })
}

/// The shared backward of both fronts: (d h, d s (B, D), d q (B, H)), and the input
/// projection's gradients added to `gw_i`, `gb_i`.
fn front_backward(dims: FrontDims, st: &FrontStep, saved: &Saved, w_i: &[f32], grad: &[f32], gw_i: &mut [f32], gb_i: &mut [f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let FrontDims { batch: b, channels: d, hidden: hd } = dims;
    let (mut d_h, mut d_q) = (vec![0f32; b * hd], vec![0f32; b * hd]);
    for row in 0..b {
        for j in 0..hd {
            let i = row * hd + j;
            let g = grad[row * 4 * hd + j];
            d_h[i] = g * saved.g_h[i];
            d_q[i] = g * saved.h[i] * decay_slope(saved.q[i], saved.g_h[i]);
        }
    }
    let d_pre = MatRef::new(&grad[hd..], b, 3 * hd).with_stride(4 * hd);
    matmul(gw_i, 2 * d, true, MatRef::transpose_of(&grad[hd..], 3 * hd, b).with_stride(4 * hd), MatRef::new(&saved.u, b, 2 * d), 1);
    for row in 0..b {
        gb_i.iter_mut().zip(&grad[row * 4 * hd + hd..(row + 1) * 4 * hd]).for_each(|(o, v)| *o += v);
    }
    let mut d_s = vec![0f32; b * d];
    matmul(&mut d_s, d, false, d_pre, MatRef::new(w_i, 3 * hd, d).with_stride(2 * d), 1);
    for i in 0..b * d {
        d_s[i] *= st.x_last_missing[i] * decay_slope(saved.s[i], saved.g_x[i]);
    }
    (d_h, d_s, d_q)
}

impl candle_core::CustomOp3 for RateFrontOp {
    fn name(&self) -> &'static str {
        "fused-rate-front"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout, s3: &CpuStorage, l3: &Layout) -> Result<(CpuStorage, Shape)> {
        let FrontDims { batch, channels, hidden } = self.dims;
        let op = self.name();
        let h = f32_operand(op, "h", s1, l1, batch * hidden)?;
        let rates = f32_operand(op, "the rates", s2, l2, batch * 2 * channels)?;
        let packed = f32_operand(op, "the packed parameters", s3, l3, self.param_count())?;
        let (out, saved, a_h) = self.forward(h, rates, packed);
        self.saved.store(op, (saved, a_h))?;
        Ok((CpuStorage::F32(out), Shape::from((batch, 4 * hidden))))
    }

    fn bwd(&self, _h: &Tensor, _rates: &Tensor, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let FrontDims { batch: b, channels: d, hidden: hd } = self.dims;
        let guard = self.saved.lock(self.name())?;
        let (saved, a_h) = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{}: backward before forward", self.name())))?;
        let packed_host = host_f32(packed)?;
        let grad = host_f32(grad)?;
        let w_m = &packed_host[..hd * d];
        let w_i = &packed_host[hd * d + hd..hd * d + hd + 3 * hd * 2 * d];
        let mut d_packed = vec![0f32; self.param_count()];
        let (gw_m, rest) = d_packed.split_at_mut(hd * d);
        let (gb_m, rest) = rest.split_at_mut(hd);
        let (gw_i, gb_i) = rest.split_at_mut(3 * hd * 2 * d);
        let (d_h, d_s, d_q) = front_backward(self.dims, &self.step, saved, w_i, &grad, gw_i, gb_i);
        matmul(gw_m, d, false, MatRef::transpose_of(&d_q, hd, b), MatRef::new(a_h, b, d), 1);
        add_column_sums(gb_m, &d_q);
        let mut d_a_h = vec![0f32; b * d];
        matmul(&mut d_a_h, d, false, MatRef::new(&d_q, b, hd), MatRef::new(w_m, hd, d), 1);
        let mut d_rates = vec![0f32; b * 2 * d];
        for row in 0..b {
            d_rates[row * 2 * d..row * 2 * d + d].copy_from_slice(&d_s[row * d..(row + 1) * d]);
            d_rates[row * 2 * d + d..(row + 1) * 2 * d].copy_from_slice(&d_a_h[row * d..(row + 1) * d]);
        }
        Ok((
            Some(tensor_f32(d_h, &[b, hd])?),
            Some(tensor_f32(d_rates, &[b, 2 * d])?),
            Some(tensor_f32(d_packed, &[self.param_count()])?),
        ))
    }
}


/// `[h_hat, pre]` (B, 4H) from the decay ODEs' `rates` [a_x, a_h] (B, 2D), the state
/// `h` (B, H) and `packed` from [`pack`](crate::models::layers::fused_host::pack) of `[W_m, b_m, w_i, b_i]`. f32 on the CPU.
pub fn fused_rate_front(h: &Tensor, rates: &Tensor, packed: &Tensor, step: Arc<FrontStep>, dims: FrontDims) -> Result<Tensor> {
    let op = RateFrontOp { dims, step, saved: SavedForward::empty() };
    if h.dims() != [dims.batch, dims.hidden] || rates.dims() != [dims.batch, 2 * dims.channels] || packed.elem_count() != op.param_count() {
        candle_core::bail!("fused-rate-front: h {:?}, rates {:?} and {} parameters do not fit {dims:?}", h.dims(), rates.dims(), packed.elem_count());
    }
    h.contiguous()?.apply_op3(&rates.contiguous()?, &packed.contiguous()?, op)
}
