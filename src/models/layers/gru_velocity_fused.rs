//! The GRU-D cell's velocity as one candle op with a hand-derived backward pass:
//! the right-hand side of ODE-GRU-D's hidden-state ODE (MODELS.md 2.3) and, plus h,
//! the GRU jump of ODE-RNN and the Latent ODE's encoders.
//!
//! The taped form ([`super::gru_cell::GruCell::velocity`]) records about 15 graph
//! nodes per evaluation, and an rk4 step evaluates it four times; here one
//! evaluation is one node. The solver's stages stay on candle's tape: only the
//! right-hand side is fused. With rows b of the batch and the input part
//! `pre = W_i u + b_i` (B, 3H) fixed over a solve:
//!
//! ```text
//! [r, z] = sigmoid(pre_rz + h U_rz^T),   n = tanh(pre_n + (r * h) U_n^T)
//! v_b    = s_b * z * (n - h)              (s_b: the row's duration, or 1)
//! ```
//!
//! Backward, from g = dL/dv (B, H), with g' = s g:
//!
//! ```text
//! d pre_n = g' z (1 - n^2),   d pre_z = g' (n - h) z (1 - z)
//! d(rh)   = d pre_n U_n,       d pre_r = d(rh) h r (1 - r)
//! d h     = -g' z + d(rh) r + [d pre_r, d pre_z] U_rz
//! d U_rz  = [d pre_r, d pre_z]^T h,   d U_n = d pre_n^T (r h)
//! ```
//!
//! `tests/ode_fused.rs` checks values and every gradient against the taped form.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use super::fast_math::{map_in_place, sigmoid, tanh};
use super::fused_host::{add_column_sums, f32_operand, repeat_rows, tensor_f32, with_host_f32, ActiveRows, RowScale, SavedForward};
use crate::util::gemm::{matmul, MatRef};

const OP: &str = "fused-gru-velocity";

/// What the backward pass needs from the forward pass (active rows only).
pub(crate) struct Saved {
    active: ActiveRows,
    h: Vec<f32>,
    /// (B, 2H) the gates [r, z].
    rz: Vec<f32>,
    /// (B, H) r * h and the candidate n.
    rh: Vec<f32>,
    n: Vec<f32>,
}

/// The op on (h (B, H), pre (B, 3H), u (3H, H) = [U_rz; U_n]) -> v (B, H).
/// Rows whose scale is 0 are skipped (their velocity is 0).
pub(crate) struct GruVelocityOp {
    batch: usize,
    hidden: usize,
    scale: RowScale,
    saved: SavedForward<Saved>,
}

impl GruVelocityOp {
    /// The op for a batch of `batch` rows of width `hidden`, rows scaled by `scale`.
    pub(crate) fn new(batch: usize, hidden: usize, scale: RowScale) -> Self {
        Self { batch, hidden, scale, saved: SavedForward::empty() }
    }

    /// The forward pass on the active rows; `scale` is theirs, compacted.
    pub(crate) fn forward(&self, active: ActiveRows, h: &[f32], pre: &[f32], u: &[f32]) -> (Vec<f32>, Saved) {
        let (b, hd) = (active.count(), self.hidden);
        let scale = active.compact_scale(&self.scale);
        let (h, pre) = (active.gather(h, hd), active.gather(pre, 3 * hd));
        let (h, pre) = (&*h, &*pre);
        let (u_rz, u_n) = u.split_at(2 * hd * hd);
        // [r, z] pre-activations: pre_rz + h U_rz^T.
        let mut rz = Vec::with_capacity(b * 2 * hd);
        for row in pre.chunks_exact(3 * hd) {
            rz.extend_from_slice(&row[..2 * hd]);
        }
        matmul(&mut rz, 2 * hd, true, MatRef::new(h, b, hd), MatRef::transpose_of(u_rz, hd, 2 * hd), 1);
        map_in_place(&mut rz, sigmoid);
        let mut rh = vec![0f32; b * hd];
        let mut n = Vec::with_capacity(b * hd);
        for row in 0..b {
            let r = &rz[row * 2 * hd..row * 2 * hd + hd];
            let h_row = &h[row * hd..(row + 1) * hd];
            rh[row * hd..(row + 1) * hd].iter_mut().zip(r.iter().zip(h_row)).for_each(|(o, (r, h))| *o = r * h);
            n.extend_from_slice(&pre[row * 3 * hd + 2 * hd..(row + 1) * 3 * hd]);
        }
        matmul(&mut n, hd, true, MatRef::new(&rh, b, hd), MatRef::transpose_of(u_n, hd, hd), 1);
        map_in_place(&mut n, tanh);
        let mut v = vec![0f32; b * hd];
        for row in 0..b {
            let s = scale.get(row);
            let z = &rz[row * 2 * hd + hd..(row + 1) * 2 * hd];
            for j in 0..hd {
                let i = row * hd + j;
                v[i] = s * z[j] * (n[i] - h[i]);
            }
        }
        let v = active.scatter(v, hd);
        (v, Saved { active, h: h.to_vec(), rz, rh, n })
    }

    /// (d h, d pre, d u) from d v.
    pub(crate) fn backward(&self, saved: &Saved, u: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let Saved { active, h, rz, rh, n } = saved;
        let (b, hd) = (active.count(), self.hidden);
        let scale = active.compact_scale(&self.scale);
        let grad = active.gather(grad, hd);
        let (u_rz, u_n) = u.split_at(2 * hd * hd);
        let mut d_pre = vec![0f32; b * 3 * hd];
        let mut d_h = vec![0f32; b * hd];
        for row in 0..b {
            let s = scale.get(row);
            for j in 0..hd {
                let i = row * hd + j;
                let g = s * grad[i];
                let z = rz[row * 2 * hd + hd + j];
                d_pre[row * 3 * hd + 2 * hd + j] = g * z * (1.0 - n[i] * n[i]);
                d_pre[row * 3 * hd + hd + j] = g * (n[i] - h[i]) * z * (1.0 - z);
                d_h[i] = -g * z;
            }
        }
        let mut d_rh = vec![0f32; b * hd];
        matmul(&mut d_rh, hd, false, MatRef::new(&d_pre[2 * hd..], b, hd).with_stride(3 * hd), MatRef::new(u_n, hd, hd), 1);
        for row in 0..b {
            for j in 0..hd {
                let i = row * hd + j;
                let r = rz[row * 2 * hd + j];
                d_pre[row * 3 * hd + j] = d_rh[i] * h[i] * r * (1.0 - r);
                d_h[i] += d_rh[i] * r;
            }
        }
        let d_pre_rz = MatRef::new(&d_pre, b, 2 * hd).with_stride(3 * hd);
        matmul(&mut d_h, hd, true, d_pre_rz, MatRef::new(u_rz, 2 * hd, hd), 1);
        let mut d_u = vec![0f32; 3 * hd * hd];
        let (d_u_rz, d_u_n) = d_u.split_at_mut(2 * hd * hd);
        let d_pre_t = |offset: usize, cols: usize| MatRef::transpose_of(&d_pre[offset..], cols, b).with_stride(3 * hd);
        matmul(d_u_rz, hd, false, d_pre_t(0, 2 * hd), MatRef::new(h, b, hd), 1);
        matmul(d_u_n, hd, false, d_pre_t(2 * hd, hd), MatRef::new(rh, b, hd), 1);
        (active.scatter(d_h, hd), active.scatter(d_pre, 3 * hd), d_u)
    }
}

impl CustomOp3 for GruVelocityOp {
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
        let (b, hd) = (self.batch, self.hidden);
        let h = f32_operand(OP, "h", s1, l1, b * hd)?;
        let pre = f32_operand(OP, "the input part", s2, l2, b * 3 * hd)?;
        let u = f32_operand(OP, "the recurrent weights", s3, l3, 3 * hd * hd)?;
        let (v, saved) = self.forward(ActiveRows::of(&self.scale, b), h, pre, u);
        self.saved.store(OP, saved)?;
        Ok((CpuStorage::F32(v), Shape::from((b, hd))))
    }

    fn bwd(
        &self,
        _h: &Tensor,
        _pre: &Tensor,
        u: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, hd) = (self.batch, self.hidden);
        let guard = self.saved.lock(OP)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let (d_h, d_pre, d_u) = with_host_f32(u, |u| with_host_f32(grad, |grad| self.backward(saved, u, grad)))??;
        Ok((
            Some(tensor_f32(d_h, &[b, hd])?),
            Some(tensor_f32(d_pre, &[b, 3 * hd])?),
            Some(tensor_f32(d_u, u.dims())?),
        ))
    }
}

/// `s_b * z * (h_tilde - h)` for the GRU cell with input part `pre` (B, 3H), rows
/// [r; z; candidate], and recurrent weights `u` (3H, H) = [U_rz; U_n]; `h` (B, H).
/// f32 on the CPU; differentiable with respect to all three tensors.
pub fn fused_gru_velocity(h: &Tensor, pre: &Tensor, u: &Tensor, scale: RowScale) -> Result<Tensor> {
    let (batch, hidden) = h.dims2()?;
    scale.check(OP, batch)?;
    if pre.dims() != [batch, 3 * hidden] || u.dims() != [3 * hidden, hidden] {
        candle_core::bail!("{OP}: h {:?}, pre {:?}, u {:?} do not fit (B, H), (B, 3H), (3H, H)", h.dims(), pre.dims(), u.dims());
    }
    let op = GruVelocityOp { batch, hidden, scale, saved: SavedForward::empty() };
    h.contiguous()?.apply_op3(&pre.contiguous()?, &u.contiguous()?, op)
}

/// A whole GRU step from a data input as one op: `h' = h + z (h_tilde - h)` with the
/// input part `pre = x W_i^T + b_i` computed inside, for inputs that need no gradient
/// (ODE-RNN's [x m; m], the Latent ODE's RNN encoder input). On (h (B, H), x (B, I),
/// packed [W_i (3H, I); b_i (3H); U_rz (2H, H); U_n (H, H)]) -> h' (B, H); the
/// gradients are those of the velocity plus the identity for h, and d W_i = d pre^T x,
/// d b_i = sum_b d pre. Saves the taped linear layer and the add of every jump.
struct GruStepOp {
    velocity: GruVelocityOp,
    layout: GruStepLayout,
    /// The data input, kept for the weight gradient.
    x: SavedForward<Vec<f32>>,
}

impl GruStepOp {
    fn name(&self) -> &'static str {
        "fused-gru-step"
    }
}

/// The packed parameters `[W_i (3H, I); b_i (3H); U (3H, H)]` of a GRU step from a data
/// input (the fused step here and the fused scan of [`super::gru_scan_fused`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct GruStepLayout {
    pub hidden: usize,
    pub input: usize,
}

impl GruStepLayout {
    /// Number of packed values.
    pub fn count(&self) -> usize {
        let hd = self.hidden;
        3 * hd * self.input + 3 * hd + 3 * hd * hd
    }

    /// `(W_i, b_i, U)` of the packed values (or of their gradient).
    pub fn split<'a>(&self, packed: &'a [f32]) -> (&'a [f32], &'a [f32], &'a [f32]) {
        let (w_i, rest) = packed.split_at(3 * self.hidden * self.input);
        let (b_i, u) = rest.split_at(3 * self.hidden);
        (w_i, b_i, u)
    }

    /// `pre = x W_i^T + b_i` (B, 3H) for the data input `x` (B, I) of `rows` rows.
    pub fn input_part(&self, packed: &[f32], x: &[f32], rows: usize) -> Vec<f32> {
        let (w_i, b_i, _) = self.split(packed);
        let mut pre = repeat_rows(b_i, rows);
        matmul(&mut pre, 3 * self.hidden, true, MatRef::new(x, rows, self.input), MatRef::transpose_of(w_i, self.input, 3 * self.hidden), 1);
        pre
    }

    /// Writes (or, with `accumulate`, adds) d W_i = d pre^T x and adds d b_i = sum_b d pre
    /// into the packed gradient `d_packed`, for `rows` rows of `d_pre` (B, 3H) and `x` (B, I).
    pub fn add_input_gradients(&self, d_packed: &mut [f32], d_pre: &[f32], x: &[f32], rows: usize, accumulate: bool) {
        let (hd, i) = (self.hidden, self.input);
        let (d_w_i, rest) = d_packed.split_at_mut(3 * hd * i);
        matmul(d_w_i, i, accumulate, MatRef::transpose_of(d_pre, 3 * hd, rows), MatRef::new(x, rows, i), 1);
        add_column_sums(&mut rest[..3 * hd], d_pre);
    }
}

impl CustomOp3 for GruStepOp {
    fn name(&self) -> &'static str {
        GruStepOp::name(self)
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
        let op = GruStepOp::name(self);
        let (b, hd, i) = (self.velocity.batch, self.velocity.hidden, self.layout.input);
        let h = f32_operand(op, "h", s1, l1, b * hd)?;
        let x = f32_operand(op, "the input", s2, l2, b * i)?;
        let packed = f32_operand(op, "the packed parameters", s3, l3, self.layout.count())?;
        let pre = self.layout.input_part(packed, x, b);
        let (_, _, u) = self.layout.split(packed);
        let (mut v, saved) = self.velocity.forward(ActiveRows::of(&RowScale::none(), b), h, &pre, u);
        v.iter_mut().zip(h).for_each(|(v, h)| *v += h);
        self.velocity.saved.store(op, saved)?;
        self.x.store(op, x.to_vec())?;
        Ok((CpuStorage::F32(v), Shape::from((b, hd))))
    }

    fn bwd(&self, _h: &Tensor, _x: &Tensor, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let op = GruStepOp::name(self);
        let (b, hd) = (self.velocity.batch, self.velocity.hidden);
        let guard = self.velocity.saved.lock(op)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{op}: backward before forward")))?;
        let (d_h, d_pre, d_u) = with_host_f32(packed, |packed| {
            with_host_f32(grad, |grad| {
                let (_, _, u) = self.layout.split(packed);
                let (mut d_h, d_pre, d_u) = self.velocity.backward(saved, u, grad);
                d_h.iter_mut().zip(grad).for_each(|(d, g)| *d += g);
                (d_h, d_pre, d_u)
            })
        })??;
        let x_guard = self.x.lock(op)?;
        let x = x_guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{op}: backward before forward")))?;
        let mut d_packed = vec![0f32; self.layout.count()];
        self.layout.add_input_gradients(&mut d_packed, &d_pre, x, b, false);
        let u_start = d_packed.len() - d_u.len();
        d_packed[u_start..].copy_from_slice(&d_u);
        Ok((Some(tensor_f32(d_h, &[b, hd])?), None, Some(tensor_f32(d_packed, packed.dims())?)))
    }
}


/// One GRU step `h + z (h_tilde - h)` for state `h` (B, H) and data input `x` (B, I)
/// (not differentiated), with `packed` from [`pack`](super::fused_host::pack) of `[W_i, b_i, U]`. f32 on the CPU.
pub fn fused_gru_step(h: &Tensor, x: &Tensor, packed: &Tensor) -> Result<Tensor> {
    let (batch, hidden) = h.dims2()?;
    let (xb, input) = x.dims2()?;
    let velocity = GruVelocityOp { batch, hidden, scale: RowScale::none(), saved: SavedForward::empty() };
    let op = GruStepOp { velocity, layout: GruStepLayout { hidden, input }, x: SavedForward::empty() };
    if xb != batch || packed.elem_count() != op.layout.count() {
        candle_core::bail!("fused-gru-step: h {:?}, x {:?} and {} parameters do not fit", h.dims(), x.dims(), packed.elem_count());
    }
    h.contiguous()?.apply_op3(&x.contiguous()?, &packed.contiguous()?, op)
}
