//! Streaming MEDS data shards into the look-back windows of the labels: an event inside
//! some sample's window becomes a row of that sample, anything else is counted and dropped
//! without being kept. Shards are read one row group at a time.

use super::labels::Labels;
use super::parquet_table::{parquet_files, ParquetTable};
use arrow_array::Array;
use anyhow::{bail, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The reserved code whose time gives the subject's age at each prediction time.
pub const BIRTH_CODE: &str = "MEDS_BIRTH";
const MICROS_PER_MINUTE: i64 = 60_000_000;
const MICROS_PER_YEAR: f64 = 365.25 * 24.0 * 3600.0 * 1e6;

/// How an event enters a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// A timed event with a numeric value: the value.
    Value,
    /// A timed event without one: the number of events per step.
    Count,
    /// A static (null-time) event with a value, at the window's start.
    StaticValue,
    /// A static event without one: how many there are, at the window's start.
    StaticCount,
    /// `MEDS_BIRTH`: the age in years at the prediction time, at the window's start.
    Age,
}

impl Kind {
    pub fn is_static(self) -> bool {
        matches!(self, Kind::StaticValue | Kind::StaticCount | Kind::Age)
    }
    pub fn is_count(self) -> bool {
        matches!(self, Kind::Count | Kind::StaticCount)
    }
}

/// One event of one sample.
#[derive(Debug, Clone, Copy)]
pub struct EventRow {
    /// The sample (label row index).
    pub sample: u32,
    /// Floored minutes since the window's start.
    pub minute: u16,
    /// Index into [`WindowedEvents::keys`].
    pub key: u32,
    pub value: f32,
}

/// What reading the shards counted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventCounts {
    pub events: u64,
    /// Timed events in no labelled sample's window (or of a subject without labels).
    pub outside_windows: u64,
    /// Non-finite numeric values, dropped.
    pub non_finite: u64,
    pub subjects: u64,
}

/// The rows of every labelled sample's window.
pub struct WindowedEvents {
    pub rows: Vec<EventRow>,
    /// (code, kind) of each key index.
    pub keys: Vec<(String, Kind)>,
    /// Subjects with at least one event.
    pub subjects_seen: std::collections::HashSet<i64>,
    pub counts: EventCounts,
    pub shards: Vec<PathBuf>,
}

/// Interns (code, kind) pairs without allocating for codes met before.
#[derive(Default)]
struct KeyTable {
    codes: HashMap<String, u32>,
    by_code_kind: HashMap<(u32, Kind), u32>,
    keys: Vec<(String, Kind)>,
}

impl KeyTable {
    fn key(&mut self, code: &str, kind: Kind) -> u32 {
        let c = match self.codes.get(code) {
            Some(&c) => c,
            None => {
                let c = self.codes.len() as u32;
                self.codes.insert(code.to_string(), c);
                c
            }
        };
        let n = self.keys.len() as u32;
        *self.by_code_kind.entry((c, kind)).or_insert_with(|| {
            self.keys.push((code.to_string(), kind));
            n
        })
    }
}

/// Where the reader is in the data, for the checks MEDS's layout rules ask.
struct Order {
    /// Subject -> the shard it was read from, for subjects already finished.
    done: HashMap<i64, usize>,
    current: Option<i64>,
    last_time: Option<i64>,
}

/// How far back each sample's window reaches before its prediction time.
pub enum Lookback<'a> {
    /// The same for every sample (the card's `window_hours`).
    Same(u32),
    /// Minutes per sample (per-time labels: a subject's sequence reaches back to its first
    /// label's window). Each subject's windows must start in the order they end.
    PerSample(&'a [u32]),
}

impl Lookback<'_> {
    fn micros(&self, sample: usize) -> i64 {
        let minutes = match self {
            Lookback::Same(m) => *m,
            Lookback::PerSample(m) => m[sample],
        };
        minutes as i64 * MICROS_PER_MINUTE
    }
}

/// Reads `dataset/data/**/*.parquet` into the windows of `labels` (`usable[i]`: sample i
/// has a label; others get no rows). Refuses data that breaks MEDS's layout: a missing or
/// mistyped column, a subject in two shards or not contiguous, times not sorted.
pub fn read_windows(dataset: &Path, labels: &Labels, usable: &[bool], lookback: Lookback) -> Result<WindowedEvents> {
    let shards = parquet_files(&dataset.join("data"), "MEDS data folder")?;
    let mut keys = KeyTable::default();
    let mut rows = Vec::new();
    let mut counts = EventCounts::default();
    let mut order = Order { done: HashMap::new(), current: None, last_time: None };
    for (shard, path) in shards.iter().enumerate() {
        let t = ParquetTable::open(path)?;
        t.require(&["subject_id", "time", "code"])?;
        for rg in 0..t.row_groups() {
            let cols = t.read(rg, &["subject_id", "time", "code", "numeric_value"])?;
            let (subjects, times, codes) = (cols.int64("subject_id")?, cols.timestamp_us("time")?, cols.strings("code")?);
            let values = cols.float32_opt("numeric_value")?;
            let at = |row: usize| format!("{} row group {rg} row {row}", path.display());
            for i in 0..cols.rows() {
                counts.events += 1;
                let subject = subjects.value(i);
                let time = (!times.is_null(i)).then(|| times.value(i));
                check_order(&mut order, subject, time, shard, &shards, || at(i))?;
                if codes.is_null(i) {
                    bail!("{}: column `code` is empty; every event needs a code", at(i));
                }
                let Some(range) = labels.by_subject.get(&subject) else {
                    counts.outside_windows += 1;
                    continue;
                };
                let value = values.as_ref().and_then(|v| (!v.is_null(i)).then(|| v.value(i)));
                if value.is_some_and(|v| !v.is_finite()) {
                    counts.non_finite += 1;
                    continue;
                }
                let code = codes.value(i);
                let samples = &labels.rows[range.clone()];
                let first = range.start;
                let Some(time) = time else {
                    let key = keys.key(code, if value.is_some() { Kind::StaticValue } else { Kind::StaticCount });
                    for (j, _) in samples.iter().enumerate().filter(|(j, _)| usable[first + j]) {
                        rows.push(EventRow { sample: (first + j) as u32, minute: 0, key, value: value.unwrap_or(1.0) });
                    }
                    continue;
                };
                if code == BIRTH_CODE {
                    let key = keys.key(code, Kind::Age);
                    for (j, l) in samples.iter().enumerate().filter(|(j, _)| usable[first + j]) {
                        let age = ((l.prediction_time - time) as f64 / MICROS_PER_YEAR) as f32;
                        rows.push(EventRow { sample: (first + j) as u32, minute: 0, key, value: age });
                    }
                    continue;
                }
                // Samples whose window [pt - lookback, pt] holds `time`: pt >= time, and (windows
                // start in the order they end) none after the first that starts past `time`.
                let lo = samples.partition_point(|l| l.prediction_time < time);
                let mut inside = false;
                for (j, l) in samples.iter().enumerate().skip(lo) {
                    let start = l.prediction_time - lookback.micros(first + j);
                    if start > time {
                        break;
                    }
                    if !usable[first + j] {
                        continue;
                    }
                    inside = true;
                    let minute = ((time - start) / MICROS_PER_MINUTE) as u16;
                    let kind = if value.is_some() { Kind::Value } else { Kind::Count };
                    let key = keys.key(code, kind);
                    rows.push(EventRow { sample: (first + j) as u32, minute, key, value: value.unwrap_or(1.0) });
                }
                counts.outside_windows += !inside as u64;
            }
        }
        if let Some(s) = order.current.take() {
            order.done.insert(s, shard);
        }
    }
    counts.subjects = order.done.len() as u64;
    let subjects_seen = order.done.keys().copied().collect();
    Ok(WindowedEvents { rows, keys: keys.keys, subjects_seen, counts, shards })
}

/// MEDS's layout: each subject's events lie together in one shard, timed ones sorted.
fn check_order(
    o: &mut Order,
    subject: i64,
    time: Option<i64>,
    shard: usize,
    shards: &[PathBuf],
    at: impl Fn() -> String,
) -> Result<()> {
    if o.current != Some(subject) {
        if let Some(prev) = o.current.replace(subject) {
            o.done.insert(prev, shard);
        }
        o.last_time = None;
        if let Some(&other) = o.done.get(&subject) {
            if other == shard {
                bail!(
                    "{}: subject {subject}'s events are not together (the subject appears earlier in this shard): \
                     MEDS keeps each subject's events contiguous, sorted by time; sort the shard by subject_id, time",
                    at()
                );
            }
            bail!(
                "{}: subject {subject} is also in {}: MEDS puts each subject in one shard; merge the subject's events",
                at(),
                shards[other].display()
            );
        }
    }
    if let Some(t) = time {
        if let Some(last) = o.last_time {
            if t < last {
                bail!(
                    "{}: column `time`: subject {subject}'s events are not sorted by time ({} after {}): sort each \
                     subject's events by time",
                    at(),
                    super::format_time(t),
                    super::format_time(last)
                );
            }
        }
        o.last_time = Some(t);
    }
    Ok(())
}
