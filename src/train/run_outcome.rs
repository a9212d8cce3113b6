//! What a finished run leaves: its test predictions and metrics, its curves and
//! `summary.json` ([`RunSummary`]), written the same way by every trainer.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::checkpoint::{RunDir, TrainerState};
use super::config::{ExperimentConfig, Problem};
use super::online_metrics::{online_summary, OnlineSummary};
use crate::data::online::SETA_HOURS;
use super::epoch_record::EpochRecord;
use super::metrics::{task_metrics, TaskMetrics};
use super::predictions::{run_predictions_path, Predictions};
use super::provenance::Provenance;
use super::run_data::RunData;
use super::curves_drawer::{draw_curves, CurveMarks};
use crate::util::atomic::write_atomic;

/// `summary.json`: the outcome of a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub run: String,
    pub model: String,
    pub problem: String,
    pub fold: usize,
    pub seed: u64,
    pub epochs_run: usize,
    pub best_epoch: Option<usize>,
    pub best_val_auroc: f64,
    pub test: TaskMetrics,
    pub mean_epoch_seconds: f64,
    pub train_samples_per_sec: f64,
    pub peak_rss_mib: f64,
    /// Mean right-hand-side evaluations per training epoch (forward passes).
    pub mean_epoch_nfe: f64,
    /// The odegrud version and git commit that trained the run (absent in older runs).
    #[serde(flatten)]
    pub provenance: Option<Provenance>,
    /// The tree model (and a stack's tree member): trees kept per task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boosting_rounds: Option<Vec<usize>>,
    /// A stack: the neural member's weight per task (fitted on the validation split or fixed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub neural_weight: Option<Vec<f64>>,
    /// An online run: AUROC by hour and, for an onset task, the alarms' figure (test fold).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineSummary>,
}

/// Metrics, mean BCE and the predictions of (N, K) probabilities `probs` of the records `idx`
/// (an online run: (R, K), one row per label time, scored over all rows).
pub fn scored(cfg: &ExperimentConfig, rd: &RunData, idx: &[usize], probs: Vec<f64>) -> Result<(TaskMetrics, f64, Predictions)> {
    let labels: Vec<f64> = rd.labels(idx).into_iter().flatten().map(|v| v as f64).collect();
    let names: Vec<&str> = rd.card.task_names.iter().map(|s| s.as_str()).collect();
    let metrics = task_metrics(&probs, &labels, &names).map_err(|e| anyhow::anyhow!("scoring: {e}"))?;
    let loss = mean_bce(&probs, &labels);
    let (record_ids, times) = match rd.label_times(idx) {
        Some(times) => {
            let ids = idx.iter().zip(&times).flat_map(|(&i, t)| std::iter::repeat_n(rd.data.sequences[i].record_id, t.len())).collect();
            (ids, Some(times.into_iter().flatten().collect()))
        }
        None => (idx.iter().map(|&i| rd.data.sequences[i].record_id).collect(), None),
    };
    let rows = labels.len() / rd.card.dims.tasks.max(1);
    let predictions = Predictions { tasks: rd.card.task_names.clone(), record_ids, folds: vec![Some(cfg.training.fold); rows], labels, probs, times };
    Ok((metrics, loss, predictions))
}

fn mean_bce(probs: &[f64], labels: &[f64]) -> f64 {
    let eps = 1e-12;
    let total: f64 = probs
        .iter()
        .zip(labels)
        .map(|(&p, &y)| -(y * p.max(eps).ln() + (1.0 - y) * (1.0 - p).max(eps).ln()))
        .sum();
    total / probs.len().max(1) as f64
}

/// Hands every epoch so far, the best epoch and (once known) the test AUROC up to the
/// installed drawer of `curves.svg` ([`super::curves_drawer`]).
pub fn write_curves(cfg: &ExperimentConfig, run: &RunDir, history: &[EpochRecord], marks: CurveMarks) -> Result<()> {
    draw_curves(cfg, run, history, &marks)
}

/// What a summary adds for the tree model and the stack.
#[derive(Debug, Clone, Default)]
pub struct SummaryExtras {
    pub boosting_rounds: Option<Vec<usize>>,
    pub neural_weight: Option<Vec<f64>>,
}

/// Writes a finished run's test predictions, curves and `summary.json`.
pub fn write_outcome(
    cfg: &ExperimentConfig,
    run: &RunDir,
    state: &TrainerState,
    history: &[EpochRecord],
    test: TaskMetrics,
    predictions: &Predictions,
    extras: SummaryExtras,
) -> Result<RunSummary> {
    predictions.write(&run_predictions_path(&run.root))?;
    let marks = CurveMarks { best_epoch: state.best_epoch, test_auroc: Some(test.mean_auroc) };
    write_curves(cfg, run, history, marks)?;
    let n = history.len().max(1) as f64;
    let summary = RunSummary {
        run: cfg.run_name(),
        model: cfg.model.label(),
        problem: cfg.data.problem.name().into(),
        fold: cfg.training.fold,
        seed: cfg.training.seed,
        epochs_run: state.epochs_done,
        best_epoch: state.best_epoch,
        best_val_auroc: state.best_val_auroc,
        test,
        mean_epoch_seconds: history.iter().map(|r| r.seconds).sum::<f64>() / n,
        train_samples_per_sec: history.iter().map(|r| r.train_samples_per_sec).sum::<f64>() / n,
        peak_rss_mib: history.iter().map(|r| r.peak_rss_mib).fold(0.0, f64::max),
        mean_epoch_nfe: history.iter().map(|r| r.solver.nfe as f64).sum::<f64>() / n,
        provenance: Some(Provenance::current()),
        boosting_rounds: extras.boosting_rounds,
        neural_weight: extras.neural_weight,
        online: online_summary(predictions, cfg.data.problem == Problem::AkiOnline, *SETA_HOURS.end() as f32),
    };
    write_atomic(&run.summary(), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(summary)
}
