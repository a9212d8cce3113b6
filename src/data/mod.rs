//! PhysioNet 2012 data (and long-format datasets): reading, tensorisation, folds, normalisation and the HDF5 cache.
//!
//! - [`channels`]: the 41 input channels, their order and plausibility ranges.
//! - [`record`]: parsing one record file; [`outcomes`]: `Outcomes-*.txt`.
//! - [`source`]: where the data is (flag / config / `PHYSIONET_DIR`), reading a `.tar.gz` or folder.
//! - [`tensorize`]: a record -> an irregular [`Sequence`] at a time resolution.
//! - [`labels`], [`split`], [`normalize`]: labels, stratified folds, z-score statistics.
//! - [`cache`]: the HDF5 cache; [`report`]: the `prepare` report.
//! - [`batch`]: padded, normalised per-step tensors for the models.
//! - [`dataset_card`], [`long_format`]: any dataset as a long table `id, time, variable, value`
//!   described by a YAML card; it joins the same pipeline (folds, z-scores, cache, report).
//! - [`online`]: per-time labels (a stay's label times and labels) and set-a's online tasks.
//! - `assemble.rs`: that shared tail (folds, training-split z-scores, the report) of both readers.

mod assemble;
pub mod batch;
pub mod cache;
pub mod channels;
pub mod data_args;
pub mod dataset_card;
pub mod labels;
pub mod input_coverage;
pub mod long_format;
mod long_tables;
pub mod parquet_text;
pub mod meds;
pub mod normalize;
pub mod online;
pub mod outcomes;
pub mod record;
pub mod report;
pub mod source;
pub mod split;
pub mod tensorize;

pub use cache::InputChecksums;
pub use data_args::DataArgs;
pub use normalize::Normalizer;
pub use outcomes::{read_outcomes, Outcome};
pub use record::{parse_record_bytes, parse_record_text, LineIssue, LineIssues, Observation, ParsedRecord, RecordFile, SkippedFile};
pub use report::PrepareReport;
pub use source::{read_records, DataPaths, RecordSet};
pub use split::FoldSplit;
pub use tensorize::{sequence_from_record, Carried, Sequence};

use anyhow::Result;
use std::path::Path;

/// Settings that determine the prepared data (all stored in, and checked against, the cache).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PrepSettings {
    /// Time resolution of the steps, 1 to 60 minutes.
    pub resolution_minutes: u32,
    /// Seed of the folds.
    pub seed: u64,
    pub n_folds: usize,
    /// The validation part is 1 / this of each fold's non-test records.
    pub val_fraction_denominator: usize,
    /// Skip and count malformed lines instead of failing.
    pub lenient: bool,
}

impl Default for PrepSettings {
    fn default() -> Self {
        Self { resolution_minutes: 60, seed: 0, n_folds: 5, val_fraction_denominator: 8, lenient: false }
    }
}

/// Every labelled record tensorised, with labels, folds and per-fold normalisers.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedData {
    /// D channel names. PhysioNet: D = 41, the 37 series in MODELS.md order, then Age,
    /// Gender, Height, ICUType. A dataset card: its variables (see [`dataset_card`]).
    pub channels: Vec<String>,
    /// N sequences sorted by record id (records with an outcome only).
    pub sequences: Vec<Sequence>,
    /// N rows of K labels named by `label_names`. PhysioNet: K = 4, [in-hospital death,
    /// LoS < 3, ICUType <= 2, ICUType in {2, 4}]; a dataset card: its `labels`.
    pub labels: Vec<Vec<f32>>,
    /// K label names (PhysioNet: [`labels::TASKS`]).
    pub label_names: Vec<String>,
    /// N rows of the static descriptors named by `static_names` in natural units, NaN if not
    /// recorded. PhysioNet: [Age, Gender, Height, ICUType].
    pub statics: Vec<Vec<f32>>,
    pub static_names: Vec<String>,
    /// N PhysioNet outcome rows; empty for a dataset card (its labels are all there is).
    pub outcomes: Vec<Outcome>,
    /// A dataset card with `online: true`: each sequence's label rows (times and labels);
    /// `labels` then holds each stay's any-positive per task. `None` otherwise (set-a's
    /// online tasks are derived from the data at run time, [`online`]).
    pub online: Option<online::OnlineLabels>,
    pub folds: Vec<FoldSplit>,
    /// One per fold, fitted on that fold's train indices only.
    pub normalizers: Vec<Normalizer>,
    pub settings: PrepSettings,
    pub input_checksums: InputChecksums,
    pub report: PrepareReport,
}

impl PreparedData {
    /// Reads records + outcomes, tensorises, splits and normalises (no cache).
    pub fn prepare(records: &Path, outcomes: &Path, settings: &PrepSettings) -> Result<Self> {
        tensorize::check_resolution(settings.resolution_minutes)?;
        let set = read_records(records, settings.lenient)?;
        let (outs, outcome_lines_skipped) = read_outcomes(outcomes, settings.lenient)?;
        let outcomes_sha256 = source::file_sha256(outcomes)?;
        Self::from_parts(&set, &outs, outcome_lines_skipped, records, outcomes, outcomes_sha256, settings)
    }

    /// Builds the prepared data from parsed parts (shared by [`Self::prepare`] and tests).
    pub fn from_parts(
        set: &RecordSet,
        outs: &std::collections::BTreeMap<u32, Outcome>,
        outcome_lines_skipped: usize,
        records_path: &Path,
        outcomes_path: &Path,
        outcomes_sha256: String,
        settings: &PrepSettings,
    ) -> Result<Self> {
        tensorize::check_resolution(settings.resolution_minutes)?;
        let d = channels::NUM_CHANNELS;
        let mut implausible = vec![0u64; d];
        let mut missing = vec![0u64; d];
        for r in &set.records {
            for c in 0..d {
                implausible[c] += r.implausible[c] as u64;
                missing[c] += r.missing[c] as u64;
            }
        }
        let mut without_outcome = Vec::new();
        let (mut sequences, mut labels, mut statics, mut outcomes) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in &set.records {
            let Some(o) = outs.get(&r.record_id) else {
                without_outcome.push(r.record_id);
                continue;
            };
            let st = tensorize::statics_of(r);
            labels.push(labels::labels_for(o, st[3]).to_vec());
            statics.push(st.to_vec());
            outcomes.push(*o);
            sequences.push(sequence_from_record(r, settings.resolution_minutes));
        }
        let ids: std::collections::HashSet<u32> = set.records.iter().map(|r| r.record_id).collect();
        let without_record: Vec<u32> = outs.keys().copied().filter(|id| !ids.contains(id)).collect();
        let length_of_stay_unknown = outcomes.iter().filter(|o| labels::los_unknown(o)).count();
        let parts = assemble::Parts {
            channels_listed_in: None,
            channels: channels::channel_names(),
            is_static: (0..d).map(|c| c >= channels::NUM_SERIES).collect(),
            sequences,
            folds: assemble::FoldPlan::Records,
            labels,
            label_names: labels::TASKS.iter().map(|s| s.to_string()).collect(),
            statics,
            static_names: channels::STATIC.iter().map(|s| s.to_string()).collect(),
            outcomes,
            online: None,
            implausible,
            missing,
            records_path: records_path.display().to_string(),
            outcomes_path: outcomes_path.display().to_string(),
            record_files: set.records.len(),
            outcome_rows: outs.len(),
            without_outcome,
            without_record,
            length_of_stay_unknown,
            issues: set.issues.clone(),
            skipped_files: set.skipped_files.iter().map(|f| format!("{}: {}", f.file, f.reason)).collect(),
            outcome_lines_skipped,
        };
        let checksums = InputChecksums { records_sha256: set.sha256.clone(), outcomes_sha256 };
        assemble::assemble(parts, settings, checksums)
    }

    /// Uses the HDF5 cache at `cache` if its format, settings and input checksums match;
    /// otherwise prepares from the inputs and (re)writes the cache, saying why on stderr.
    pub fn load_or_prepare(records: &Path, outcomes: &Path, cache: &Path, settings: &PrepSettings) -> Result<Self> {
        tensorize::check_resolution(settings.resolution_minutes)?;
        // Before reading the inputs: a path that is not odegrud's cache is refused first.
        cache::ensure_replaceable(cache)?;
        cache::remove_stale_temps(cache);
        if cache.exists() {
            let want = InputChecksums {
                records_sha256: source::records_checksum(records)?,
                outcomes_sha256: source::file_sha256(outcomes)?,
            };
            match cache::read_header(cache) {
                Ok((s, c)) if s == *settings && c == want => match Self::load_h5(cache) {
                    Ok(d) => return Ok(d),
                    Err(e) => eprintln!("cache {} cannot be used ({e:#}); rebuilding it", cache.display()),
                },
                Ok(_) => eprintln!("cache {} was built from other inputs/settings; rebuilding", cache.display()),
                Err(e) => eprintln!("cache {} is unreadable ({e:#}); rebuilding", cache.display()),
            }
        }
        let data = Self::prepare(records, outcomes, settings)?;
        data.save_h5(cache)?; // its error names the cache
        Ok(data)
    }

    /// Writes the HDF5 cache atomically (temp file + rename).
    pub fn save_h5(&self, path: &Path) -> Result<()> {
        cache::save(self, path)
    }

    /// Reads an HDF5 cache; a missing, corrupt or foreign file is an error naming it.
    pub fn load_h5(path: &Path) -> Result<Self> {
        cache::load(path)
    }

    /// D (41).
    pub fn num_channels(&self) -> usize {
        self.channels.len()
    }

    /// N.
    pub fn len(&self) -> usize {
        self.sequences.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sequences.is_empty()
    }
}
