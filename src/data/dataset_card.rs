//! The dataset card: a YAML file that describes a long-format dataset (docs/own_data.md).
//!
//! It says which file is which, how the columns are named, the time unit, the observation
//! window, the variables (optionally with plausibility ranges) and which outcome columns
//! form the problem. Unknown keys are errors naming the card, line and key. File paths in
//! the card are relative to the card's folder.

use crate::util::excerpt::quoted;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The latest window end the tensoriser can hold: minutes are stored as u16.
pub const MAX_WINDOW_HOURS: f64 = u16::MAX as f64 / 60.0;
/// At most this many variables (a sequence stores channel indices as u8).
pub const MAX_VARIABLES: usize = super::tensorize::MAX_CHANNELS;

/// The unit of the time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimeUnit {
    /// Decimal hours since the start of the record, e.g. `1.5`.
    #[serde(rename = "hours")]
    Hours,
    /// Decimal minutes, e.g. `90`.
    #[serde(rename = "minutes")]
    Minutes,
    /// Decimal seconds, e.g. `5400`.
    #[serde(rename = "seconds")]
    Seconds,
    /// `HH:MM` (hours may exceed 24, e.g. `47:30`), as PhysioNet 2012 writes times.
    #[serde(rename = "hh:mm")]
    HoursMinutes,
}

impl TimeUnit {
    /// Parses one time cell into minutes since the start of the record (not yet floored).
    pub fn minutes(&self, cell: &str) -> std::result::Result<f64, String> {
        let num = |s: &str| -> std::result::Result<f64, String> {
            s.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| format!("non-numeric time {}", quoted(s)))
        };
        match self {
            TimeUnit::Hours => Ok(num(cell)? * 60.0),
            TimeUnit::Minutes => num(cell),
            TimeUnit::Seconds => Ok(num(cell)? / 60.0),
            TimeUnit::HoursMinutes => {
                let bad = || format!("bad time {} (expected HH:MM, e.g. 07:30 or 47:05)", quoted(cell));
                let (h, m) = cell.split_once(':').ok_or_else(bad)?;
                let digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
                if !digits(h) || m.len() != 2 || !digits(m) || h.len() > 5 {
                    return Err(bad());
                }
                let (h, m): (f64, f64) = (h.parse().map_err(|_| bad())?, m.parse().map_err(|_| bad())?);
                if m >= 60.0 {
                    return Err(format!("bad time {} (minutes must be below 60)", quoted(cell)));
                }
                Ok(h * 60.0 + m)
            }
        }
    }
}

/// `files:` the tables, relative to the card's folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardFiles {
    /// Long table `id, time, variable, value` (CSV, optionally gzipped).
    pub observations: PathBuf,
    /// `id, label_1, ..., label_K` with 0/1 labels; an empty or `NA` cell is a missing label.
    pub outcomes: PathBuf,
    /// Optional wide table `id, static_1, ..., static_S`; its values enter at time 0.
    #[serde(default)]
    pub statics: Option<PathBuf>,
}

fn col_id() -> String {
    "id".into()
}
fn col_time() -> String {
    "time".into()
}
fn col_variable() -> String {
    "variable".into()
}
fn col_value() -> String {
    "value".into()
}

/// `columns:` header names of the observation table (the id column name holds for every table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardColumns {
    #[serde(default = "col_id")]
    pub id: String,
    #[serde(default = "col_time")]
    pub time: String,
    #[serde(default = "col_variable")]
    pub variable: String,
    #[serde(default = "col_value")]
    pub value: String,
}

impl Default for CardColumns {
    fn default() -> Self {
        Self { id: col_id(), time: col_time(), variable: col_variable(), value: col_value() }
    }
}

/// One entry of `variables:`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardVariable {
    /// The name as written in the variable column (or the statics table's header).
    pub name: String,
    /// Inclusive plausibility range `[lo, hi]`; values outside are dropped and counted.
    #[serde(default)]
    pub range: Option<[f32; 2]>,
    /// A static descriptor: observed only at time 0 (or in the statics table).
    #[serde(default, rename = "static")]
    pub is_static: bool,
}

fn default_top_k_codes() -> usize {
    64
}

/// `meds:` a MEDS dataset and one task's labels, in place of `files:` (docs/meds.md).
/// Each label row is one sample: the subject's events in the `window_hours` before its
/// `prediction_time` (inclusive), times counted from the window's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MedsFiles {
    /// The MEDS root: `data/**/*.parquet` (and `metadata/`).
    pub dataset: PathBuf,
    /// The task's label folder (or one file): parquet with `subject_id`, `prediction_time`
    /// and `boolean_value`.
    pub labels: PathBuf,
    /// Without `variables:`, the channels are the K most frequent of the training split
    /// (the least count over the folds' training splits), ties by name.
    #[serde(default = "default_top_k_codes")]
    pub top_k_codes: usize,
    /// Where the train / validation / test split comes from.
    #[serde(default)]
    pub splits: MedsSplits,
}

/// `meds.splits`: the dataset's own split, or the project's folds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MedsSplits {
    /// `metadata/subject_splits.parquet` when the dataset has one, else `folds`.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// `metadata/subject_splits.parquet` (train, tuning = validation, held_out = test): one fold.
    #[serde(rename = "subject_splits")]
    SubjectSplits,
    /// The seeded stratified folds, grouped by subject.
    #[serde(rename = "folds")]
    Folds,
}

/// A whole dataset card: a long-format dataset (`files:`) or a MEDS one (`meds:`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetCard {
    /// A name shown in reports; defaults to the card's file stem.
    #[serde(default)]
    pub name: Option<String>,
    /// The long-format tables; exactly one of `files` and `meds`.
    #[serde(default)]
    pub files: Option<CardFiles>,
    /// A MEDS dataset and task; exactly one of `files` and `meds`.
    #[serde(default)]
    pub meds: Option<MedsFiles>,
    #[serde(default)]
    pub columns: CardColumns,
    /// The unit of the observation table's time column (`files:` only; MEDS has timestamps).
    #[serde(default)]
    pub time_unit: Option<TimeUnit>,
    /// Observations at times in `[0, window_hours]` are used; a time outside is bad input.
    /// For MEDS: the look-back before each prediction time.
    pub window_hours: f64,
    /// Drop (and count) rows whose time is outside the window instead of treating them as
    /// bad input: for extracts that run past the window (e.g. whole ICU stays, first 48 h used).
    #[serde(default)]
    pub drop_outside_window: bool,
    /// Drop (and count) rows of variables not in `variables` instead of treating them as bad
    /// input: for extracts with more items than the model should see.
    #[serde(default)]
    pub drop_other_variables: bool,
    /// The resolution this dataset is meant for; the config's `data.resolution_minutes` must agree.
    #[serde(default)]
    pub resolution_minutes: Option<u32>,
    /// Outcome columns that form the problem, in task order (folds are stratified by the first).
    pub labels: Vec<String>,
    /// Per-time labels: an id's label rows at several times (MEDS: a subject's label rows)
    /// form one sequence, predicted at every label time from one pass; the config's
    /// `data.problem` is then `card_online`. The outcomes table gains the time column
    /// (`columns.time`, in `time_unit`). False: one label row per id (MEDS: per window).
    #[serde(default)]
    pub online: bool,
    /// The input channels in this order; omitted: every variable observed in the training
    /// split of every fold, sorted by name (statics-table columns are static).
    #[serde(default)]
    pub variables: Option<Vec<CardVariable>>,
}

/// A card with the folder its relative paths start from.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedCard {
    pub card: DatasetCard,
    /// The card file itself (in messages).
    pub path: PathBuf,
    /// The card file's bytes (part of the cache checksum: the card decides the preparation).
    pub bytes: Vec<u8>,
}

impl LoadedCard {
    /// Reads and checks a card; every problem is an error naming the card and the key.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read dataset card {}", path.display()))?;
        Self::from_bytes(path, bytes)
    }

    /// A card from its bytes (say, the copy a trained model carries), as if read from
    /// `path` (its relative paths start from `path`'s folder; messages name `path`).
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self> {
        let text = std::str::from_utf8(&bytes).with_context(|| format!("dataset card {}: not UTF-8 text", path.display()))?;
        let card: DatasetCard = crate::util::yaml::from_str(text, "dataset card", &path.display().to_string())?;
        card.validate().map_err(|e| anyhow::anyhow!("dataset card {}: {e}", path.display()))?;
        Ok(Self { card, path: path.to_path_buf(), bytes })
    }

    /// A path of the card resolved against the card's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            return p.to_path_buf();
        }
        self.path.parent().unwrap_or(Path::new(".")).join(p)
    }

    /// The long-format tables, or an error for a MEDS card (validation ensures one of them).
    pub fn long_files(&self) -> Result<&CardFiles> {
        match &self.card.files {
            Some(f) => Ok(f),
            None => bail!(
                "dataset card {} describes a MEDS dataset (meds:), not long-format files: this command reads long-format \
                 tables only; give it a card with files:",
                self.path.display()
            ),
        }
    }
    /// The MEDS source of a `meds:` card.
    pub fn meds(&self) -> Option<&MedsFiles> {
        self.card.meds.as_ref()
    }
    /// The time unit of a long-format card (validation ensures it is set).
    pub fn time_unit(&self) -> TimeUnit {
        self.card.time_unit.unwrap_or(TimeUnit::Hours)
    }

    pub fn observations(&self) -> Result<PathBuf> {
        Ok(self.resolve(&self.long_files()?.observations))
    }
    pub fn outcomes(&self) -> Result<PathBuf> {
        Ok(self.resolve(&self.long_files()?.outcomes))
    }
    pub fn statics(&self) -> Result<Option<PathBuf>> {
        Ok(self.long_files()?.statics.as_deref().map(|p| self.resolve(p)))
    }

    /// The name shown in reports and default cache names.
    pub fn name(&self) -> String {
        self.card.name.clone().unwrap_or_else(|| {
            let stem = self.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            stem.trim_end_matches(".card").to_string()
        })
    }

    /// Whether the card gives per-time labels (`online: true`).
    pub fn is_online(&self) -> bool {
        self.card.online
    }

    /// The window end in minutes.
    pub fn window_minutes(&self) -> f64 {
        self.card.window_hours * 60.0
    }
}

impl DatasetCard {
    /// Checks values and combinations; the message names the key and the fix.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.window_hours > 0.0 && self.window_hours <= MAX_WINDOW_HOURS) {
            return Err(format!("window_hours = {} must be above 0 and at most {MAX_WINDOW_HOURS:.1}", self.window_hours));
        }
        if let Some(r) = self.resolution_minutes {
            if !(1..=60).contains(&r) {
                return Err(format!("resolution_minutes = {r} must be between 1 and 60"));
            }
        }
        match (&self.files, &self.meds) {
            (Some(_), Some(_)) => return Err("both files: and meds: are given: a card describes one dataset, keep one".into()),
            (None, None) => {
                return Err("neither files: (long-format tables) nor meds: (a MEDS dataset and task) is given".into())
            }
            (Some(_), None) if self.time_unit.is_none() => {
                return Err("time_unit is missing: say how the time column is written (hours, minutes, seconds or \"hh:mm\")".into())
            }
            (None, Some(m)) => {
                if self.time_unit.is_some() {
                    return Err("time_unit is for files: only; MEDS times are timestamps: remove the key".into());
                }
                if self.labels.len() != 1 {
                    return Err(format!(
                        "labels lists {} names, but a MEDS label folder holds one task: name it once, e.g. `labels: [mortality]`",
                        self.labels.len()
                    ));
                }
                if m.top_k_codes == 0 || m.top_k_codes > MAX_VARIABLES {
                    return Err(format!("meds.top_k_codes = {} must be between 1 and {MAX_VARIABLES}", m.top_k_codes));
                }
            }
            _ => {}
        }
        if self.labels.is_empty() {
            return Err("labels is empty: name at least one outcome column, e.g. `labels: [death]`".into());
        }
        let c = &self.columns;
        let cols = [&c.id, &c.time, &c.variable, &c.value];
        if cols.iter().any(|s| s.is_empty()) || (0..4).any(|i| (0..i).any(|j| cols[i] == cols[j])) {
            return Err(format!("columns must be four different non-empty names, got {cols:?}"));
        }
        if let Some(i) = self.labels.iter().position(|l| l.trim().is_empty()) {
            return Err(format!("labels[{i}] is empty: name an outcome column as its header writes it"));
        }
        if let Some(dup) = first_duplicate(self.labels.iter()) {
            return Err(format!("labels lists {dup:?} twice"));
        }
        if let Some(vars) = &self.variables {
            if vars.is_empty() {
                return Err("variables is empty: list the variables, or leave the key out to use all".into());
            }
            if vars.len() > MAX_VARIABLES {
                return Err(format!("variables lists {} names; at most {MAX_VARIABLES} are supported", vars.len()));
            }
            for (i, v) in vars.iter().enumerate() {
                check_variable_name(i, &v.name)?;
            }
            if let Some(dup) = first_duplicate(vars.iter().map(|v| &v.name)) {
                return Err(format!("variables lists {dup:?} twice"));
            }
            for v in vars {
                if let Some([lo, hi]) = v.range {
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(format!("variables: {}: range [{lo}, {hi}] must be finite with lo <= hi", v.name));
                    }
                }
            }
        }
        Ok(())
    }
}

/// A variable's name must be one a table cell can hold: not empty, and without spaces at
/// either end (cells are read trimmed, so such a name would never match a row).
fn check_variable_name(i: usize, name: &str) -> std::result::Result<(), String> {
    if name.trim().is_empty() {
        return Err(format!(
            "variables[{i}].name is empty: give the name as the variable column (or the statics header) writes it"
        ));
    }
    if name.trim() != name {
        return Err(format!(
            "variables[{i}].name {} has spaces at an end: table cells are read trimmed, so it would match no row; write {}",
            quoted(name),
            quoted(name.trim())
        ));
    }
    Ok(())
}

fn first_duplicate<'a>(items: impl Iterator<Item = &'a String>) -> Option<&'a String> {
    let mut seen = std::collections::HashSet::new();
    items.into_iter().find(|s| !seen.insert(s.as_str()))
}

/// Fails unless `resolution` (from `source`, e.g. the config's `data.resolution_minutes`)
/// agrees with the card's, when the card sets one.
pub fn check_resolution(card: &LoadedCard, resolution: u32, source: &str) -> Result<()> {
    if let Some(r) = card.card.resolution_minutes {
        if r != resolution {
            bail!(
                "dataset card {} sets resolution_minutes: {r}, but {source} is {resolution}: make them agree \
                 (or remove resolution_minutes from the card)",
                card.path.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_units() {
        assert_eq!(TimeUnit::Hours.minutes("1.5"), Ok(90.0));
        assert_eq!(TimeUnit::Minutes.minutes("90"), Ok(90.0));
        assert_eq!(TimeUnit::Seconds.minutes("5400"), Ok(90.0));
        assert_eq!(TimeUnit::HoursMinutes.minutes("01:30"), Ok(90.0));
        assert_eq!(TimeUnit::HoursMinutes.minutes("47:05"), Ok(47.0 * 60.0 + 5.0));
        for bad in ["1:5", "01:60", "x", "1.5", "-1:00", ":30"] {
            assert!(TimeUnit::HoursMinutes.minutes(bad).is_err(), "{bad}");
        }
        assert!(TimeUnit::Hours.minutes("abc").is_err());
        assert!(TimeUnit::Hours.minutes("inf").is_err());
    }
}
