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
//! rises while a variable stays unobserved. The input and hidden rate ODEs are
//! independent per variable and share one solve (state [a_x; a_h], (B, 2D)).
//!
//! How it is solved (same flow, cheaper and bounded): delta_t grows by the gap while a
//! variable is unobserved and restarts after an observation, so a(delta_t) is the
//! previous step's rate carried on over the gap, or a fresh solve from a0 over the
//! gap ([`RateSchedule`]). Each step's decay solve therefore runs over one gap per
//! patient, with the solver's bounded fixed steps ([`crate::ode::solve_rows`]), not
//! over up to 48 hours of delta in one step. Per-variable durations differ, so each
//! row runs over its own tau in [0, 1] with the right-hand side scaled by the
//! variable's duration.
//!
//! Initialisation ([`DecayOde`]): FL's weights start at 0, where a = a0 +
//! softplus(bias) delta and the decays are exactly GRU-D's with w = softplus(bias) (a
//! tested identity), with slopes on GRU-D's scale and every rate positive, so the
//! decays start unsaturated (`tests/ext_ode_grud_init.rs`).

use candle_core::{Result, Tensor};
use candle_nn::{Init, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::models::config::{
    check_hidden_and_dropout, check_positive, check_solver, default_dropout, default_fused, default_hidden, default_solver,
};
use crate::models::grud::grud::decayed_step_inputs;
use crate::models::grud::grud_front_fused::{fused_rate_front, FrontDims, FrontStep};
use crate::models::layers::activation::softplus;
use crate::models::layers::decay::decay_from_rate;
use crate::models::layers::filter_linear::FilterLinear;
use crate::models::layers::fused_host::{fused_ops_supported, pack};
use crate::models::layers::gru_cell::{advance, scan_steps_states_with, scan_steps_with, CellVelocity, GruCell};
use crate::models::layers::head::Head;
use crate::models::layers::label_gather::gather_label_states;
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::ode::{solve_rows, solve_rows_adjoint, SolveStats, SolverConfig};
use super::decay_rate_adjoint::DecayRateAdjoint;
use super::decay_rate_fused::fused_decay_rate;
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
    /// The decay-rate and hidden-state solves (default rk4, steps of at most one time unit).
    #[serde(default = "default_solver")]
    pub solver: SolverConfig,
    /// `gap` or `unit` hidden-state solve durations (default gap).
    #[serde(default = "default_interval")]
    pub interval: IntervalMode,
    /// Hours per ODE time unit of the hidden-state solve (default 1).
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
    /// Evaluate each right-hand side (and GRU jump) as one fused op where it runs
    /// (f32 on the CPU; default true); false records them op by op on the tape, the
    /// reference the fused ops are tested against. The solver's stages are taped either way.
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

/// softplus^-1(w) = ln(e^w - 1): the FilterLinear bias whose softplus is the slope w.
fn inverse_softplus(w: f64) -> f64 {
    w.exp_m1().ln()
}

/// Where each variable's rate ODE starts and how far it runs at one step (data only).
///
/// GRU-D's delta_t (eq. 4) is the elapsed time since variable j was last observed;
/// it resets after an observation and otherwise grows by the gap. The rate
/// a(delta_t) is therefore the previous step's a(delta_{t-1}) carried on over the
/// gap, or a fresh solve from a0 over [0, gap] after an observation: every solve
/// runs over one gap (exactly the flow of MODELS.md 2.4, by its semigroup property),
/// so the step policy bounds its steps by the gap, not by the up to 48 hours of
/// delta. All tensors are (B, 2D): the input rates' D columns, then the hidden rates'.
struct RateSchedule {
    /// 1 where the rate restarts from a0 (observed at the previous step, or step 0).
    restart: Tensor,
    /// (2, B, 2D): the elapsed time s0 at the start of the solve and its duration, hours.
    data: Tensor,
    /// Each row's longest duration, hours.
    longest: Vec<f64>,
}

impl RateSchedule {
    fn at(batch: &Batch, t: usize) -> Result<Self> {
        let (b, d) = batch.delta[t].dims2()?;
        let delta = batch.delta[t].to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
        let (prev_m, prev_delta) = if t == 0 {
            (vec![1f32; b * d], vec![0f32; b * d])
        } else {
            let host = |x: &Tensor| x.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>();
            (host(&batch.m[t - 1])?, host(&batch.delta[t - 1])?)
        };
        let (mut restart, mut s0, mut dur) = (vec![0u8; b * 2 * d], vec![0f32; b * 2 * d], vec![0f32; b * 2 * d]);
        let mut longest = vec![0f64; b];
        for row in 0..b {
            for j in 0..d {
                let i = row * d + j;
                let start = if prev_m[i] > 0.5 { 0.0 } else { prev_delta[i] };
                // Padding repeats or zeroes delta; never run backwards.
                let run = (delta[i] - start).max(0.0);
                longest[row] = longest[row].max(run as f64);
                for col in [row * 2 * d + j, row * 2 * d + d + j] {
                    restart[col] = u8::from(prev_m[i] > 0.5);
                    s0[col] = start;
                    dur[col] = run;
                }
            }
        }
        let (dtype, dev) = (batch.delta[t].dtype(), batch.delta[t].device());
        let shaped = |v: Vec<f32>, shape: &[usize]| Tensor::from_vec(v, shape, dev)?.to_dtype(dtype);
        s0.extend(dur);
        Ok(Self { restart: Tensor::from_vec(restart, (b, 2 * d), dev)?, data: shaped(s0, &[2, b, 2 * d])?, longest })
    }
}

/// The two decay-rate ODEs. Parameters: `rate_fl.*` (FilterLinear over 2D
/// variables: the D input rates, then the D hidden rates), `rate_init` (2D) = a0,
/// `hidden_map.{weight (H, D), bias (H)}` = W_h, b_h.
///
/// Initialisation (MODELS.md 2.4): FL's weights are 0, so at initialisation a is
/// linear in the elapsed time and the decays are exactly GRU-D's with slopes
/// w = softplus(bias), drawn on GRU-D's scale (w in [0.05, 1] / sqrt(D), GRU-D's
/// |w_x| <= 1 / sqrt(D)); a0 in [0, 1 / sqrt(D)] and a non-negative W_h and b_h
/// keep every rate positive. So no gamma starts at exactly 1 (a rate <= 0, where
/// relu passes no gradient) or 0 (a rate of order 10^2, as random FL weights over
/// raw hours gave), and every decay parameter has a gradient from the first batch.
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
        let slope = Init::Uniform { lo: inverse_softplus(0.05 * bound), up: inverse_softplus(bound) };
        let fl = vb.pp("rate_fl");
        let rate_fl = FilterLinear {
            weight_a: fl.get_with_hints(2 * channels, "weight_a", Init::Const(0.0))?,
            weight_s: fl.get_with_hints(2 * channels, "weight_s", Init::Const(0.0))?,
            bias: fl.get_with_hints(2 * channels, "bias", slope)?,
        };
        let map = vb.pp("hidden_map");
        let hidden_map = Linear::new(
            map.get_with_hints((hidden, channels), "weight", Init::Uniform { lo: 0.0, up: 1.0 / channels as f64 })?,
            Some(map.get_with_hints(hidden, "bias", Init::Uniform { lo: 0.0, up: bound })?),
        );
        Ok(Self {
            rate_fl,
            rate_init: vb.get_with_hints(2 * channels, "rate_init", Init::Uniform { lo: 0.0, up: bound })?,
            hidden_map,
            channels,
        })
    }

    /// The FilterLinear's parameters as the fused op takes them, (3, 2D) = [w_a; w_s; b],
    /// when the fused ops run on tensors like `like`; once per forward pass.
    fn fused_params(&self, run: &RunOptions, like: &Tensor) -> Result<Option<Tensor>> {
        if run.fused && fused_ops_supported(like.dtype(), like.device()) {
            Ok(Some(Tensor::stack(&[&self.rate_fl.weight_a, &self.rate_fl.weight_s, &self.rate_fl.bias], 0)?))
        } else {
            Ok(None)
        }
    }

    /// The rates (B, 2D) at step `t`, from the previous step's `rates` (None at step 0);
    /// `params` from [`Self::fused_params`] selects the fused right-hand side.
    #[allow(clippy::too_many_arguments)]
    fn advance_rates(
        &self,
        batch: &Batch,
        t: usize,
        rates: Option<&Tensor>,
        params: Option<&Tensor>,
        solver: &SolverConfig,
        run: &RunOptions,
        stats: &mut SolveStats,
    ) -> Result<Tensor> {
        let plan = RateSchedule::at(batch, t)?;
        let a0 = self.rate_init.unsqueeze(0)?.broadcast_as(plan.restart.shape())?;
        let start = match rates {
            None => a0.contiguous()?,
            Some(prev) => plan.restart.where_cond(&a0, prev)?,
        };
        let (s0, dur) = (plan.data.get(0)?, plan.data.get(1)?);
        let column = |v: &[f64]| Tensor::from_vec(v.to_vec(), (v.len(), 1), start.device())?.to_dtype(start.dtype());
        let rhs = |tau: &[f64], factor: &[f64], a: &Tensor| match params {
            Some(p) => fused_decay_rate(a, p, &plan.data, tau, factor),
            None => {
                let s = (&s0 + dur.broadcast_mul(&column(tau)?)?)?;
                (softplus(&self.rate_fl.forward(a, &s)?)? * &dur)?.broadcast_mul(&column(factor)?)
            }
        };
        let lengths: Vec<f64> = plan.longest.iter().map(|l| l / run.time_scale).collect();
        let sol = if solver.adjoint {
            let (fused, params) = match params {
                Some(p) => (true, vec![p.clone()]),
                None => (false, vec![self.rate_fl.weight_a.clone(), self.rate_fl.weight_s.clone(), self.rate_fl.bias.clone()]),
            };
            let adjoint = DecayRateAdjoint { data: plan.data.clone(), fused };
            solve_rows_adjoint(solver, adjoint.shared(), &params, &start, &lengths)
        } else {
            solve_rows(solver, &rhs, &start, &lengths)
        };
        let sol = sol.map_err(candle_core::Error::wrap)?;
        *stats += sol.stats;
        Ok(sol.y)
    }

    /// (gamma_x (B, D), gamma_h (B, H)) from the rates (B, 2D).
    fn gammas(&self, rates: &Tensor) -> Result<(Tensor, Tensor)> {
        let a_x = rates.narrow(1, 0, self.channels)?;
        let a_h = rates.narrow(1, self.channels, self.channels)?;
        Ok((decay_from_rate(&a_x)?, decay_from_rate(&self.hidden_map.forward(&a_h)?)?))
    }
}

/// What the decay solves need besides the solver: the time scale and the fused switch.
#[derive(Debug, Clone, Copy)]
struct RunOptions {
    time_scale: f64,
    fused: bool,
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
    run: RunOptions,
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
            run: RunOptions { time_scale: cfg.time_scale, fused: cfg.fused },
        })
    }

    /// The decays at every step, `(gamma_x (B, D), gamma_h (B, H))` for t = 0..T
    /// (for tests and pictures); padded steps repeat the last real step's.
    pub fn decay_path(&self, batch: &Batch) -> Result<Vec<(Tensor, Tensor)>> {
        let mut stats = SolveStats::default();
        let mut rates: Option<Tensor> = None;
        let mut path = Vec::with_capacity(batch.steps());
        let params = self.decay.fused_params(&self.run, &batch.x[0])?;
        for t in 0..batch.steps() {
            let next = self.decay.advance_rates(batch, t, rates.as_ref(), params.as_ref(), &self.solver, &self.run, &mut stats)?;
            let kept = match &rates {
                Some(prev) => advance(batch, t, prev, next)?,
                None => next,
            };
            path.push(self.decay.gammas(&kept)?);
            rates = Some(kept);
        }
        Ok(path)
    }

    /// The decays the model uses at step `t` (for tests): (gamma_x, gamma_h).
    pub fn decays(&self, batch: &Batch, t: usize) -> Result<(Tensor, Tensor)> {
        self.decay_path(batch)?
            .into_iter()
            .nth(t)
            .ok_or_else(|| candle_core::Error::Msg(format!("step {t} is past the batch's {} steps", batch.steps())))
    }

    pub fn encode(&self, batch: &Batch) -> Result<(Tensor, SolveStats)> {
        self.scan(batch, false)
    }

    /// The hidden state after every step (T, B, H), or after each patient's last step
    /// (B, H), with the solver statistics: one step rule for both.
    fn scan(&self, batch: &Batch, every_step: bool) -> Result<(Tensor, SolveStats)> {
        let mut stats = SolveStats::default();
        let width = 2 * self.decay.channels;
        let velocity = CellVelocity::new(&self.cell, self.run.fused, &batch.x[0])?;
        let params = self.decay.fused_params(&self.run, &batch.x[0])?;
        let front = match &params {
            Some(_) => {
                let [w_i, b_i, _, _] = self.cell.params();
                let map = &self.decay.hidden_map;
                let bias = map.bias().expect("hidden_map has a bias");
                Some(pack(&[map.weight(), bias, w_i, b_i])?)
            }
            None => None,
        };
        let dims = FrontDims { batch: batch.size(), channels: self.decay.channels, hidden: self.hidden };
        let step = |t: usize, state: &[Tensor]| {
            let (h, rates) = (&state[0], &state[1]);
            let rates = self.decay.advance_rates(batch, t, (t > 0).then_some(rates), params.as_ref(), &self.solver, &self.run, &mut stats)?;
            let (h_hat, inp) = match &front {
                Some(packed) => {
                    let out = fused_rate_front(h, &rates, packed, std::sync::Arc::new(FrontStep::of(batch, t)?), dims)?;
                    (out.narrow(1, 0, self.hidden)?, self.cell.input_part_from(out.narrow(1, self.hidden, 3 * self.hidden)?)?)
                }
                None => {
                    let (gamma_x, gamma_h) = self.decay.gammas(&rates)?;
                    decayed_step_inputs(&self.cell, batch, t, h, &gamma_x, &gamma_h)?
                }
            };
            let durations = step_durations(batch, t, self.interval, self.run.time_scale)?;
            let h = solve_hidden(&velocity, &self.solver, &inp, &h_hat, &durations, &mut stats)?;
            Ok(vec![h, rates])
        };
        let widths = [self.hidden, width];
        let h = if every_step {
            scan_steps_states_with(batch, &widths, step)?
        } else {
            scan_steps_with(batch, &widths, step)?.into_iter().next().expect("scan returns the hidden state first")
        };
        Ok((h, stats))
    }
}

impl Classifier for ExtOdeGruD {
    /// Online, a label point reads the state after the last step before its time, as
    /// ODE-GRU-D's does (the decay ODEs run over each gap at the step that ends it).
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
