//! GRU-D's whole recurrence as one candle op with a hand-derived backward pass
//! (backpropagation through time), the way cuDNN fuses its RNNs.
//!
//! The taped path ([`super::grud::GruD::encode_taped`]) records about 30 graph
//! nodes per step; at PhysioNet's sizes (B = 64, H = 64, T = 49) candle's
//! per-node allocation and dispatch cost more than the arithmetic. This kernel
//! computes the same function on plain slices:
//!
//! - everything that does not depend on the hidden state (input decay and
//!   imputation, the hidden decays, the gates' input projections) is done for all
//!   T x B rows at once in two large matrix products;
//! - the loop over steps does only the two recurrent products and the gates;
//! - the backward loop does the two transposed recurrent products; every weight
//!   gradient is one large product over all steps after the loop.
//!
//! Its exp, sigmoid and tanh are [`crate::models::layers::fast_math`]'s vectorised ones. It is
//! used for f32 on the CPU. `tests/grud_fused.rs` checks its value and every
//! parameter gradient against the taped path. The equations are those of
//! [`super::grud`]; with rows r = t B + b (step-major), for step t:
//!
//! ```text
//! s = w_x * delta + b_x,   g_x = exp(-relu(s)),   x_hat = x + g_x * x_last_missing
//! q = delta W_h^T + b_h,   g_h = exp(-relu(q)),   h_hat = g_h * h
//! p = [x_hat, m] W_i^T + b_i                               (B, 3H): [r; z; n] parts
//! [r, z] = sigmoid(p_rz + h_hat U_rz^T),  n = tanh(p_n + (r * h_hat) U_n^T)
//! h' = h_hat + z (n - h_hat) where the step is real, h where it is padding
//! ```

use std::sync::{Arc, Mutex};

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

use crate::data::batch::Batch;
use crate::models::layers::fast_math::{decay, decay_slope, map_in_place, sigmoid, tanh};
use crate::models::layers::fused_host::pack;
use crate::util::gemm::{matmul, MatRef};

/// Sizes of one fused GRU-D pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FusedDims {
    /// Batch size B.
    pub batch: usize,
    /// Padded steps T.
    pub steps: usize,
    /// Input channels D.
    pub channels: usize,
    /// Hidden size H.
    pub hidden: usize,
}

impl FusedDims {
    fn of(batch: &Batch, hidden: usize) -> Self {
        Self { batch: batch.size(), steps: batch.steps(), channels: batch.channels(), hidden }
    }

    /// T x B, the number of (step, patient) rows.
    fn rows(&self) -> usize {
        self.steps * self.batch
    }

    /// Lengths of the parameters in their packed order (see `GrudParams`).
    fn param_lens(&self) -> [usize; 8] {
        let (d, h) = (self.channels, self.hidden);
        [d, d, h * d, h, 3 * h * 2 * d, 3 * h, 2 * h * h, h * h]
    }

    /// Length of the packed parameter vector.
    fn param_count(&self) -> usize {
        self.param_lens().iter().sum()
    }
}

/// GRU-D's parameters as slices of the packed vector, in this order:
/// `w_x` (D), `b_x` (D), `w_h` (H, D), `b_h` (H), `w_i` (3H, 2D), `b_i` (3H),
/// `u_rz` (2H, H), `u_n` (H, H); matrices row-major as candle stores them.
struct GrudParams<'a> {
    w_x: &'a [f32],
    b_x: &'a [f32],
    w_h: &'a [f32],
    b_h: &'a [f32],
    w_i: &'a [f32],
    b_i: &'a [f32],
    u_rz: &'a [f32],
    u_n: &'a [f32],
}

/// Splits the packed parameter vector into its eight parts.
fn split_packed<'a>(packed: &'a [f32], dims: &FusedDims) -> [&'a [f32]; 8] {
    let mut rest = packed;
    dims.param_lens().map(|len| {
        let (head, tail) = rest.split_at(len);
        rest = tail;
        head
    })
}

/// Splits the packed gradient vector into its eight parts, as [`split_packed`].
fn split_packed_mut<'a>(packed: &'a mut [f32], dims: &FusedDims) -> [&'a mut [f32]; 8] {
    let mut rest = packed;
    dims.param_lens().map(|len| {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
        rest = tail;
        head
    })
}

impl<'a> GrudParams<'a> {
    fn new(packed: &'a [f32], dims: &FusedDims) -> Self {
        let [w_x, b_x, w_h, b_h, w_i, b_i, u_rz, u_n] = split_packed(packed, dims);
        Self { w_x, b_x, w_h, b_h, w_i, b_i, u_rz, u_n }
    }
}

/// A batch's data in host memory, step-major: row t B + b holds patient b at step t.
#[derive(Debug, Clone)]
struct FusedSteps {
    dims: FusedDims,
    /// (TB, D) z-scored values, 0 where unobserved.
    x: Vec<f32>,
    /// (TB, D) (1 - m) x_last.
    x_last_missing: Vec<f32>,
    /// (TB, D) observation mask.
    m: Vec<f32>,
    /// (TB, D) hours since each channel was last observed.
    delta: Vec<f32>,
    /// (TB) 1 where the step is real, 0 on padding.
    valid: Vec<f32>,
}

impl FusedSteps {
    /// Copies a (f32) batch's per-step tensors into one buffer per quantity.
    fn from_batch(batch: &Batch, dims: FusedDims) -> Result<Self> {
        let gather = |steps: &[Tensor]| -> Result<Vec<f32>> {
            let mut out = Vec::with_capacity(dims.rows() * dims.channels);
            for s in steps {
                out.extend(s.flatten_all()?.to_vec1::<f32>()?);
            }
            Ok(out)
        };
        let mut valid = Vec::with_capacity(dims.rows());
        for t in 0..dims.steps {
            valid.extend(batch.lengths.iter().map(|&l| if t < l { 1.0 } else { 0.0 }));
        }
        Ok(Self {
            dims,
            x: gather(&batch.x)?,
            x_last_missing: gather(&batch.x_last_missing)?,
            m: gather(&batch.m)?,
            delta: gather(&batch.delta)?,
            valid,
        })
    }
}

/// What the forward pass keeps for the backward pass; all step-major over TB rows.
struct Tape {
    /// (TB, D) input-decay rates s and decays g_x.
    s: Vec<f32>,
    g_x: Vec<f32>,
    /// (TB, 2D) the cell's inputs [x_hat, m].
    u: Vec<f32>,
    /// (TB, H) hidden-decay rates q and decays g_h.
    q: Vec<f32>,
    g_h: Vec<f32>,
    /// (TB, H) the state before each step, and after decay.
    h_prev: Vec<f32>,
    h_hat: Vec<f32>,
    /// (TB, 2H) the gates [r, z].
    rz: Vec<f32>,
    /// (TB, H) r * h_hat and the candidate n.
    rh: Vec<f32>,
    n: Vec<f32>,
}


/// Sets every row of `out` ((rows, bias.len()), row-major) to `bias`.
fn fill_rows(out: &mut [f32], bias: &[f32]) {
    out.chunks_exact_mut(bias.len()).for_each(|row| row.copy_from_slice(bias));
}

/// Adds the column sums of `a` ((rows, out.len()) with row stride `stride`) to `out`.
fn add_column_sums(out: &mut [f32], a: &[f32], stride: usize) {
    for row in a.chunks(stride) {
        out.iter_mut().zip(row).for_each(|(o, v)| *o += v);
    }
}

/// The forward pass: h at each sequence's last step (B, H) and the tape.
fn forward(steps: &FusedSteps, p: &GrudParams, threads: usize) -> (Vec<f32>, Tape) {
    let FusedDims { batch: b, steps: t_len, channels: d, hidden: h } = steps.dims;
    let rows = steps.dims.rows();
    // Everything that depends only on the data, for all rows at once.
    let mut s = vec![0f32; rows * d];
    let mut g_x = vec![0f32; rows * d];
    let mut u = vec![0f32; rows * 2 * d];
    let (w_x, b_x) = (&p.w_x[..d], &p.b_x[..d]);
    for r in 0..rows {
        let span = r * d..(r + 1) * d;
        let (delta, x, x_lm) = (&steps.delta[span.clone()], &steps.x[span.clone()], &steps.x_last_missing[span.clone()]);
        let (s_r, g_r) = (&mut s[span.clone()], &mut g_x[span.clone()]);
        let (x_hat, m) = u[r * 2 * d..(r + 1) * 2 * d].split_at_mut(d);
        for j in 0..d {
            s_r[j] = w_x[j] * delta[j] + b_x[j];
            g_r[j] = decay(s_r[j]);
            x_hat[j] = x[j] + g_r[j] * x_lm[j];
        }
        m.copy_from_slice(&steps.m[span]);
    }
    let mut q = vec![0f32; rows * h];
    fill_rows(&mut q, p.b_h);
    matmul(&mut q, h, true, MatRef::new(&steps.delta, rows, d), MatRef::transpose_of(p.w_h, d, h), threads);
    let mut g_h = q.clone();
    map_in_place(&mut g_h, decay);
    let mut pre = vec![0f32; rows * 3 * h];
    fill_rows(&mut pre, p.b_i);
    matmul(&mut pre, 3 * h, true, MatRef::new(&u, rows, 2 * d), MatRef::transpose_of(p.w_i, 2 * d, 3 * h), threads);

    // The recurrence. `pre` becomes the gates' full pre-activations step by step.
    let mut state = vec![0f32; b * h];
    let (mut h_prev, mut h_hat) = (vec![0f32; rows * h], vec![0f32; rows * h]);
    let (mut rz, mut rh, mut n) = (vec![0f32; rows * 2 * h], vec![0f32; rows * h], vec![0f32; rows * h]);
    for t in 0..t_len {
        let (hb, gb) = (t * b * h, t * b * h + b * h);
        h_prev[hb..gb].copy_from_slice(&state);
        let hh = &mut h_hat[hb..gb];
        hh.iter_mut().zip(&g_h[hb..gb]).zip(&state).for_each(|((o, g), s)| *o = g * s);
        let pre_t = &mut pre[t * b * 3 * h..(t + 1) * b * 3 * h];
        matmul(pre_t, 3 * h, true, MatRef::new(hh, b, h), MatRef::transpose_of(p.u_rz, h, 2 * h), 1);
        let rz_t = &mut rz[t * b * 2 * h..(t + 1) * b * 2 * h];
        let rh_t = &mut rh[hb..gb];
        for row in 0..b {
            let rz_row = &mut rz_t[row * 2 * h..(row + 1) * 2 * h];
            rz_row.copy_from_slice(&pre_t[row * 3 * h..row * 3 * h + 2 * h]);
            map_in_place(rz_row, sigmoid);
            let (r, hh_row) = (&rz_row[..h], &hh[row * h..(row + 1) * h]);
            rh_t[row * h..(row + 1) * h].iter_mut().zip(r.iter().zip(hh_row)).for_each(|(o, (r, v))| *o = r * v);
        }
        matmul(&mut pre_t[2 * h..], 3 * h, true, MatRef::new(rh_t, b, h), MatRef::transpose_of(p.u_n, h, h), 1);
        let n_t = &mut n[hb..gb];
        for row in 0..b {
            let cand = &mut n_t[row * h..(row + 1) * h];
            cand.copy_from_slice(&pre_t[row * 3 * h + 2 * h..(row + 1) * 3 * h]);
            map_in_place(cand, tanh);
            // Padding rows keep their state.
            if steps.valid[t * b + row] > 0.5 {
                let z = &rz_t[row * 2 * h + h..(row + 1) * 2 * h];
                let (hh_row, state_row) = (&hh[row * h..(row + 1) * h], &mut state[row * h..(row + 1) * h]);
                for j in 0..h {
                    state_row[j] = hh_row[j] + z[j] * (cand[j] - hh_row[j]);
                }
            }
        }
    }
    (state, Tape { s, g_x, u, q, g_h, h_prev, h_hat, rz, rh, n })
}

/// The states after every step, (T, B, H) step-major: the state before step t + 1 is
/// the one after step t, so the tape's `h_prev` from step 1 on, then the last state.
fn every_state(tape: &Tape, last: &[f32]) -> Vec<f32> {
    let mut all = Vec::with_capacity(tape.h_prev.len());
    all.extend_from_slice(&tape.h_prev[last.len()..]);
    all.extend_from_slice(last);
    all
}

/// The backward pass: the packed parameters' gradient from d loss / d output, where the
/// output is h at the last step (B, H) or, with `every_step`, the state after each
/// step (T, B, H), whose gradient joins the state's at that step.
fn backward(steps: &FusedSteps, p: &GrudParams, tape: &Tape, grad_out: &[f32], every_step: bool, threads: usize) -> Vec<f32> {
    let FusedDims { batch: b, steps: t_len, hidden: h, .. } = steps.dims;
    let rows = steps.dims.rows();
    // d loss / d pre-activation of [r, z, n] for every row, filled step by step.
    let mut d_pre = vec![0f32; rows * 3 * h];
    let mut d_q = vec![0f32; rows * h];
    let mut grad = if every_step { vec![0f32; b * h] } else { grad_out.to_vec() };
    let (mut d_new, mut d_rh, mut d_hat) = (vec![0f32; b * h], vec![0f32; b * h], vec![0f32; b * h]);
    for t in (0..t_len).rev() {
        let (hb, gb) = (t * b * h, t * b * h + b * h);
        if every_step {
            grad.iter_mut().zip(&grad_out[hb..gb]).for_each(|(g, o)| *g += o);
        }
        let (rz, n, hh) = (&tape.rz[t * b * 2 * h..(t + 1) * b * 2 * h], &tape.n[hb..gb], &tape.h_hat[hb..gb]);
        let d_pre_t = &mut d_pre[t * b * 3 * h..(t + 1) * b * 3 * h];
        // Padding rows pass the gradient straight through: their d_new is 0.
        for row in 0..b {
            let v = steps.valid[t * b + row];
            for j in 0..h {
                let i = row * h + j;
                let g = v * grad[i];
                d_new[i] = g;
                let z = rz[row * 2 * h + h + j];
                d_pre_t[row * 3 * h + 2 * h + j] = g * z * (1.0 - n[i] * n[i]);
                d_pre_t[row * 3 * h + h + j] = g * (n[i] - hh[i]) * z * (1.0 - z);
            }
        }
        matmul(&mut d_rh, h, false, MatRef::new(&d_pre_t[2 * h..], b, h).with_stride(3 * h), MatRef::new(p.u_n, h, h), 1);
        for row in 0..b {
            for j in 0..h {
                let i = row * h + j;
                let (r, z) = (rz[row * 2 * h + j], rz[row * 2 * h + h + j]);
                d_pre_t[row * 3 * h + j] = d_rh[i] * hh[i] * r * (1.0 - r);
                d_hat[i] = d_new[i] * (1.0 - z) + d_rh[i] * r;
            }
        }
        matmul(&mut d_hat, h, true, MatRef::new(d_pre_t, b, 2 * h).with_stride(3 * h), MatRef::new(p.u_rz, 2 * h, h), 1);
        for row in 0..b {
            let pass = 1.0 - steps.valid[t * b + row];
            for j in 0..h {
                let i = row * h + j;
                let (gh, q) = (tape.g_h[hb + i], tape.q[hb + i]);
                d_q[hb + i] = d_hat[i] * tape.h_prev[hb + i] * decay_slope(q, gh);
                grad[i] = d_hat[i] * gh + pass * grad[i];
            }
        }
    }
    weight_gradients(steps, p, tape, &d_pre, &d_q, threads)
}

/// Every parameter's gradient from the per-row pre-activation gradients, as large
/// products over all steps; packed in `GrudParams` order.
fn weight_gradients(steps: &FusedSteps, p: &GrudParams, tape: &Tape, d_pre: &[f32], d_q: &[f32], threads: usize) -> Vec<f32> {
    let FusedDims { channels: d, hidden: h, .. } = steps.dims;
    let rows = steps.dims.rows();
    let mut packed = vec![0f32; steps.dims.param_count()];
    let [gw_x, gb_x, gw_h, gb_h, gw_i, gb_i, gu_rz, gu_n] = split_packed_mut(&mut packed, &steps.dims);
    // Recurrent weights: d U_rz = d_pre_rz^T h_hat, d U_n = d_pre_n^T (r h_hat).
    let d_pre_t = |offset: usize, cols: usize| MatRef::transpose_of(&d_pre[offset..], cols, rows).with_stride(3 * h);
    matmul(gu_rz, h, false, d_pre_t(0, 2 * h), MatRef::new(&tape.h_hat, rows, h), threads);
    matmul(gu_n, h, false, d_pre_t(2 * h, h), MatRef::new(&tape.rh, rows, h), threads);
    // Input projection: d W_i = d_pre^T u, d b_i = column sums.
    matmul(gw_i, 2 * d, false, d_pre_t(0, 3 * h), MatRef::new(&tape.u, rows, 2 * d), threads);
    add_column_sums(gb_i, d_pre, 3 * h);
    // Hidden decay: d W_h = d_q^T delta.
    matmul(gw_h, d, false, MatRef::transpose_of(d_q, h, rows), MatRef::new(&steps.delta, rows, d), threads);
    add_column_sums(gb_h, d_q, h);
    // Input decay, through x_hat = (d_pre W_i)[:, :D].
    let mut d_x_hat = vec![0f32; rows * d];
    matmul(&mut d_x_hat, d, false, MatRef::new(d_pre, rows, 3 * h), MatRef::new(p.w_i, 3 * h, d).with_stride(2 * d), threads);
    for r in 0..rows {
        for j in 0..d {
            let i = r * d + j;
            let d_s = d_x_hat[i] * steps.x_last_missing[i] * decay_slope(tape.s[i], tape.g_x[i]);
            gw_x[j] += d_s * steps.delta[i];
            gb_x[j] += d_s;
        }
    }
    packed
}

/// The candle op: packed parameters (P) -> h at each sequence's last step (B, H), or
/// with `every_step` the state after every step (T, B, H).
struct FusedGrudOp {
    steps: Arc<FusedSteps>,
    every_step: bool,
    /// Filled by the forward pass, read by the backward pass.
    tape: Mutex<Option<Tape>>,
}

impl CustomOp1 for FusedGrudOp {
    fn name(&self) -> &'static str {
        "fused-grud"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let packed = packed_slice(storage, layout, &self.steps.dims)?;
        let (h_last, tape) = forward(&self.steps, &GrudParams::new(packed, &self.steps.dims), threads());
        let FusedDims { batch, steps, hidden, .. } = self.steps.dims;
        let (out, shape) = if self.every_step {
            (every_state(&tape, &h_last), Shape::from((steps, batch, hidden)))
        } else {
            (h_last, Shape::from((batch, hidden)))
        };
        *self.tape.lock().map_err(|_| candle_core::Error::Msg("fused-grud: tape lock poisoned".into()))? = Some(tape);
        Ok((CpuStorage::F32(out), shape))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let packed = arg.to_vec1::<f32>()?;
        let grad_out = grad_res.flatten_all()?.to_vec1::<f32>()?;
        let guard = self.tape.lock().map_err(|_| candle_core::Error::Msg("fused-grud: tape lock poisoned".into()))?;
        let tape = guard
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("fused-grud: backward before forward".into()))?;
        let grads = backward(&self.steps, &GrudParams::new(&packed, &self.steps.dims), tape, &grad_out, self.every_step, threads());
        Ok(Some(Tensor::from_vec(grads, packed.len(), arg.device())?))
    }
}

fn threads() -> usize {
    candle_core::utils::get_num_threads()
}

fn packed_slice<'a>(storage: &'a CpuStorage, layout: &Layout, dims: &FusedDims) -> Result<&'a [f32]> {
    let CpuStorage::F32(all) = storage else {
        candle_core::bail!("fused-grud: parameters must be f32 (use the taped path for other dtypes)")
    };
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("fused-grud: packed parameters must be contiguous".into()))?;
    if end - start != dims.param_count() {
        candle_core::bail!("fused-grud: {} packed parameters, the sizes need {}", end - start, dims.param_count());
    }
    Ok(&all[start..end])
}

/// Runs the fused recurrence: `params` are GRU-D's eight parameter tensors in
/// this order: `w_x` (D), `b_x` (D), `w_h` (H, D), `b_h` (H), `w_i` (3H, 2D), `b_i` (3H),
/// `u_rz` (2H, H), `u_n` (H, H) (any shapes with those lengths, f32, CPU). Returns h at
/// each sequence's last step, (B, H), differentiable with respect to every parameter.
pub fn fused_grud(batch: &Batch, hidden: usize, params: &[&Tensor; 8]) -> Result<Tensor> {
    apply_fused(batch, hidden, params, false)
}

/// As [`fused_grud`], returning the state after every step, (T, B, H); on a sequence's
/// padding steps the state is its last real one.
pub fn fused_grud_states(batch: &Batch, hidden: usize, params: &[&Tensor; 8]) -> Result<Tensor> {
    apply_fused(batch, hidden, params, true)
}

fn apply_fused(batch: &Batch, hidden: usize, params: &[&Tensor; 8], every_step: bool) -> Result<Tensor> {
    let dims = FusedDims::of(batch, hidden);
    for (i, (p, len)) in params.iter().zip(dims.param_lens()).enumerate() {
        if p.elem_count() != len || p.dtype() != DType::F32 {
            candle_core::bail!("fused-grud: parameter {i} has {} {:?} values, expected {len} f32", p.elem_count(), p.dtype());
        }
    }
    let steps = FusedSteps::from_batch(batch, dims)?;
    let packed = pack(params)?;
    packed.apply_op1(FusedGrudOp { steps: Arc::new(steps), every_step, tape: Mutex::new(None) })
}
