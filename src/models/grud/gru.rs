//! A plain GRU over imputed inputs: the shared body of GRU-Mean, GRU-Forward and
//! GRU-Simple (paper section 3). Each baseline is an [`Imputation`] rule.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::models::config::{check_hidden_and_dropout, default_dropout, default_fused, default_hidden};
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::models::layers::gru_cell::{scan_steps_states, CellVelocity, GruCell};
use crate::models::layers::head::Head;
use crate::models::layers::label_gather::gather_label_states;

/// `model:` of kinds `gru_mean`, `gru_forward` and `gru_simple` (one body, so one config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImputedGruConfig {
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Run the GRU over the whole sequence as one fused op where it runs (f32 on the
    /// CPU; default true); false records it step by step on the tape, the reference
    /// the fused scan is tested against.
    #[serde(default = "default_fused")]
    pub fused: bool,
}

impl Default for ImputedGruConfig {
    fn default() -> Self {
        Self { hidden: default_hidden(), dropout: default_dropout(), fused: default_fused() }
    }
}

impl ImputedGruConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_hidden_and_dropout(self.hidden, self.dropout)
    }
}

/// How a baseline turns a step's (x, m, delta, x_last) into the GRU's input.
pub trait Imputation: std::fmt::Debug + Send + Sync {
    /// GRU input width for D channels.
    fn input_width(&self, channels: usize) -> usize;
    /// The GRU input at step `t`, (B, input_width).
    fn input(&self, batch: &Batch, t: usize) -> Result<Tensor>;
    /// Whether [`Self::input`] reads the batch's carried values (delta, x_last_missing).
    fn reads_carried(&self) -> bool {
        true
    }
}

/// Parameters: `cell.*`, `head.*`.
#[derive(Debug)]
pub struct ImputedGru<I: Imputation> {
    imputation: I,
    cell: GruCell,
    head: Head,
    /// `model.fused`: the GRU as one fused scan where it runs (f32 CPU).
    fused: bool,
}

impl<I: Imputation> ImputedGru<I> {
    pub fn new(imputation: I, cfg: &ImputedGruConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        let width = imputation.input_width(dims.channels);
        Ok(Self {
            imputation,
            cell: GruCell::new(width, cfg.hidden, vb.pp("cell"))?,
            head: Head::new(cfg.hidden, dims.tasks, cfg.dropout, vb.pp("head"))?,
            fused: cfg.fused,
        })
    }
}

impl<I: Imputation> Classifier for ImputedGru<I> {
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let gru = CellVelocity::new(&self.cell, self.fused, &batch.x[0])?;
        let h = match &batch.label_points {
            // Online: the state after every step, each label point reading its own. The
            // fused scan returns the last state only, so this runs the cell step by step.
            Some(points) => {
                let states = scan_steps_states(batch, self.cell.hidden_size(), |t, h| gru.step(&self.imputation.input(batch, t)?, h))?;
                gather_label_states(points, &states)?
            }
            None => gru.scan(batch, false, |t| Ok(vec![self.imputation.input(batch, t)?]))?,
        };
        Ok(ModelOutput::logits_only(self.head.forward(&h, ctx)?))
    }

    fn reads_carried(&self) -> bool {
        self.imputation.reads_carried()
    }
}

/// Forward filling in z-scored space: m x + (1 - m) x_last, where x_last is 0
/// (the training mean) before a channel's first observation; x is 0 where
/// unobserved, so this is x + (1 - m) x_last. (B, D)
pub fn forward_fill(batch: &Batch, t: usize) -> Result<Tensor> {
    &batch.x[t] + &batch.x_last_missing[t]
}
