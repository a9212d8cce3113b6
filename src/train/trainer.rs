//! The training loop: seeded shuffling and dropout, Adam with clipping, early
//! stopping on validation AUROC, checkpoints every epoch, `--resume`.
//!
//! Reproducibility: epoch e's shuffle and dropout streams are derived from
//! (seed, e), so a run resumed from the checkpoint after epoch e draws exactly
//! the numbers an uninterrupted run draws, and ends with the same result.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};

use super::checkpoint::{load_checkpoint, save_checkpoint, save_checkpoint_with, RunDir, TrainerState};
use super::config::ExperimentConfig;
use super::lock::RunLock;
use super::epoch_record::{history_text, parse_history, EpochRecord};
use super::run_data::RunData;
use super::run_outcome::{scored, write_curves, write_outcome, RunSummary, SummaryExtras};
use super::observer::Interrupted;
use super::run_start::{check_can_start, check_resumable, nothing_to_resume, TrainOptions};
use super::inference::{predict, predict_at_label_times};
use super::logit_offsets::LogitOffsets;
use super::loss::bce_with_logits;
use super::obs_dropout::thin_observations;
use super::metrics::TaskMetrics;
use super::optim::Adam;
use super::predictions::Predictions;
use super::curves_drawer::CurveMarks;
use crate::data::{PreparedData, Sequence};
use crate::models::{ForwardCtx, Instance};
use crate::ode::SolveStats;
use crate::util::atomic::write_atomic;
use crate::util::mem::peak_rss_bytes;
use crate::util::rng::Rng;

/// Trains (or resumes) the neural model of `cfg` in `run` and returns its summary (`None`
/// when `stop_after` ended the call before training finished). Any kind: [`super::run::train`].
pub fn train_neural(cfg: &ExperimentConfig, data: &PreparedData, run: &RunDir, opts: TrainOptions) -> Result<Option<RunSummary>> {
    train_neural_on(cfg, data, run, opts, None)
}

/// [`train_neural`] with the model's logits added to `offsets` (a residual stack's
/// neural member): in the loss, and in every score, early stopping's included.
pub fn train_neural_on(cfg: &ExperimentConfig, data: &PreparedData, run: &RunDir, opts: TrainOptions, offsets: Option<LogitOffsets>) -> Result<Option<RunSummary>> {
    let resume = opts.resume;
    std::env::set_var("RAYON_NUM_THREADS", cfg.training.threads.to_string());
    let device = Device::Cpu;
    let mut rd = RunData::new(cfg, data)?;
    rd.logit_offsets = offsets;
    let inst = Instance::new(&cfg.model, &rd.card.dims, cfg.training.seed, &device)?;
    let mut adam = Adam::new(inst.named_vars(), &cfg.optimizer)?;
    if resume && !run.root.is_dir() {
        bail!(nothing_to_resume(run));
    }
    // Held until this function returns: no other run writes into the folder meanwhile.
    let lock = RunLock::acquire(&run.root)?;
    check_can_start(run, resume)?;
    let leftovers = lock.remove_leftovers()?;
    if !leftovers.is_empty() {
        eprintln!("removed leftovers of an interrupted run from {}: {}", run.root.display(), leftovers.join(", "));
    }
    let (mut state, mut history) = start_or_resume(cfg, run, resume, &rd, &inst, &mut adam, &device)?;

    let batches_per_epoch = batches_per_epoch(cfg, rd.train.len());
    let bar = progress_bar((cfg.training.epochs - state.epochs_done.min(cfg.training.epochs)) * batches_per_epoch);
    let mut best_weights: Option<HashMap<String, Tensor>> = None;
    let mut epochs_this_call = 0;
    while !state.finished && state.epochs_done < cfg.training.epochs {
        if opts.stop_after == Some(epochs_this_call) {
            bar.finish_and_clear();
            return Ok(None);
        }
        epochs_this_call += 1;
        let epoch = state.epochs_done;
        let Some(record) = run_epoch(cfg, &rd, &inst, &mut adam, epoch, &bar, run, opts)? else {
            bar.finish_and_clear();
            return Err(Interrupted { run: run.root.clone(), epochs_done: state.epochs_done }.into());
        };
        state.adam_step = adam.step;
        state.epochs_done += 1;
        // Each write checks first that the folder is still the one locked (not deleted or
        // replaced meanwhile), and a write that fails because it went away says so.
        if record.val_auroc > state.best_val_auroc {
            state.best_val_auroc = record.val_auroc;
            state.best_epoch = Some(epoch);
            state.epochs_since_best = 0;
            let snap = inst.snapshot()?;
            lock.guard(|| save_checkpoint(&run.best(), &snap, None, &state))?;
            best_weights = Some(snap);
        } else {
            state.epochs_since_best += 1;
        }
        state.finished = state.epochs_since_best >= cfg.training.patience || state.epochs_done == cfg.training.epochs;
        let line = epoch_line(cfg, &record, &state);
        history.push(record);
        // The history goes into the checkpoint's atomic swap; metrics.jsonl is a copy of it.
        let metrics = history_text(&history)?;
        let (weights, moments) = (inst.snapshot()?, adam.state_tensors()?);
        lock.guard(|| save_checkpoint_with(&run.last(), &weights, Some(&moments), &state, &[(METRICS_IN_CHECKPOINT, metrics.as_bytes())]))?;
        lock.guard(|| write_atomic(&run.metrics(), metrics.as_bytes()))?;
        let marks = CurveMarks { best_epoch: state.best_epoch, test_auroc: None };
        lock.guard(|| write_curves(cfg, run, &history, marks))?;
        if let Some(observer) = opts.observer {
            observer.epoch(history.last().expect("just pushed"), &line);
        }
        log_epoch(&bar, line);
    }
    bar.finish_and_clear();
    lock.guard(|| finish(cfg, run, &rd, &inst, &state, &history, best_weights, &device)).map(Some)
}

/// Name of the epoch history inside the `last/` checkpoint.
const METRICS_IN_CHECKPOINT: &str = "metrics.jsonl";

/// A fresh run's state, or the resumed one with its epoch history ([`check_can_start`]
/// has passed: `resume` means the folder holds a checkpoint).
fn start_or_resume(
    cfg: &ExperimentConfig,
    run: &RunDir,
    resume: bool,
    rd: &RunData,
    inst: &Instance,
    adam: &mut Adam,
    device: &Device,
) -> Result<(TrainerState, Vec<EpochRecord>)> {
    std::fs::create_dir_all(&run.root).with_context(|| format!("cannot create {}", run.root.display()))?;
    if !resume {
        write_atomic(&run.config(), cfg.to_yaml()?.as_bytes())?;
        run.write_card(&rd.card)?;
        return Ok((TrainerState::fresh(), Vec::new()));
    }
    check_resumable(cfg, run, rd)?;
    let ckpt = load_checkpoint(&run.last(), device)?;
    inst.load_weights(&ckpt.weights).with_context(|| format!("resuming {}", run.last().display()))?;
    let opt = ckpt.optimizer.context("the last checkpoint has no optimizer state")?;
    adam.load_state(&opt, ckpt.state.adam_step, &run.last())?;
    eprintln!("resuming {} after epoch {}", run.root.display(), ckpt.state.epochs_done);
    let history = match ckpt.extra.get(METRICS_IN_CHECKPOINT) {
        Some(bytes) => parse_history(&String::from_utf8_lossy(bytes), &run.last().join(METRICS_IN_CHECKPOINT), ckpt.state.epochs_done)?,
        // A checkpoint from an older version: the folder's copy is all there is.
        None => read_history(run, ckpt.state.epochs_done)?,
    };
    // Restores metrics.jsonl if a kill lost its last line after the checkpoint swap.
    write_atomic(&run.metrics(), history_text(&history)?.as_bytes())?;
    Ok((ckpt.state, history))
}


fn batches_per_epoch(cfg: &ExperimentConfig, n_train: usize) -> usize {
    let full = n_train.div_ceil(cfg.training.batch_size);
    cfg.training.max_batches_per_epoch.map_or(full, |m| m.min(full))
}

/// What one pass over the training batches did.
#[derive(Debug, Clone, Default)]
pub struct PassStats {
    /// Sum over samples of the training loss.
    pub loss_sum: f64,
    pub samples: usize,
    pub solver: SolveStats,
    pub seconds: f64,
    /// `on_batch` broke the pass off before its last batch.
    pub stopped: bool,
}

/// One epoch of optimisation over `rd.train`, shuffled by (seed, epoch).
/// `on_batch` sees the running mean loss after each batch; `Break` ends the pass there.
pub fn train_pass(
    cfg: &ExperimentConfig,
    rd: &RunData,
    inst: &Instance,
    adam: &mut Adam,
    epoch: usize,
    nonfinite_dir: Option<&RunDir>,
    mut on_batch: impl FnMut(f64) -> ControlFlow<()>,
) -> Result<PassStats> {
    let start = Instant::now();
    let seed = cfg.training.seed;
    let device = Device::Cpu;
    let mut order = rd.train.clone();
    Rng::derive(seed, &format!("shuffle-{epoch}")).shuffle(&mut order);
    let mut dropout_rng = Rng::derive(seed, &format!("dropout-{epoch}"));
    let mut thinning_rng = Rng::derive(seed, &format!("obs-dropout-{epoch}"));
    adam.set_lr(cfg.optimizer.schedule.lr_at(cfg.optimizer.lr, epoch, cfg.training.epochs));
    let mut pass = PassStats::default();
    let n_batches = batches_per_epoch(cfg, order.len());
    for (b, idx) in order.chunks(cfg.training.batch_size).take(n_batches).enumerate() {
        let p = cfg.training.obs_dropout;
        let thinned: Vec<Sequence>;
        let seqs = if p > 0.0 {
            thinned = rd.seqs(idx).into_iter().map(|s| thin_observations(s, p, &mut thinning_rng)).collect();
            thinned.iter().collect()
        } else {
            rd.seqs(idx)
        };
        let batch = rd.batch(inst.model.as_ref(), &seqs, idx, &device)?;
        let mut ctx = ForwardCtx { train: true, rng: &mut dropout_rng, epoch };
        let out = inst.model.forward(&batch, &mut ctx)?;
        pass.solver += out.stats;
        let logits = match &rd.logit_offsets {
            Some(offsets) => out.logits.broadcast_add(&offsets.batch(idx, &device)?.to_dtype(out.logits.dtype())?)?,
            None => out.logits,
        };
        let mut loss = bce_with_logits(&logits, &batch.labels)?;
        if let Some(aux) = &out.aux_loss {
            loss = (loss + aux)?;
        }
        let value = loss.to_scalar::<f32>()? as f64;
        if !value.is_finite() {
            return Err(nonfinite_loss(inst, nonfinite_dir, value, epoch, b));
        }
        let grads = loss.backward()?;
        adam.apply(&grads).with_context(|| format!("epoch {epoch}, batch {b}"))?;
        pass.loss_sum += value * idx.len() as f64;
        pass.samples += idx.len();
        if on_batch(pass.loss_sum / pass.samples as f64).is_break() {
            pass.stopped = true;
            break;
        }
    }
    pass.seconds = start.elapsed().as_secs_f64();
    Ok(pass)
}

/// Saves the weights before the failing batch (when a run folder is given) and
/// returns the error that says where they are and what to change.
fn nonfinite_loss(inst: &Instance, run: Option<&RunDir>, value: f64, epoch: usize, batch: usize) -> anyhow::Error {
    let mut msg = format!("the training loss became {value} in epoch {epoch}, batch {batch}");
    if let Some(run) = run {
        let dir = run.root.join("nonfinite");
        match inst.snapshot().map_err(anyhow::Error::from).and_then(|w| save_checkpoint(&dir, &w, None, &TrainerState::fresh())) {
            Ok(()) => {
                msg.push_str(&format!(": the weights before this batch are saved in {}", dir.display()));
                if run.has_checkpoint() {
                    msg.push_str(&format!(", the last good epoch in {}", run.last().display()));
                }
            }
            Err(e) => msg.push_str(&format!(" (and saving the weights failed: {e:#})")),
        }
    }
    anyhow::anyhow!("{msg}; lower optimizer.lr or set optimizer.grad_clip")
}

#[allow(clippy::too_many_arguments)]
fn run_epoch(
    cfg: &ExperimentConfig,
    rd: &RunData,
    inst: &Instance,
    adam: &mut Adam,
    epoch: usize,
    bar: &ProgressBar,
    run: &RunDir,
    opts: TrainOptions,
) -> Result<Option<EpochRecord>> {
    let start = Instant::now();
    let pass = train_pass(cfg, rd, inst, adam, epoch, Some(run), |loss| {
        bar.set_message(format!("epoch {}/{} loss {loss:.4}", epoch + 1, cfg.training.epochs));
        bar.inc(1);
        if let Some(observer) = opts.observer {
            observer.batch(bar.position() as usize, bar.length().unwrap_or(0) as usize, epoch, loss);
        }
        if opts.stop_requested() { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    })?;
    if pass.stopped {
        return Ok(None);
    }
    let (val_metrics, val_loss) = score(cfg, rd, inst, &rd.val, &Device::Cpu)?;
    Ok(Some(EpochRecord {
        epoch,
        train_loss: pass.loss_sum / pass.samples.max(1) as f64,
        val_loss,
        val_auroc: val_metrics.mean_auroc,
        val_auprc: val_metrics.mean_auprc,
        seconds: start.elapsed().as_secs_f64(),
        train_samples_per_sec: pass.samples as f64 / pass.seconds.max(1e-9),
        peak_rss_mib: peak_rss_bytes().unwrap_or(0) as f64 / (1024.0 * 1024.0),
        solver: pass.solver,
    }))
}

/// Metrics and mean BCE of the model on an index set.
pub fn score(cfg: &ExperimentConfig, rd: &RunData, inst: &Instance, idx: &[usize], device: &Device) -> Result<(TaskMetrics, f64)> {
    score_with_predictions(cfg, rd, inst, idx, device).map(|(m, loss, _)| (m, loss))
}

/// [`score`] and the predictions it scored ((N, K) probabilities and labels).
fn score_with_predictions(
    cfg: &ExperimentConfig,
    rd: &RunData,
    inst: &Instance,
    idx: &[usize],
    device: &Device,
) -> Result<(TaskMetrics, f64, Predictions)> {
    let k = rd.card.dims.tasks;
    if let Some(times) = rd.label_times(idx) {
        let res = cfg.data.resolution_minutes;
        let probs = predict_at_label_times(inst.model.as_ref(), &rd.seqs(idx), &times, k, &rd.view, res, cfg.training.eval_batch_size, device)?;
        return scored(cfg, rd, idx, probs);
    }
    let mut probs = predict(inst.model.as_ref(), &rd.seqs(idx), k, &rd.view, cfg.training.eval_batch_size, device)?;
    if let Some(offsets) = &rd.logit_offsets {
        probs = offsets.shift_probabilities(idx, &probs)?;
    }
    scored(cfg, rd, idx, probs)
}

pub(super) fn progress_bar(total: usize) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} batches, {elapsed} elapsed, {eta} left")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

/// Prints a per-epoch line above the progress bar, or as a plain line on stderr when
/// stderr is not a terminal (nohup, batch schedulers, `scripts/reproduce.sh` logs), where
/// the bar is hidden and would swallow it.
fn log_epoch(bar: &ProgressBar, line: String) {
    if std::io::stderr().is_terminal() {
        bar.println(line);
    } else {
        eprintln!("{line}");
    }
}

/// One line per epoch. Epochs are numbered as in `metrics.jsonl` and `summary.json`
/// (0-based); `done/total` counts the epochs run.
fn epoch_line(cfg: &ExperimentConfig, r: &EpochRecord, s: &TrainerState) -> String {
    format!(
        "epoch {:>3} ({}/{}) train loss {:.4}  val loss {:.4}  val AUROC {:.4}  AUPRC {:.4}  (best {:.4} @ {})  {:.1}s  {:.0} samples/s",
        r.epoch,
        r.epoch + 1,
        cfg.training.epochs,
        r.train_loss,
        r.val_loss,
        r.val_auroc,
        r.val_auprc,
        s.best_val_auroc,
        s.best_epoch.unwrap_or(0),
        r.seconds,
        r.train_samples_per_sec
    )
}

fn read_history(run: &RunDir, epochs_done: usize) -> Result<Vec<EpochRecord>> {
    let Ok(text) = std::fs::read_to_string(run.metrics()) else {
        return Ok(Vec::new());
    };
    parse_history(&text, &run.metrics(), epochs_done)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    cfg: &ExperimentConfig,
    run: &RunDir,
    rd: &RunData,
    inst: &Instance,
    state: &TrainerState,
    history: &[EpochRecord],
    best_weights: Option<HashMap<String, Tensor>>,
    device: &Device,
) -> Result<RunSummary> {
    let best = match best_weights {
        Some(w) => w,
        None => load_checkpoint(&run.best(), device)?.weights,
    };
    inst.load_weights(&best)?;
    let (test, _, predictions) = score_with_predictions(cfg, rd, inst, &rd.test, device)?;
    write_outcome(cfg, run, state, history, test, &predictions, SummaryExtras::default())
}

