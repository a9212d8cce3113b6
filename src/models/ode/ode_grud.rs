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
use crate::models::config::{
    check_hidden_and_dropout, check_positive, check_solver, default_dropout, default_fused, default_hidden, default_solver,
};
use crate::models::grud::grud::GrudFront;
use crate::models::layers::fused_host::RowScale;
use crate::models::layers::gru_cell::{scan_steps, scan_steps_states, CellVelocity, InputPart};
use crate::models::layers::head::Head;
use crate::models::layers::label_gather::gather_label_states;
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::ode::{solve_rows, solve_rows_adjoint, solve_scaled, SolveStats, SolverConfig};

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

fn default_interval() -> IntervalMode {
    IntervalMode::Gap
}

/// ODE-GRU-D measures time in hours.
fn default_time_scale() -> f64 {
    1.0
}

/// `model:` of kind `ode_grud`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdeGrudConfig {
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// The hidden-state solve of each step (default rk4, steps of at most one time unit).
    #[serde(default = "default_solver")]
    pub solver: SolverConfig,
    /// `gap` or `unit` solve durations (default gap).
    #[serde(default = "default_interval")]
    pub interval: IntervalMode,
    /// Hours per ODE time unit (default 1).
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
    /// Evaluate each right-hand side (and GRU jump) as one fused op where it runs
    /// (f32 on the CPU; default true); false records them op by op on the tape, the
    /// reference the fused ops are tested against. The solver's stages are taped either way.
    #[serde(default = "default_fused")]
    pub fused: bool,
}

impl Default for OdeGrudConfig {
    fn default() -> Self {
        Self {
            hidden: default_hidden(),
            dropout: default_dropout(),
            solver: default_solver(),
            interval: default_interval(),
            time_scale: default_time_scale(),
            fused: default_fused(),
        }
    }
}

impl OdeGrudConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_hidden_and_dropout(self.hidden, self.dropout)?;
        check_solver(&self.solver)?;
        check_positive("time_scale", self.time_scale)
    }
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

/// The hidden-state ODE of 2.3: starts at h_hat and follows the GRU-D cell's
/// `velocity` (fused or taped, [`CellVelocity`]) for each sample's duration (B,) in
/// model time units. With `solver.adjoint` the solve is one adjoint op on the tape
/// ([`crate::ode::solve_rows_adjoint`]) whose parameters are the input part and the
/// recurrent weights.
pub fn solve_hidden(
    velocity: &CellVelocity,
    solver: &SolverConfig,
    inp: &InputPart,
    h_hat: &Tensor,
    durations: &Tensor,
    stats: &mut SolveStats,
) -> Result<Tensor> {
    let sol = if solver.adjoint {
        let host = durations.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?;
        let (rhs, params) = velocity.adjoint_rhs(inp, host.clone());
        solve_rows_adjoint(solver, rhs.shared(), &params, h_hat, &host)
    } else if velocity.is_fused() {
        let host = durations.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?;
        let rhs = |_tau: &[f64], factor: &[f64], h: &Tensor| velocity.eval(inp, h, RowScale::product(&host, factor));
        solve_rows(solver, &rhs, h_hat, &host)
    } else {
        let rhs = |_tau: f64, h: &Tensor| velocity.eval(inp, h, RowScale::none());
        solve_scaled(solver, &rhs, h_hat, durations)
    };
    let sol = sol.map_err(candle_core::Error::wrap)?;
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
    /// `model.fused`: fused right-hand sides where they run (f32 on the CPU).
    fused: bool,
}

impl OdeGruD {
    pub fn new(cfg: &OdeGrudConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            front: GrudFront::new(dims, cfg.hidden, &vb.pp("front"))?,
            head: Head::new(cfg.hidden, dims.tasks, cfg.dropout, vb.pp("head"))?,
            hidden: cfg.hidden,
            solver: cfg.solver.clone(),
            interval: cfg.interval,
            time_scale: cfg.time_scale,
            fused: cfg.fused,
        })
    }

    /// The hidden state at each patient's last step (B, H) and the solver statistics.
    pub fn encode(&self, batch: &Batch) -> Result<(Tensor, SolveStats)> {
        self.scan(batch, false)
    }

    /// The hidden state after every step (T, B, H), or after each patient's last step
    /// (B, H), with the solver statistics: one step rule for both.
    fn scan(&self, batch: &Batch, every_step: bool) -> Result<(Tensor, SolveStats)> {
        let mut stats = SolveStats::default();
        let velocity = CellVelocity::new(&self.front.cell, self.fused, &batch.x[0])?;
        let packed_front = if velocity.is_fused() { Some(self.front.packed()?) } else { None };
        let step = |t: usize, h: &Tensor| {
            let (h_hat, inp) = match &packed_front {
                Some(p) => self.front.prepare_step_fused(batch, t, h, p)?,
                None => self.front.prepare_step(batch, t, h)?,
            };
            let durations = step_durations(batch, t, self.interval, self.time_scale)?;
            solve_hidden(&velocity, &self.solver, &inp, &h_hat, &durations, &mut stats)
        };
        let h = if every_step { scan_steps_states(batch, self.hidden, step)? } else { scan_steps(batch, self.hidden, false, step)? };
        Ok((h, stats))
    }
}

impl Classifier for OdeGruD {
    /// Online, a label point reads the state after the last step before its time: the
    /// hidden ODE runs at observations (the input held over each solve), and between them
    /// the state waits for the next step's decay, as GRU-D's does.
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let (h, stats) = match &batch.label_points {
            Some(points) => {
                let (states, stats) = self.scan(batch, true)?;
                (gather_label_states(points, &states)?, stats)
            }
            None => self.encode(batch)?,
        };
        Ok(ModelOutput { logits: self.head.forward(&h, ctx)?, aux_loss: None, stats })
    }
}
