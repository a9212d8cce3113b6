//! Running a search ([`super::plan::Plan`]), whole or one trial at a time (a Slurm array
//! task), resumably.
//!
//! A trial trains as `odegrud train` would, on each of its folds, in
//! `<out>/runs/trial-KKKK/<run name>/`; its score on a fold is that run's best
//! validation AUROC (the inner validation split of the training fold, the score early
//! stopping uses). The test fold is never read for selection.

use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::plan::Plan;
use super::record::{Status, UnitResult};
use super::space::override_strings;
use crate::data::PreparedData;
use crate::train::checkpoint::RunDir;
use crate::train::lock::ensure_not_locked;
use crate::train::run::train;
use crate::train::run_start::TrainOptions;

/// Which part of the search a call runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Every rung, every trial.
    All,
    /// One trial's runs of one rung (a Slurm array task); nothing if it was not promoted.
    Trial { trial: usize, rung: usize },
    /// No training: rebuild the trials file, the summary and the tuned config.
    Summarize,
}

/// Runs `mode` of the search on `data` (loaded for [`Plan::data_config`]).
pub fn run(plan: &Plan, data: &PreparedData, mode: Mode) -> Result<()> {
    let out = &plan.spec.out;
    if let Some(f) = plan.spec.folds.iter().find(|&&f| f >= data.folds.len()) {
        bail!("--folds names fold {f}, but the prepared data has {} fold(s): a fold must be {}", data.folds.len(), one_of(data.folds.len()));
    }
    // Before anything is written: a wrong --trial or --rung leaves no search folder behind.
    if let Mode::Trial { trial, rung } = mode {
        if trial >= plan.spec.trials {
            bail!("--trial {trial}: the search has {} trial(s) (--trials {}): the trial must be {}", plan.spec.trials, plan.spec.trials, one_of(plan.spec.trials));
        }
        if rung >= plan.schedule.rungs() {
            bail!("--rung {rung}: the search has {} rung(s): the rung must be {}", plan.schedule.rungs(), one_of(plan.schedule.rungs()));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    plan.record()?.write_or_check(out)?;
    match mode {
        Mode::All => {
            for rung in 0..plan.schedule.rungs() {
                let members = members_or_missing(plan, rung)?;
                eprintln!("tune: rung {rung}: {} trials on folds {:?}", members.len(), plan.folds_at(rung));
                for t in members {
                    run_trial_rung(plan, data, t, rung)?;
                }
            }
        }
        Mode::Trial { trial, rung } => {
            if members_or_missing(plan, rung)?.contains(&trial) {
                run_trial_rung(plan, data, trial, rung)?;
            } else {
                eprintln!("tune: trial {trial} was not promoted to rung {rung}: nothing to train");
            }
        }
        Mode::Summarize => {}
    }
    super::summary::write_all(plan)
}

/// The numbers 0 to n - 1 in words a user reads as meant ("0", "0 or 1", "0 to 4"),
/// not Rust's end-exclusive `0..n`.
fn one_of(n: usize) -> String {
    match n {
        0 => "one of none (there are none)".into(),
        1 => "0".into(),
        2 => "0 or 1".into(),
        n => format!("0 to {} (inclusive)", n - 1),
    }
}

/// The trials of `rung`, or an error naming the runs of earlier rungs still missing.
fn members_or_missing(plan: &Plan, rung: usize) -> Result<Vec<usize>> {
    let mut missing = Vec::new();
    match plan.members_at(rung, &mut missing)? {
        Some(m) => Ok(m),
        None => {
            let list: Vec<String> = missing.iter().take(10).map(|(t, f)| format!("trial {t} fold {f}")).collect();
            bail!(
                "rung {rung} needs every run of rung {} first; missing: {}{}: run them (--trial K --rung {}) and try again",
                rung - 1,
                list.join(", "),
                if missing.len() > 10 { format!(" and {} more", missing.len() - 10) } else { String::new() },
                rung - 1
            )
        }
    }
}

/// Trains trial `t` on the folds of `rung` it has no result for.
fn run_trial_rung(plan: &Plan, data: &PreparedData, t: usize, rung: usize) -> Result<()> {
    for &fold in plan.folds_at(rung) {
        if let Some(done) = UnitResult::read(&plan.spec.out, t, fold)? {
            eprintln!("tune: trial {t} fold {fold}: finished before ({}), skipped", describe(&done));
            continue;
        }
        let values = override_strings(&plan.trials[t].values).join(" ");
        eprintln!("tune: trial {t}/{} fold {fold} (rung {rung}): {values}", plan.spec.trials);
        let result = run_unit(plan, data, t, fold)?;
        result.write(&plan.spec.out)?;
        eprintln!("tune: trial {t} fold {fold}: {}", describe(&result));
        super::summary::write_trials_file(plan)?;
    }
    Ok(())
}

/// Trains (or continues, when a killed run left a checkpoint) one run; a training
/// error is the trial's result, not the search's.
fn run_unit(plan: &Plan, data: &PreparedData, t: usize, fold: usize) -> Result<UnitResult> {
    let cfg = plan.unit_config(t, fold);
    let run = RunDir::new(cfg.output.dir.join(cfg.run_name()));
    // Another process on this run (a duplicated array task) is the search's error.
    ensure_not_locked(&run.root, "train it as part of this search")?;
    let resume = run.has_checkpoint();
    let before = if resume { recorded_epoch_seconds(&run.metrics()) } else { 0.0 };
    let opts = TrainOptions { resume, ..TrainOptions::default() };
    let start = Instant::now();
    let outcome = train(&cfg, data, &run, opts);
    let mut result = UnitResult {
        trial: t,
        fold,
        seed: cfg.training.seed,
        overrides: plan.trials[t].values.clone(),
        status: Status::Ok,
        val_auroc: None,
        best_epoch: None,
        epochs_run: None,
        wall_seconds: before + start.elapsed().as_secs_f64(),
        resumed_after_seconds: resume.then_some(before),
        run: run.root.clone(),
        error: None,
    };
    match outcome {
        // Only the validation score is taken from the summary.
        Ok(Some(summary)) => {
            result.val_auroc = Some(summary.best_val_auroc);
            result.best_epoch = summary.best_epoch;
            result.epochs_run = Some(summary.epochs_run);
        }
        Ok(None) => bail!("training {} returned before it finished", run.root.display()),
        Err(e) => {
            result.status = Status::Failed;
            result.error = Some(format!("{e:#}"));
        }
    }
    Ok(result)
}

/// The sum of the `seconds` of the epochs a run's `metrics.jsonl` holds (0 without one):
/// the time a killed run had spent, which its resumed run's clock does not see.
fn recorded_epoch_seconds(metrics: &std::path::Path) -> f64 {
    let Ok(text) = std::fs::read_to_string(metrics) else { return 0.0 };
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("seconds").and_then(|s| s.as_f64()))
        .sum()
}

fn describe(r: &UnitResult) -> String {
    match (r.status, r.val_auroc) {
        (Status::Ok, Some(v)) => format!("val AUROC {v:.4}, {:.1} s", r.wall_seconds),
        _ => format!("failed: {}", r.error.as_deref().unwrap_or("no score")),
    }
}
