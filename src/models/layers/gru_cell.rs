//! The GRU cell in Che et al.'s form, shared by GRU-D, the GRU baselines,
//! ODE-GRU-D and ODE-RNN.
//!
//! r = sigma(W_r u + U_r h + b_r), z = sigma(W_z u + U_z h + b_z),
//! h_tilde = tanh(W u + U (r * h) + b), h' = (1 - z) h + z h_tilde,
//! where u is the step's input (for GRU-D, u = [x_hat; m], so W and V of the
//! paper are the two halves of one input matrix).

use candle_core::{Result, Tensor};
use candle_nn::{linear, linear_no_bias, Linear, Module, VarBuilder};

use crate::data::batch::Batch;
use super::activation::tanh;
use super::fused_host::{fused_ops_supported, pack, RowScale};
use super::gru_velocity_adjoint::GruVelocityAdjoint;
use super::gru_scan_fused::fused_gru_scan;
use super::gru_velocity_fused::{fused_gru_step, fused_gru_velocity};

/// GRU cell with input width `input` and hidden width `hidden`.
///
/// Parameters: `input.weight` (3H, input), `input.bias` (3H), rows ordered
/// [r; z; candidate]; `hidden_rz.weight` (2H, H); `hidden_n.weight` (H, H).
#[derive(Debug, Clone)]
pub struct GruCell {
    input: Linear,
    hidden_rz: Linear,
    hidden_n: Linear,
    hidden: usize,
}

/// The part of the gates that depends only on the step's input, `(B, 3H)` split
/// into `rz` `(B, 2H)` and `n` `(B, H)`. Computed once per step and reused by
/// every right-hand-side evaluation of an ODE solve.
#[derive(Debug, Clone)]
pub struct InputPart {
    /// (B, 3H), for the fused velocity.
    pre: Tensor,
    rz: Tensor,
    n: Tensor,
}

impl GruCell {
    pub fn new(input: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            input: linear(input, 3 * hidden, vb.pp("input"))?,
            hidden_rz: linear_no_bias(hidden, 2 * hidden, vb.pp("hidden_rz"))?,
            hidden_n: linear_no_bias(hidden, hidden, vb.pp("hidden_n"))?,
            hidden,
        })
    }

    pub fn hidden_size(&self) -> usize {
        self.hidden
    }

    /// The weights as the fused kernels take them: input weight (3H, input) and
    /// bias (3H), recurrent weights for [r; z] (2H, H) and for the candidate (H, H).
    pub fn params(&self) -> [&Tensor; 4] {
        [
            self.input.weight(),
            self.input.bias().expect("GruCell's input projection has a bias"),
            self.hidden_rz.weight(),
            self.hidden_n.weight(),
        ]
    }

    /// `u`: (B, input) -> the input part of the gates.
    pub fn input_part(&self, u: &Tensor) -> Result<InputPart> {
        let pre = self.input.forward(u)?;
        Ok(InputPart {
            rz: pre.narrow(1, 0, 2 * self.hidden)?,
            n: pre.narrow(1, 2 * self.hidden, self.hidden)?,
            pre,
        })
    }

    /// The input part from precomputed pre-activations `pre` (B, 3H) (a fused front).
    pub fn input_part_from(&self, pre: Tensor) -> Result<InputPart> {
        Ok(InputPart {
            rz: pre.narrow(1, 0, 2 * self.hidden)?,
            n: pre.narrow(1, 2 * self.hidden, self.hidden)?,
            pre: pre.contiguous()?,
        })
    }

    /// The update gate z and candidate h_tilde at hidden state `h` (B, H).
    pub fn gates(&self, inp: &InputPart, h: &Tensor) -> Result<(Tensor, Tensor)> {
        let rz = candle_nn::ops::sigmoid(&(&inp.rz + self.hidden_rz.forward(h)?)?)?;
        let r = rz.narrow(1, 0, self.hidden)?;
        let z = rz.narrow(1, self.hidden, self.hidden)?;
        let h_tilde = tanh(&(&inp.n + self.hidden_n.forward(&(r * h)?)?)?)?;
        Ok((z, h_tilde))
    }

    /// dh = z * (h_tilde - h): the GRU update as a velocity. One Euler step of
    /// length 1 from h is exactly the discrete GRU update.
    pub fn velocity(&self, inp: &InputPart, h: &Tensor) -> Result<Tensor> {
        let (z, h_tilde) = self.gates(inp, h)?;
        z * (h_tilde - h)?
    }

    /// The discrete update (1 - z) h + z h_tilde from a precomputed input part.
    pub fn update(&self, inp: &InputPart, h: &Tensor) -> Result<Tensor> {
        let (z, h_tilde) = self.gates(inp, h)?;
        h + (z * (h_tilde - h)?)?
    }

    /// The discrete update for input `u` (B, input).
    pub fn step(&self, u: &Tensor, h: &Tensor) -> Result<Tensor> {
        self.update(&self.input_part(u)?, h)
    }
}

/// The cell's velocity z (h_tilde - h) as an ODE right-hand side and its GRU jump,
/// either as one fused op per evaluation ([`super::gru_velocity_fused`]) or recorded
/// op by op on the tape (the reference; f64 and other devices always use it).
#[derive(Debug, Clone)]
pub struct CellVelocity<'a> {
    cell: &'a GruCell,
    /// [U_rz; U_n] (3H, H), packed once per forward pass, when fused.
    packed: Option<Tensor>,
    /// [W_i; b_i; U_rz; U_n] for [`Self::step`], packed on first use.
    step_packed: std::cell::OnceCell<Tensor>,
}

impl<'a> CellVelocity<'a> {
    /// Fused when `fused` is set and `like` (a tensor of the batch) is f32 on the CPU.
    pub fn new(cell: &'a GruCell, fused: bool, like: &Tensor) -> Result<Self> {
        let packed = if fused && fused_ops_supported(like.dtype(), like.device()) {
            Some(Tensor::cat(&[cell.hidden_rz.weight(), cell.hidden_n.weight()], 0)?)
        } else {
            None
        };
        Ok(Self { cell, packed, step_packed: std::cell::OnceCell::new() })
    }

    pub fn is_fused(&self) -> bool {
        self.packed.is_some()
    }

    /// `scale_b * z * (h_tilde - h)` (B, H); the taped path ignores `scale` (the solver
    /// scales it), so call it with [`RowScale::none`] there.
    pub fn eval(&self, inp: &InputPart, h: &Tensor, scale: RowScale) -> Result<Tensor> {
        match &self.packed {
            Some(u) => fused_gru_velocity(h, &inp.pre, u, scale),
            None => self.cell.velocity(inp, h),
        }
    }

    /// The velocity as an adjoint right-hand side over per-row `durations` (B,) and the
    /// parameters it reads (see [`GruVelocityAdjoint`]): the fused op's where it runs.
    pub fn adjoint_rhs(&self, inp: &InputPart, durations: Vec<f64>) -> (GruVelocityAdjoint, Vec<Tensor>) {
        let hidden = self.cell.hidden;
        match &self.packed {
            Some(u) => (GruVelocityAdjoint { hidden, durations, fused: true }, vec![inp.pre.clone(), u.clone()]),
            None => (
                GruVelocityAdjoint { hidden, durations, fused: false },
                vec![inp.pre.clone(), self.cell.hidden_rz.weight().clone(), self.cell.hidden_n.weight().clone()],
            ),
        }
    }

    /// The discrete GRU update for a data input `u` (B, input) that needs no gradient:
    /// one fused op (input projection and update) or the taped cell.
    pub fn step(&self, u: &Tensor, h: &Tensor) -> Result<Tensor> {
        match self.step_packed()? {
            Some(packed) => fused_gru_step(h, u, packed),
            None => self.cell.step(u, h),
        }
    }

    /// `[W_i; b_i; U_rz; U_n]` packed (once per forward pass) for the fused step and
    /// scan; `None` on the taped path.
    fn step_packed(&self) -> Result<Option<&Tensor>> {
        let Some(recurrent) = &self.packed else { return Ok(None) };
        if let Some(p) = self.step_packed.get() {
            return Ok(Some(p));
        }
        let [w_i, b_i, _, _] = self.cell.params();
        let p = pack(&[w_i, b_i, recurrent])?;
        Ok(Some(self.step_packed.get_or_init(|| p)))
    }

    /// The GRU over the batch's steps from h = 0 (B, H), forwards or backwards in
    /// time, with step t's data input `input(t)` (B, I) as column blocks (B, I_p) (not
    /// differentiated; the fused op keeps the blocks, not one more copy); padded
    /// steps leave a row's state as it is. Returns the state after each sequence's
    /// last step. Fused: one op over all steps ([`fused_gru_scan`], which keeps H floats
    /// per row and step for its backward pass); taped: [`scan_steps`] with [`Self::step`].
    pub fn scan(&self, batch: &Batch, backwards: bool, input: impl Fn(usize) -> Result<Vec<Tensor>>) -> Result<Tensor> {
        let packed = match self.step_packed()? {
            Some(p) if batch.steps() > 0 => p,
            _ => return scan_steps(batch, self.cell.hidden, backwards, |t, h| self.step(&Tensor::cat(&input(t)?, 1)?, h)),
        };
        let order: Vec<usize> = if backwards { (0..batch.steps()).rev().collect() } else { (0..batch.steps()).collect() };
        let inputs = order.iter().map(|&t| input(t)).collect::<Result<Vec<_>>>()?;
        let real = order.iter().map(|&t| real_rows(batch, t)).collect();
        fused_gru_scan(inputs, real, packed, self.cell.hidden)
    }

    /// The discrete GRU update h + z (h_tilde - h).
    pub fn jump(&self, inp: &InputPart, h: &Tensor) -> Result<Tensor> {
        match &self.packed {
            Some(u) => h + fused_gru_velocity(h, &inp.pre, u, RowScale::none())?,
            None => self.cell.update(inp, h),
        }
    }
}

/// Runs a recurrence over the batch's steps from h = 0 (B, `hidden`), forwards or
/// backwards in time: `step(t, h)` gives the next state, which is kept only where
/// step `t` is real. Forwards it returns the state at each sequence's last step;
/// backwards (which starts on each sequence's own last step) at its first.
pub fn scan_steps(
    batch: &Batch,
    hidden: usize,
    backwards: bool,
    mut step: impl FnMut(usize, &Tensor) -> Result<Tensor>,
) -> Result<Tensor> {
    let mut h = Tensor::zeros((batch.size(), hidden), batch.x[0].dtype(), batch.x[0].device())?;
    let steps = batch.steps();
    for i in 0..steps {
        let t = if backwards { steps - 1 - i } else { i };
        let h_new = step(t, &h)?;
        h = advance(batch, t, &h, h_new)?;
    }
    Ok(h)
}

/// As [`scan_steps`] forward in time, returning the state after every step, (T, B, H)
/// (on a sequence's padding steps its last real state), for [`super::readout`].
pub fn scan_steps_states(batch: &Batch, hidden: usize, mut step: impl FnMut(usize, &Tensor) -> Result<Tensor>) -> Result<Tensor> {
    let mut h = Tensor::zeros((batch.size(), hidden), batch.x[0].dtype(), batch.x[0].device())?;
    let mut states = Vec::with_capacity(batch.steps());
    for t in 0..batch.steps() {
        let h_new = step(t, &h)?;
        h = advance(batch, t, &h, h_new)?;
        states.push(h.clone());
    }
    Tensor::stack(&states, 0)
}

/// As [`scan_steps`] for a state of several parts, `(B, widths[i])` each, all
/// starting at 0: `step(t, parts)` returns the next parts, each kept only where
/// step `t` is real. Returns the parts after each sequence's last step.
pub fn scan_steps_with(
    batch: &Batch,
    widths: &[usize],
    mut step: impl FnMut(usize, &[Tensor]) -> Result<Vec<Tensor>>,
) -> Result<Vec<Tensor>> {
    let (dtype, dev) = (batch.x[0].dtype(), batch.x[0].device());
    let mut state = widths.iter().map(|&w| Tensor::zeros((batch.size(), w), dtype, dev)).collect::<Result<Vec<_>>>()?;
    for t in 0..batch.steps() {
        let next = step(t, &state)?;
        state = state.iter().zip(next).map(|(prev, new)| advance(batch, t, prev, new)).collect::<Result<Vec<_>>>()?;
    }
    Ok(state)
}

/// As [`scan_steps_with`], returning part 0 of the state after every step, (T, B,
/// widths[0]) (on a sequence's padding steps its last real state), for the label points
/// of an online batch.
pub fn scan_steps_states_with(
    batch: &Batch,
    widths: &[usize],
    mut step: impl FnMut(usize, &[Tensor]) -> Result<Vec<Tensor>>,
) -> Result<Tensor> {
    let (dtype, dev) = (batch.x[0].dtype(), batch.x[0].device());
    let mut state = widths.iter().map(|&w| Tensor::zeros((batch.size(), w), dtype, dev)).collect::<Result<Vec<_>>>()?;
    let mut states = Vec::with_capacity(batch.steps());
    for t in 0..batch.steps() {
        let next = step(t, &state)?;
        state = state.iter().zip(next).map(|(prev, new)| advance(batch, t, prev, new)).collect::<Result<Vec<_>>>()?;
        states.push(state[0].clone());
    }
    Tensor::stack(&states, 0)
}

/// Which rows step `t` is real for, as a row scale (1 real, 0 padding; none when all are real).
fn real_rows(batch: &Batch, t: usize) -> RowScale {
    if batch.all_valid(t) {
        return RowScale::none();
    }
    RowScale::new(batch.lengths.iter().map(|&l| if l > t { 1.0 } else { 0.0 }).collect())
}

/// The state after step `t`: `h_new` where the step is real, `h_prev` on padding.
/// Steps where no sequence has ended yet skip the masking (most steps on the hourly grid).
pub fn advance(batch: &Batch, t: usize, h_prev: &Tensor, h_new: Tensor) -> Result<Tensor> {
    if batch.all_valid(t) {
        return Ok(h_new);
    }
    h_prev + (h_new - h_prev)?.broadcast_mul(&batch.valid[t])?
}
