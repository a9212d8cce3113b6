//! Training the tree model ([`Gbdt`]) and the stack of a neural model with it.
//!
//! A tree run has a run folder laid out as a neural one (`config.yaml`, `model.json`,
//! `best/` and `last/` checkpoints whose "weights" are the boosters, `metrics.jsonl`
//! with one record, `summary.json`, `predictions.csv`, `curves.svg`), so `evaluate`,
//! `export`, `predict`, `report` and the study read it alike. LightGBM trains a fold in
//! seconds, so there is nothing to resume part way: `--resume` on a finished run
//! re-scores it, and a killed run starts over.
//!
//! On an online problem the trees read [`OnlineFeatures`]: one row per label row of the
//! training stays (trained on), of the validation stays (early stopping) and of the test
//! stays (scored through the same [`scored`] as the neural online runs). A mixing stack
//! there fits its weight on the validation stays' label rows and mixes its members'
//! predictions row by row; a residual stack is refused (its offsets are per record).
//!
//! A stack run trains its members as runs of their own inside its folder (`neural/`,
//! `trees/`; each resumable as usual), then fits the neural weight per task on the
//! validation split and scores the stack on the test fold. A mixing stack (`mode: mix`)
//! trains both members as they train alone; a residual stack (`mode: residual`) trains the
//! trees first and its neural member on top of their logits ([`residual_offsets`]: out of
//! fold on the training split), so the neural member learns only what the trees miss.

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};

use super::checkpoint::{load_checkpoint, save_checkpoint, save_checkpoint_with, RunDir, TrainerState};
use super::config::ExperimentConfig;
use super::lock::RunLock;
use super::run_start::{check_can_start, check_resumable, nothing_to_resume, TrainOptions};
use super::metrics::auroc;
use super::predictor::Predictor;
use super::session::TrainedModel;
use super::epoch_record::{history_text, EpochRecord};
use super::run_data::RunData;
use super::run_outcome::{scored, write_curves, write_outcome, RunSummary, SummaryExtras};
use super::logit_offsets::LogitOffsets;
use super::trainer::train_neural_on;
use crate::util::rng::Rng;
use crate::data::PreparedData;
use crate::models::gbdt::{Gbdt, GbdtConfig, OnlineFeatures, SummaryFeatures, Table, TreeFeatures};
use crate::models::config::StackConfig;
use crate::models::stack::{weight_grid, StackMode};
use crate::models::ModelConfig;
use super::curves_drawer::CurveMarks;
use crate::util::atomic::write_atomic;
use crate::util::mem::peak_rss_bytes;

/// Name of the epoch history inside the `last/` checkpoint (as the neural trainer's).
const METRICS_IN_CHECKPOINT: &str = "metrics.jsonl";

/// Trains (or, with `--resume` on a finished run, re-scores) a tree run.
pub fn train_trees(cfg: &ExperimentConfig, trees: &GbdtConfig, data: &PreparedData, run: &RunDir, opts: TrainOptions) -> Result<Option<RunSummary>> {
    let rd = RunData::new(cfg, data)?;
    let Some(lock) = open_run(cfg, run, &rd, opts)? else { return Ok(None) };
    if let Some((weights, state, history)) = finished_checkpoint(cfg, run, opts)? {
        let predictor = Predictor::Trees(Gbdt::from_weights(&weights, &rd.card.channels, rd.card.dims.tasks)?);
        predictor.ensure_features_of(cfg.data.problem, &run.root.display().to_string())?;
        return finish_trees(cfg, run, &rd, &predictor, &state, &history).map(Some);
    }
    let start = Instant::now();
    let model = fit_trees(cfg, trees, &rd)?;
    let seconds = start.elapsed().as_secs_f64();
    let predictor = Predictor::Trees(model);
    lock.ensure_held()?;
    let (state, history) = save_fitted(cfg, run, &rd, &predictor, seconds)?;
    finish_trees(cfg, run, &rd, &predictor, &state, &history).map(Some)
}

/// Trains (or resumes) a stack run: its members, then the weights.
pub fn train_stack(cfg: &ExperimentConfig, stack: &StackConfig, data: &PreparedData, run: &RunDir, opts: TrainOptions) -> Result<Option<RunSummary>> {
    let rd = RunData::new(cfg, data)?;
    let Some(lock) = open_run(cfg, run, &rd, opts)? else { return Ok(None) };
    if let Some((weights, state, history)) = finished_checkpoint(cfg, run, opts)? {
        let predictor = Predictor::from_weights(&cfg.model, &rd.card.dims, &rd.card.channels, &weights, &Device::Cpu)?;
        predictor.ensure_features_of(cfg.data.problem, &run.root.display().to_string())?;
        return finish_trees(cfg, run, &rd, &predictor, &state, &history).map(Some);
    }
    let start = Instant::now();
    let neural_run = RunDir::new(run.root.join("neural"));
    let trees_run = RunDir::new(run.root.join("trees"));
    let neural_cfg = member_config(cfg, *stack.neural.clone(), &neural_run)?;
    let trees_cfg = member_config(cfg, ModelConfig::Gbdt(stack.trees.clone()), &trees_run)?;
    // The tree member, once loaded (a residual stack needs it before its neural member).
    let mut trees_loaded = None;
    let finished = match stack.mode {
        StackMode::Mix => train_member(&neural_cfg, data, &neural_run, opts, None)? && train_member(&trees_cfg, data, &trees_run, opts, None)?,
        // The trees first: the neural member is trained on their logits.
        StackMode::Residual => {
            train_member(&trees_cfg, data, &trees_run, opts, None)? && {
                let trees = member_predictor(&trees_run)?;
                let Predictor::Trees(model) = &trees.predictor else { bail!("the stack's tree member is not a tree model") };
                let offsets = residual_offsets(cfg, stack, &rd, model)?;
                trees_loaded = Some(trees);
                train_member(&neural_cfg, data, &neural_run, opts, Some(offsets))?
            }
        }
    };
    if !finished {
        return Ok(None);
    }
    let neural = member_predictor(&neural_run)?;
    let trees = match trees_loaded {
        Some(trees) => trees,
        None => member_predictor(&trees_run)?,
    };
    // Online, the weight is fitted on the validation stays' label rows.
    let p_neural = predict_rows(cfg, &rd, &neural.predictor, &rd.val)?;
    let p_trees = predict_rows(cfg, &rd, &trees.predictor, &rd.val)?;
    let neural_weight = match stack.neural_weight {
        Some(w) => vec![w; rd.card.dims.tasks],
        None => fit_weights(stack.mode, &p_neural, &p_trees, &rd.labels(&rd.val))?,
    };
    let (Predictor::Neural(neural), Predictor::Trees(trees)) = (neural.predictor, trees.predictor) else {
        bail!("a stack member is not of the kind its config names");
    };
    let predictor = Predictor::Stack { neural, trees, neural_weight, mode: stack.mode };
    lock.ensure_held()?;
    let (state, history) = save_fitted(cfg, run, &rd, &predictor, start.elapsed().as_secs_f64())?;
    finish_trees(cfg, run, &rd, &predictor, &state, &history).map(Some)
}

/// Locks the run folder and checks it can be started or resumed (config and data the
/// same); a fresh run gets its `config.yaml` and `model.json`. `None`: `stop_after: 0`.
fn open_run(cfg: &ExperimentConfig, run: &RunDir, rd: &RunData, opts: TrainOptions) -> Result<Option<RunLock>> {
    if opts.resume && !run.root.is_dir() {
        bail!(nothing_to_resume(run));
    }
    if opts.stop_after == Some(0) {
        return Ok(None);
    }
    std::fs::create_dir_all(&run.root).with_context(|| format!("cannot create {}", run.root.display()))?;
    let lock = RunLock::acquire(&run.root)?;
    let leftovers = lock.remove_leftovers()?;
    if !leftovers.is_empty() {
        eprintln!("removed leftovers of an interrupted run from {}: {}", run.root.display(), leftovers.join(", "));
    }
    check_can_start(run, opts.resume)?;
    if opts.resume {
        check_resumable(cfg, run, rd)?;
    } else {
        write_atomic(&run.config(), cfg.to_yaml()?.as_bytes())?;
        run.write_card(&rd.card)?;
    }
    Ok(Some(lock))
}

/// The finished run's best weights, state and history when `--resume` finds one.
fn finished_checkpoint(
    cfg: &ExperimentConfig,
    run: &RunDir,
    opts: TrainOptions,
) -> Result<Option<(HashMap<String, Tensor>, TrainerState, Vec<EpochRecord>)>> {
    if !(opts.resume && run.has_checkpoint()) {
        return Ok(None);
    }
    let last = load_checkpoint(&run.last(), &Device::Cpu)?;
    if !last.state.finished {
        bail!("{} holds an unfinished {} checkpoint, which this version never writes: remove the folder and train again", run.root.display(), cfg.model.label());
    }
    let best = load_checkpoint(&run.best(), &Device::Cpu)?;
    let history = match last.extra.get(METRICS_IN_CHECKPOINT) {
        Some(bytes) => parse_records(&String::from_utf8_lossy(bytes))?,
        None => Vec::new(),
    };
    eprintln!("{} is finished; scoring it again", run.root.display());
    Ok(Some((best.weights, last.state, history)))
}

fn parse_records(text: &str) -> Result<Vec<EpochRecord>> {
    text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).context("a metrics record does not parse")).collect()
}

/// The features of the records `idx` and their (N, K) labels: one row per record, or in
/// an online run one per label row.
fn table_of(rd: &RunData, features: &TreeFeatures, idx: &[usize]) -> Result<(Vec<f32>, Vec<f32>)> {
    let x = match rd.label_times(idx) {
        Some(times) => features.label_time_matrix(&rd.seqs(idx), &times, &rd.view)?,
        None => features.stay_matrix(&rd.seqs(idx), &rd.view)?,
    };
    let y = rd.labels(idx).into_iter().flatten().collect();
    Ok((x, y))
}

/// The features of the run's view: summary features of the stay, or for an online problem
/// the features at each label time (on the run's resolution). A channel is static when
/// the data lists it among its static descriptors.
pub fn run_features(rd: &RunData) -> TreeFeatures {
    let is_static = rd.card.channels.iter().map(|c| rd.data.static_names.contains(c)).collect();
    let channels = rd.card.channels.clone();
    if rd.is_online() {
        OnlineFeatures::new(channels, is_static, rd.card.config.data.resolution_minutes).into()
    } else {
        SummaryFeatures::new(channels, is_static).into()
    }
}

/// The (N, K) probabilities of the records `idx`, or in an online run the (R, K) ones at
/// their label rows.
fn predict_rows(cfg: &ExperimentConfig, rd: &RunData, predictor: &Predictor, idx: &[usize]) -> Result<Vec<f64>> {
    let (seqs, k, batch) = (rd.seqs(idx), rd.card.dims.tasks, cfg.training.eval_batch_size);
    match rd.label_times(idx) {
        Some(times) => predictor.predict_at_label_times(&seqs, &times, k, &rd.view, cfg.data.resolution_minutes, batch, &Device::Cpu),
        None => predictor.predict(&seqs, k, &rd.view, batch, &Device::Cpu),
    }
}

/// Boosters for every task on the fold's training split, stopped on its validation split.
fn fit_trees(cfg: &ExperimentConfig, trees: &GbdtConfig, rd: &RunData) -> Result<Gbdt> {
    let features = run_features(rd);
    let k = rd.card.dims.tasks;
    let (train_x, train_y) = table_of(rd, &features, &rd.train)?;
    let (val_x, val_y) = table_of(rd, &features, &rd.val)?;
    let rows = |y: &[f32]| y.len() / k.max(1);
    eprintln!(
        "gbdt: {} features of {} training and {} validation {}, {} task(s), at most {} trees each",
        features.width(),
        rows(&train_y),
        rows(&val_y),
        if rd.is_online() { "label rows" } else { "records" },
        k,
        trees.num_iterations
    );
    let train_table = Table { x: &train_x, labels: &train_y, tasks: k };
    let val_table = Table { x: &val_x, labels: &val_y, tasks: k };
    Gbdt::train(trees, features, &train_table, &val_table, cfg.training.seed, cfg.training.threads)
}

/// Saves a fitted model as the run's `best/` and finished `last/` checkpoints with its
/// one metrics record (train and validation scores, seconds, memory).
fn save_fitted(cfg: &ExperimentConfig, run: &RunDir, rd: &RunData, predictor: &Predictor, seconds: f64) -> Result<(TrainerState, Vec<EpochRecord>)> {
    let score = |idx: &[usize]| -> Result<_> { scored(cfg, rd, idx, predict_rows(cfg, rd, predictor, idx)?) };
    let (_, train_loss, _) = score(&rd.train)?;
    let (val, val_loss, _) = score(&rd.val)?;
    let record = EpochRecord {
        epoch: 0,
        train_loss,
        val_loss,
        val_auroc: val.mean_auroc,
        val_auprc: val.mean_auprc,
        seconds,
        train_samples_per_sec: rd.train.len() as f64 / seconds.max(1e-9),
        peak_rss_mib: peak_rss_bytes().unwrap_or(0) as f64 / (1024.0 * 1024.0),
        solver: Default::default(),
    };
    eprintln!("{}: val AUROC {:.4}  AUPRC {:.4}  {:.1}s", cfg.model.label(), val.mean_auroc, val.mean_auprc, seconds);
    let state = TrainerState {
        epochs_done: 1,
        best_epoch: Some(0),
        best_val_auroc: val.mean_auroc,
        epochs_since_best: 0,
        adam_step: 0,
        finished: true,
        files: Default::default(),
    };
    let history = vec![record];
    let weights = predictor.weights()?;
    let metrics = history_text(&history)?;
    save_checkpoint(&run.best(), &weights, None, &state)?;
    save_checkpoint_with(&run.last(), &weights, None, &state, &[(METRICS_IN_CHECKPOINT, metrics.as_bytes())])?;
    write_atomic(&run.metrics(), metrics.as_bytes())?;
    write_curves(cfg, run, &history, CurveMarks { best_epoch: Some(0), test_auroc: None })?;
    Ok((state, history))
}

/// Scores the model on the test fold and writes the run's outcome files.
fn finish_trees(cfg: &ExperimentConfig, run: &RunDir, rd: &RunData, predictor: &Predictor, state: &TrainerState, history: &[EpochRecord]) -> Result<RunSummary> {
    let probs = predict_rows(cfg, rd, predictor, &rd.test)?;
    let (test, _, predictions) = scored(cfg, rd, &rd.test, probs)?;
    let extras = match predictor {
        Predictor::Trees(t) => SummaryExtras { boosting_rounds: Some(t.rounds()), neural_weight: None },
        Predictor::Stack { trees, neural_weight, .. } => SummaryExtras { boosting_rounds: Some(trees.rounds()), neural_weight: Some(neural_weight.clone()) },
        Predictor::Neural(_) => SummaryExtras::default(),
    };
    write_outcome(cfg, run, state, history, test, &predictions, extras)
}

/// Trains (or resumes) one stack member in its run folder; `offsets` for a residual
/// stack's neural member. False: `stop_after` ended the call first.
fn train_member(member_cfg: &ExperimentConfig, data: &PreparedData, member_run: &RunDir, opts: TrainOptions, offsets: Option<LogitOffsets>) -> Result<bool> {
    let member_opts = TrainOptions { resume: member_run.has_checkpoint(), ..opts };
    eprintln!("stack member: {} in {}", member_cfg.model.label(), member_run.root.display());
    let finished = match &member_cfg.model {
        ModelConfig::Gbdt(trees) => train_trees(member_cfg, trees, data, member_run, member_opts)?,
        _ => train_neural_on(member_cfg, data, member_run, member_opts, offsets)?,
    };
    Ok(finished.is_some())
}

/// A residual stack's offsets for its neural member: on the training split each record's
/// tree logits from boosters trained on the other [`inner_parts`] of it (so the member
/// never sees the trees' fit to its own labels), on the validation and test splits the
/// tree member's (trained on the whole training split, as the stack predicts).
fn residual_offsets(cfg: &ExperimentConfig, stack: &StackConfig, rd: &RunData, trees: &Gbdt) -> Result<LogitOffsets> {
    let features = run_features(rd);
    let k = rd.card.dims.tasks;
    let (val_x, val_y) = table_of(rd, &features, &rd.val)?;
    let val_table = Table { x: &val_x, labels: &val_y, tasks: k };
    let mut offsets = LogitOffsets::new(k);
    // The training split's features once; each inner part takes its rows.
    let (train_x, train_y) = table_of(rd, &features, &rd.train)?;
    let position: HashMap<usize, usize> = rd.train.iter().enumerate().map(|(p, &i)| (i, p)).collect();
    let rows = |idx: &[usize], table: &[f32], width: usize| -> Vec<f32> {
        idx.iter().flat_map(|i| &table[position[i] * width..(position[i] + 1) * width]).copied().collect()
    };
    let parts = inner_parts(&rd.train, stack.inner_folds, cfg.training.seed);
    for (p, held) in parts.iter().enumerate() {
        let held_set: HashSet<usize> = held.iter().copied().collect();
        let rest: Vec<usize> = rd.train.iter().copied().filter(|i| !held_set.contains(i)).collect();
        let (x, y) = (rows(&rest, &train_x, features.width()), rows(&rest, &train_y, k));
        let booster = Gbdt::train(&stack.trees, features.clone(), &Table { x: &x, labels: &y, tasks: k }, &val_table, cfg.training.seed, cfg.training.threads)
            .with_context(|| format!("the residual stack's inner booster {p} of {}", parts.len()))?;
        offsets.insert_probabilities(held, &booster.predict_features(&rows(held, &train_x, features.width()))?);
    }
    eprintln!("residual stack: out-of-fold tree logits of {} training records from {} inner boosters", rd.train.len(), parts.len());
    for idx in [&rd.val, &rd.test] {
        offsets.insert_probabilities(idx, &trees.predict_features(&table_of(rd, &features, idx)?.0)?);
    }
    Ok(offsets)
}

/// `train` cut into `parts` disjoint parts of near-equal size that together hold every
/// index once: dealt out in an order shuffled by (`seed`, "stack-inner-parts").
pub fn inner_parts(train: &[usize], parts: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut order = train.to_vec();
    Rng::derive(seed, "stack-inner-parts").shuffle(&mut order);
    let mut out = vec![Vec::new(); parts];
    for (j, i) in order.into_iter().enumerate() {
        out[j % parts].push(i);
    }
    out
}

/// A stack member's config: the stack's with the member's model and run name.
fn member_config(cfg: &ExperimentConfig, member: ModelConfig, member_run: &RunDir) -> Result<ExperimentConfig> {
    let mut member_cfg = cfg.clone();
    member_cfg.model = member;
    let leaf = member_run.root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    member_cfg.output.run_name = Some(format!("{}-{leaf}", cfg.run_name()));
    member_cfg.validate().map_err(|e| anyhow::anyhow!("the stack's {leaf} member: {e}"))?;
    Ok(member_cfg)
}

fn member_predictor(run: &RunDir) -> Result<TrainedModel> {
    TrainedModel::from_run(&run.root, &Device::Cpu).with_context(|| format!("loading the stack member {}", run.root.display()))
}

/// The neural weight per task with the best validation AUROC ([`fit_neural_weight`]).
fn fit_weights(mode: StackMode, p_neural: &[f64], p_trees: &[f64], labels: &[Vec<f32>]) -> Result<Vec<f64>> {
    let k = labels.first().map_or(0, Vec::len);
    (0..k)
        .map(|t| {
            let column = |p: &[f64]| p.iter().skip(t).step_by(k).copied().collect::<Vec<f64>>();
            let y: Vec<f64> = labels.iter().map(|row| row[t] as f64).collect();
            fit_neural_weight(mode, &column(p_neural), &column(p_trees), &y).map_err(|e| anyhow::anyhow!("fitting the stack's weight of task {t}: {e}"))
        })
        .collect()
}

/// The grid weight whose stack (combined as `mode` does) has the highest AUROC on
/// (`p_neural`, `p_trees`, `y`), one task's validation predictions; ties go to the weight
/// nearest 0.5.
pub fn fit_neural_weight(mode: StackMode, p_neural: &[f64], p_trees: &[f64], y: &[f64]) -> Result<f64, String> {
    let mut best: Option<(f64, f64)> = None;
    for w in weight_grid() {
        let p: Vec<f64> = p_neural.iter().zip(p_trees).map(|(&a, &b)| mode.combine(a, b, w)).collect();
        let score = auroc(&p, y).map_err(|e| e.to_string())?;
        let better = match best {
            None => true,
            Some((bw, bs)) => score > bs + 1e-12 || ((score - bs).abs() <= 1e-12 && (w - 0.5).abs() < (bw - 0.5).abs()),
        };
        if better {
            best = Some((w, score));
        }
    }
    Ok(best.expect("the grid is not empty").0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_weight_follows_the_member_that_ranks() {
        // The neural member ranks perfectly, the trees' logits are its negation: the stack is
        // (2w - 1) logit(neural), perfect for every w > 0.5, and of those ties 0.55 is nearest 0.5.
        let y = [0.0, 0.0, 1.0, 1.0];
        let neural = [0.1, 0.2, 0.8, 0.9];
        let trees = [0.9, 0.8, 0.2, 0.1];
        assert_eq!(fit_neural_weight(StackMode::Mix, &neural, &trees, &y).unwrap(), 0.55);
        assert_eq!(fit_neural_weight(StackMode::Mix, &trees, &neural, &y).unwrap(), 0.45);
        // Trees that rank one pair wrong, a neural member with small logits that ranks all:
        // the stack is perfect from w = 0.6 on (0.75 below), so 0.6.
        let trees = [0.1, 0.6, 0.5, 0.9];
        let neural = [0.45, 0.46, 0.54, 0.55];
        assert_eq!(fit_neural_weight(StackMode::Mix, &neural, &trees, &y).unwrap(), 0.6);
        // Both rank perfectly: every weight ties, and the tie goes to 0.5.
        assert_eq!(fit_neural_weight(StackMode::Mix, &neural, &neural, &y).unwrap(), 0.5);
    }

    #[test]
    fn a_residual_weight_of_zero_is_chosen_when_the_neural_residual_only_harms() {
        // Trees that rank perfectly and a neural residual that reverses them at full weight:
        // only weights small enough to keep the trees' order are best, and of those the
        // tie rule takes the one nearest 0.5, still small.
        let y = [0.0, 0.0, 1.0, 1.0];
        let trees = [0.3, 0.4, 0.6, 0.7];
        let neural = [0.99, 0.99, 0.01, 0.01];
        let w = fit_neural_weight(StackMode::Residual, &neural, &trees, &y).unwrap();
        let p: Vec<f64> = neural.iter().zip(&trees).map(|(&a, &b)| StackMode::Residual.combine(a, b, w)).collect();
        assert_eq!(auroc(&p, &y).unwrap(), 1.0, "w {w}");
        assert!(w < 0.1, "w {w}");
    }

    #[test]
    fn inner_parts_deal_the_training_split_out_once() {
        let train: Vec<usize> = (100..223).collect();
        let parts = inner_parts(&train, 5, 3);
        assert_eq!(parts.len(), 5);
        assert!(parts.iter().all(|p| p.len() == 24 || p.len() == 25), "{:?}", parts.iter().map(Vec::len).collect::<Vec<_>>());
        let mut all: Vec<usize> = parts.concat();
        all.sort();
        assert_eq!(all, train);
        assert_eq!(parts, inner_parts(&train, 5, 3), "the same seed, the same parts");
        assert_ne!(parts, inner_parts(&train, 5, 4), "another seed, other parts");
    }
}
