//! What turns sequences into probabilities, for every kind of model: a neural
//! [`Instance`], the tree model ([`Gbdt`]) or their [`stack`](crate::models::stack).
//! Each is stored as named tensors (checkpoints, exported files): a stack's are its
//! members' under `neural.` and `trees.`, and its weights as `stack.neural_weight` (K,).

use std::collections::HashMap;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};

use super::config::Problem;
use super::inference::{predict, predict_at_label_times};
use crate::data::batch::ChannelView;
use crate::data::Sequence;
use crate::models::gbdt::{Gbdt, TreeFeatures};
use crate::models::stack::StackMode;
use crate::models::{Dims, Instance, ModelConfig};

/// Prefix of the neural member's tensors in a stack.
pub const NEURAL_PREFIX: &str = "neural.";
/// Prefix of the tree member's tensors in a stack.
pub const TREES_PREFIX: &str = "trees.";
/// The stack's (K,) neural weights.
pub const STACK_WEIGHT_KEY: &str = "stack.neural_weight";

/// A trained model of any kind.
pub enum Predictor {
    Neural(Instance),
    Trees(Gbdt),
    /// Members, the neural weight per task, and how they combine (the config's `mode`).
    Stack { neural: Instance, trees: Gbdt, neural_weight: Vec<f64>, mode: StackMode },
}

impl Predictor {
    /// The model `cfg` describes over `channels`, with its tensors from `weights`.
    pub fn from_weights(cfg: &ModelConfig, dims: &Dims, channels: &[String], weights: &HashMap<String, Tensor>, device: &Device) -> Result<Self> {
        Ok(match cfg {
            ModelConfig::Gbdt(_) => Predictor::Trees(Gbdt::from_weights(weights, channels, dims.tasks)?),
            ModelConfig::Stack(stack) => {
                let neural = Instance::new(&stack.neural, dims, 0, device)?;
                neural.load_weights(&with_prefix_removed(weights, NEURAL_PREFIX)).context("the stack's neural member")?;
                let trees = Gbdt::from_weights(&with_prefix_removed(weights, TREES_PREFIX), channels, dims.tasks).context("the stack's tree member")?;
                let w: Vec<f64> = weights.get(STACK_WEIGHT_KEY).with_context(|| format!("the stack's weights lack `{STACK_WEIGHT_KEY}`"))?.to_vec1()?;
                if w.len() != dims.tasks || w.iter().any(|w| !(0.0..=1.0).contains(w)) {
                    bail!("`{STACK_WEIGHT_KEY}` must hold {} weights in [0, 1], it holds {w:?}: the file is corrupt", dims.tasks);
                }
                Predictor::Stack { neural, trees, neural_weight: w, mode: stack.mode }
            }
            neural => {
                let instance = Instance::new(neural, dims, 0, device)?;
                instance.load_weights(weights)?;
                Predictor::Neural(instance)
            }
        })
    }

    /// The tensors [`Self::from_weights`] reads back.
    pub fn weights(&self) -> Result<HashMap<String, Tensor>> {
        Ok(match self {
            Predictor::Neural(instance) => instance.snapshot()?,
            Predictor::Trees(trees) => trees.to_weights()?,
            Predictor::Stack { neural, trees, neural_weight, .. } => stack_weights(&neural.snapshot()?, &trees.to_weights()?, neural_weight)?,
        })
    }

    /// The neural network, where there is one (a stack's member included).
    pub fn neural(&self) -> Option<&Instance> {
        match self {
            Predictor::Neural(instance) | Predictor::Stack { neural: instance, .. } => Some(instance),
            Predictor::Trees(_) => None,
        }
    }

    /// (N, K) probabilities row-major for `seqs` through `view`, in the order given.
    pub fn predict(&self, seqs: &[&Sequence], tasks: usize, view: &ChannelView, batch_size: usize, device: &Device) -> Result<Vec<f64>> {
        match self {
            Predictor::Neural(instance) => predict(instance.model.as_ref(), seqs, tasks, view, batch_size, device),
            Predictor::Trees(trees) => trees.predict_features(&trees.features.stay_matrix(seqs, view)?),
            Predictor::Stack { neural, trees, neural_weight, mode } => {
                let p_neural = predict(neural.model.as_ref(), seqs, tasks, view, batch_size, device)?;
                let p_trees = trees.predict_features(&trees.features.stay_matrix(seqs, view)?)?;
                Ok(stacked(*mode, &p_neural, &p_trees, neural_weight))
            }
        }
    }

    /// Refuses a tree model whose features are not `problem`'s: rows at label times for an
    /// online problem, stay summaries otherwise (`holder` names where the model was read).
    pub fn ensure_features_of(&self, problem: Problem, holder: &str) -> Result<()> {
        let (Predictor::Trees(trees) | Predictor::Stack { trees, .. }) = self else { return Ok(()) };
        if trees.features.is_online() != problem.is_online() {
            let (has, wants) = if trees.features.is_online() { ("online (per label time)", "stay-level") } else { ("stay summary", "online") };
            bail!(
                "{holder} holds a tree model on {has} features, but data.problem = {} is {wants}: the file is corrupt \
                 or belongs to another run",
                problem.name()
            );
        }
        Ok(())
    }

    /// An online model's (R, K) probabilities row-major at the label `times` of each
    /// sequence (sequence order, then time order), for a grid of `resolution_minutes`:
    /// the neural models' one pass ([`predict_at_label_times`]), the trees' rows of
    /// online features, a stack's mix of the two row by row. Trees on stay summaries do
    /// not predict online.
    #[allow(clippy::too_many_arguments)]
    pub fn predict_at_label_times(
        &self,
        seqs: &[&Sequence],
        times: &[Vec<f32>],
        tasks: usize,
        view: &ChannelView,
        resolution_minutes: u32,
        batch_size: usize,
        device: &Device,
    ) -> Result<Vec<f64>> {
        match self {
            Predictor::Neural(instance) => predict_at_label_times(instance.model.as_ref(), seqs, times, tasks, view, resolution_minutes, batch_size, device),
            Predictor::Trees(trees) => trees_at_label_times(trees, seqs, times, view, resolution_minutes),
            Predictor::Stack { neural, trees, neural_weight, mode } => {
                let p_neural = predict_at_label_times(neural.model.as_ref(), seqs, times, tasks, view, resolution_minutes, batch_size, device)?;
                let p_trees = trees_at_label_times(trees, seqs, times, view, resolution_minutes)?;
                Ok(stacked(*mode, &p_neural, &p_trees, neural_weight))
            }
        }
    }
}

/// The tree model's (R, K) probabilities at the label `times` of each sequence, from its
/// rows of online features (refused when they read another grid than the data's).
fn trees_at_label_times(trees: &Gbdt, seqs: &[&Sequence], times: &[Vec<f32>], view: &ChannelView, resolution_minutes: u32) -> Result<Vec<f64>> {
    if let TreeFeatures::Online(f) = &trees.features {
        if f.resolution_minutes() != resolution_minutes {
            bail!(
                "the tree model's online features read steps on a {}-minute grid, the data is binned at {resolution_minutes} minutes",
                f.resolution_minutes()
            );
        }
    }
    trees.predict_features(&trees.features.label_time_matrix(seqs, times, view)?)
}

/// The stack's (N, K) probabilities from its members' and the (K,) weights.
pub fn stacked(mode: StackMode, p_neural: &[f64], p_trees: &[f64], neural_weight: &[f64]) -> Vec<f64> {
    let k = neural_weight.len();
    p_neural.iter().zip(p_trees).enumerate().map(|(i, (&a, &b))| mode.combine(a, b, neural_weight[i % k])).collect()
}

/// A stack's tensors from its members' and its weights.
pub fn stack_weights(neural: &HashMap<String, Tensor>, trees: &HashMap<String, Tensor>, neural_weight: &[f64]) -> Result<HashMap<String, Tensor>> {
    let mut all: HashMap<String, Tensor> = neural.iter().map(|(k, v)| (format!("{NEURAL_PREFIX}{k}"), v.clone())).collect();
    all.extend(trees.iter().map(|(k, v)| (format!("{TREES_PREFIX}{k}"), v.clone())));
    all.insert(STACK_WEIGHT_KEY.into(), Tensor::from_slice(neural_weight, neural_weight.len(), &Device::Cpu)?);
    Ok(all)
}

/// The tensors whose names start with `prefix`, without it.
fn with_prefix_removed(weights: &HashMap<String, Tensor>, prefix: &str) -> HashMap<String, Tensor> {
    weights.iter().filter_map(|(k, v)| k.strip_prefix(prefix).map(|name| (name.to_string(), v.clone()))).collect()
}
