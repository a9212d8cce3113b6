//! ODE-GRU-D (paper section 5.1, MODELS.md 2.3): GRU-D whose discrete update is
//! replaced by an ODE solve of the GRU-D cell from h_hat,
//!
//! ```text
//! dh/dt = z(h) * (h_tilde(h) - h),
//! ```
//!
//! with x_hat and m held constant over the solve. The paper's Algorithm 2 writes
//! `(h - h_tilde) * z`, which makes h_tilde repelling; we use the sign for which one
//! Euler step of length 1 is exactly GRU-D's update (a tested identity).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::models::{Classifier, Dims, ForwardCtx, ModelConfig, ModelOutput};
use crate::models::grud::grud::GrudFront;
use crate::models::layers::gru_cell::{scan_steps, GruCell, InputPart};
use crate::models::layers::head::Head;
use crate::ode::{solve_scaled, SolveStats, SolverConfig};

/// How long each step's hidden-state solve runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntervalMode {
    /// The real time since the previous step, in hours / `time_scale`. The first step
    /// has no previous step; it integrates over one unit so that the admission
    /// observations (t = 0) enter the state.
    Gap,
    /// [0, 1] at every step (the paper: the gap length is not used by the hidden dynamics).
    Unit,
}

/// Per-sample solve durations (B,) for step `t`: 0 on padding.
pub fn step_durations(batch: &Batch, t: usize, mode: IntervalMode, time_scale: f64) -> Result<Tensor> {
    let valid = batch.valid[t].squeeze(1)?;
    match mode {
        IntervalMode::Unit => Ok(valid),
        IntervalMode::Gap if t == 0 => Ok(valid),
        IntervalMode::Gap => batch.gap[t].affine(1.0 / time_scale, 0.0),
    }
}

/// The hidden-state ODE of 2.3: starts at h_hat and follows the GRU-D cell's velocity.
pub fn solve_hidden(
    cell: &GruCell,
    solver: &SolverConfig,
    inp: &InputPart,
    h_hat: &Tensor,
    durations: &Tensor,
    stats: &mut SolveStats,
) -> Result<Tensor> {
    let rhs = |_tau: f64, h: &Tensor| cell.velocity(inp, h);
    let sol = solve_scaled(solver, &rhs, h_hat, durations).map_err(candle_core::Error::wrap)?;
    *stats += sol.stats;
    Ok(sol.y)
}

/// ODE-GRU-D classifier. Parameters: `front.*` (as GRU-D), `head.*`.
#[derive(Debug, Clone)]
pub struct OdeGruD {
    front: GrudFront,
    head: Head,
    hidden: usize,
    solver: SolverConfig,
    interval: IntervalMode,
    time_scale: f64,
}

impl OdeGruD {
    pub fn new(cfg: &ModelConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            front: GrudFront::new(dims, cfg.hidden, &vb.pp("front"))?,
            head: Head::new(cfg.hidden, dims.tasks, cfg.dropout, vb.pp("head"))?,
            hidden: cfg.hidden,
            solver: cfg.solver_or_default(),
            interval: cfg.interval.unwrap_or(IntervalMode::Gap),
            time_scale: cfg.time_scale.unwrap_or(1.0),
        })
    }

    /// The hidden state at each patient's last step (B, H) and the solver statistics.
    pub fn encode(&self, batch: &Batch) -> Result<(Tensor, SolveStats)> {
        let mut stats = SolveStats::default();
        let h = scan_steps(batch, self.hidden, false, |t, h| {
            let (h_hat, inp) = self.front.prepare_step(batch, t, h)?;
            let durations = step_durations(batch, t, self.interval, self.time_scale)?;
            solve_hidden(&self.front.cell, &self.solver, &inp, &h_hat, &durations, &mut stats)
        })?;
        Ok((h, stats))
    }
}

impl Classifier for OdeGruD {
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let (h, stats) = self.encode(batch)?;
        Ok(ModelOutput { logits: self.head.forward(&h, ctx)?, aux_loss: None, stats })
    }
}
