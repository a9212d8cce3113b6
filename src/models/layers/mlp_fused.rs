//! A two-layer tanh MLP as one candle op with a hand-derived backward pass: the
//! right-hand side of ODE-RNN's ODE and of the Latent ODE's dynamics (MODELS.md 2.5,
//! 2.6), evaluated four times per rk4 step.
//!
//! The taped form ([`super::mlp::TanhMlp::forward`]) records two linear layers and a
//! tanh (about 7 nodes); here one evaluation is one node, and the solver's stages
//! stay on candle's tape. With the parameters packed as [W0 (U, I); b0 (U);
//! W1 (O, U); b1 (O)] and each row b scaled by s_b (a solve's duration, or 1):
//!
//! ```text
//! t = tanh(x W0^T + b0),   y_b = s_b (t W1^T + b1)
//! ```
//!
//! Backward, from g = dL/dy with g' = s g: dW1 = g'^T t, db1 = sum_b g',
//! da = (g' W1) (1 - t^2), dW0 = da^T x, db0 = sum_b da, dx = da W0.

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use super::fast_math::{map_in_place, tanh};
use super::fused_host::{add_column_sums, f32_operand, repeat_rows, tensor_f32, with_host_f32, ActiveRows, RowScale, SavedForward};
use crate::util::gemm::{matmul, MatRef};

const OP: &str = "fused-tanh-mlp";

/// Widths of the MLP: input I, hidden units U, output O.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MlpDims {
    pub input: usize,
    pub units: usize,
    pub output: usize,
}

impl MlpDims {
    /// Lengths of W0, b0, W1, b1 in the packed vector.
    fn lens(&self) -> [usize; 4] {
        [self.units * self.input, self.units, self.output * self.units, self.output]
    }

    /// Length of the packed parameter vector.
    pub fn param_count(&self) -> usize {
        self.lens().iter().sum()
    }

    fn split<'a>(&self, packed: &'a [f32]) -> [&'a [f32]; 4] {
        let mut rest = packed;
        self.lens().map(|len| {
            let (head, tail) = rest.split_at(len);
            rest = tail;
            head
        })
    }
}

/// What the backward pass needs (active rows only).
struct Saved {
    active: ActiveRows,
    x: Vec<f32>,
    /// (B, U) tanh of the first layer.
    t: Vec<f32>,
}

/// The op on (x (B, I), packed parameters (P,)) -> y (B, O). Rows whose scale is 0
/// are skipped (their output is 0).
struct TanhMlpOp {
    dims: MlpDims,
    batch: usize,
    scale: RowScale,
    saved: SavedForward<Saved>,
}

impl TanhMlpOp {
    fn forward(&self, active: ActiveRows, x: &[f32], packed: &[f32]) -> (Vec<f32>, Saved) {
        let MlpDims { input, units, output } = self.dims;
        let b = active.count();
        let scale = active.compact_scale(&self.scale);
        let x = active.gather(x, input);
        let x = &*x;
        let [w0, b0, w1, b1] = self.dims.split(packed);
        let mut t: Vec<f32> = repeat_rows(b0, b);
        matmul(&mut t, units, true, MatRef::new(x, b, input), MatRef::transpose_of(w0, input, units), 1);
        map_in_place(&mut t, tanh);
        let mut y: Vec<f32> = repeat_rows(b1, b);
        matmul(&mut y, output, true, MatRef::new(&t, b, units), MatRef::transpose_of(w1, units, output), 1);
        for (row, out) in y.chunks_exact_mut(output).enumerate() {
            let s = scale.get(row);
            if s != 1.0 {
                out.iter_mut().for_each(|v| *v *= s);
            }
        }
        let y = active.scatter(y, output);
        (y, Saved { active, x: x.to_vec(), t })
    }

    /// (d x, d packed) from d y.
    fn backward(&self, saved: &Saved, packed: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let MlpDims { input, units, output } = self.dims;
        let active = &saved.active;
        let b = active.count();
        let scale = active.compact_scale(&self.scale);
        let [w0, _, w1, _] = self.dims.split(packed);
        let mut g = active.gather(grad, output).into_owned();
        for (row, gr) in g.chunks_exact_mut(output).enumerate() {
            let s = scale.get(row);
            gr.iter_mut().for_each(|v| *v *= s);
        }
        let mut d_packed = vec![0f32; self.dims.param_count()];
        let (d_w0, rest) = d_packed.split_at_mut(units * input);
        let (d_b0, rest) = rest.split_at_mut(units);
        let (d_w1, d_b1) = rest.split_at_mut(output * units);
        matmul(d_w1, units, false, MatRef::transpose_of(&g, output, b), MatRef::new(&saved.t, b, units), 1);
        add_column_sums(d_b1, &g);
        let mut da = vec![0f32; b * units];
        matmul(&mut da, units, false, MatRef::new(&g, b, output), MatRef::new(w1, output, units), 1);
        da.iter_mut().zip(&saved.t).for_each(|(d, t)| *d *= 1.0 - t * t);
        matmul(d_w0, input, false, MatRef::transpose_of(&da, units, b), MatRef::new(&saved.x, b, input), 1);
        add_column_sums(d_b0, &da);
        let mut dx = vec![0f32; b * input];
        matmul(&mut dx, input, false, MatRef::new(&da, b, units), MatRef::new(w0, units, input), 1);
        (active.scatter(dx, input), d_packed)
    }
}

impl CustomOp2 for TanhMlpOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_operand(OP, "the input", s1, l1, self.batch * self.dims.input)?;
        let packed = f32_operand(OP, "the packed parameters", s2, l2, self.dims.param_count())?;
        let (y, saved) = self.forward(ActiveRows::of(&self.scale, self.batch), x, packed);
        self.saved.store(OP, saved)?;
        Ok((CpuStorage::F32(y), Shape::from((self.batch, self.dims.output))))
    }

    fn bwd(&self, _x: &Tensor, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let guard = self.saved.lock(OP)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let (dx, d_packed) = with_host_f32(packed, |packed| with_host_f32(grad, |grad| self.backward(saved, packed, grad)))??;
        Ok((
            Some(tensor_f32(dx, &[self.batch, self.dims.input])?),
            Some(tensor_f32(d_packed, &[self.dims.param_count()])?),
        ))
    }
}


/// `s_b (tanh(x W0^T + b0) W1^T + b1)` for `x` (B, I) and `packed` from [`pack`](super::fused_host::pack) of `[W0, b0, W1, b1]`.
/// f32 on the CPU; differentiable with respect to `x` and `packed`.
pub fn fused_tanh_mlp(x: &Tensor, packed: &Tensor, dims: MlpDims, scale: RowScale) -> Result<Tensor> {
    let (batch, input) = x.dims2()?;
    if input != dims.input || packed.elem_count() != dims.param_count() {
        candle_core::bail!("{OP}: input {:?} and {} parameters do not fit {dims:?}", x.dims(), packed.elem_count());
    }
    scale.check(OP, batch)?;
    let op = TanhMlpOp { dims, batch, scale, saved: SavedForward::empty() };
    x.contiguous()?.apply_op2(&packed.contiguous()?, op)
}
