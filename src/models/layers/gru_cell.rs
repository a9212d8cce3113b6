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

/// The state after step `t`: `h_new` where the step is real, `h_prev` on padding.
/// Steps where no sequence has ended yet skip the masking (most steps on the hourly grid).
pub fn advance(batch: &Batch, t: usize, h_prev: &Tensor, h_new: Tensor) -> Result<Tensor> {
    if batch.all_valid(t) {
        return Ok(h_new);
    }
    h_prev + (h_new - h_prev)?.broadcast_mul(&batch.valid[t])?
}
