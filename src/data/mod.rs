//! PhysioNet 2012 data: reading, tensorisation, folds, normalisation and the HDF5 cache.
//!
//! - [`channels`]: the 41 input channels, their order and plausibility ranges.
//! - [`record`]: parsing one record file; [`outcomes`]: `Outcomes-*.txt`.
//! - [`source`]: where the data is (flag / config / `PHYSIONET_DIR`), reading a `.tar.gz` or folder.
//! - [`tensorize`]: a record -> an irregular [`Sequence`] at a time resolution.
//! - [`labels`], [`split`], [`normalize`]: labels, stratified folds, z-score statistics.
//! - [`cache`]: the HDF5 cache; [`report`]: the `prepare` report.
//! - [`batch`]: padded, normalised per-step tensors for the models.

pub mod batch;
pub mod cache;
pub mod channels;
pub mod labels;
pub mod normalize;
pub mod outcomes;
pub mod record;
pub mod report;
pub mod source;
pub mod split;
pub mod tensorize;

pub use cache::InputChecksums;
pub use normalize::Normalizer;
pub use outcomes::{read_outcomes, Outcome};
pub use record::{parse_record_bytes, parse_record_text, LineIssue, LineIssues, Observation, ParsedRecord, RecordFile, SkippedFile};
pub use report::PrepareReport;
pub use source::{read_records, DataPaths, RecordSet};
pub use split::FoldSplit;
pub use tensorize::{sequence_from_record, Sequence};

use anyhow::{Context, Result};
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
    /// D = 41: the 37 series in MODELS.md order, then Age, Gender, Height, ICUType.
    pub channels: Vec<String>,
    /// N sequences sorted by record id (records with an outcome only).
    pub sequences: Vec<Sequence>,
    /// N: [in-hospital death, LoS < 3, ICUType <= 2, ICUType in {2, 4}].
    pub labels: Vec<[f32; 4]>,
    /// N: the static descriptors [Age, Gender, Height, ICUType] in natural units, NaN if not recorded.
    pub statics: Vec<[f32; 4]>,
    /// N: the outcome rows.
    pub outcomes: Vec<Outcome>,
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
        let mut implausible = [0u64; channels::NUM_CHANNELS];
        let mut missing = [0u64; channels::NUM_CHANNELS];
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
            labels.push(labels::labels_for(o, st[3]));
            statics.push(st);
            outcomes.push(*o);
            sequences.push(sequence_from_record(r, settings.resolution_minutes));
        }
        let ids: std::collections::HashSet<u32> = set.records.iter().map(|r| r.record_id).collect();
        let without_record: Vec<u32> = outs.keys().copied().filter(|id| !ids.contains(id)).collect();
        if !without_outcome.is_empty() {
            eprintln!(
                "warning: {} record(s) have no outcome in {} and are left out of the labelled data (first: {:?})",
                without_outcome.len(),
                outcomes_path.display(),
                &without_outcome[..without_outcome.len().min(report::FIRST_IDS)]
            );
        }
        if sequences.is_empty() {
            anyhow::bail!(
                "no record in {} has an outcome in {}",
                records_path.display(),
                outcomes_path.display()
            );
        }
        let deaths: Vec<bool> = labels.iter().map(|l| l[0] > 0.5).collect();
        let folds = split::stratified_folds(&deaths, settings.n_folds, settings.val_fraction_denominator, settings.seed)?;
        let normalizers: Vec<Normalizer> =
            folds.iter().map(|f| Normalizer::fit_sequences(f.train.iter().map(|&i| &sequences[i]), d)).collect();

        // Report.
        let n = sequences.len();
        let total_steps: usize = sequences.iter().map(|s| s.len()).sum();
        let mut obs_steps = vec![0usize; d];
        let mut obs_records = vec![0usize; d];
        for s in &sequences {
            let mut any = vec![false; d];
            for row in s.m.chunks_exact(d) {
                for c in 0..d {
                    if row[c] > 0.0 {
                        obs_steps[c] += 1;
                        any[c] = true;
                    }
                }
            }
            for c in 0..d {
                obs_records[c] += any[c] as usize;
            }
        }
        let no_series: Vec<u32> = sequences.iter().filter(|s| !s.has_series()).map(|s| s.record_id).collect();
        let first = |v: &[u32]| v[..v.len().min(report::FIRST_IDS)].to_vec();
        let tasks = (0..4)
            .map(|t| {
                let p = labels.iter().filter(|l| l[t] > 0.5).count();
                report::TaskReport { task: labels::TASKS[t].to_string(), positives: p, prevalence: p as f64 / n as f64 }
            })
            .collect();
        let skipped_lines_first = set
            .issues
            .iter()
            .flat_map(|f| f.lines.iter().map(move |l| format!("{} line {}: {}, got {:?}", f.file, l.line, l.reason, l.content)))
            .take(report::FIRST_IDS)
            .collect();
        let report = PrepareReport {
            records_path: records_path.display().to_string(),
            outcomes_path: outcomes_path.display().to_string(),
            resolution_minutes: settings.resolution_minutes,
            record_files: set.records.len(),
            outcome_rows: outs.len(),
            records: n,
            deaths: deaths.iter().filter(|&&x| x).count(),
            records_without_outcome: without_outcome.len(),
            records_without_outcome_first: first(&without_outcome),
            outcomes_without_record: without_record.len(),
            outcomes_without_record_first: first(&without_record),
            records_with_no_series: no_series.len(),
            records_with_no_series_first: first(&no_series),
            records_with_nothing_observed: sequences.iter().filter(|s| s.m.iter().all(|&v| v == 0.0)).count(),
            length_of_stay_unknown: outcomes.iter().filter(|o| labels::los_unknown(o)).count(),
            total_steps,
            max_steps: sequences.iter().map(|s| s.len()).max().unwrap_or(0),
            implausible_dropped_total: implausible.iter().sum(),
            lines_skipped: set.lines_skipped(),
            files_with_skipped_lines: set.issues.len(),
            skipped_lines_first,
            files_skipped: set.skipped_files.len(),
            files_skipped_first: set.skipped_files.iter().take(report::FIRST_IDS).map(|f| format!("{}: {}", f.file, f.reason)).collect(),
            outcome_lines_skipped,
            channels: (0..d)
                .map(|c| report::ChannelReport {
                    name: channels::channel_name(c).to_string(),
                    observed_fraction: obs_steps[c] as f64 / total_steps as f64,
                    records_observed_fraction: obs_records[c] as f64 / n as f64,
                    implausible_dropped: implausible[c],
                    recorded_as_missing: missing[c],
                })
                .collect(),
            tasks,
        };
        Ok(Self {
            channels: channels::channel_names(),
            sequences,
            labels,
            statics,
            outcomes,
            folds,
            normalizers,
            settings: settings.clone(),
            input_checksums: InputChecksums { records_sha256: set.sha256.clone(), outcomes_sha256 },
            report,
        })
    }

    /// Uses the HDF5 cache at `cache` if its format, settings and input checksums match;
    /// otherwise prepares from the inputs and (re)writes the cache, saying why on stderr.
    pub fn load_or_prepare(records: &Path, outcomes: &Path, cache: &Path, settings: &PrepSettings) -> Result<Self> {
        tensorize::check_resolution(settings.resolution_minutes)?;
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
        data.save_h5(cache).with_context(|| format!("writing cache {}", cache.display()))?;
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
