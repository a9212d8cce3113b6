//! A GRU run over a whole sequence of data inputs as one candle op, with
//! backpropagation through time that recomputes each step's gates instead of keeping
//! them: the Latent ODE's RNN encoder (MODELS.md 2.6).
//!
//! Run step by step ([`super::gru_cell::scan_steps`] with [`super::gru_cell::CellVelocity::step`]),
//! the tape keeps for every step its input, the op's copy of it, the gates
//! `[r, z]`, `r * h`, the candidate, the new state and the padding's mask
//! arithmetic: about 8H + 2I floats per row and step, the largest part of that
//! model's training memory at 1-minute resolution (hundreds of steps), and the part
//! the adjoint cannot remove since the encoder has no ODE. Here the forward pass keeps
//! only the state before each step (H floats per row and step) and the inputs as the
//! column blocks the caller holds anyway (the batch's x and m: no concatenated copy);
//! the backward pass walks the steps in reverse, recomputes
//! each step's gates from its saved state (one more forward product per step) and
//! back-propagates through them with [`GruVelocityOp`]'s hand-derived backward.
//!
//! With rows b, the input part `pre_t = u_t W_i^T + b_i` and `v` the GRU velocity of
//! [`super::gru_velocity_fused`], step t is
//!
//! ```text
//! h_t' = h_t + v(h_t, pre_t)   where step t is real for row b,   h_t' = h_t on padding
//! ```
//!
//! so the backward pass, from g = dL/dh_t', is `dL/dh_t = g + dv^T g` on real rows and
//! g on padding, and the weight gradients are sums over the steps: `d W_i += d pre_t^T u_t`,
//! `d b_i += sum_b d pre_t`, `d U += dv/dU^T g`. `tests/ode_fused.rs` checks the value and
//! every parameter gradient against the taped scan, forwards and backwards in time, on
//! ragged batches.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

use super::fused_host::{f32_operand, tensor_f32, with_host_f32, ActiveRows, RowScale, SavedForward};
use super::gru_velocity_fused::{GruStepLayout, GruVelocityOp};

const OP: &str = "fused-gru-scan";

/// The scan over `steps` in processing order; the parameters packed as
/// [`GruStepLayout`] are the op's one differentiated input.
struct GruScanOp {
    batch: usize,
    layout: GruStepLayout,
    /// The data input of each processed step, (B, I) each as column blocks (B, I_p), in
    /// processing order.
    inputs: Vec<Vec<Tensor>>,
    /// Which rows each processed step is real for (1) or padding (0); none when all are real.
    real: Vec<RowScale>,
    /// The state before each processed step, (B, H) each.
    states: SavedForward<Vec<Vec<f32>>>,
}

impl GruScanOp {
    /// Runs `f` on processed step `k`'s input (B, I) row-major: the one block in place,
    /// else the blocks side by side in a scratch copy.
    fn with_input<R>(&self, k: usize, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
        let blocks = &self.inputs[k];
        if let [one] = blocks.as_slice() {
            return with_host_f32(one, f);
        }
        let mut x = vec![0f32; self.batch * self.layout.input];
        let mut col = 0;
        for block in blocks {
            let width = block.dim(1)?;
            with_host_f32(block, |v| {
                for (row, src) in v.chunks_exact(width).enumerate() {
                    let start = row * self.layout.input + col;
                    x[start..start + width].copy_from_slice(src);
                }
            })?;
            col += width;
        }
        Ok(f(&x))
    }

    /// The velocity op of step `k` (its padding rows inactive).
    fn velocity(&self, k: usize) -> GruVelocityOp {
        GruVelocityOp::new(self.batch, self.layout.hidden, self.real[k].clone())
    }

    /// The state after every step, and the states before each.
    fn run(&self, packed: &[f32]) -> Result<(Vec<f32>, Vec<Vec<f32>>)> {
        let (_, _, u) = self.layout.split(packed);
        let mut h = vec![0f32; self.batch * self.layout.hidden];
        let mut states = Vec::with_capacity(self.inputs.len());
        for k in 0..self.inputs.len() {
            let pre = self.with_input(k, |x| self.layout.input_part(packed, x, self.batch))?;
            let (v, _) = self.velocity(k).forward(ActiveRows::of(&self.real[k], self.batch), &h, &pre, u);
            let next: Vec<f32> = h.iter().zip(&v).map(|(h, v)| h + v).collect();
            states.push(std::mem::replace(&mut h, next));
        }
        Ok((h, states))
    }

    /// d packed from dL/dh after the last step.
    fn backward(&self, packed: &[f32], states: &[Vec<f32>], grad: &[f32]) -> Result<Vec<f32>> {
        let (_, _, u) = self.layout.split(packed);
        let mut d_packed = vec![0f32; self.layout.count()];
        let u_start = d_packed.len() - u.len();
        let mut g = grad.to_vec();
        for k in (0..self.inputs.len()).rev() {
            self.with_input(k, |x| {
                let pre = self.layout.input_part(packed, x, self.batch);
                let velocity = self.velocity(k);
                let (_, saved) = velocity.forward(ActiveRows::of(&self.real[k], self.batch), &states[k], &pre, u);
                let (d_h, d_pre, d_u) = velocity.backward(&saved, u, &g);
                g.iter_mut().zip(&d_h).for_each(|(g, d)| *g += d);
                self.layout.add_input_gradients(&mut d_packed, &d_pre, x, self.batch, true);
                d_packed[u_start..].iter_mut().zip(&d_u).for_each(|(d, v)| *d += v);
            })?;
        }
        Ok(d_packed)
    }
}

impl CustomOp1 for GruScanOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let packed = f32_operand(OP, "the packed parameters", storage, layout, self.layout.count())?;
        let (h, states) = self.run(packed)?;
        self.states.store(OP, states)?;
        Ok((CpuStorage::F32(h), Shape::from((self.batch, self.layout.hidden))))
    }

    fn bwd(&self, packed: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let guard = self.states.lock(OP)?;
        let states = guard.as_ref().ok_or_else(|| candle_core::Error::Msg(format!("{OP}: backward before forward")))?;
        let d_packed = with_host_f32(packed, |packed| with_host_f32(grad, |grad| self.backward(packed, states, grad)))???;
        Ok(Some(tensor_f32(d_packed, packed.dims())?))
    }
}

/// The GRU `h' = h + z (h_tilde - h)` from h = 0 over the data inputs `inputs[k]`
/// (B, I) each as column blocks (B, I_p) side by side, not differentiated, taken in
/// the order given; `real[k]` marks the rows
/// for which step k is real (the others keep their state; [`RowScale::none`]: all real).
/// `packed` is [`pack`](super::fused_host::pack) of `[W_i, b_i, U]` with U = [U_rz; U_n]
/// (3H, H). Returns the state after the last step (B, H). f32 on the CPU.
pub fn fused_gru_scan(inputs: Vec<Vec<Tensor>>, real: Vec<RowScale>, packed: &Tensor, hidden: usize) -> Result<Tensor> {
    let Some(first) = inputs.first() else { candle_core::bail!("{OP}: no steps") };
    let widths = |blocks: &[Tensor]| blocks.iter().map(|b| b.dims2()).collect::<Result<Vec<_>>>();
    let first_widths = widths(first)?;
    let Some(&(batch, _)) = first_widths.first() else { candle_core::bail!("{OP}: a step with no input blocks") };
    let input = first_widths.iter().map(|w| w.1).sum();
    if real.len() != inputs.len() {
        candle_core::bail!("{OP}: {} masks for {} steps", real.len(), inputs.len());
    }
    for blocks in &inputs {
        let w = widths(blocks)?;
        if w.iter().any(|&(rows, _)| rows != batch) || w.iter().map(|w| w.1).sum::<usize>() != input {
            candle_core::bail!("{OP}: a step's input blocks are {w:?}, the first step's {first_widths:?}");
        }
    }
    for r in &real {
        r.check(OP, batch)?;
    }
    let inputs = inputs.iter().map(|blocks| blocks.iter().map(Tensor::contiguous).collect::<Result<Vec<_>>>()).collect::<Result<Vec<_>>>()?;
    let op = GruScanOp { batch, layout: GruStepLayout { hidden, input }, inputs, real, states: SavedForward::empty() };
    if packed.elem_count() != op.layout.count() {
        candle_core::bail!("{OP}: {} parameters for hidden {hidden} and input {input} (expected {})", packed.elem_count(), op.layout.count());
    }
    packed.contiguous()?.apply_op1(op)
}
