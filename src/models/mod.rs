//! Classifiers: the GRU-D family ([`grud`]) and the neural-ODE family ([`ode`]),
//! built from the shared [`layers`] and configured by [`config`]; beside them the
//! tabular baseline ([`gbdt`], gradient-boosted trees on summary features) and the
//! [`stack`] of a neural model with it. Here: the
//! [`Classifier`] trait every model implements (a [`Batch`] to K logits), [`build`]
//! and the [`Instance`] of a model with its variables.

pub mod config;
pub mod gbdt;
pub mod grud;
pub mod layers;
pub mod ode;
pub mod stack;

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use crate::ode::SolveStats;
use crate::util::rng::Rng;

pub use config::{
    EncoderKind, ExtOdeGrudConfig, GrudConfig, ImputedGruConfig, IntervalMode, LatentOdeConfig, ModelConfig, ModelKind,
    OdeGrudConfig, OdeRnnConfig, GbdtConfig, StackConfig,
};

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

    /// Whether the forward pass reads GRU-D's carried values (`batch.delta`,
    /// `batch.x_last_missing`); a model that does not is given batches built
    /// [`Batch::without_carried`] ([`batch_for`]).
    fn reads_carried(&self) -> bool {
        true
    }
}

/// The batch `model` reads: from `seqs` and their label rows, without the carried
/// values when it reads none.
pub fn batch_for(
    model: &dyn Classifier,
    seqs: &[&crate::data::Sequence],
    labels: &[Vec<f32>],
    view: &crate::data::batch::ChannelView,
    device: &candle_core::Device,
) -> Result<Batch> {
    if model.reads_carried() {
        Batch::new(seqs, labels, view, device)
    } else {
        Batch::without_carried(seqs, labels, view, device)
    }
}

/// Builds the model a config names, creating its parameters through `vb`.
pub fn build(cfg: &ModelConfig, dims: &Dims, vb: VarBuilder) -> Result<Box<dyn Classifier>> {
    use grud::gru::ImputedGru;
    Ok(match cfg {
        ModelConfig::Grud(c) => Box::new(grud::grud::GruD::new(c, dims, vb)?),
        ModelConfig::GruMean(c) => Box::new(ImputedGru::new(grud::gru_mean::MeanImputation, c, dims, vb)?),
        ModelConfig::GruForward(c) => Box::new(ImputedGru::new(grud::gru_forward::ForwardImputation, c, dims, vb)?),
        ModelConfig::GruSimple(c) => Box::new(ImputedGru::new(grud::gru_simple::SimpleImputation, c, dims, vb)?),
        ModelConfig::OdeGrud(c) => Box::new(ode::ode_grud::OdeGruD::new(c, dims, vb)?),
        ModelConfig::ExtOdeGrud(c) => Box::new(ode::ext_ode_grud::ExtOdeGruD::new(c, dims, vb)?),
        ModelConfig::OdeRnn(c) => Box::new(ode::ode_rnn::OdeRnn::new(c, dims, vb)?),
        ModelConfig::LatentOde(c) => Box::new(ode::latent_ode::LatentOde::new(c, dims, vb)?),
        ModelConfig::Gbdt(_) | ModelConfig::Stack(_) => {
            return Err(candle_core::Error::Msg(format!("model kind {} is not a neural network: it has no candle module", cfg.kind().name())))
        }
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
