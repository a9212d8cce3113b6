//! The reader-independent tail of preparation: stratified folds, training-split z-scores
//! and the `prepare` report, from tensorised sequences and labels. Both the PhysioNet reader
//! and the long-format reader end here, so everything after reading is one code path.

use super::record::LineIssues;
use super::report::{self, ChannelReport, PrepareReport, TaskReport};
use super::online::OnlineLabels;
use super::{split, FoldSplit, InputChecksums, Normalizer, Outcome, PrepSettings, PreparedData, Sequence};
use anyhow::{bail, ensure, Context, Result};

/// What a reader hands over: N labelled sequences and what it counted on the way.
pub struct Parts {
    /// D channel names, in column order.
    pub channels: Vec<String>,
    /// D flags: static descriptors (they do not count as "series" in the report).
    pub is_static: Vec<bool>,
    /// N sequences, sorted by record id.
    pub sequences: Vec<Sequence>,
    /// How the records are split into folds.
    pub folds: FoldPlan,
    /// N rows of K labels in {0, 1}; folds are stratified by label 0.
    pub labels: Vec<Vec<f32>>,
    pub label_names: Vec<String>,
    /// N rows of P static values (NaN = not recorded).
    pub statics: Vec<Vec<f32>>,
    pub static_names: Vec<String>,
    /// PhysioNet outcome rows (N), or empty.
    pub outcomes: Vec<Outcome>,
    /// A card's per-time labels (`online: true`): N stays' label rows; `labels` then hold
    /// each stay's any-positive ([`OnlineLabels::stay_labels`]).
    pub online: Option<OnlineLabels>,
    /// D counts of values dropped as implausible, over all records read.
    pub implausible: Vec<u64>,
    /// D counts of values recorded as "missing" (PhysioNet's -1), over all records read.
    pub missing: Vec<u64>,
    pub records_path: String,
    pub outcomes_path: String,
    /// Records read (before matching outcomes).
    pub record_files: usize,
    /// Outcome rows read.
    pub outcome_rows: usize,
    /// Records left out for want of an outcome (or a label).
    pub without_outcome: Vec<u32>,
    /// Outcome rows with no record.
    pub without_record: Vec<u32>,
    pub length_of_stay_unknown: usize,
    /// Lines skipped under `--lenient`, per file.
    pub issues: Vec<LineIssues>,
    /// Files skipped whole under `--lenient`, as "file: reason".
    pub skipped_files: Vec<String>,
    pub outcome_lines_skipped: usize,
    /// Where the channels were listed (a card's `variables`), when a user listed them: a
    /// listed channel no labelled record holds is then a warning, all of them an error.
    pub channels_listed_in: Option<String>,
}

/// How a reader's records are split into folds.
pub enum FoldPlan {
    /// `settings.n_folds` stratified folds, each record on its own.
    Records,
    /// Stratified folds over groups, one key per record (MEDS: the subject of each sample):
    /// no group has records on two sides of a fold.
    Grouped(Vec<u64>),
    /// Folds the reader made already: MEDS's one split from `subject_splits.parquet`, or its
    /// subject-grouped folds, which it needs before assembly to rank codes on the training
    /// samples. There are `settings.n_folds` of them (1 for a given split).
    Made(Vec<FoldSplit>),
}

impl FoldPlan {
    /// The folds of the records whose stratum (label 0) is `strata`, with `settings`' count,
    /// validation share and seed.
    pub fn folds(self, strata: &[bool], settings: &PrepSettings) -> Result<Vec<FoldSplit>> {
        let (k, v, seed) = (settings.n_folds, settings.val_fraction_denominator, settings.seed);
        match self {
            FoldPlan::Records => split::stratified_folds(strata, k, v, seed),
            FoldPlan::Grouped(groups) => split::grouped_stratified_folds(strata, &groups, k, v, seed),
            FoldPlan::Made(folds) => Ok(folds),
        }
    }
}

fn first(v: &[u32]) -> Vec<u32> {
    v[..v.len().min(report::FIRST_IDS)].to_vec()
}

/// Splits, normalises and reports. Fails when no record has an outcome.
pub fn assemble(mut p: Parts, settings: &PrepSettings, input_checksums: InputChecksums) -> Result<PreparedData> {
    let d = p.channels.len();
    if !p.without_outcome.is_empty() {
        eprintln!(
            "warning: {} record(s) have no outcome in {} and are left out of the labelled data (first: {:?})",
            p.without_outcome.len(),
            p.outcomes_path,
            first(&p.without_outcome)
        );
    }
    if p.sequences.is_empty() {
        bail!("no record in {} has an outcome in {}", p.records_path, p.outcomes_path);
    }
    let strata: Vec<bool> = p.labels.iter().map(|l| l[0] > 0.5).collect();
    let plan = std::mem::replace(&mut p.folds, FoldPlan::Records);
    let folds = plan.folds(&strata, settings).with_context(|| format!("splitting the records of {} into folds", p.records_path))?;
    // The cache header and the trainer read the fold count from the settings.
    ensure!(
        folds.len() == settings.n_folds,
        "{} has {} fold(s) but its settings say {}: a reader must pass the settings its folds were made with",
        p.records_path,
        folds.len(),
        settings.n_folds
    );
    let settings = settings.clone();
    let normalizers: Vec<Normalizer> =
        folds.iter().map(|f| Normalizer::fit_sequences(f.train.iter().map(|&i| &p.sequences[i]), d)).collect();
    let report = build_report(&p, &strata, &settings);
    check_listed_channels_occur(&p, &report)?;
    Ok(PreparedData {
        channels: p.channels,
        sequences: p.sequences,
        labels: p.labels,
        label_names: p.label_names,
        statics: p.statics,
        static_names: p.static_names,
        outcomes: p.outcomes,
        online: p.online,
        folds,
        normalizers,
        settings,
        input_checksums,
        report,
    })
}

/// Listed channels that no labelled record holds: a warning naming each and where it was
/// listed (a misspelt or absent code trains as if never measured); none occurring is an error.
fn check_listed_channels_occur(p: &Parts, report: &PrepareReport) -> Result<()> {
    let Some(listed_in) = &p.channels_listed_in else { return Ok(()) };
    let never = &report.channels_never_observed;
    if never.is_empty() {
        return Ok(());
    }
    if never.len() == p.channels.len() {
        bail!(
            "none of the {} channels listed in {listed_in} ({}) occurs in a labelled record of {}: \
             list the names the data uses",
            never.len(),
            never.join(", "),
            p.records_path
        );
    }
    eprintln!(
        "warning: {} of the {} channels listed in {listed_in} never occur in a labelled record of {} ({}): \
         they train as if never measured; check their names",
        never.len(),
        p.channels.len(),
        p.records_path,
        never.join(", ")
    );
    Ok(())
}

fn build_report(p: &Parts, strata: &[bool], settings: &PrepSettings) -> PrepareReport {
    let d = p.channels.len();
    let n = p.sequences.len();
    let total_steps: usize = p.sequences.iter().map(|s| s.len()).sum();
    let mut obs_steps = vec![0usize; d];
    let mut obs_records = vec![0usize; d];
    let mut no_series = Vec::new();
    for s in &p.sequences {
        let mut any = vec![false; d];
        for (c, _) in (0..s.len()).flat_map(|t| s.step(t)) {
            obs_steps[c] += 1;
            any[c] = true;
        }
        for c in 0..d {
            obs_records[c] += any[c] as usize;
        }
        if !(0..d).any(|c| any[c] && !p.is_static[c]) {
            no_series.push(s.record_id);
        }
    }
    let tasks = p
        .label_names
        .iter()
        .enumerate()
        .map(|(t, name)| {
            let positives = p.labels.iter().filter(|l| l[t] > 0.5).count();
            TaskReport { task: name.clone(), positives, prevalence: positives as f64 / n as f64 }
        })
        .collect();
    let skipped_lines_first = p
        .issues
        .iter()
        .flat_map(|f| f.lines.iter().map(move |l| format!("{} line {}: {}, got {:?}", f.file, l.line, l.reason, l.content)))
        .take(report::FIRST_IDS)
        .collect();
    PrepareReport {
        records_path: p.records_path.clone(),
        outcomes_path: p.outcomes_path.clone(),
        resolution_minutes: settings.resolution_minutes,
        record_files: p.record_files,
        outcome_rows: p.outcome_rows,
        records: n,
        deaths: strata.iter().filter(|&&x| x).count(),
        records_without_outcome: p.without_outcome.len(),
        records_without_outcome_first: first(&p.without_outcome),
        outcomes_without_record: p.without_record.len(),
        outcomes_without_record_first: first(&p.without_record),
        records_with_no_series: no_series.len(),
        records_with_no_series_first: first(&no_series),
        records_with_nothing_observed: p.sequences.iter().filter(|s| s.observation_count() == 0).count(),
        length_of_stay_unknown: p.length_of_stay_unknown,
        total_steps,
        max_steps: p.sequences.iter().map(|s| s.len()).max().unwrap_or(0),
        implausible_dropped_total: p.implausible.iter().sum(),
        lines_skipped: p.issues.iter().map(|i| i.count()).sum(),
        files_with_skipped_lines: p.issues.iter().filter(|i| !i.is_empty()).count(),
        skipped_lines_first,
        files_skipped: p.skipped_files.len(),
        files_skipped_first: p.skipped_files.iter().take(report::FIRST_IDS).cloned().collect(),
        outcome_lines_skipped: p.outcome_lines_skipped,
        channels: (0..d)
            .map(|c| ChannelReport {
                name: p.channels[c].clone(),
                observed_fraction: obs_steps[c] as f64 / total_steps as f64,
                records_observed_fraction: obs_records[c] as f64 / n as f64,
                implausible_dropped: p.implausible[c],
                recorded_as_missing: p.missing[c],
            })
            .collect(),
        channels_never_observed: (0..d).filter(|&c| obs_records[c] == 0).map(|c| p.channels[c].clone()).collect(),
        channels_listed_in: p.channels_listed_in.clone(),
        tasks,
        label_rows: p.online.as_ref().map(report::LabelRowCounts::of),
    }
}
