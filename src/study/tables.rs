//! The study tables, rebuilt from committed run records alone: per problem, one row per
//! entry (test AUROC/AUPRC mean ± sample std over every (fold, seed) run, epochs run,
//! the epoch-cap flag, pooled out-of-fold AUROC with its bootstrap interval, the commits
//! and commands that made the runs) and the paired comparison of each entry against
//! GRU-D on the same (fold, seed) test sets, with Holm-adjusted p-values over the table
//! and a plain reading of each; and the resolution ablation, each `<model>_res<N>min`
//! entry paired against the same model at 60 minutes. Rows follow the paper's Table 1,
//! with the published AUROC beside ours. Deterministic: the bootstraps are seeded, so
//! the same records always give the same text (the staleness test relies on it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::record::RunRecord;
use crate::plots::forest::{forest_svg, ForestRow};
use crate::plots::paired::paired_svg;
use crate::stats::delong;
use crate::stats::paired_bootstrap::{auroc_interval, paired_bootstrap, PairedUnit};
pub use crate::stats::paired_row::{holm, PairedRow, ALPHA};
use crate::train::report::{mean_std, published};
use crate::util::atomic::write_atomic;

/// The entry every other entry is compared with.
pub const BASELINE: &str = "grud";
/// The tabular baseline (issue 24): where a problem has it, every other main entry is
/// also paired against it.
pub const TABULAR: &str = "gbdt";
/// Bootstrap resamples of the paired comparison and of the pooled interval.
pub const RESAMPLES: usize = 1000;
/// Seed of every bootstrap in the tables.
pub const BOOTSTRAP_SEED: u64 = 11;

/// Row order: the baseline, the paper's Table 1 (the GRU baselines, the ODE-RNN and
/// Latent ODE family, the paper's two models), then the control, the tree model and the
/// stacks; a tuned or pooled-readout row after its plain one; any other entry after these, a resolution
/// entry after its model.
const ORDER: [&str; 17] = [
    "grud",
    "grud_tuned",
    "grud_pooled",
    "gru_mean",
    "gru_forward",
    "gru_simple",
    "ode_rnn",
    "latent_ode_rnn",
    "latent_ode_ode",
    "latent_ode_poisson",
    "ode_grud",
    "ext_ode_grud",
    "ode_grud_control",
    "gbdt",
    "gbdt_tuned",
    "stack_grud",
    "residual_grud",
];

/// `<model>_res<minutes>min` -> (model, minutes).
pub fn resolution_entry(entry: &str) -> Option<(&str, u32)> {
    let (model, rest) = entry.rsplit_once("_res")?;
    let minutes = rest.strip_suffix("min")?.parse().ok()?;
    Some((model, minutes))
}

/// The sort key of an entry (see [`ORDER`]): a model, then its resolution entries from
/// the coarsest to the finest.
fn order_key(entry: &str) -> (usize, std::cmp::Reverse<u32>, String) {
    let (model, minutes) = resolution_entry(entry).unwrap_or((entry, u32::MAX));
    let rank = ORDER.iter().position(|e| *e == model).unwrap_or(ORDER.len());
    (rank, std::cmp::Reverse(minutes), entry.to_string())
}

/// Pooled out-of-fold AUROC: each record scored by the fold model that held it out,
/// its probability averaged over the seeds that scored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pooled {
    pub auroc: f64,
    pub lo: f64,
    pub hi: f64,
    pub records: usize,
}

/// One entry's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    pub entry: String,
    pub model: String,
    pub folds: Vec<usize>,
    pub seeds: Vec<u64>,
    /// Test AUROC (mean over tasks) of each run, in (fold, seed) order.
    pub auroc: Vec<f64>,
    pub auroc_mean: f64,
    pub auroc_std: f64,
    pub auprc_mean: f64,
    pub auprc_std: f64,
    /// Per task: (name, AUROC mean, AUROC std) over runs.
    pub tasks: Vec<(String, f64, f64)>,
    pub epochs_run: Vec<usize>,
    /// The largest `training.epochs` of the runs.
    pub epoch_cap: usize,
    /// Runs that stopped at their cap.
    pub cap_hits: usize,
    /// More than a third of the runs hit the cap: the row may be under-trained.
    pub cap_flag: bool,
    pub pooled: Pooled,
    /// The published AUROC(s) of this entry, as text ("" when none is published).
    #[serde(default)]
    pub published: String,
    /// Distinct git commits (with "-dirty" where the tree was) that trained the runs.
    pub commits: Vec<String>,
    /// Distinct command lines that trained the runs.
    pub commands: Vec<String>,
}

fn apply_holm(rows: &mut [PairedRow]) {
    let adjusted = holm(&rows.iter().map(|r| r.p_value).collect::<Vec<_>>());
    rows.iter_mut().zip(adjusted).for_each(|(r, p)| r.p_holm = p);
}

/// The tables of one problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyTables {
    pub problem: String,
    pub rows: Vec<StudyRow>,
    /// Every entry but the baseline and the resolution entries, against the baseline.
    pub paired: Vec<PairedRow>,
    /// Each resolution entry against its model at 60 minutes.
    #[serde(default)]
    pub resolution: Vec<PairedRow>,
    /// Every main entry but the tree model against it ([`TABULAR`]; empty without it).
    #[serde(default)]
    pub against_trees: Vec<PairedRow>,
}

fn distinct<T: Ord + Clone>(xs: impl Iterator<Item = T>) -> Vec<T> {
    let mut v: Vec<T> = xs.collect();
    v.sort();
    v.dedup();
    v
}

/// Pooled out-of-fold predictions of `runs`: record id -> (labels K, mean probabilities K).
fn pooled_predictions(runs: &[&RunRecord]) -> Result<BTreeMap<u32, (Vec<f64>, Vec<f64>)>> {
    let mut sums: BTreeMap<u32, (Vec<f64>, Vec<f64>, usize)> = BTreeMap::new();
    for r in runs {
        let p = &r.predictions;
        let k = p.tasks.len();
        for (i, &id) in p.record_ids.iter().enumerate() {
            let labels = p.labels[i * k..(i + 1) * k].to_vec();
            let slot = sums.entry(id).or_insert_with(|| (labels.clone(), vec![0.0; k], 0));
            if slot.0 != labels {
                bail!("record {id} has different labels in two runs of {} ({})", r.entry, r.summary.run);
            }
            for (s, v) in slot.1.iter_mut().zip(&p.probs[i * k..(i + 1) * k]) {
                *s += v;
            }
            slot.2 += 1;
        }
    }
    Ok(sums.into_iter().map(|(id, (y, s, n))| (id, (y, s.iter().map(|v| v / n as f64).collect()))).collect())
}

/// Flattens pooled predictions into (labels, probabilities), record-id order.
fn flatten(pooled: &BTreeMap<u32, (Vec<f64>, Vec<f64>)>) -> (Vec<f64>, Vec<f64>) {
    pooled.values().fold((vec![], vec![]), |(mut y, mut p), (ly, lp)| {
        y.extend(ly);
        p.extend(lp);
        (y, p)
    })
}

/// The published AUROCs of `entry` on `problem` as one cell.
fn published_text(problem: &str, entry: &str) -> String {
    let cell = |p: &crate::train::report::Published| match p.std {
        Some(s) => format!("{:.4} ± {s:.3} ({})", p.auroc, p.source),
        None => format!("{:.4} ({})", p.auroc, p.source),
    };
    published(problem, entry).iter().map(cell).collect::<Vec<_>>().join("; ")
}

fn row(problem: &str, entry: &str, runs: &[&RunRecord]) -> Result<StudyRow> {
    let auroc: Vec<f64> = runs.iter().map(|r| r.summary.test.mean_auroc).collect();
    let auprc: Vec<f64> = runs.iter().map(|r| r.summary.test.mean_auprc).collect();
    let (auroc_mean, auroc_std) = mean_std(&auroc);
    let (auprc_mean, auprc_std) = mean_std(&auprc);
    let task_names: Vec<String> = runs[0].summary.test.tasks.iter().map(|t| t.0.clone()).collect();
    let tasks = task_names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let (m, s) = mean_std(&runs.iter().map(|r| r.summary.test.tasks[i].1.auroc).collect::<Vec<_>>());
            (n.clone(), m, s)
        })
        .collect();
    let cap_hits = runs.iter().filter(|r| r.hit_epoch_cap()).count();
    let pooled = pooled_predictions(runs)?;
    let (labels, probs) = flatten(&pooled);
    let (p_auc, lo, hi) = auroc_interval(&labels, &probs, task_names.len(), RESAMPLES, BOOTSTRAP_SEED)
        .with_context(|| format!("pooled out-of-fold AUROC of {entry}"))?;
    let provenance = |f: fn(&crate::train::provenance::Provenance) -> String| {
        distinct(runs.iter().map(|r| r.summary.provenance.as_ref().map_or("not recorded".to_string(), f)))
    };
    Ok(StudyRow {
        entry: entry.into(),
        model: runs[0].summary.model.clone(),
        folds: runs.iter().map(|r| r.summary.fold).collect(),
        seeds: runs.iter().map(|r| r.summary.seed).collect(),
        auroc,
        auroc_mean,
        auroc_std,
        auprc_mean,
        auprc_std,
        tasks,
        epochs_run: runs.iter().map(|r| r.summary.epochs_run).collect(),
        epoch_cap: runs.iter().map(|r| r.epoch_cap).max().unwrap_or(0),
        cap_hits,
        cap_flag: 3 * cap_hits > runs.len(),
        pooled: Pooled { auroc: p_auc, lo, hi, records: pooled.len() },
        published: published_text(problem, entry),
        commits: provenance(|p| p.git_commit.clone()),
        commands: provenance(|p| p.command.clone()),
    })
}

/// Predictions of a run sorted by record id: (ids, labels N x K, probs N x K).
fn sorted_predictions(r: &RunRecord) -> (Vec<u32>, Vec<f64>, Vec<f64>) {
    let p = &r.predictions;
    let k = p.tasks.len();
    let mut order: Vec<usize> = (0..p.record_ids.len()).collect();
    order.sort_by_key(|&i| p.record_ids[i]);
    let pick = |v: &[f64]| order.iter().flat_map(|&i| v[i * k..(i + 1) * k].to_vec()).collect();
    (order.iter().map(|&i| p.record_ids[i]).collect(), pick(&p.labels), pick(&p.probs))
}

/// `entry`'s runs against `baseline`'s on the (fold, seed) test sets both have; the
/// pooled DeLong test uses those same runs of each, so neither side averages over seeds
/// the other lacks. `None` when they share no test set.
fn paired_row(entry: &str, runs: &[&RunRecord], baseline: &str, base: &[&RunRecord]) -> Result<Option<PairedRow>> {
    let same_set = |a: &RunRecord, b: &RunRecord| a.summary.fold == b.summary.fold && a.summary.seed == b.summary.seed;
    let runs: Vec<&RunRecord> = runs.iter().copied().filter(|r| base.iter().any(|b| same_set(r, b))).collect();
    let base: Vec<&RunRecord> = base.iter().copied().filter(|b| runs.iter().any(|r| same_set(r, b))).collect();
    let mut units = Vec::new();
    for r in &runs {
        let Some(b) = base.iter().find(|b| same_set(r, b)) else { continue };
        let (ids, labels, a) = sorted_predictions(r);
        let (bids, blabels, bp) = sorted_predictions(b);
        if ids != bids || labels != blabels {
            bail!("{} and {} scored different test records: they were not trained on the same split", r.summary.run, b.summary.run);
        }
        units.push(PairedUnit { fold: r.summary.fold, labels, a, b: bp, tasks: r.predictions.tasks.len() });
    }
    if units.is_empty() {
        return Ok(None);
    }
    let boot = paired_bootstrap(&units, RESAMPLES, BOOTSTRAP_SEED).with_context(|| format!("paired bootstrap of {entry} against {baseline}"))?;
    let delong = if units[0].tasks == 1 {
        let (pa, pb) = (pooled_predictions(&runs)?, pooled_predictions(&base)?);
        let common: Vec<u32> = pa.keys().filter(|id| pb.contains_key(id)).copied().collect();
        let y: Vec<f64> = common.iter().map(|id| pa[id].0[0]).collect();
        let a: Vec<f64> = common.iter().map(|id| pa[id].1[0]).collect();
        let b: Vec<f64> = common.iter().map(|id| pb[id].1[0]).collect();
        let d = delong::paired(&a, &b, &y)?;
        Some((d.difference, d.lo, d.hi, d.p_value))
    } else {
        None
    };
    Ok(Some(PairedRow {
        entry: entry.into(),
        baseline: baseline.into(),
        pairs: units.len(),
        difference: boot.difference,
        lo: boot.lo,
        hi: boot.hi,
        p_value: boot.p_value,
        p_holm: boot.p_value,
        delong,
    }))
}

/// The tables of every problem in `records` (sorted by problem; rows in [`ORDER`]).
pub fn build(records: &[RunRecord]) -> Result<Vec<StudyTables>> {
    let mut out = Vec::new();
    for problem in distinct(records.iter().map(|r| r.summary.problem.clone())) {
        let of_problem: Vec<&RunRecord> = records.iter().filter(|r| r.summary.problem == problem).collect();
        let mut entries = distinct(of_problem.iter().map(|r| r.entry.clone()));
        entries.sort_by_key(|e| order_key(e));
        let runs_of = |e: &str| of_problem.iter().copied().filter(|r| r.entry == e).collect::<Vec<_>>();
        let rows = entries.iter().map(|e| row(&problem, e, &runs_of(e))).collect::<Result<Vec<_>>>()?;
        let base = runs_of(BASELINE);
        let trees = runs_of(TABULAR);
        let (mut paired, mut resolution, mut against_trees) = (Vec::new(), Vec::new(), Vec::new());
        for e in entries.iter().filter(|e| *e != BASELINE) {
            match resolution_entry(e) {
                Some((model, _)) => resolution.extend(paired_row(e, &runs_of(e), model, &runs_of(model))?),
                None => paired.extend(paired_row(e, &runs_of(e), BASELINE, &base)?),
            }
        }
        if !trees.is_empty() {
            for e in entries.iter().filter(|e| *e != TABULAR && resolution_entry(e).is_none()) {
                against_trees.extend(paired_row(e, &runs_of(e), TABULAR, &trees)?);
            }
        }
        apply_holm(&mut paired);
        apply_holm(&mut resolution);
        apply_holm(&mut against_trees);
        out.push(StudyTables { problem, rows, paired, resolution, against_trees });
    }
    Ok(out)
}

fn short(commit: &str) -> String {
    let dirty = commit.ends_with("-dirty");
    let hex = commit.trim_end_matches("-dirty");
    format!("{}{}", &hex[..hex.len().min(10)], if dirty { "-dirty" } else { "" })
}

/// The Markdown of one problem's tables.
pub fn markdown(t: &StudyTables) -> String {
    let mut out = format!("# Study, {}: every row rebuilt from the committed run records (results/runs/{}/)\n\n", t.problem, t.problem);
    out.push_str("Written by `odegrud study-tables` from the committed run records alone (no retraining); do not edit.\n");
    out.push_str("Test AUROC and AUPRC: mean ± sample std over every (fold, seed) run. Pooled OOF: each record scored by the fold\n");
    out.push_str(&format!("model that held it out, probabilities averaged over seeds, 95% bootstrap interval ({RESAMPLES} stratified resamples).\n"));
    out.push_str("Cap: runs that stopped at the epoch cap; ⚠ where more than a third did (the row may be under-trained).\n\n");
    out.push_str("| model | runs | folds × seeds | AUROC | AUPRC | pooled OOF AUROC [95%] | published AUROC | epochs run (mean, min–max) | cap hit | commit |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &t.rows {
        let mean_epochs = r.epochs_run.iter().sum::<usize>() as f64 / r.epochs_run.len() as f64;
        out.push_str(&format!(
            "| {} | {} | {} × {} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.4} [{:.4}, {:.4}] ({} records) | {} | {:.1} ({}–{}) | {}/{} of {}{} | {} |\n",
            r.entry,
            r.auroc.len(),
            distinct(r.folds.iter()).len(),
            distinct(r.seeds.iter()).len(),
            r.auroc_mean,
            r.auroc_std,
            r.auprc_mean,
            r.auprc_std,
            r.pooled.auroc,
            r.pooled.lo,
            r.pooled.hi,
            r.pooled.records,
            if r.published.is_empty() { "—" } else { &r.published },
            mean_epochs,
            r.epochs_run.iter().min().unwrap_or(&0),
            r.epochs_run.iter().max().unwrap_or(&0),
            r.cap_hits,
            r.auroc.len(),
            r.epoch_cap,
            if r.cap_flag { " ⚠" } else { "" },
            r.commits.iter().map(|c| short(c)).collect::<Vec<_>>().join(", "),
        ));
    }
    if t.rows.iter().any(|r| r.tasks.len() > 1) {
        let names: Vec<&str> = t.rows[0].tasks.iter().map(|x| x.0.as_str()).collect();
        out.push_str(&format!("\nPer task (test AUROC, mean ± std over runs):\n\n| model | {} |\n|---|{}\n", names.join(" | "), "---|".repeat(names.len())));
        for r in &t.rows {
            let cells: Vec<String> = r.tasks.iter().map(|(_, m, s)| format!("{m:.4} ± {s:.4}")).collect();
            out.push_str(&format!("| {} | {} |\n", r.entry, cells.join(" | ")));
        }
    }
    out.push_str(&format!("\n## Paired against {BASELINE} on the same (fold, seed) test sets\n\n"));
    out.push_str(&format!(
        "Difference: mean over pairs of AUROC(model) − AUROC({BASELINE}); interval and p from a paired bootstrap over test records\n\
         within each fold ({RESAMPLES} resamples, the same for both models and every seed of a fold). Holm: the bootstrap p adjusted\n\
         over every comparison of this table (Holm's step-down); the reading counts a difference only where it is below {ALPHA}.\n\
         DeLong: the paired test on the pooled out-of-fold predictions (single-task problems). Why these tests: docs/study.md.\n\n"
    ));
    paired_markdown(&mut out, &t.paired);
    if !t.against_trees.is_empty() {
        out.push_str(&format!("\n## Paired against {TABULAR} (gradient-boosted trees on summary features) on the same (fold, seed) test sets\n\n"));
        out.push_str(&format!(
            "As above with the tree model as the baseline (issue 24: does a sequence model beat the tabular baseline?); Holm over\n\
             this table.\n\n"
        ));
        paired_markdown(&mut out, &t.against_trees);
    }
    if !t.resolution.is_empty() {
        out.push_str("\n## Resolution ablation: each model against itself at 60 minutes\n\n");
        out.push_str(
            "`<model>_res<N>min`: the model trained on data quantised to N minutes instead of 60, paired with the same model's\n\
             60-minute runs on the (fold, seed) test sets both have (the ablation runs fewer seeds); Holm over this table.\n\n",
        );
        paired_markdown(&mut out, &t.resolution);
    }
    out.push_str("\n## Commands that trained the runs, row by row\n\n");
    for r in &t.rows {
        for c in &r.commands {
            out.push_str(&format!("- {}: `{c}`\n", r.entry));
        }
    }
    out
}

/// The rows of a paired table.
fn paired_markdown(out: &mut String, rows: &[PairedRow]) {
    out.push_str("| model | against | pairs | mean difference | 95% interval | p (paired bootstrap) | p (Holm) | reading | pooled OOF difference (DeLong) [95%] | p (DeLong) |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for p in rows {
        let delong = p.delong.map_or(("—".to_string(), "—".to_string()), |(d, lo, hi, pv)| (format!("{d:+.4} [{lo:+.4}, {hi:+.4}]"), format!("{pv:.4}")));
        out.push_str(&format!(
            "| {} | {} | {} | {:+.4} | [{:+.4}, {:+.4}] | {:.4} | {:.4} | {} | {} | {} |\n",
            p.entry,
            p.baseline,
            p.pairs,
            p.difference,
            p.lo,
            p.hi,
            p.p_value,
            p.p_holm,
            p.reading(),
            delong.0,
            delong.1
        ));
    }
}

/// The files of one problem's tables under `out`: (`<problem>.md`, `<problem>.json`).
pub fn table_paths(out: &Path, problem: &str) -> (PathBuf, PathBuf) {
    (out.join(format!("{problem}.md")), out.join(format!("{problem}.json")))
}

/// The pictures of one problem's tables under `out`: the AUROC forest plot
/// (`<problem>_auroc.svg`) and the paired differences (`<problem>_paired.svg`).
pub fn picture_paths(out: &Path, problem: &str) -> (PathBuf, PathBuf) {
    (out.join(format!("{problem}_auroc.svg")), out.join(format!("{problem}_paired.svg")))
}

/// The forest plot of a table's rows: each run's test AUROC and the published value.
fn auroc_svg(t: &StudyTables) -> Result<String> {
    let rows: Vec<ForestRow> = t
        .rows
        .iter()
        .map(|r| {
            let first = published(&t.problem, &r.entry).first().map(|p| (p.auroc, p.std));
            ForestRow { name: r.entry.clone(), values: r.auroc.clone(), published: first }
        })
        .collect();
    forest_svg(&format!("{} · test AUROC of every (fold, seed) run · odegrud study", t.problem), &rows)
}

/// The short table docs/results.md quotes (`<problem>_summary.md`): per main entry its AUROC,
/// pooled AUROC, published AUROC and paired difference from the baseline with its
/// Holm reading. `tests/study.rs` checks that docs/results.md holds it verbatim.
pub fn summary_markdown(t: &StudyTables) -> String {
    let trees = !t.against_trees.is_empty();
    let mut out = String::from("| model | runs | AUROC | pooled OOF AUROC [95%] | published AUROC | paired difference from grud [95%] | reading (Holm p) |");
    out.push_str(if trees { " paired difference from gbdt [95%] | reading (Holm p) |\n|---|---|---|---|---|---|---|---|---|\n" } else { "\n|---|---|---|---|---|---|---|\n" });
    for r in t.rows.iter().filter(|r| resolution_entry(&r.entry).is_none()) {
        let paired = t.paired.iter().find(|p| p.entry == r.entry);
        let difference = paired.map_or("—".to_string(), |p| format!("{:+.4} [{:+.4}, {:+.4}]", p.difference, p.lo, p.hi));
        let reading = paired.map_or("(the baseline)".to_string(), |p| format!("{} ({:.3})", p.verdict(), p.p_holm));
        let against_trees = if trees {
            let p = t.against_trees.iter().find(|p| p.entry == r.entry);
            let difference = p.map_or("—".to_string(), |p| format!("{:+.4} [{:+.4}, {:+.4}]", p.difference, p.lo, p.hi));
            let reading = p.map_or("(the tabular baseline)".to_string(), |p| format!("{} ({:.3})", p.verdict(), p.p_holm));
            format!(" {difference} | {reading} |")
        } else {
            String::new()
        };
        let published = if r.published.is_empty() { "—".to_string() } else { r.published.replace("Habiba & Pearlmutter, Table 1", "paper") };
        out.push_str(&format!(
            "| {} | {} | {:.4} ± {:.4} | {:.4} [{:.4}, {:.4}] | {published} | {difference} | {reading} |{against_trees}\n",
            r.entry,
            r.auroc.len(),
            r.auroc_mean,
            r.auroc_std,
            r.pooled.auroc,
            r.pooled.lo,
            r.pooled.hi
        ));
    }
    out
}

/// Every file of one problem under `out` with its contents: the tables (`.md`, `.json`,
/// `_summary.md`) and the pictures (`_auroc.svg`, `_paired.svg`), all deterministic.
pub fn files(t: &StudyTables, out: &Path) -> Result<Vec<(PathBuf, String)>> {
    let (md, json) = table_paths(out, &t.problem);
    let (auroc, paired) = picture_paths(out, &t.problem);
    let comparisons: Vec<PairedRow> = t.paired.iter().chain(&t.resolution).cloned().collect();
    let title = format!("{} · paired AUROC differences (Holm-adjusted reading) · odegrud study", t.problem);
    Ok(vec![
        (md, markdown(t)),
        (json, serde_json::to_string_pretty(t)? + "\n"),
        (out.join(format!("{}_summary.md", t.problem)), summary_markdown(t)),
        (auroc, auroc_svg(t)?),
        (paired, paired_svg(&title, &comparisons)?),
    ])
}

/// Writes every problem's tables and pictures under `out`; returns the files written.
pub fn write(tables: &[StudyTables], out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut written = Vec::new();
    for t in tables {
        for (path, text) in files(t, out)? {
            write_atomic(&path, text.as_bytes())?;
            written.push(path);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holm_multiplies_the_smallest_p_by_the_family_size_and_stays_monotone() {
        let adjusted = holm(&[0.01, 0.04, 0.03, 0.5]);
        // Sorted 0.01, 0.03, 0.04, 0.5 -> 4 * 0.01, 3 * 0.03, max(0.09, 2 * 0.04), max(0.09, 0.5).
        let want = [0.04, 0.09, 0.09, 0.5];
        for (a, w) in adjusted.iter().zip(want) {
            assert!((a - w).abs() < 1e-12, "{adjusted:?}");
        }
        assert_eq!(holm(&[0.6, 0.7]), vec![1.0, 1.0]);
    }

    #[test]
    fn resolution_entries_are_parsed_and_sorted_after_their_model() {
        assert_eq!(resolution_entry("ode_grud_res10min"), Some(("ode_grud", 10)));
        assert_eq!(resolution_entry("ext_ode_grud_res1min"), Some(("ext_ode_grud", 1)));
        assert_eq!(resolution_entry("ode_grud"), None);
        assert_eq!(resolution_entry("grud_resmin"), None);
        let mut entries = vec!["ode_grud_res1min", "ext_ode_grud", "grud", "zzz", "ode_grud", "gru_mean", "ode_grud_res10min"];
        entries.sort_by_key(|e| order_key(e));
        assert_eq!(entries, vec!["grud", "gru_mean", "ode_grud", "ode_grud_res10min", "ode_grud_res1min", "ext_ode_grud", "zzz"]);
    }
}
