//! The `prepare` report: what was read, dropped, missing and how the labels look.

use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// How many ids to list in the report for each kind of mismatch.
pub const FIRST_IDS: usize = 10;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelReport {
    pub name: String,
    /// Fraction of all steps (of the labelled records) at which the channel is observed.
    pub observed_fraction: f64,
    /// Fraction of the labelled records with at least one observation of the channel.
    pub records_observed_fraction: f64,
    /// Values outside the plausibility range, dropped (over all records read).
    pub implausible_dropped: u64,
    /// Values recorded as -1 ("not recorded"; descriptors and Weight), over all records read.
    pub recorded_as_missing: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskReport {
    pub task: String,
    pub positives: usize,
    pub prevalence: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrepareReport {
    pub records_path: String,
    pub outcomes_path: String,
    pub resolution_minutes: u32,
    /// Record files read.
    pub record_files: usize,
    /// Outcome rows read.
    pub outcome_rows: usize,
    /// Labelled records (records with an outcome): N.
    pub records: usize,
    pub deaths: usize,
    pub records_without_outcome: usize,
    pub records_without_outcome_first: Vec<u32>,
    pub outcomes_without_record: usize,
    pub outcomes_without_record_first: Vec<u32>,
    /// Labelled records with no value of any of the 37 series (descriptors only).
    pub records_with_no_series: usize,
    pub records_with_no_series_first: Vec<u32>,
    /// Labelled records with nothing observed at all (one all-zero step).
    pub records_with_nothing_observed: usize,
    pub length_of_stay_unknown: usize,
    pub total_steps: usize,
    pub max_steps: usize,
    pub implausible_dropped_total: u64,
    /// Malformed lines skipped with --lenient (record files), and files that had any.
    pub lines_skipped: usize,
    pub files_with_skipped_lines: usize,
    pub skipped_lines_first: Vec<String>,
    /// Record files skipped whole with --lenient (not UTF-8, empty, not a record), and the
    /// first of them as "file: reason".
    #[serde(default)]
    pub files_skipped: usize,
    #[serde(default)]
    pub files_skipped_first: Vec<String>,
    pub outcome_lines_skipped: usize,
    pub channels: Vec<ChannelReport>,
    /// Channels no labelled record observes (absent in reports of older versions).
    #[serde(default)]
    pub channels_never_observed: Vec<String>,
    /// Where the channels were listed, when a user listed them (a card's `variables`).
    #[serde(default)]
    pub channels_listed_in: Option<String>,
    pub tasks: Vec<TaskReport>,
    /// A card's per-time labels (`online: true`): how many label rows, and positive ones
    /// per task (`tasks` then counts stays with any positive row).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_rows: Option<LabelRowCounts>,
}

/// The label rows of per-time labels, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelRowCounts {
    pub rows: usize,
    /// Per task, rows labelled 1.
    pub positive_rows: Vec<usize>,
    pub max_rows_per_stay: usize,
}

impl LabelRowCounts {
    pub fn of(o: &super::online::OnlineLabels) -> Self {
        let all = || o.rows.iter().flatten();
        Self {
            rows: all().count(),
            positive_rows: (0..o.task_names.len()).map(|t| all().filter(|r| r.labels[t] == 1.0).count()).collect(),
            max_rows_per_stay: o.rows.iter().map(Vec::len).max().unwrap_or(0),
        }
    }
}

impl PrepareReport {
    /// The human-readable report that `odegrud prepare` prints.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let ids = |v: &[u32]| v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ");
        let _ = writeln!(s, "records:  {} ({} files read from {})", self.records, self.record_files, self.records_path);
        let _ = writeln!(s, "outcomes: {} rows from {}", self.outcome_rows, self.outcomes_path);
        let _ = writeln!(
            s,
            "deaths:   {} ({:.2}%)",
            self.deaths,
            100.0 * self.deaths as f64 / self.records.max(1) as f64
        );
        let _ = writeln!(s, "resolution: {} min; steps: {} total, {} max per record", self.resolution_minutes, self.total_steps, self.max_steps);
        let _ = writeln!(s, "records with no series (descriptors only): {}{}", self.records_with_no_series,
            if self.records_with_no_series > 0 { format!(" (first: {})", ids(&self.records_with_no_series_first)) } else { String::new() });
        let _ = writeln!(s, "records with nothing observed: {}", self.records_with_nothing_observed);
        let _ = writeln!(s, "records without outcome (excluded): {}{}", self.records_without_outcome,
            if self.records_without_outcome > 0 { format!(" (first: {})", ids(&self.records_without_outcome_first)) } else { String::new() });
        let _ = writeln!(s, "outcomes without record: {}{}", self.outcomes_without_record,
            if self.outcomes_without_record > 0 { format!(" (first: {})", ids(&self.outcomes_without_record_first)) } else { String::new() });
        let _ = writeln!(s, "length of stay unknown (-1, counted as not < 3): {}", self.length_of_stay_unknown);
        if self.lines_skipped > 0 || self.outcome_lines_skipped > 0 {
            let _ = writeln!(s, "malformed lines skipped (--lenient): {} in {} record files, {} in outcomes",
                self.lines_skipped, self.files_with_skipped_lines, self.outcome_lines_skipped);
            for l in &self.skipped_lines_first {
                let _ = writeln!(s, "  {l}");
            }
        }
        if self.files_skipped > 0 {
            let _ = writeln!(s, "record files skipped (--lenient): {}", self.files_skipped);
            for f in &self.files_skipped_first {
                let _ = writeln!(s, "  {f}");
            }
        }
        let _ = writeln!(s, "values dropped as implausible: {}", self.implausible_dropped_total);
        let _ = writeln!(s, "{:<12} {:>10} {:>10} {:>12} {:>10}", "channel", "obs/step", "records", "implausible", "-1");
        for c in &self.channels {
            let _ = writeln!(
                s,
                "{:<12} {:>9.2}% {:>9.2}% {:>12} {:>10}",
                c.name,
                100.0 * c.observed_fraction,
                100.0 * c.records_observed_fraction,
                c.implausible_dropped,
                c.recorded_as_missing
            );
        }
        if !self.channels_never_observed.is_empty() {
            let listed = self.channels_listed_in.as_ref().map(|l| format!(" (listed in {l})")).unwrap_or_default();
            let _ = writeln!(s, "channels never observed in a labelled record{listed}: {}", self.channels_never_observed.join(", "));
        }
        if let Some(r) = &self.label_rows {
            let _ = writeln!(s, "label rows (per-time labels): {} in all, at most {} per stay", r.rows, r.max_rows_per_stay);
            for (t, n) in self.tasks.iter().zip(&r.positive_rows) {
                let _ = writeln!(s, "  {:<26} {:>6} positive rows ({:.2}%)", t.task, n, 100.0 * *n as f64 / r.rows.max(1) as f64);
            }
        }
        let _ = writeln!(s, "label prevalence{}:", if self.label_rows.is_some() { " (stays with a positive row)" } else { "" });
        for t in &self.tasks {
            let _ = writeln!(s, "  {:<26} {:>6} ({:.2}%)", t.task, t.positives, 100.0 * t.prevalence);
        }
        s
    }
}
