//! Gradient-boosted trees on [`TreeFeatures`] (a stay's [`SummaryFeatures`], or an online
//! problem's rows at every label time): LightGBM 4.7 (through `lightgbm3`), one binary
//! booster per task, trained on a fold's training split with early stopping on its
//! validation split's AUROC (the neural models' rule), the best iteration kept.
//!
//! Its "weights" are tensors like every other model's, so checkpoints, `export` and the
//! exported file's checksums treat it alike: `booster.<k>` (the LightGBM model text of
//! task k as UTF-8 bytes, u8), `static_mask` (D,) u8, which channels are static, and for a
//! model on online features only, `online_features` (1,) u32, the resolution in minutes its
//! causal rule reads the steps on. A stay-level model has no `online_features`, so its
//! files are what they were before online trees existed and old files load unchanged.

use std::collections::HashMap;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::feature_kind::TreeFeatures;
use super::features::SummaryFeatures;
use super::online_features::OnlineFeatures;
use super::lightgbm_train::{boost, Rows};
use super::model_text::{check_model_text, MAX_LEAVES};

/// `model:` of kind `gbdt`. The keys are LightGBM's own parameter names (passed to it
/// unchanged, so `scripts/gbdt_reference.py` gives Python's `lightgbm` the same ones);
/// the defaults are common untuned settings (those of issue 24's XGBoost where LightGBM
/// has the same knob).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GbdtConfig {
    /// Most boosting rounds (trees per task); 1 to [`MAX_ROUNDS`].
    #[serde(default = "default_num_iterations")]
    pub num_iterations: usize,
    /// Stop after this many rounds without a better validation AUROC; keep the best round.
    /// 1 to [`MAX_ROUNDS`].
    #[serde(default = "default_early_stopping_rounds")]
    pub early_stopping_rounds: usize,
    /// Shrinkage per tree; in (0, 1].
    #[serde(default = "default_learning_rate")]
    pub learning_rate: f64,
    /// Leaves per tree (15 = a full tree of depth 4); 2 to 131072 (LightGBM's limit).
    #[serde(default = "default_num_leaves")]
    pub num_leaves: usize,
    /// Depth limit per tree; 1 to 2^31 - 1.
    #[serde(default = "default_max_depth")]
    pub max_depth: usize,
    /// Fewest training records in a leaf; 0 to 2^31 - 1.
    #[serde(default = "default_min_data_in_leaf")]
    pub min_data_in_leaf: usize,
    /// Smallest hessian sum in a leaf (XGBoost's min_child_weight); finite, at least 0.
    #[serde(default = "default_min_sum_hessian_in_leaf")]
    pub min_sum_hessian_in_leaf: f64,
    /// Fraction of the features each tree may use (XGBoost's colsample_bytree); in (0, 1].
    #[serde(default = "default_feature_fraction")]
    pub feature_fraction: f64,
    /// Fraction of the training records each tree sees (XGBoost's subsample); in (0, 1].
    #[serde(default = "default_bagging_fraction")]
    pub bagging_fraction: f64,
    /// Redraw the bagged records every this many rounds (0: no bagging); 0 to 2^31 - 1.
    #[serde(default = "default_bagging_freq")]
    pub bagging_freq: usize,
    /// L2 penalty on leaf values; finite, at least 0. Far above the training records'
    /// hessian sum (about N / 4) it shrinks every leaf to nothing: training then fails
    /// with a constant-model error rather than report AUROC 0.5.
    #[serde(default)]
    pub lambda_l2: f64,
}

fn default_num_iterations() -> usize {
    1000
}
fn default_early_stopping_rounds() -> usize {
    50
}
fn default_learning_rate() -> f64 {
    0.03
}
fn default_num_leaves() -> usize {
    15
}
fn default_max_depth() -> usize {
    4
}
fn default_min_data_in_leaf() -> usize {
    20
}
fn default_min_sum_hessian_in_leaf() -> f64 {
    3.0
}
fn default_feature_fraction() -> f64 {
    0.6
}
fn default_bagging_fraction() -> f64 {
    0.8
}
fn default_bagging_freq() -> usize {
    1
}

impl Default for GbdtConfig {
    fn default() -> Self {
        serde_json::from_value(json!({})).expect("every key has a default")
    }
}

impl GbdtConfig {
    /// Checks every value against its range (LightGBM reads integers as 32-bit, so a
    /// larger value would wrap silently); the error names the key, the range and the value.
    pub fn validate(&self) -> std::result::Result<(), String> {
        for (key, value, lo, hi) in self.integer_ranges() {
            if !(lo..=hi).contains(&value) {
                return Err(format!("model.{key} = {value} is outside its range: it must be {lo} to {hi}"));
            }
        }
        for (key, value, range) in self.float_ranges() {
            if !range.contains(value) {
                return Err(format!("model.{key} = {value} must be in {}", range.describe()));
            }
        }
        Ok(())
    }

    /// (key, value, least, most) of the integer parameters, inclusive.
    fn integer_ranges(&self) -> [(&'static str, usize, usize, usize); 6] {
        const I32_MAX: usize = i32::MAX as usize;
        [
            ("num_iterations", self.num_iterations, 1, MAX_ROUNDS),
            ("early_stopping_rounds", self.early_stopping_rounds, 1, MAX_ROUNDS),
            ("num_leaves", self.num_leaves, 2, MAX_LEAVES),
            ("max_depth", self.max_depth, 1, I32_MAX),
            ("min_data_in_leaf", self.min_data_in_leaf, 0, I32_MAX),
            ("bagging_freq", self.bagging_freq, 0, I32_MAX),
        ]
    }

    /// (key, value, range) of the float parameters.
    fn float_ranges(&self) -> [(&'static str, f64, FloatRange); 5] {
        [
            ("learning_rate", self.learning_rate, FloatRange::Fraction),
            ("feature_fraction", self.feature_fraction, FloatRange::Fraction),
            ("bagging_fraction", self.bagging_fraction, FloatRange::Fraction),
            ("min_sum_hessian_in_leaf", self.min_sum_hessian_in_leaf, FloatRange::NonNegative),
            ("lambda_l2", self.lambda_l2, FloatRange::NonNegative),
        ]
    }

    /// LightGBM's parameters as its `key=value ...` string: these keys (but the round
    /// limit and early stopping, which the loop applies) plus the fixed ones (binary
    /// objective, AUROC for early stopping, deterministic single-order histograms, the
    /// seed of bagging and feature sampling).
    pub fn lightgbm_params(&self, seed: u64, threads: usize) -> String {
        let mut params = serde_json::to_value(self).expect("a config serialises");
        let fixed = json!({
            "objective": "binary",
            "metric": "auc",
            "seed": seed,
            "deterministic": true,
            "force_row_wise": true,
            "num_threads": threads,
            "verbosity": -1,
        });
        let params = params.as_object_mut().expect("an object");
        params.extend(fixed.as_object().expect("an object").clone());
        params.remove("num_iterations");
        params.remove("early_stopping_rounds");
        params
            .iter()
            .map(|(k, v)| match v {
                serde_json::Value::String(s) => format!("{k}={s}"),
                other => format!("{k}={other}"),
            })
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// The most boosting rounds (`num_iterations`, `early_stopping_rounds`): far past any use.
pub const MAX_ROUNDS: usize = 1_000_000;

/// The range a float parameter must lie in.
#[derive(Debug, Clone, Copy)]
enum FloatRange {
    /// (0, 1].
    Fraction,
    /// [0, finite).
    NonNegative,
}

impl FloatRange {
    fn contains(self, v: f64) -> bool {
        match self {
            FloatRange::Fraction => v > 0.0 && v <= 1.0,
            FloatRange::NonNegative => v >= 0.0 && v.is_finite(),
        }
    }
    fn describe(self) -> &'static str {
        match self {
            FloatRange::Fraction => "(0, 1], more than 0 and at most 1",
            FloatRange::NonNegative => "[0, infinity), finite and at least 0",
        }
    }
}

/// Name of task k's booster among the weights.
pub fn booster_key(task: usize) -> String {
    format!("booster.{task}")
}

/// Name of the static-channel mask among the weights.
pub const STATIC_MASK_KEY: &str = "static_mask";

/// Name of the marker of a model on online features among the weights (its value: the
/// resolution in minutes); absent for a model on stay summaries.
pub const ONLINE_FEATURES_KEY: &str = "online_features";

/// One booster per task over the features of [`TreeFeatures`].
pub struct Gbdt {
    pub features: TreeFeatures,
    boosters: Vec<lightgbm3::Booster>,
    /// Per task, the model text the booster was loaded from.
    texts: Vec<String>,
    /// Per task, the validation AUROC after each round (empty for a loaded model).
    pub val_auroc: Vec<Vec<f64>>,
}

/// A (N, F) feature matrix with its (N, K) labels, row-major.
pub struct Table<'a> {
    pub x: &'a [f32],
    pub labels: &'a [f32],
    pub tasks: usize,
}

impl<'a> Table<'a> {
    fn rows(&self) -> usize {
        self.labels.len() / self.tasks
    }
    fn task_labels(&self, k: usize) -> Vec<f32> {
        self.labels.iter().skip(k).step_by(self.tasks).copied().collect()
    }
}

impl Gbdt {
    /// Trains one booster per task on `train`, stopping early on `val`.
    pub fn train(cfg: &GbdtConfig, features: impl Into<TreeFeatures>, train: &Table, val: &Table, seed: u64, threads: usize) -> Result<Self> {
        let features = features.into();
        if train.rows() == 0 || val.rows() == 0 {
            bail!("the tree model needs training and validation records; the fold has {} and {}", train.rows(), val.rows());
        }
        let params = cfg.lightgbm_params(seed, threads);
        let (mut texts, mut val_auroc) = (Vec::new(), Vec::new());
        for k in 0..train.tasks {
            let (train_y, val_y) = (train.task_labels(k), val.task_labels(k));
            let rows = |x, y| Rows { x, y };
            let boosted = boost(&params, features.width(), &rows(train.x, &train_y), &rows(val.x, &val_y), cfg.num_iterations, cfg.early_stopping_rounds)
                .with_context(|| format!("task {k}"))?;
            texts.push(boosted.model_text);
            val_auroc.push(boosted.val_auroc);
        }
        let mut model = Self::from_texts(features, texts)?;
        model.val_auroc = val_auroc;
        model.refuse_constant(cfg, train)?;
        Ok(model)
    }

    /// Fails when a task's booster gives every training record the same probability: its
    /// leaves carry no value (a huge `lambda_l2`, say), so it ranks nothing (AUROC 0.5)
    /// and would otherwise be reported as if it had learned.
    fn refuse_constant(&self, cfg: &GbdtConfig, train: &Table) -> Result<()> {
        let p = self.predict_features(train.x)?;
        let k = self.boosters.len();
        for t in 0..k {
            let first = p[t];
            if p.iter().skip(t).step_by(k).all(|&v| v == first) {
                bail!(
                    "task {t}: the trained trees give every one of the {} training records the same probability ({first:.6}): \
                     a constant model, whose AUROC is 0.5. Its leaves carry no value: lower model.lambda_l2 (now {:?}), \
                     model.min_sum_hessian_in_leaf (now {:?}) or model.min_data_in_leaf (now {})",
                    train.rows(),
                    cfg.lambda_l2,
                    cfg.min_sum_hessian_in_leaf,
                    cfg.min_data_in_leaf
                );
            }
        }
        Ok(())
    }

    /// The model of per-task LightGBM model texts.
    fn from_texts(features: TreeFeatures, texts: Vec<String>) -> Result<Self> {
        let mut boosters = Vec::with_capacity(texts.len());
        for (t, text) in texts.iter().enumerate() {
            // LightGBM's parser trusts its input: damage is caught here, not by a crash there.
            check_model_text(text, features.width()).map_err(|e| anyhow::anyhow!("`{}` is not a usable LightGBM model: {e}; the file is damaged", booster_key(t)))?;
            let booster = lightgbm3::Booster::from_string(text).map_err(lgbm("loading a booster"))?;
            if booster.num_features() as usize != features.width() {
                bail!("booster {t} reads {} features, the channels give {}: the file is corrupt", booster.num_features(), features.width());
            }
            boosters.push(booster);
        }
        Ok(Self { features, boosters, texts, val_auroc: Vec::new() })
    }

    /// Trees kept per task (the best round by validation AUROC).
    pub fn rounds(&self) -> Vec<usize> {
        self.boosters.iter().map(|b| b.num_iterations().max(0) as usize).collect()
    }

    /// (N, K) probabilities row-major for a (N, F) row-major feature matrix.
    pub fn predict_features(&self, x: &[f32]) -> Result<Vec<f64>> {
        let f = self.features.width();
        let n = x.len() / f;
        let k = self.boosters.len();
        let mut out = vec![0f64; n * k];
        if n == 0 {
            return Ok(out);
        }
        for (t, booster) in self.boosters.iter().enumerate() {
            let p = booster.predict(x, f as i32, true).map_err(lgbm("predicting"))?;
            for (i, v) in p.into_iter().enumerate() {
                out[i * k + t] = v;
            }
        }
        Ok(out)
    }

    /// The model as named tensors (see the module docs).
    pub fn to_weights(&self) -> Result<HashMap<String, Tensor>> {
        let mut weights = HashMap::new();
        for (t, text) in self.texts.iter().enumerate() {
            let bytes = text.clone().into_bytes();
            let n = bytes.len();
            weights.insert(booster_key(t), Tensor::from_vec(bytes, n, &Device::Cpu)?);
        }
        let mask: Vec<u8> = self.features.static_mask().iter().map(|&s| s as u8).collect();
        let d = mask.len();
        weights.insert(STATIC_MASK_KEY.into(), Tensor::from_vec(mask, d, &Device::Cpu)?);
        if let TreeFeatures::Online(f) = &self.features {
            weights.insert(ONLINE_FEATURES_KEY.into(), Tensor::from_vec(vec![f.resolution_minutes()], 1, &Device::Cpu)?);
        }
        Ok(weights)
    }

    /// The model from [`Self::to_weights`]'s tensors, over `channels` and `tasks` tasks.
    pub fn from_weights(weights: &HashMap<String, Tensor>, channels: &[String], tasks: usize) -> Result<Self> {
        let mask: Vec<u8> = weights
            .get(STATIC_MASK_KEY)
            .context("the tree model's weights lack `static_mask`: they belong to another model")?
            .to_vec1()?;
        if mask.len() != channels.len() {
            bail!("the tree model's static_mask has {} channels, its card {}: the file is corrupt", mask.len(), channels.len());
        }
        let is_static: Vec<bool> = mask.iter().map(|&m| m != 0).collect();
        let features = match weights.get(ONLINE_FEATURES_KEY) {
            None => TreeFeatures::Summary(SummaryFeatures::new(channels.to_vec(), is_static)),
            Some(t) => {
                let v: Vec<u32> = t.to_vec1().with_context(|| format!("`{ONLINE_FEATURES_KEY}` is not a u32 vector: the file is corrupt"))?;
                match v.as_slice() {
                    &[res] if res > 0 => TreeFeatures::Online(OnlineFeatures::new(channels.to_vec(), is_static, res)),
                    _ => bail!("`{ONLINE_FEATURES_KEY}` must hold one resolution in minutes above 0, it holds {v:?}: the file is corrupt"),
                }
            }
        };
        let mut texts = Vec::with_capacity(tasks);
        for t in 0..tasks {
            let bytes: Vec<u8> = weights
                .get(&booster_key(t))
                .with_context(|| format!("the tree model's weights lack `{}` (task {t})", booster_key(t)))?
                .to_vec1()?;
            texts.push(String::from_utf8(bytes).with_context(|| format!("`{}` is not LightGBM model text: the file is corrupt", booster_key(t)))?);
        }
        let expected = tasks + 1 + features.is_online() as usize;
        let known = |k: &str| k == STATIC_MASK_KEY || k == ONLINE_FEATURES_KEY || (0..tasks).any(|t| k == booster_key(t));
        if let Some(extra) = weights.keys().find(|k| !known(k)) {
            bail!("the tree model's weights hold `{extra}` besides the {expected} it has: they belong to another model");
        }
        Self::from_texts(features, texts)
    }
}

/// LightGBM's error as an anyhow error saying what was being done.
fn lgbm(doing: &'static str) -> impl Fn(lightgbm3::Error) -> anyhow::Error {
    move |e| anyhow::anyhow!("LightGBM, {doing}: {e}")
}
