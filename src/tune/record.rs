//! What a search writes into its output folder, and reads back on a rerun:
//!
//! - `tune.json`: the search (base config, space, seed, trials, folds, eta); a rerun with
//!   other settings is refused, so finished results are never mixed with another search's;
//! - `results/trial-KKKK-fold-F.json`: one file per (trial, fold) trained, written
//!   atomically when that run ends; its presence is what makes a rerun skip it (a killed
//!   run left none, so it reruns). One file each, so Slurm array tasks never write the
//!   same file;
//! - `trials.jsonl`: one line per trial, rebuilt from the result files after each run and
//!   by `--summarize`.
//!
//! A result holds the validation score only: the test fold's metrics stay in the run
//! folder's `summary.json`, which the search never reads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::util::atomic::write_atomic;

/// `tune.json`: what identifies a search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchRecord {
    /// The base config file as given.
    pub base_config: String,
    /// The resolved base config (its `--set` values applied), as YAML.
    pub base_resolved: String,
    pub space: Value,
    pub seed: u64,
    pub trials: usize,
    pub folds: Vec<usize>,
    pub eta: Option<usize>,
}

impl SearchRecord {
    /// Writes `tune.json`, or checks that the one there is this search; the error lists
    /// what differs and what to do.
    pub fn write_or_check(&self, out: &Path) -> Result<()> {
        let path = out.join("tune.json");
        if path.exists() {
            let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
            let was: SearchRecord =
                serde_json::from_str(&text).with_context(|| format!("{} is not a search record: remove it or choose another --out", path.display()))?;
            let diff = self.differences(&was);
            if !diff.is_empty() {
                bail!(
                    "{} holds another search ({}): rerun with the same --config, --set, --space, --trials, --seed, --folds and --halving to continue it, or choose another --out",
                    out.display(),
                    diff.join("; ")
                );
            }
            return Ok(());
        }
        write_atomic(&path, serde_json::to_string_pretty(self)?.as_bytes())
    }

    fn differences(&self, was: &SearchRecord) -> Vec<String> {
        let mut out = Vec::new();
        if self.base_resolved != was.base_resolved {
            out.push(format!("the resolved base config differs from the one of {}", was.base_config));
        }
        if self.space != was.space {
            out.push("the search space differs".into());
        }
        let pairs = [
            ("--seed", self.seed.to_string(), was.seed.to_string()),
            ("--trials", self.trials.to_string(), was.trials.to_string()),
            ("--folds", format!("{:?}", self.folds), format!("{:?}", was.folds)),
            ("--halving", format!("{:?}", self.eta), format!("{:?}", was.eta)),
        ];
        for (flag, now, then) in pairs {
            if now != then {
                out.push(format!("{flag} was {then}, now {now}"));
            }
        }
        out
    }
}

/// How a (trial, fold) run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    /// Training returned an error (e.g. a non-finite loss at a large learning rate):
    /// recorded, so a rerun does not repeat it; the trial is ranked last.
    Failed,
}

/// `results/trial-KKKK-fold-F.json`: one finished (trial, fold) run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnitResult {
    pub trial: usize,
    pub fold: usize,
    /// The training seed (the base config's `training.seed`).
    pub seed: u64,
    pub overrides: BTreeMap<String, Value>,
    pub status: Status,
    /// Best validation AUROC (mean over tasks) of the run: the score early stopping used.
    pub val_auroc: Option<f64>,
    pub best_epoch: Option<usize>,
    pub epochs_run: Option<usize>,
    /// Seconds the run took, all of it: a run resumed from a killed one's checkpoint
    /// counts its epochs before the kill too (`resumed_after_seconds`).
    pub wall_seconds: f64,
    /// A resumed run: the seconds of the epochs its `metrics.jsonl` held when it resumed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_after_seconds: Option<f64>,
    /// The run folder.
    pub run: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The result file of (trial, fold).
pub fn result_path(out: &Path, trial: usize, fold: usize) -> PathBuf {
    out.join("results").join(format!("trial-{trial:04}-fold-{fold}.json"))
}

/// The folder holding trial `trial`'s run folders.
pub fn trial_runs_dir(out: &Path, trial: usize) -> PathBuf {
    out.join("runs").join(format!("trial-{trial:04}"))
}

impl UnitResult {
    /// Writes the result file atomically.
    pub fn write(&self, out: &Path) -> Result<()> {
        let path = result_path(out, self.trial, self.fold);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        write_atomic(&path, serde_json::to_string_pretty(self)?.as_bytes())
    }

    /// The result of (trial, fold) if it finished; a damaged file is an error naming it.
    pub fn read(out: &Path, trial: usize, fold: usize) -> Result<Option<Self>> {
        let path = result_path(out, trial, fold);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        let r: Self = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a trial result: remove it to rerun that trial and fold", path.display()))?;
        if r.trial != trial || r.fold != fold {
            bail!("{} records trial {} fold {}: remove it to rerun that trial and fold", path.display(), r.trial, r.fold);
        }
        Ok(Some(r))
    }
}

/// One line of `trials.jsonl`: a trial and what it reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialLine {
    pub trial: usize,
    pub overrides: BTreeMap<String, Value>,
    pub seed: u64,
    /// The folds it finished, in the search's order, and each one's validation AUROC.
    pub folds: Vec<usize>,
    pub val_auroc: Vec<Option<f64>>,
    /// Mean validation AUROC over `folds`; `None` when a fold failed or none finished.
    pub score: Option<f64>,
    /// The last rung it reached (its score is over that rung's folds).
    pub rung: usize,
    pub wall_seconds: f64,
    pub runs: Vec<PathBuf>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<String>,
}

/// Writes `trials.jsonl` atomically.
pub fn write_trials(out: &Path, lines: &[TrialLine]) -> Result<()> {
    let mut text = String::new();
    for l in lines {
        text.push_str(&serde_json::to_string(l)?);
        text.push('\n');
    }
    write_atomic(&out.join("trials.jsonl"), text.as_bytes())
}
