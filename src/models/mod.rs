//! Classifiers: the GRU-D family ([`grud`]) and the neural-ODE family ([`ode`]),
//! built from the shared [`layers`]. Every model maps a [`Batch`] to K logits.

pub mod grud;
pub mod layers;
pub mod ode;

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::ode::{SolveStats, SolverConfig};
use crate::util::rng::Rng;

pub use ode::latent_ode::EncoderKind;
pub use ode::ode_grud::IntervalMode;

/// Which model a config builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Grud,
    GruMean,
    GruForward,
    GruSimple,
    OdeGrud,
    ExtOdeGrud,
    OdeRnn,
    LatentOde,
}

impl ModelKind {
    pub fn name(&self) -> &'static str {
        match self {
            ModelKind::Grud => "grud",
            ModelKind::GruMean => "gru_mean",
            ModelKind::GruForward => "gru_forward",
            ModelKind::GruSimple => "gru_simple",
            ModelKind::OdeGrud => "ode_grud",
            ModelKind::ExtOdeGrud => "ext_ode_grud",
            ModelKind::OdeRnn => "ode_rnn",
            ModelKind::LatentOde => "latent_ode",
        }
    }

    /// The optional `model:` keys this kind reads (others are refused).
    fn keys(&self) -> &'static [&'static str] {
        match self {
            ModelKind::Grud => &["fused"],
            ModelKind::GruMean | ModelKind::GruForward | ModelKind::GruSimple => &[],
            ModelKind::OdeGrud | ModelKind::ExtOdeGrud => &["solver", "interval", "time_scale"],
            ModelKind::OdeRnn => &["solver", "time_scale", "ode_units"],
            ModelKind::LatentOde => &[
                "solver", "time_scale", "ode_units", "latent_dim", "encoder", "poisson", "obs_std", "ce_weight",
                "kl_warmup_epochs",
            ],
        }
    }

    /// Whether the model integrates an ODE (and so reports solver statistics).
    pub fn uses_solver(&self) -> bool {
        self.keys().contains(&"solver")
    }
}

fn default_hidden() -> usize {
    64
}

fn default_dropout() -> f64 {
    0.3
}

/// The `model:` section of an experiment config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub kind: ModelKind,
    /// Hidden size H.
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Dropout before the output layer.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// ODE models: the solver (default rk4, one step per interval).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverConfig>,
    /// ODE-GRU-D models: `gap` or `unit` hidden-state solve durations (default gap).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<IntervalMode>,
    /// Hours per ODE time unit (default 1 for ODE-GRU-D, 48 for ODE-RNN / Latent ODE).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_scale: Option<f64>,
    /// Hidden units of the ODE right-hand-side MLPs (default: hidden).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ode_units: Option<usize>,
    /// Latent ODE: size of z (default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latent_dim: Option<usize>,
    /// Latent ODE: `rnn` or `ode` encoder (default rnn).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder: Option<EncoderKind>,
    /// Latent ODE: add the Poisson process likelihood of the observation times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poisson: Option<bool>,
    /// Latent ODE: fixed std of the Gaussian likelihood (default 0.5, in z-score units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_std: Option<f64>,
    /// Latent ODE: weight of the classification loss against the ELBO (default 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ce_weight: Option<f64>,
    /// Latent ODE: epochs over which the KL weight rises linearly from 0 to 1 (default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kl_warmup_epochs: Option<usize>,
    /// GRU-D: run the recurrence as one fused op on f32 CPU tensors (default true);
    /// false records it op by op on candle's tape, the reference it is tested against.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fused: Option<bool>,
}

impl ModelConfig {
    /// Checks the values; the error names the key and a valid range.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.hidden == 0 {
            return Err("model.hidden must be at least 1 (try 64)".into());
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(format!("model.dropout = {} must be in [0, 1) (try 0.3)", self.dropout));
        }
        let allowed = self.kind.keys();
        for (key, set) in self.optional_keys() {
            if set && !allowed.contains(&key) {
                return Err(format!("model.{key} is not used by kind {}; remove it", self.kind.name()));
            }
        }
        if let Some(solver) = &self.solver {
            solver.validate().map_err(|e| format!("model.solver: {e}"))?;
        }
        for (key, v) in [("time_scale", self.time_scale), ("obs_std", self.obs_std), ("ce_weight", self.ce_weight)] {
            if let Some(v) = v {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(format!("model.{key} = {v} must be positive"));
                }
            }
        }
        Ok(())
    }

    fn optional_keys(&self) -> [(&'static str, bool); 11] {
        [
            ("solver", self.solver.is_some()),
            ("interval", self.interval.is_some()),
            ("time_scale", self.time_scale.is_some()),
            ("ode_units", self.ode_units.is_some()),
            ("latent_dim", self.latent_dim.is_some()),
            ("encoder", self.encoder.is_some()),
            ("poisson", self.poisson.is_some()),
            ("obs_std", self.obs_std.is_some()),
            ("ce_weight", self.ce_weight.is_some()),
            ("kl_warmup_epochs", self.kl_warmup_epochs.is_some()),
            ("fused", self.fused.is_some()),
        ]
    }

    /// A name for run folders and tables: the kind, and for the Latent ODE its variant
    /// (`latent_ode_rnn`, `latent_ode_ode`, `latent_ode_poisson`).
    pub fn label(&self) -> String {
        match self.kind {
            ModelKind::LatentOde if self.poisson == Some(true) => "latent_ode_poisson".into(),
            ModelKind::LatentOde => match self.encoder.unwrap_or(EncoderKind::Rnn) {
                EncoderKind::Rnn => "latent_ode_rnn".into(),
                EncoderKind::Ode => "latent_ode_ode".into(),
            },
            kind => kind.name().into(),
        }
    }

    /// The configured solver, or rk4 with one step per interval.
    pub fn solver_or_default(&self) -> SolverConfig {
        self.solver.clone().unwrap_or_else(|| SolverConfig::rk4(1))
    }

    /// A plain config of `kind` with hidden size `hidden` and no dropout (tests, benchmarks).
    pub fn plain(kind: ModelKind, hidden: usize) -> Self {
        Self {
            kind,
            hidden,
            dropout: 0.0,
            solver: None,
            interval: None,
            time_scale: None,
            ode_units: None,
            latent_dim: None,
            encoder: None,
            poisson: None,
            obs_std: None,
            ce_weight: None,
            kl_warmup_epochs: None,
            fused: None,
        }
    }
}

/// Sizes derived from the data and the problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// Input channels D.
    pub channels: usize,
    /// Output tasks K (1 mortality, 4 multi-task).
    pub tasks: usize,
}

/// Per-call state of a forward pass: training mode and the dropout RNG.
pub struct ForwardCtx<'a> {
    pub train: bool,
    pub rng: &'a mut Rng,
    /// Epoch index (for schedules such as KL annealing).
    pub epoch: usize,
}

/// What a forward pass returns.
#[derive(Debug, Clone)]
pub struct ModelOutput {
    /// (B, K) logits.
    pub logits: Tensor,
    /// A model-specific loss added to the classification loss (a scalar), e.g. a negative ELBO.
    pub aux_loss: Option<Tensor>,
    /// ODE solver statistics summed over the forward pass (zero for discrete models).
    pub stats: SolveStats,
}

impl ModelOutput {
    pub fn logits_only(logits: Tensor) -> Self {
        Self { logits, aux_loss: None, stats: SolveStats::default() }
    }
}

/// A sequence classifier.
pub trait Classifier {
    fn forward(&self, batch: &Batch, ctx: &mut ForwardCtx) -> Result<ModelOutput>;
}

/// Builds the model a config names, creating its parameters through `vb`.
pub fn build(cfg: &ModelConfig, dims: &Dims, vb: VarBuilder) -> Result<Box<dyn Classifier>> {
    Ok(match cfg.kind {
        ModelKind::Grud => Box::new(grud::grud::GruD::new(cfg, dims, vb)?),
        ModelKind::GruMean => Box::new(grud::gru::ImputedGru::new(grud::gru_mean::MeanImputation, cfg, dims, vb)?),
        ModelKind::GruForward => Box::new(grud::gru::ImputedGru::new(grud::gru_forward::ForwardImputation, cfg, dims, vb)?),
        ModelKind::GruSimple => Box::new(grud::gru::ImputedGru::new(grud::gru_simple::SimpleImputation, cfg, dims, vb)?),
        ModelKind::OdeGrud => Box::new(ode::ode_grud::OdeGruD::new(cfg, dims, vb)?),
        ModelKind::ExtOdeGrud => Box::new(ode::ext_ode_grud::ExtOdeGruD::new(cfg, dims, vb)?),
        ModelKind::OdeRnn => Box::new(ode::ode_rnn::OdeRnn::new(cfg, dims, vb)?),
        ModelKind::LatentOde => Box::new(ode::latent_ode::LatentOde::new(cfg, dims, vb)?),
    })
}

/// A freshly initialised model and the map of its trainable variables.
pub struct Instance {
    pub varmap: candle_nn::VarMap,
    pub model: Box<dyn Classifier>,
}

impl Instance {
    /// Builds `cfg` with parameters drawn from `seed` (f32 on `device`).
    pub fn new(cfg: &ModelConfig, dims: &Dims, seed: u64, device: &candle_core::Device) -> Result<Self> {
        Self::with_dtype(cfg, dims, seed, candle_core::DType::F32, device)
    }

    /// As [`Self::new`] in another dtype (f64 for gradient checks).
    pub fn with_dtype(cfg: &ModelConfig, dims: &Dims, seed: u64, dtype: candle_core::DType, device: &candle_core::Device) -> Result<Self> {
        let varmap = candle_nn::VarMap::new();
        let vb = layers::init::SeededInit::var_builder(&varmap, seed, dtype, device);
        let model = build(cfg, dims, vb)?;
        Ok(Self { varmap, model })
    }

    /// Variables sorted by name (a fixed order for the optimiser and for saving).
    pub fn named_vars(&self) -> Vec<(String, candle_core::Var)> {
        let data = self.varmap.data().lock().expect("varmap poisoned");
        let mut vars: Vec<_> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        vars
    }

    /// A deep copy of every weight (not `detach`, which shares storage with the variable).
    pub fn snapshot(&self) -> Result<std::collections::HashMap<String, Tensor>> {
        self.named_vars().into_iter().map(|(k, v)| Ok((k, v.as_tensor().copy()?))).collect()
    }

    /// Sets every variable from `weights`; names and shapes must match exactly.
    pub fn load_weights(&self, weights: &std::collections::HashMap<String, Tensor>) -> anyhow::Result<()> {
        let vars = self.named_vars();
        for (name, var) in &vars {
            let w = weights
                .get(name)
                .ok_or_else(|| anyhow::anyhow!("weights lack parameter `{name}`: they belong to another model or config"))?;
            if w.shape() != var.shape() {
                anyhow::bail!("parameter `{name}` has shape {:?} in the weights, the model wants {:?}", w.shape(), var.shape());
            }
            var.set(&w.to_dtype(var.dtype())?)?;
        }
        if let Some(extra) = weights.keys().find(|k| !vars.iter().any(|(n, _)| n == *k)) {
            anyhow::bail!("weights hold `{extra}`, which this model does not have: they belong to another model or config");
        }
        Ok(())
    }
}
