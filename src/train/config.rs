//! Experiment configs: YAML files with `data`, `model`, `optimizer`, `training`
//! and `output` sections. Unknown keys and wrong types are errors that name the
//! file and the key; `--set section.key=value` overrides any value; the resolved
//! config is saved with each run.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::lr_schedule::LrSchedule;
use crate::models::ModelConfig;

/// The prediction problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Problem {
    /// In-hospital death (K = 1).
    Mortality,
    /// [death, length of stay < 3 days, cardiac condition, surgical recovery] (K = 4).
    Multitask,
    /// The labels listed by the dataset card (`data.card`), in its order.
    Card,
    /// Online: the dataset card's per-time labels (a card with `online: true`), each label
    /// row predicted from one pass over its stay.
    CardOnline,
    /// Online: in-hospital death predicted at every hour 1..48 of a stay (K = 1;
    /// [`crate::data::online::mortality_online`]).
    MortalityOnline,
    /// Online: KDIGO stage-1 AKI onset within the next 6 hours, at every hour 1..48
    /// (K = 1; [`crate::data::online::aki_online`]).
    AkiOnline,
}

impl Problem {
    /// Task names: for PhysioNet the label names of the HDF5 cache and `prepare`'s report
    /// ([`crate::data::labels::TASKS`]), for [`Problem::Card`] the card's (`card_labels`,
    /// the prepared data's label names): one name per label everywhere.
    pub fn task_names(&self, card_labels: &[String]) -> Vec<String> {
        match self {
            Problem::Mortality => vec![crate::data::labels::TASKS[0].into()],
            Problem::Multitask => crate::data::labels::TASKS.map(String::from).to_vec(),
            Problem::Card | Problem::CardOnline => card_labels.to_vec(),
            Problem::MortalityOnline => vec![crate::data::labels::TASKS[0].into()],
            Problem::AkiOnline => vec!["aki_onset_6h".into()],
        }
    }

    /// Whether the problem predicts at label times inside a stay (one label row per time).
    pub fn is_online(&self) -> bool {
        matches!(self, Problem::MortalityOnline | Problem::AkiOnline | Problem::CardOnline)
    }

    /// Whether the problem's labels come from a dataset card.
    pub fn is_card(&self) -> bool {
        matches!(self, Problem::Card | Problem::CardOnline)
    }

    /// The label rows of an online problem on `data` (`None` for a stay-level problem).
    pub fn online_labels(&self, data: &crate::data::PreparedData) -> Result<Option<crate::data::online::OnlineLabels>> {
        Ok(match self {
            Problem::MortalityOnline => Some(crate::data::online::mortality_online(data)?),
            Problem::AkiOnline => Some(crate::data::online::aki_online(data)?),
            Problem::CardOnline => Some(data.online.clone().context(
                "data.problem = card_online needs per-time labels: set `online: true` in the dataset card and give \
                 its outcomes table a time column (docs/own_data.md, docs/meds.md)",
            )?),
            Problem::Card if data.online.is_some() => bail!(
                "the dataset card sets `online: true` (a label row at each of several times), so data.problem must be \
                 card_online, not card"
            ),
            Problem::Mortality | Problem::Multitask | Problem::Card => None,
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            Problem::Mortality => "mortality",
            Problem::Multitask => "multitask",
            Problem::Card => "card",
            Problem::CardOnline => "card_online",
            Problem::MortalityOnline => "mortality_online",
            Problem::AkiOnline => "aki_online",
        }
    }
}

fn default_set() -> String {
    "a".into()
}
fn default_resolution() -> u32 {
    60
}
fn default_lr() -> f64 {
    1e-3
}
fn default_beta1() -> f64 {
    0.9
}
fn default_beta2() -> f64 {
    0.999
}
fn default_eps() -> f64 {
    1e-8
}
fn default_clip() -> Option<f64> {
    Some(1.0)
}
fn default_epochs() -> usize {
    30
}
fn default_batch() -> usize {
    64
}
fn default_eval_batch() -> usize {
    256
}
fn default_patience() -> usize {
    10
}
fn default_threads() -> usize {
    1
}
fn default_out_dir() -> PathBuf {
    PathBuf::from("checkpoints")
}

/// `data:` where the records are and how they are prepared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Folder with `set-<set>.tar.gz` (or `set-<set>/`) and `Outcomes-<set>.txt`;
    /// when absent, `PHYSIONET_DIR` is used. A command-line flag beats both.
    #[serde(default)]
    pub dir: Option<PathBuf>,
    #[serde(default = "default_set")]
    pub set: String,
    /// A dataset card (YAML, docs/own_data.md) describing a long-format dataset; used
    /// instead of `dir`/`set`, with `problem: card`. Relative to the working directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub card: Option<PathBuf>,
    /// HDF5 cache of the prepared tensors; default `<output.dir>/cache/set-<set>-<res>min-split<seed>.h5`
    /// (`card-<card stem>-...` with a card), beside the run folders, so `train --out DIR`
    /// keeps its cache in `DIR/cache/`.
    #[serde(default)]
    pub cache: Option<PathBuf>,
    pub problem: Problem,
    #[serde(default = "default_resolution")]
    pub resolution_minutes: u32,
    /// Seed of the 5-fold split (kept apart from the training seed so folds stay fixed).
    #[serde(default)]
    pub split_seed: u64,
    /// Channels left out of the model input (the multi-task problem must drop ICUType).
    #[serde(default)]
    pub exclude_channels: Vec<String>,
    /// Skip malformed record lines (counted) instead of failing.
    #[serde(default)]
    pub lenient: bool,
}

/// `optimizer:` Adam with optional decoupled weight decay and gradient clipping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerConfig {
    #[serde(default = "default_lr")]
    pub lr: f64,
    #[serde(default)]
    pub weight_decay: f64,
    #[serde(default = "default_beta1")]
    pub beta1: f64,
    #[serde(default = "default_beta2")]
    pub beta2: f64,
    #[serde(default = "default_eps")]
    pub eps: f64,
    /// Clip the global gradient L2 norm to this value; `null` disables clipping.
    #[serde(default = "default_clip")]
    pub grad_clip: Option<f64>,
    /// The rate over the epochs: `constant` (default) or `cosine` ([`LrSchedule`]).
    /// Not written out when constant, so configs saved before the key existed read back as written.
    #[serde(default, skip_serializing_if = "LrSchedule::is_constant")]
    pub schedule: LrSchedule,
}

/// `training:` the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingConfig {
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    #[serde(default = "default_eval_batch")]
    pub eval_batch_size: usize,
    /// Stop after this many epochs without a better validation AUROC.
    #[serde(default = "default_patience")]
    pub patience: usize,
    /// Seed of initialisation, dropout and shuffling.
    #[serde(default)]
    pub seed: u64,
    /// Cross-validation fold (0-based) whose test part is held out.
    #[serde(default)]
    pub fold: usize,
    /// CPU threads for candle's kernels (1 was fastest for these sizes on 2 cores).
    #[serde(default = "default_threads")]
    pub threads: usize,
    /// Cap on training batches per epoch (for smoke tests); `null` = all.
    #[serde(default)]
    pub max_batches_per_epoch: Option<usize>,
    /// Probability of hiding each observed value of a training record, drawn anew each
    /// epoch ([`super::obs_dropout`]); 0 (default) trains on the records as they are.
    /// Not written out when 0, so configs saved before the key existed read back as written.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub obs_dropout: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// `output:` where the run folder goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    #[serde(default = "default_out_dir")]
    pub dir: PathBuf,
    /// Run folder name; default `<problem>-<model label>-fold<k>-seed<s>`.
    #[serde(default)]
    pub run_name: Option<String>,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self { dir: default_out_dir(), run_name: None }
    }
}

/// A whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub data: DataConfig,
    pub model: ModelConfig,
    pub optimizer: OptimizerConfig,
    pub training: TrainingConfig,
    #[serde(default)]
    pub output: OutputConfig,
}

impl ExperimentConfig {
    /// Reads `path`, applies `overrides` (`section.key=value`, value in YAML syntax) and validates.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::from_yaml(&text, &path.display().to_string(), overrides)
    }

    /// As [`Self::load`] from text; `origin` names the source in errors.
    pub fn from_yaml(text: &str, origin: &str, overrides: &[String]) -> Result<Self> {
        // Parse the file as written first, so that its errors carry line numbers.
        let parsed: Self = crate::util::yaml::from_str(text, "config", origin)?;
        let cfg = if overrides.is_empty() {
            parsed
        } else {
            let mut value = serde_json::to_value(&parsed)?;
            for ov in overrides {
                apply_override(&mut value, ov).with_context(|| format!("--set {ov}"))?;
            }
            serde_path_to_error::deserialize(value).map_err(|e| {
                anyhow::anyhow!("config {origin} with --set overrides: key `{}`: {}", e.path(), e.inner())
            })?
        };
        cfg.validate().map_err(|e| anyhow::anyhow!("config {origin}: {e}"))?;
        // Before anything is allocated: a model that cannot fit is refused here, not by a
        // failed allocation, and threads beyond the cores are capped.
        let mut cfg = cfg;
        cfg.training.threads =
            super::resources::check_machine(&cfg.model, cfg.training.threads).map_err(|e| anyhow::anyhow!("config {origin}: {e}"))?;
        Ok(cfg)
    }

    /// Checks values and combinations; the error names the key and the fix.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.model.validate()?;
        if !(1..=60).contains(&self.data.resolution_minutes) {
            return Err(format!(
                "data.resolution_minutes = {} must be between 1 and 60",
                self.data.resolution_minutes
            ));
        }
        match (&self.data.card, self.data.problem) {
            (Some(_), Problem::Card | Problem::CardOnline) | (None, Problem::Mortality | Problem::Multitask | Problem::MortalityOnline | Problem::AkiOnline) => {}
            (Some(_), p) => {
                return Err(format!(
                    "data.card is set, so data.problem must be `card` (the card's labels form the problem; \
                     `card_online` for a card with `online: true`), not `{}`",
                    p.name()
                ))
            }
            (None, p @ (Problem::Card | Problem::CardOnline)) => {
                return Err(format!("data.problem = {} needs data.card: the path of a dataset card (docs/own_data.md)", p.name()))
            }
        }
        if self.data.problem.is_online() {
            self.model.predicts_online().map_err(|e| format!("data.problem = {}: {e}", self.data.problem.name()))?;
        }
        if self.data.problem == Problem::Multitask && !self.data.exclude_channels.iter().any(|c| c == "ICUType") {
            return Err("data.problem = multitask needs `exclude_channels: [ICUType]`: two of its labels \
                        (cardiac, surgery) are derived from ICUType, so it must not be an input"
                .into());
        }
        if self.optimizer.lr <= 0.0 || !self.optimizer.lr.is_finite() {
            return Err(format!("optimizer.lr = {} must be positive", self.optimizer.lr));
        }
        if self.optimizer.weight_decay < 0.0 || !self.optimizer.weight_decay.is_finite() {
            return Err(format!("optimizer.weight_decay = {} must be 0 or positive", self.optimizer.weight_decay));
        }
        self.optimizer.validate_adam()?;
        if let Some(c) = self.optimizer.grad_clip {
            if c <= 0.0 {
                return Err(format!("optimizer.grad_clip = {c} must be positive or null"));
            }
        }
        if self.training.batch_size == 0 || self.training.eval_batch_size == 0 {
            return Err("training.batch_size and training.eval_batch_size must be at least 1".into());
        }
        if self.training.max_batches_per_epoch == Some(0) {
            return Err("training.max_batches_per_epoch must be at least 1, or null for all batches".into());
        }
        if self.training.epochs == 0 {
            return Err("training.epochs must be at least 1".into());
        }
        if !(0.0..1.0).contains(&self.training.obs_dropout) {
            return Err(format!(
                "training.obs_dropout = {} must be in [0, 1): the probability of hiding an observed value (0 turns it off)",
                self.training.obs_dropout
            ));
        }
        if self.training.threads == 0 {
            return Err("training.threads must be at least 1".into());
        }
        check_run_name(self.output.run_name.as_deref())
    }

    /// The run folder name unless `output.run_name` sets one.
    pub fn run_name(&self) -> String {
        self.output.run_name.clone().unwrap_or_else(|| {
            format!(
                "{}-{}-fold{}-seed{}",
                self.data.problem.name(),
                self.model.label(),
                self.training.fold,
                self.training.seed
            )
        })
    }

    /// The resolved config as YAML (saved with each run).
    pub fn to_yaml(&self) -> Result<String> {
        serde_saphyr::to_string(self).map_err(|e| anyhow::anyhow!("cannot write config as YAML: {e}"))
    }
}

/// A run name is one folder name inside `output.dir`: a name with a path separator, `..`
/// or `.` would put the run folder (and what `train` writes) elsewhere.
fn check_run_name(name: Option<&str>) -> std::result::Result<(), String> {
    let Some(name) = name else { return Ok(()) };
    if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']) {
        return Err(format!(
            "output.run_name = {name:?} must be one folder name (no `/`, `\\`, `.` or `..`): the run folder goes inside \
             output.dir; to put it elsewhere, set output.dir (or --out)"
        ));
    }
    Ok(())
}

impl OptimizerConfig {
    /// Adam's moment decays must lie in [0, 1) (1 never forgets, and the bias
    /// correction divides by 1 - beta^t = 0) and its `eps` must be positive (it keeps
    /// the update's denominator away from 0; a negative one can make it 0 or negative).
    fn validate_adam(&self) -> std::result::Result<(), String> {
        for (key, beta) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&beta) {
                return Err(format!("optimizer.{key} = {beta} must be in [0, 1) (the default is {})", if key == "beta1" { default_beta1() } else { default_beta2() }));
            }
        }
        if !(self.eps > 0.0 && self.eps.is_finite()) {
            return Err(format!("optimizer.eps = {} must be positive (the default is {:e})", self.eps, default_eps()));
        }
        Ok(())
    }
}

/// The dotted keys whose values differ between two configs, each as `key: old -> new`.
pub fn config_diff(old: &ExperimentConfig, new: &ExperimentConfig) -> Result<Vec<String>> {
    let mut out = Vec::new();
    diff_values("", &serde_json::to_value(old)?, &serde_json::to_value(new)?, &mut out);
    Ok(out)
}

fn diff_values(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                diff_values(&sub, x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), out);
            }
        }
        _ if a != b => out.push(format!("{path}: {a} -> {b}")),
        _ => {}
    }
}

/// Sets `section.key[.sub]=value` in a JSON tree; the value is parsed as YAML
/// (so `1e-3`, `true`, `null`, `[a, b]` and plain strings all work).
fn apply_override(root: &mut serde_json::Value, ov: &str) -> Result<()> {
    let Some((path, raw)) = ov.split_once('=') else {
        bail!("expected section.key=value");
    };
    let value: serde_json::Value = serde_saphyr::from_str(raw)
        .map_err(|e| anyhow::anyhow!("value `{raw}` is not valid YAML: {e}"))?;
    let keys: Vec<&str> = path.trim().split('.').collect();
    if keys.len() < 2 {
        bail!("`{path}` names no section: write section.key=value, e.g. optimizer.lr=1e-3");
    }
    let mut node = root;
    for (i, key) in keys.iter().enumerate() {
        let obj = node
            .as_object_mut()
            .ok_or_else(|| anyhow::anyhow!("`{}` is not a section", keys[..i].join(".")))?;
        if i + 1 == keys.len() {
            obj.insert((*key).to_string(), value);
            return Ok(());
        }
        if !obj.contains_key(*key) {
            bail!("unknown section `{}`", keys[..=i].join("."));
        }
        node = obj.get_mut(*key).expect("checked above");
        if node.is_null() {
            *node = serde_json::Value::Object(Default::default());
        }
    }
    Ok(())
}
