//! Extended ODE-GRU-D (paper section 5.2, MODELS.md 2.4): ODE-GRU-D whose input and
//! hidden decay rates are themselves ODE solutions of a FilterLinear network over
//! each variable's elapsed time,
//!
//! ```text
//! da/ds = softplus(FL([a; s])),  a(0) = a0,  s in [0, delta_d],
//! ```
//!
//! gamma_x = exp(-relu(a_x(delta))), gamma_h = exp(-relu(W_h a_h(delta) + b_h)).
//! The right-hand side is non-negative, so a grows with elapsed time and gamma never
//! rises while a variable stays unobserved. Durations differ per variable, so the
//! solve runs over tau in [0, 1] with the right-hand side scaled by delta elementwise.
//! The input and hidden rate ODEs are independent per variable and share one solve
//! (state [a_x; a_h], (B, 2D)). With FL's weights zero, a = a0 + softplus(bias) delta
//! and the decays are GRU-D's with w = softplus(bias) (a tested identity).

use candle_core::{Result, Tensor};
use candle_nn::{linear, Init, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::models::config::{
    check_hidden_and_dropout, check_positive, check_solver, default_dropout, default_fused, default_hidden, default_solver,
};
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::models::grud::grud::decayed_step_inputs;
use crate::models::layers::decay::decay_from_rate;
use crate::models::layers::filter_linear::FilterLinear;
use crate::models::layers::gru_cell::{scan_steps, GruCell};
use crate::models::layers::head::Head;
use crate::ode::{solve, SolveStats, SolverConfig};
use super::ode_grud::{solve_hidden, step_durations, IntervalMode};

fn default_interval() -> IntervalMode {
    IntervalMode::Gap
}

/// Extended ODE-GRU-D measures time in hours, as ODE-GRU-D.
fn default_time_scale() -> f64 {
    1.0
}

/// `model:` of kind `ext_ode_grud` (ODE-GRU-D's options; the decay ODEs use the same solver).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtOdeGrudConfig {
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// The decay-rate and hidden-state solves (default rk4, one step per interval).
    #[serde(default = "default_solver")]
    pub solver: SolverConfig,
    /// `gap` or `unit` hidden-state solve durations (default gap).
    #[serde(default = "default_interval")]
    pub interval: IntervalMode,
    /// Hours per ODE time unit of the hidden-state solve (default 1).
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
    /// Use the fused right-hand-side kernels (default true); false: the taped
    /// reference. Not read yet: until the fused kernels land, every solve is taped.
    #[serde(default = "default_fused")]
    pub fused: bool,
}

impl Default for ExtOdeGrudConfig {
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

impl ExtOdeGrudConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_hidden_and_dropout(self.hidden, self.dropout)?;
        check_solver(&self.solver)?;
        check_positive("time_scale", self.time_scale)
    }
}

/// The two decay-rate ODEs. Parameters: `rate_fl.*` (FilterLinear over 2D
/// variables: the D input rates, then the D hidden rates), `rate_init` (2D) = a0,
/// `hidden_map.{weight (H, D), bias (H)}` = W_h, b_h.
#[derive(Debug, Clone)]
pub struct DecayOde {
    rate_fl: FilterLinear,
    rate_init: Tensor,
    hidden_map: Linear,
    channels: usize,
}

impl DecayOde {
    pub fn new(channels: usize, hidden: usize, vb: &VarBuilder) -> Result<Self> {
        let bound = 1.0 / (channels as f64).sqrt();
        Ok(Self {
            rate_fl: FilterLinear::new(2 * channels, vb.pp("rate_fl"))?,
            rate_init: vb.get_with_hints(2 * channels, "rate_init", Init::Uniform { lo: -bound, up: bound })?,
            hidden_map: linear(channels, hidden, vb.pp("hidden_map"))?,
            channels,
        })
    }

    /// `delta` (B, D) -> (gamma_x (B, D), gamma_h (B, H)).
    pub fn gammas(&self, delta: &Tensor, solver: &SolverConfig, stats: &mut SolveStats) -> Result<(Tensor, Tensor)> {
        let d2 = Tensor::cat(&[delta, delta], 1)?;
        let a0 = self.rate_init.unsqueeze(0)?.broadcast_as(d2.shape())?.contiguous()?;
        let rhs = |tau: f64, a: &Tensor| {
            let s = d2.affine(tau, 0.0)?;
            let rate = softplus(&self.rate_fl.forward(a, &s)?)?;
            rate * &d2
        };
        let sol = solve(solver, &rhs, &a0, 0.0, 1.0).map_err(candle_core::Error::wrap)?;
        *stats += sol.stats;
        let a_x = sol.y.narrow(1, 0, self.channels)?;
        let a_h = sol.y.narrow(1, self.channels, self.channels)?;
        Ok((decay_from_rate(&a_x)?, decay_from_rate(&self.hidden_map.forward(&a_h)?)?))
    }
}

/// softplus(x) = log(1 + exp(x)), in the overflow-free form relu(x) + log(1 + exp(-|x|)).
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + x.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?
}

/// Extended ODE-GRU-D classifier. Parameters: `decay.*`, `cell.*` (a [`GruCell`]
/// on [x_hat; m]), `head.*`.
#[derive(Debug, Clone)]
pub struct ExtOdeGruD {
    decay: DecayOde,
    cell: GruCell,
    head: Head,
    hidden: usize,
    solver: SolverConfig,
    interval: IntervalMode,
    time_scale: f64,
}

impl ExtOdeGruD {
    pub fn new(cfg: &ExtOdeGrudConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            decay: DecayOde::new(dims.channels, cfg.hidden, &vb.pp("decay"))?,
            cell: GruCell::new(2 * dims.channels, cfg.hidden, vb.pp("cell"))?,
            head: Head::new(cfg.hidden, dims.tasks, cfg.dropout, vb.pp("head"))?,
            hidden: cfg.hidden,
            solver: cfg.solver.clone(),
            interval: cfg.interval,
            time_scale: cfg.time_scale,
        })
    }

    /// The decays the model uses at step `t` (for tests): (gamma_x, gamma_h).
    pub fn decays(&self, batch: &Batch, t: usize) -> Result<(Tensor, Tensor)> {
        self.decay.gammas(&batch.delta[t], &self.solver, &mut SolveStats::default())
    }

    pub fn encode(&self, batch: &Batch) -> Result<(Tensor, SolveStats)> {
        let mut stats = SolveStats::default();
        let h = scan_steps(batch, self.hidden, false, |t, h| {
            let (gamma_x, gamma_h) = self.decay.gammas(&batch.delta[t], &self.solver, &mut stats)?;
            let (h_hat, inp) = decayed_step_inputs(&self.cell, batch, t, h, &gamma_x, &gamma_h)?;
            let durations = step_durations(batch, t, self.interval, self.time_scale)?;
            solve_hidden(&self.cell, &self.solver, &inp, &h_hat, &durations, &mut stats)
        })?;
        Ok((h, stats))
    }
}

impl Classifier for ExtOdeGruD {
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let (h, stats) = self.encode(batch)?;
        Ok(ModelOutput { logits: self.head.forward(&h, ctx)?, aux_loss: None, stats })
    }
}
