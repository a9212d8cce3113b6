//! `softplus(z W^T + b)` as one candle op with a hand-derived backward pass: the
//! Poisson intensity lambda(z) of the Latent ODE (MODELS.md 2.6), which its augmented
//! ODE integrates alongside z. The taped form is a linear layer and a six-node
//! softplus; this is one node. Row b is scaled by s_b (the solve's duration times the
//! step share, [`RowScale`]); rows with s_b = 0 are skipped.
//!
//! Backward, from g = dL/dout with g' = s g sigmoid(p), p = z W^T + b:
//! dW = g'^T z, db = sum_b g', dz = g' W.

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use super::fast_math::{sigmoid, softplus};
use super::fused_host::{add_column_sums, f32_operand, repeat_rows, tensor_f32, with_host_f32, ActiveRows, RowScale, SavedForward};
use crate::util::gemm::{matmul, MatRef};

const OP: &str = "fused-softplus-linear";

struct Saved {
    active: ActiveRows,
    /// Active rows of z (A, L) and of the pre-activation p (A, O).
    z: Vec<f32>,
    p: Vec<f32>,
}

/// The op on (z (B, L), packed [W (O, L); b (O)]) -> (B, O).
struct SoftplusLinearOp {
    batch: usize,
    input: usize,
    output: usize,
    scale: RowScale,
    saved: SavedForward<Saved>,
}

impl SoftplusLinearOp {
    fn forward(&self, z: &[f32], packed: &[f32]) -> (Vec<f32>, Saved) {
        let (l, o) = (self.input, self.output);
        let active = ActiveRows::of(&self.scale, self.batch);
        let scale = active.compact_scale(&self.scale);
        let z = active.gather(z, l);
        let a = active.count();
        let (w, b) = packed.split_at(o * l);
        let mut p: Vec<f32> = repeat_rows(b, a);
        matmul(&mut p, o, true, MatRef::new(&z, a, l), MatRef::transpose_of(w, l, o), 1);
        let mut out = vec![0f32; a * o];
        for row in 0..a {
            let s = scale.get(row);
            for j in 0..o {
                out[row * o + j] = s * softplus(p[row * o + j]);
            }
        }
        (active.scatter(out, o), Saved { active, z: z.into_owned(), p })
    }

    fn backward(&self, saved: &Saved, packed: &[f32], grad: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (l, o) = (self.input, self.output);
        let active = &saved.active;
        let scale = active.compact_scale(&self.scale);
        let a = active.count();
        let grad = active.gather(grad, o);
        let mut g = vec![0f32; a * o];
        for row in 0..a {
            let s = scale.get(row);
            for j in 0..o {
                let i = row * o + j;
                g[i] = s * grad[i] * sigmoid(saved.p[i]);
            }
        }
        let w = &packed[..o * l];
        let mut d_packed = vec![0f32; o * l + o];
        let (d_w, d_b) = d_packed.split_at_mut(o * l);
        matmul(d_w, l, false, MatRef::transpose_of(&g, o, a), MatRef::new(&saved.z, a, l), 1);
        add_column_sums(d_b, &g);
        let mut d_z = vec![0f32; a * l];
        matmul(&mut d_z, l, false, MatRef::new(&g, a, o), MatRef::new(w, o, l), 1);
        (active.scatter(d_z, l), d_packed)
    }
}

impl CustomOp2 for SoftplusLinearOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let z = f32_operand(OP, "the input", s1, l1, self.batch * self.input)?;
        let packed = f32_operand(OP, "the packed parameters", s2, l2, self.output * self.input + self.output)?;
        let (out, saved) = self.forward(z, packed);
        self.saved.store(OP, saved)?;
        Ok((CpuStorage::F32(out), Shape::from((self.batch, self.output))))
    }

    fn bwd(&self, _z: &Tensor, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let guard = self.saved.lock(OP)?;
        let saved = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let (d_z, d_packed) = with_host_f32(packed, |packed| with_host_f32(grad, |grad| self.backward(saved, packed, grad)))??;
        Ok((Some(tensor_f32(d_z, &[self.batch, self.input])?), Some(tensor_f32(d_packed, packed.dims())?)))
    }
}


/// `s_b softplus(z W^T + b)` for `z` (B, L) and `packed` from [`pack`](super::fused_host::pack) of `[W, b]` with
/// `output` = O. f32 on the CPU; differentiable with respect to `z` and `packed`.
pub fn fused_softplus_linear(z: &Tensor, packed: &Tensor, output: usize, scale: RowScale) -> Result<Tensor> {
    let (batch, input) = z.dims2()?;
    if packed.elem_count() != output * input + output {
        candle_core::bail!("{OP}: {} parameters do not fit input {input} and output {output}", packed.elem_count());
    }
    scale.check(OP, batch)?;
    let op = SoftplusLinearOp { batch, input, output, scale, saved: SavedForward::empty() };
    z.contiguous()?.apply_op2(&packed.contiguous()?, op)
}
