//! Scoring a trained model: on its run's test fold, or on any PhysioNet-format set,
//! always with the normalisation stored in the model, with bootstrap 95% intervals.

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};
use serde::Serialize;

use super::checkpoint::ModelCard;
use super::metrics::{auprc, auroc, bootstrap_interval, grouped_bootstrap_interval, task_metrics, BinaryMetrics, Interval};
use super::online_metrics::stay_spans;
use super::predictions::Predictions;
use super::session::TrainedModel;
use super::run_data::task_labels;
use crate::data::batch::ChannelView;
use crate::data::{PreparedData, Sequence};

/// One task's scores with bootstrap intervals.
#[derive(Debug, Clone, Serialize)]
pub struct TaskEvaluation {
    #[serde(flatten)]
    pub metrics: BinaryMetrics,
    pub auroc_ci95: Interval,
    pub auprc_ci95: Interval,
}

/// What `odegrud evaluate --json` prints. For several tasks, `auroc`/`auprc` are
/// means over tasks and `positives` counts the first task (mortality).
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    pub auroc: f64,
    pub auprc: f64,
    pub n: usize,
    pub positives: usize,
    pub tasks: BTreeMap<String, TaskEvaluation>,
    /// What was scored (e.g. "test fold 0 of set a", "test fold 0 of dataset synthetic").
    pub scored: String,
    /// The per-record predictions scored (`fold` left empty: the caller knows it).
    #[serde(skip)]
    pub predictions: Predictions,
}

/// The card's channels located in the data's channel list, with the card's normalisation.
pub fn card_view(card: &ModelCard, channels: &[String]) -> Result<ChannelView> {
    let columns = card
        .channels
        .iter()
        .map(|name| {
            channels.iter().position(|c| c == name).ok_or_else(|| {
                anyhow::anyhow!("the model reads channel `{name}`, which the data does not have")
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ChannelView { columns, mean: card.mean.clone(), std: card.std.clone() })
}

/// Ids shown in a message about overlapping records (the count says how many in all).
const IDS_SHOWN: usize = 10;

/// The records of `data` (another set, from `source`) that `model` may be scored on, and
/// a description of them: every record, unless some are records the run trained or
/// validated on. Those are refused (scoring them would overstate the model), or with
/// `exclude` left out and counted. A run of an older version, which does not record its
/// training records, is scored on every record with a warning. `run` names it.
pub fn unseen_records(model: &TrainedModel, data: &PreparedData, source: &str, exclude: bool, run: &str) -> Result<(Vec<usize>, String)> {
    let all: Vec<usize> = (0..data.sequences.len()).collect();
    let ids: Vec<u32> = data.sequences.iter().map(|s| s.record_id).collect();
    let fit = match &model.card.data {
        Some(d) if !d.fit_record_ids.is_empty() => d,
        _ => {
            eprintln!("warning: {run} does not record its training records (an older version): cannot check that {source} holds none of them");
            return Ok((all.clone(), format!("all {} records of {source}", all.len())));
        }
    };
    let overlap = fit.fit_overlap(&ids);
    if overlap.is_empty() {
        return Ok((all.clone(), format!("all {} records of {source}", all.len())));
    }
    let shown: Vec<String> = overlap.iter().take(IDS_SHOWN).map(|id| id.to_string()).collect();
    let more = if overlap.len() > IDS_SHOWN { format!(", and {} more", overlap.len() - IDS_SHOWN) } else { String::new() };
    if !exclude {
        bail!(
            "{} of the {} records of {source} are records {run} was trained or validated on (ids {}{more}): scoring them \
             would overstate the model. Score a set it has not seen, its own test fold (evaluate --run without \
             --records/--outcomes), or pass --exclude-trained to leave them out and score the other {}",
            overlap.len(),
            ids.len(),
            shown.join(", "),
            ids.len() - overlap.len()
        );
    }
    let keep: Vec<usize> = all.into_iter().filter(|&i| fit.fit_overlap(&ids[i..=i]).is_empty()).collect();
    eprintln!("--exclude-trained: left out {} records of {source} that {run} was trained or validated on (ids {}{more})", overlap.len(), shown.join(", "));
    let scored = format!("{} records of {source} ({} training/validation records of the run left out)", keep.len(), overlap.len());
    Ok((keep, scored))
}

/// Scores `model` on the sequences `idx` of `data`.
pub fn evaluate(model: &TrainedModel, data: &PreparedData, idx: &[usize], scored: String, bootstrap: usize) -> Result<Evaluation> {
    let card = &model.card;
    if card.config.data.problem.is_online() {
        return evaluate_online(model, data, idx, None, scored, bootstrap);
    }
    let view = card_view(card, &data.channels)?;
    let seqs: Vec<&Sequence> = idx.iter().map(|&i| &data.sequences[i]).collect();
    let probs = model.predict(&seqs, &view)?;
    let labels: Vec<f64> = idx
        .iter()
        .flat_map(|&i| task_labels(&data.labels[i], card.config.data.problem))
        .map(|v| v as f64)
        .collect();
    let predictions = Predictions {
        tasks: card.task_names.clone(),
        record_ids: idx.iter().map(|&i| data.sequences[i].record_id).collect(),
        folds: vec![None; idx.len()],
        labels,
        probs,
        times: None,
    };
    score_predictions(predictions, scored, bootstrap)
}

/// Scores an online model at every label time of the sequences `idx` of `data` (those
/// without a label row are left out): one row per label time, with `fold` in each row, and
/// intervals by resampling stays. The label rows are the problem's on `data` (set-a's
/// online tasks derive them from the records; `card_online` reads the card's).
pub fn evaluate_online(model: &TrainedModel, data: &PreparedData, idx: &[usize], fold: Option<usize>, scored: String, bootstrap: usize) -> Result<Evaluation> {
    let card = &model.card;
    let cfg = &card.config;
    let online = cfg.data.problem.online_labels(data)?.context("an online problem has label rows")?;
    let idx: Vec<usize> = idx.iter().copied().filter(|&i| !online.rows[i].is_empty()).collect();
    let view = card_view(card, &data.channels)?;
    let times: Vec<Vec<f32>> = idx.iter().map(|&i| online.rows[i].iter().map(|r| r.time).collect()).collect();
    let seqs: Vec<&Sequence> = idx.iter().map(|&i| &data.sequences[i]).collect();
    let probs = model.predict_at_label_times(&seqs, &times, &view, cfg.data.resolution_minutes)?;
    let labels: Vec<f64> = idx.iter().flat_map(|&i| online.rows[i].iter().flat_map(|r| r.labels.iter().map(|&v| v as f64))).collect();
    let record_ids: Vec<u32> =
        idx.iter().zip(&times).flat_map(|(&i, t)| std::iter::repeat_n(data.sequences[i].record_id, t.len())).collect();
    let rows = record_ids.len();
    let predictions = Predictions {
        tasks: card.task_names.clone(),
        record_ids,
        folds: vec![fold; rows],
        labels,
        probs,
        times: Some(times.into_iter().flatten().collect()),
    };
    score_predictions(predictions, scored, bootstrap)
}

/// The scores of `predictions` (what was `scored`), each task's with `bootstrap`-resample
/// 95% intervals: [`evaluate`]'s, and an ensemble's of its members' mean.
pub fn score_predictions(predictions: Predictions, scored: String, bootstrap: usize) -> Result<Evaluation> {
    if predictions.record_ids.is_empty() {
        bail!("nothing to score in {scored}");
    }
    let (probs, labels, k) = (&predictions.probs, &predictions.labels, predictions.tasks.len());
    let names: Vec<&str> = predictions.tasks.iter().map(String::as_str).collect();
    let tm = task_metrics(probs, labels, &names).map_err(|e| anyhow::anyhow!("scoring {scored}: {e}"))?;
    let mut tasks = BTreeMap::new();
    for (t, (name, metrics)) in tm.tasks.iter().enumerate() {
        let p: Vec<f64> = probs.iter().skip(t).step_by(k).copied().collect();
        let y: Vec<f64> = labels.iter().skip(t).step_by(k).copied().collect();
        // Online predictions (label times): the rows of one stay move together.
        let ci = |f| match &predictions.times {
            Some(_) => grouped_bootstrap_interval(&p, &y, &stay_spans(&predictions.record_ids), f, bootstrap, 0),
            None => bootstrap_interval(&p, &y, f, bootstrap, 0),
        }
        .map_err(|e| anyhow::anyhow!("bootstrap of {name}: {e}"));
        tasks.insert(name.clone(), TaskEvaluation { metrics: metrics.clone(), auroc_ci95: ci(auroc)?, auprc_ci95: ci(auprc)? });
    }
    Ok(Evaluation {
        auroc: tm.mean_auroc,
        auprc: tm.mean_auprc,
        n: predictions.record_ids.len(),
        positives: tm.tasks[0].1.positives,
        tasks,
        scored,
        predictions,
    })
}
