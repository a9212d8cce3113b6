//! ODE-RNN (Rubanova et al. 2019, MODELS.md 2.5): between observations the hidden
//! state follows dh/dt = f(h) (a tanh MLP); at each observation a GRU cell takes
//! [x * m; m]. A classifier MLP reads the last hidden state.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::models::config::{
    check_hidden_and_dropout, check_ode_units, check_positive, check_solver, default_dropout, default_fused, default_hidden, default_solver,
};
use crate::models::layers::fused_host::RowScale;
use crate::models::layers::gru_cell::{scan_steps, scan_steps_states, CellVelocity, GruCell};
use crate::models::layers::head::Head;
use crate::models::layers::label_gather::gather_label_states;
use crate::models::layers::mlp::{MlpRhs, TanhMlp};
use crate::models::{Classifier, Dims, ForwardCtx, ModelOutput};
use crate::ode::{solve_rows, solve_rows_adjoint, solve_scaled, SolveStats, SolverConfig};

/// ODE-RNN and the Latent ODE measure time in units of the 48-hour window, as
/// Rubanova et al.'s PhysioNet code does.
pub(crate) fn default_time_scale() -> f64 {
    48.0
}

/// `model:` of kind `ode_rnn`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdeRnnConfig {
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// The solve between observations (default rk4, steps of at most one time unit).
    #[serde(default = "default_solver")]
    pub solver: SolverConfig,
    /// Hours per ODE time unit (default 48).
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
    /// Hidden units of the right-hand-side MLP; `null` (the default): the hidden size.
    #[serde(default)]
    pub ode_units: Option<usize>,
    /// Evaluate each right-hand side (and GRU jump) as one fused op where it runs
    /// (f32 on the CPU; default true); false records them op by op on the tape, the
    /// reference the fused ops are tested against. The solver's stages are taped either way.
    #[serde(default = "default_fused")]
    pub fused: bool,
}

impl Default for OdeRnnConfig {
    fn default() -> Self {
        Self {
            hidden: default_hidden(),
            dropout: default_dropout(),
            solver: default_solver(),
            time_scale: default_time_scale(),
            ode_units: None,
            fused: default_fused(),
        }
    }
}

impl OdeRnnConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_hidden_and_dropout(self.hidden, self.dropout)?;
        check_solver(&self.solver)?;
        check_ode_units(self.ode_units)?;
        check_positive("time_scale", self.time_scale)
    }
}

/// An ODE-RNN over a batch, forwards or backwards in time.
/// Parameters: `ode_func.*` (H -> units -> H), `cell.*` (GRU on [x*m; m], input 2D).
#[derive(Debug, Clone)]
pub struct OdeRnnEncoder {
    ode_func: TanhMlp,
    cell: GruCell,
    hidden: usize,
    solver: SolverConfig,
    time_scale: f64,
    fused: bool,
}

/// Evolves `y` (B, W) under the right-hand side `f` over per-sample durations in
/// model time units (B,): fused (the duration folded into the op) or taped; with
/// `solver.adjoint`, one adjoint op whose parameters are the MLP's weights.
pub fn evolve_with(rhs: &MlpRhs, solver: &SolverConfig, y: &Tensor, durations: &Tensor, stats: &mut SolveStats) -> Result<Tensor> {
    let sol = if solver.adjoint {
        let host = durations.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?;
        let (adjoint, params) = rhs.adjoint_rhs(host.clone())?;
        solve_rows_adjoint(solver, adjoint.shared(), &params, y, &host)
    } else if rhs.is_fused() {
        let host = durations.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?;
        let f = |_tau: &[f64], factor: &[f64], y: &Tensor| rhs.eval(y, RowScale::product(&host, factor));
        solve_rows(solver, &f, y, &host)
    } else {
        let f = |_tau: f64, y: &Tensor| rhs.eval(y, RowScale::none());
        solve_scaled(solver, &f, y, durations)
    };
    let sol = sol.map_err(candle_core::Error::wrap)?;
    *stats += sol.stats;
    Ok(sol.y)
}

impl OdeRnnEncoder {
    pub fn new(
        input: usize,
        hidden: usize,
        units: usize,
        solver: SolverConfig,
        time_scale: f64,
        fused: bool,
        vb: &VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            ode_func: TanhMlp::new(hidden, units, hidden, vb.pp("ode_func"))?,
            cell: GruCell::new(input, hidden, vb.pp("cell"))?,
            hidden,
            solver,
            time_scale,
            fused,
        })
    }

    /// The state after the last real step of each sample (B, H). `inputs[t]` is
    /// the GRU input at step t (B, input). Forwards, the state is evolved over
    /// gap[t] before step t; backwards (from each sample's last step to its first),
    /// backwards in time over gap[t + 1] before step t.
    pub fn run(&self, batch: &Batch, inputs: &[Tensor], backwards: bool, stats: &mut SolveStats) -> Result<Tensor> {
        let parts = self.parts(batch)?;
        scan_steps(batch, self.hidden, backwards, |t, h| self.step(&parts, batch, inputs, backwards, t, h, stats))
    }

    /// The state after every step forwards (T, B, H) (on padding, each sample's last state).
    pub fn run_states(&self, batch: &Batch, inputs: &[Tensor], stats: &mut SolveStats) -> Result<Tensor> {
        let parts = self.parts(batch)?;
        scan_steps_states(batch, self.hidden, |t, h| self.step(&parts, batch, inputs, false, t, h, stats))
    }

    /// Evolves states `h` (R, H) under the ODE alone for `hours` (R,) each: from a last
    /// observation to a label time.
    pub fn evolve(&self, h: &Tensor, hours: &Tensor, stats: &mut SolveStats) -> Result<Tensor> {
        let rhs = MlpRhs::new(&self.ode_func, self.fused, h)?;
        evolve_with(&rhs, &self.solver, h, &hours.affine(1.0 / self.time_scale, 0.0)?, stats)
    }

    fn parts(&self, batch: &Batch) -> Result<(MlpRhs<'_>, CellVelocity<'_>)> {
        let like = &batch.x[0];
        Ok((MlpRhs::new(&self.ode_func, self.fused, like)?, CellVelocity::new(&self.cell, self.fused, like)?))
    }

    /// One step: the solve over the gap before step `t` (see [`Self::run`]), then the jump.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        (rhs, jump): &(MlpRhs<'_>, CellVelocity<'_>),
        batch: &Batch,
        inputs: &[Tensor],
        backwards: bool,
        t: usize,
        h: &Tensor,
        stats: &mut SolveStats,
    ) -> Result<Tensor> {
        // Backwards, time runs from s_{t+1} down to s_t: a negative duration.
        let gap = if !backwards {
            Some(batch.gap[t].clone())
        } else if t + 1 < batch.steps() {
            Some(batch.gap[t + 1].neg()?)
        } else {
            None
        };
        let h_ode = match gap {
            Some(g) => evolve_with(rhs, &self.solver, h, &g.affine(1.0 / self.time_scale, 0.0)?, stats)?,
            None => h.clone(),
        };
        jump.step(&inputs[t], &h_ode)
    }
}

/// [x * m; m] for every step: the observation input of ODE-RNN. The batch's x is
/// already 0 where unobserved, so x * m is x.
pub fn masked_inputs(batch: &Batch) -> Result<Vec<Tensor>> {
    (0..batch.steps()).map(|t| Tensor::cat(&[&batch.x[t], &batch.m[t]], 1)).collect()
}

/// ODE-RNN classifier. Parameters: `encoder.*`, `head.*`.
#[derive(Debug, Clone)]
pub struct OdeRnn {
    encoder: OdeRnnEncoder,
    head: Head,
}

impl OdeRnn {
    pub fn new(cfg: &OdeRnnConfig, dims: &Dims, vb: VarBuilder) -> Result<Self> {
        let encoder = OdeRnnEncoder::new(
            2 * dims.channels,
            cfg.hidden,
            cfg.ode_units.unwrap_or(cfg.hidden),
            cfg.solver.clone(),
            cfg.time_scale,
            cfg.fused,
            &vb.pp("encoder"),
        )?;
        Ok(Self { encoder, head: Head::new(cfg.hidden, dims.tasks, cfg.dropout, vb.pp("head"))? })
    }
}

impl Classifier for OdeRnn {
    /// Reads x, m, gaps and times only.
    fn reads_carried(&self) -> bool {
        false
    }

    /// Online, a label point reads the state after the last step before its time,
    /// evolved by the ODE from that step's time to the label time itself.
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput> {
        let mut stats = SolveStats::default();
        let inputs = masked_inputs(batch)?;
        let h = match &batch.label_points {
            Some(points) => {
                let states = self.encoder.run_states(batch, &inputs, &mut stats)?;
                let hours = Tensor::new(points.hours_since_seen.as_slice(), batch.x[0].device())?.to_dtype(batch.x[0].dtype())?;
                self.encoder.evolve(&gather_label_states(points, &states)?, &hours, &mut stats)?
            }
            None => self.encoder.run(batch, &inputs, false, &mut stats)?,
        };
        Ok(ModelOutput { logits: self.head.forward(&h, ctx)?, aux_loss: None, stats })
    }
}
