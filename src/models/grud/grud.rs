//! GRU-D (Che et al. 2018): a GRU whose input and hidden state decay with the
//! time since each variable was last observed (MODELS.md 2.1).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::{Batch, LabelPoints};
use crate::models::config::{check_hidden_and_dropout, default_dropout, default_fused, default_hidden};
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::models::layers::decay::{impute_with_decay, HiddenDecay, InputDecay};
use crate::models::layers::gru_cell::{scan_steps, scan_steps_states, GruCell, InputPart};
use crate::models::layers::head::Head;
use crate::models::layers::label_gather::gather_label_states;
use crate::models::layers::readout::{batch_summary, pool_states, Readout};
use super::grud_front_fused::{fused_grud_front, FrontDims, FrontStep};
use super::grud_fused::{fused_grud, fused_grud_states};
use crate::models::layers::fused_host::{fused_ops_supported, pack};

/// `model:` of kind `grud`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrudConfig {
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Run the recurrence as one fused op on f32 CPU tensors (default true); false
    /// records it op by op on candle's tape, the reference it is tested against.
    #[serde(default = "default_fused")]
    pub fused: bool,
    /// What the head reads: `last` (default, MODELS.md's GRU-D) the state at the last step,
    /// `pooled` that state beside the mean and maximum over the steps, `summary` that state
    /// beside the window's summary statistics of the input ([`Readout`]).
    /// Not written out when `last`, so configs saved before the key existed read back as written.
    #[serde(default, skip_serializing_if = "Readout::is_last")]
    pub readout: Readout,
}

impl Default for GrudConfig {
    fn default() -> Self {
        Self { hidden: default_hidden(), dropout: default_dropout(), fused: default_fused(), readout: Readout::Last }
    }
}

impl GrudConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_hidden_and_dropout(self.hidden, self.dropout)
    }
}

/// The decay-and-impute front of a GRU-D step, shared with ODE-GRU-D.
///
/// Parameters: `decay_x.{weight,bias}` (D), `decay_h.{weight (H, D), bias (H)}`,
/// `cell.*` (a [`GruCell`] on [x_hat; m], input width 2D).
#[derive(Debug, Clone)]
pub struct GrudFront {
    pub decay_x: InputDecay,
    pub decay_h: HiddenDecay,
    pub cell: GruCell,
}

impl GrudFront {
    pub fn new(dims: &Dims, hidden: usize, vb: &VarBuilder) -> Result<Self> {
        Ok(Self {
            decay_x: InputDecay::new(dims.channels, vb.pp("decay_x"))?,
            decay_h: HiddenDecay::new(dims.channels, hidden, vb.pp("decay_h"))?,
            cell: GruCell::new(2 * dims.channels, hidden, vb.pp("cell"))?,
        })
    }

    /// For step `t`: the decayed hidden state h_hat (B, H) and the gates' input part.
    pub fn prepare_step(&self, batch: &Batch, t: usize, h: &Tensor) -> Result<(Tensor, InputPart)> {
        let gamma_x = self.decay_x.gamma(&batch.delta[t])?;
        let gamma_h = self.decay_h.gamma(&batch.delta[t])?;
        decayed_step_inputs(&self.cell, batch, t, h, &gamma_x, &gamma_h)
    }

    /// The front's parameters packed for [`Self::prepare_step_fused`] (once per forward pass).
    pub fn packed(&self) -> Result<Tensor> {
        let (w_x, b_x) = self.decay_x.params();
        let (w_h, b_h) = self.decay_h.params();
        let [w_i, b_i, _, _] = self.cell.params();
        pack(&[w_x, b_x, w_h, b_h, w_i, b_i])
    }

    /// [`Self::prepare_step`] as one fused op ([`super::grud_front_fused`]); f32 CPU.
    pub fn prepare_step_fused(&self, batch: &Batch, t: usize, h: &Tensor, packed: &Tensor) -> Result<(Tensor, InputPart)> {
        let hidden = self.cell.hidden_size();
        let dims = FrontDims { batch: batch.size(), channels: batch.channels(), hidden };
        let out = fused_grud_front(h, packed, std::sync::Arc::new(FrontStep::of(batch, t)?), dims)?;
        Ok((out.narrow(1, 0, hidden)?, self.cell.input_part_from(out.narrow(1, hidden, 3 * hidden)?)?))
    }
}

/// GRU-D's step inputs from given decays (shared with Extended ODE-GRU-D, whose
/// decays come from ODE solves): h_hat = gamma_h h (B, H) and the gates' input
/// part for u = [x_hat; m].
pub fn decayed_step_inputs(
    cell: &GruCell,
    batch: &Batch,
    t: usize,
    h: &Tensor,
    gamma_x: &Tensor,
    gamma_h: &Tensor,
) -> Result<(Tensor, InputPart)> {
    let x_hat = impute_with_decay(&batch.x[t], &batch.x_last_missing[t], gamma_x)?;
    let h_hat = (gamma_h * h)?;
    let u = Tensor::cat(&[&x_hat, &batch.m[t]], 1)?;
    Ok((h_hat, cell.input_part(&u)?))
}

/// GRU-D classifier. Parameters: `front.*`, `head.*` (input width `readout.width(H, D)`).
#[derive(Debug, Clone)]
pub struct GruD {
    front: GrudFront,
    head: Head,
    hidden: usize,
    /// `model.fused`: use the fused kernel where it runs (f32 on the CPU).
    fused: bool,
    readout: Readout,
}

impl GruD {
    pub fn new(cfg: &GrudConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            front: GrudFront::new(dims, cfg.hidden, &vb.pp("front"))?,
            head: Head::new(cfg.readout.width(cfg.hidden, dims.channels), dims.tasks, cfg.dropout, vb.pp("head"))?,
            hidden: cfg.hidden,
            fused: cfg.fused,
            readout: cfg.readout,
        })
    }

    fn runs_fused(&self, batch: &Batch) -> bool {
        let x = &batch.x[0];
        self.fused && fused_ops_supported(x.dtype(), x.device())
    }

    /// The hidden state at each patient's last step, (B, H): the fused kernel for
    /// f32 on the CPU unless `model.fused` is false, else the taped recurrence.
    pub fn encode(&self, batch: &Batch) -> Result<Tensor> {
        if self.runs_fused(batch) {
            self.encode_fused(batch)
        } else {
            self.encode_taped(batch)
        }
    }

    /// The recurrence as one op with a hand-written backward pass ([`super::grud_fused`]).
    pub fn encode_fused(&self, batch: &Batch) -> Result<Tensor> {
        fused_grud(batch, self.hidden, &self.packed_params())
    }

    /// The state after every step, (T, B, H), by the fused kernel ([`fused_grud_states`]).
    pub fn states_fused(&self, batch: &Batch) -> Result<Tensor> {
        fused_grud_states(batch, self.hidden, &self.packed_params())
    }

    /// The state after every step, (T, B, H), recorded op by op on candle's tape.
    pub fn states_taped(&self, batch: &Batch) -> Result<Tensor> {
        scan_steps_states(batch, self.hidden, |t, h| self.step_taped(batch, t, h))
    }

    /// The head's input, (B, readout width): [`Self::encode`] for `readout: last`, the
    /// pooled states for `pooled` (fused kernel or tape as for `encode`), `encode` beside
    /// [`batch_summary`] for `summary`.
    pub fn readout(&self, batch: &Batch) -> Result<Tensor> {
        match self.readout {
            Readout::Last => self.encode(batch),
            Readout::Pooled => {
                let states = if self.runs_fused(batch) { self.states_fused(batch)? } else { self.states_taped(batch)? };
                pool_states(&states, batch)
            }
            Readout::Summary => Tensor::cat(&[&self.encode(batch)?, &batch_summary(batch)?], 1),
        }
    }

    /// The fused kernel's eight parameters in their order.
    fn packed_params(&self) -> [&Tensor; 8] {
        let (w_x, b_x) = self.front.decay_x.params();
        let (w_h, b_h) = self.front.decay_h.params();
        let [w_i, b_i, u_rz, u_n] = self.front.cell.params();
        [w_x, b_x, w_h, b_h, w_i, b_i, u_rz, u_n]
    }

    /// The recurrence recorded op by op on candle's tape: the reference the fused
    /// kernel is tested against, and the path for f64 and other devices.
    pub fn encode_taped(&self, batch: &Batch) -> Result<Tensor> {
        scan_steps(batch, self.hidden, false, |t, h| self.step_taped(batch, t, h))
    }

    /// One taped step: the state after step `t` from the state `h` before it, (B, H).
    fn step_taped(&self, batch: &Batch, t: usize, h: &Tensor) -> Result<Tensor> {
        let (h_hat, inp) = self.front.prepare_step(batch, t, h)?;
        self.front.cell.update(&inp, &h_hat)
    }
}

impl GruD {
    /// The state each label point of an online batch reads, (R, H): the state after the
    /// last step before the label time, as the stay-level model reads it after a stay's
    /// last step (so the prediction at t is the one on the window that ends at t).
    fn label_point_states(&self, batch: &Batch, points: &LabelPoints) -> Result<Tensor> {
        if self.readout != Readout::Last {
            candle_core::bail!("GRU-D with a pooled or summary readout cannot predict online: they read the whole stay; use `readout: last`");
        }
        let states = if self.runs_fused(batch) { self.states_fused(batch)? } else { self.states_taped(batch)? };
        gather_label_states(points, &states)
    }
}

impl Classifier for GruD {
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let h = match &batch.label_points {
            Some(points) => self.label_point_states(batch, points)?,
            None => self.readout(batch)?,
        };
        Ok(ModelOutput::logits_only(self.head.forward(&h, ctx)?))
    }
}
