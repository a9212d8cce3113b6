//! MEDS (the Medical Event Data Standard, 0.4) as a dataset: a `meds:` dataset card names a
//! MEDS root and one task's label folder, and each label row becomes a sample whose input
//! is the subject's events in the `window_hours` before its prediction time (docs/meds.md).
//!
//! - `file_walk.rs`: the parquet files of a folder, each once, links up the tree refused.
//! - `parquet_table.rs`: typed columns of a parquet file, errors naming file, row group, column.
//! - `labels.rs`: the label rows, sorted by subject and prediction time (sample id = index).
//! - `events.rs`: the data shards streamed into the samples' windows.
//! - `episodes.rs`: per-time labels (`online: true`): a subject's label rows as sequences.
//! - here: channels (listed in the card, or the top K of the training split), the samples
//!   tensorised with the long-format reader's tensoriser, folds grouped by subject, and the
//!   shared tail (`assemble`): z-scores, cache, report are those of every other dataset.
//!
//! Channel names say where a channel's values come from: `CODE` (timed events' values),
//! `CODE (count)` (timed events without a value, counted per step), `CODE (static)` and
//! `CODE (static count)` (null-time events, at the window's start), and `age (MEDS_BIRTH)`.
//! A listed variable with `static: true` and a plain name reads the code's static values.

mod episodes;
mod events;
mod file_walk;
mod labels;
pub mod parquet_table;
pub mod predictions;
pub mod splits;

pub use events::Kind;
pub use labels::{read_labels, Label, Labels};

use super::assemble::{assemble, FoldPlan, Parts};
use super::dataset_card::{CardVariable, LoadedCard, MedsFiles, MedsSplits};
use super::tensorize::static_means;
use super::long_tables::hex;
use super::record::Observation;
use super::tensorize::{check_resolution, sequence_from_observations};
use super::{FoldSplit, InputChecksums, PrepSettings, PreparedData, Sequence};
use anyhow::{bail, Context, Result};
use episodes::Episode;
use events::{EventRow, Lookback, WindowedEvents, BIRTH_CODE};
use super::online::OnlineLabels;
use parquet_table::parquet_files;
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A timestamp (microseconds since the epoch) as `YYYY-MM-DD HH:MM:SS` (UTC), for messages.
pub fn format_time(us: i64) -> String {
    let secs = us.div_euclid(1_000_000);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// The channel name of a (code, kind) pair.
pub fn channel_name(code: &str, kind: Kind) -> String {
    match kind {
        Kind::Value => code.to_string(),
        Kind::Count => format!("{code} (count)"),
        Kind::StaticValue => format!("{code} (static)"),
        Kind::StaticCount => format!("{code} (static count)"),
        Kind::Age => format!("age ({BIRTH_CODE})"),
    }
}

/// The (code, kind) a channel reads, from its name (the inverse of [`channel_name`]); a
/// plain name of a `static` variable reads the code's static values.
pub fn channel_source(name: &str, is_static: bool) -> (String, Kind) {
    if name == channel_name("", Kind::Age) {
        return (BIRTH_CODE.to_string(), Kind::Age);
    }
    for kind in [Kind::StaticCount, Kind::StaticValue, Kind::Count] {
        let suffix = channel_name("", kind);
        if let Some(code) = name.strip_suffix(&suffix) {
            return (code.to_string(), kind);
        }
    }
    (name.to_string(), if is_static { Kind::StaticValue } else { Kind::Value })
}

fn meds_of(card: &LoadedCard) -> Result<&MedsFiles> {
    card.meds().with_context(|| format!("dataset card {} has no meds: section", card.path.display()))
}

/// The dataset root and label folder of a `meds:` card, resolved against the card's folder.
pub fn paths(card: &LoadedCard) -> Result<(PathBuf, PathBuf)> {
    let m = meds_of(card)?;
    Ok((card.resolve(&m.dataset), card.resolve(&m.labels)))
}

/// The dataset's `subject_splits.parquet` when the card's `meds.splits` uses it.
pub fn subject_splits_file(card: &LoadedCard) -> Result<Option<PathBuf>> {
    let m = meds_of(card)?;
    let (dataset, _) = paths(card)?;
    let file = splits::path(&dataset);
    Ok(match m.splits {
        MedsSplits::Folds => None,
        MedsSplits::Auto => file.is_file().then_some(file),
        MedsSplits::SubjectSplits if file.is_file() => Some(file),
        MedsSplits::SubjectSplits => bail!(
            "dataset card {} sets meds.splits: subject_splits, but {} does not exist: add it, or use meds.splits: folds",
            card.path.display(),
            file.display()
        ),
    })
}

/// The settings a card's prepared data carries: one fold when the dataset's own split is used.
pub fn effective_settings(card: &LoadedCard, settings: &PrepSettings) -> Result<PrepSettings> {
    let mut s = settings.clone();
    if card.meds().is_some() && subject_splits_file(card)?.is_some() {
        s.n_folds = 1;
    }
    Ok(s)
}

/// sha256 over the card and every data shard (`records_sha256`) and over the label files.
pub fn checksums(card: &LoadedCard) -> Result<InputChecksums> {
    let (dataset, labels) = paths(card)?;
    let digest = |tag: &[u8], files: &[PathBuf]| -> Result<String> {
        let mut h = Sha256::new();
        h.update(tag);
        h.update((card.bytes.len() as u64).to_le_bytes());
        h.update(&card.bytes);
        for f in files {
            let bytes = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
            h.update((f.to_string_lossy().len() as u64).to_le_bytes());
            h.update(f.to_string_lossy().as_bytes());
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
        Ok(hex(h.finalize()))
    };
    let mut data = parquet_files(&dataset.join("data"), "MEDS data folder")?;
    data.extend(subject_splits_file(card)?);
    Ok(InputChecksums {
        records_sha256: digest(b"odegrud-meds-data\0", &data)?,
        outcomes_sha256: digest(b"odegrud-meds-labels\0", &parquet_files(&labels, "MEDS label folder")?)?,
    })
}

/// The (subject_id, prediction_time) of every sample id of the card's labels.
pub fn sample_keys(card: &LoadedCard) -> Result<Vec<(i64, i64)>> {
    let (_, labels) = paths(card)?;
    Ok(read_labels(&labels)?.rows.iter().map(|l| (l.subject_id, l.prediction_time)).collect())
}

/// A card with `online: true`: its label rows grouped into episodes, and those as the
/// samples the event reader fills (one per episode, reaching back to its start).
struct OnlineSamples {
    episodes: Vec<Episode>,
    samples: Labels,
    lookback: Vec<u32>,
}

impl OnlineSamples {
    fn of(labels: &Labels, window_minutes: u32) -> Self {
        let usable: Vec<bool> = labels.rows.iter().map(|l| l.value.is_some()).collect();
        let episodes = episodes::episodes(labels, &usable, window_minutes);
        let (samples, lookback) = episodes::as_samples(&episodes, labels);
        Self { episodes, samples, lookback }
    }
}

/// A card with `online: true`: per sample id (episode) the (subject_id, prediction_time) of
/// each of its label rows, in time order, as the prepared data's label rows are.
pub fn online_keys(card: &LoadedCard) -> Result<Vec<Vec<(i64, i64)>>> {
    let (_, labels_dir) = paths(card)?;
    let labels = read_labels(&labels_dir)?;
    let online = OnlineSamples::of(&labels, card.window_minutes().round() as u32);
    let key = |i: usize| (labels.rows[i].subject_id, labels.rows[i].prediction_time);
    Ok(online.episodes.iter().map(|e| e.labels.iter().map(|&i| key(i)).collect()).collect())
}

/// One chosen channel: its name, whether it is static, and its plausibility range.
struct Channel {
    var: CardVariable,
    kind: Kind,
}

/// Prepares a `meds:` card's dataset and task (no cache).
pub fn prepare(card: &LoadedCard, settings: &PrepSettings) -> Result<PreparedData> {
    check_resolution(settings.resolution_minutes)?;
    let settings = &effective_settings(card, settings)?;
    let m = meds_of(card)?;
    let (dataset, labels_dir) = paths(card)?;
    let all_labels = read_labels(&labels_dir)?;
    let window_minutes = (card.window_minutes()).round() as u32;
    // A card with `online: true`: the samples are the subjects' episodes, not the label rows.
    let online = card.is_online().then(|| OnlineSamples::of(&all_labels, window_minutes));
    let labels = online.as_ref().map_or(&all_labels, |o| &o.samples);
    let usable: Vec<bool> = labels.rows.iter().map(|l| l.value.is_some()).collect();
    let lookback = online.as_ref().map_or(Lookback::Same(window_minutes), |o| Lookback::PerSample(&o.lookback));
    let events = events::read_windows(&dataset, labels, &usable, lookback)?;
    // Samples: a label and a subject with events (others are counted, as outcomes without a record).
    let mut kept: Vec<usize> = Vec::new();
    let (mut without_label, mut without_events) = (Vec::new(), Vec::new());
    for (i, l) in labels.rows.iter().enumerate() {
        if l.value.is_none() {
            without_label.push(i as u32);
        } else if !events.subjects_seen.contains(&l.subject_id) {
            without_events.push(i as u32);
        } else {
            kept.push(i);
        }
    }
    if kept.is_empty() {
        bail!(
            "no label in {} has a boolean_value and a subject with events in {}",
            labels_dir.display(),
            dataset.join("data").display()
        );
    }
    if !without_events.is_empty() {
        eprintln!(
            "warning: {} label(s) are of subjects with no event in {} and are left out (first sample ids: {:?})",
            without_events.len(),
            dataset.join("data").display(),
            &without_events[..without_events.len().min(5)]
        );
    }
    let split_file = subject_splits_file(card)?;
    let split_of = split_file.as_deref().map(splits::read).transpose()?;
    if let (Some(file), Some(split_of)) = (&split_file, &split_of) {
        let before = kept.len();
        kept.retain(|&i| split_of.contains_key(&labels.rows[i].subject_id));
        if kept.len() < before {
            eprintln!("warning: {} sample(s) are of subjects {} does not list and are left out", before - kept.len(), file.display());
        }
    }
    let strata: Vec<bool> = kept.iter().map(|&i| labels.rows[i].value == Some(true)).collect();
    let subjects: Vec<i64> = kept.iter().map(|&i| labels.rows[i].subject_id).collect();
    let folds = match (&split_file, &split_of) {
        (Some(file), Some(split_of)) => vec![given_fold(&subjects, split_of, file)?],
        _ => FoldPlan::Grouped(subjects.iter().map(|&s| s as u64).collect())
            .folds(&strata, settings)
            .with_context(|| format!("splitting the samples of {} into folds", labels_dir.display()))?,
    };
    let channels = match &card.card.variables {
        Some(vars) => listed_channels(vars),
        None => top_channels(&events, &kept, &folds, m.top_k_codes),
    };
    let (sequences, statics, implausible) = tensorise(&events, &kept, &channels, settings.resolution_minutes);
    report_counts(&events, &channels);
    let static_channels: Vec<usize> = (0..channels.len()).filter(|&c| channels[c].var.is_static).collect();
    let parts = Parts {
        channels: channels.iter().map(|c| c.var.name.clone()).collect(),
        is_static: channels.iter().map(|c| c.var.is_static).collect(),
        sequences,
        folds: FoldPlan::Made(folds),
        labels: strata.iter().map(|&y| vec![y as u8 as f32]).collect(),
        label_names: card.card.labels.clone(),
        statics,
        static_names: static_channels.iter().map(|&c| channels[c].var.name.clone()).collect(),
        outcomes: Vec::new(),
        online: online.map(|o| {
            let rows = kept.iter().map(|&i| o.episodes[i].label_rows(&all_labels)).collect();
            OnlineLabels::from_rows(card.card.labels.clone(), rows)
        }),
        implausible,
        missing: vec![0; channels.len()],
        records_path: dataset.display().to_string(),
        outcomes_path: labels_dir.display().to_string(),
        record_files: events.shards.len(),
        outcome_rows: all_labels.rows.len(),
        without_outcome: without_label,
        without_record: without_events,
        length_of_stay_unknown: 0,
        issues: Vec::new(),
        skipped_files: Vec::new(),
        outcome_lines_skipped: 0,
        channels_listed_in: card.card.variables.as_ref().map(|_| format!("dataset card {}'s `variables`", card.path.display())),
    };
    assemble(parts, settings, checksums(card)?)
}

/// The samples a trained model scores: every label row of a subject with events (its
/// `boolean_value` may be null), over the model's channels, read and tensorised as in
/// training. `dataset` and `labels_dir` may be other than the card's.
pub struct MedsSamples {
    /// (subject_id, prediction_time) of each label row; a sample's id indexes it.
    pub keys: Vec<(i64, i64)>,
    /// The label of each label row, if any.
    pub labels: Vec<Option<bool>>,
    /// One sequence per scored sample; `record_id` is the sample id (a card with
    /// `online: true`: the episode's index).
    pub sequences: Vec<Sequence>,
    /// A card with `online: true`: per sequence, its label rows in time order, each as
    /// (index into `keys`, hours since the sequence's start).
    pub online: Option<Vec<Vec<(usize, f32)>>>,
    /// Label rows left out because their subject has no event in the dataset.
    pub without_events: usize,
}

impl MedsSamples {
    /// The label rows scored, in prediction order (indices into `keys`): one per sequence,
    /// or in an online card each sequence's label rows in time order.
    pub fn scored_rows(&self) -> Vec<usize> {
        match &self.online {
            Some(rows) => rows.iter().flatten().map(|&(i, _)| i).collect(),
            None => self.sequences.iter().map(|s| s.record_id as usize).collect(),
        }
    }

    /// An online card's label times of each sequence (hours), as a model predicts at them.
    pub fn label_times(&self) -> Option<Vec<Vec<f32>>> {
        self.online.as_ref().map(|rows| rows.iter().map(|r| r.iter().map(|&(_, t)| t).collect()).collect())
    }
}

/// Reads `dataset` and `labels_dir` into the samples of a model trained on `card` with
/// inputs `channels` (the model's, in order).
pub fn read_samples(card: &LoadedCard, dataset: &Path, labels_dir: &Path, channels: &[String], resolution_minutes: u32) -> Result<MedsSamples> {
    check_resolution(resolution_minutes)?;
    let labels = read_labels(labels_dir)?;
    let window_minutes = card.window_minutes().round() as u32;
    // A card with `online: true`: every label row is scored (its value may be null), so
    // the episodes are made of all of them, as training made them of the labelled ones.
    let usable = vec![true; labels.rows.len()];
    let episodes = card.is_online().then(|| episodes::episodes(&labels, &usable, window_minutes));
    let episode_samples = episodes.as_ref().map(|e| episodes::as_samples(e, &labels));
    let (samples, lookback) = match &episode_samples {
        Some((samples, lookback)) => (samples, Lookback::PerSample(lookback)),
        None => (&labels, Lookback::Same(window_minutes)),
    };
    let events = events::read_windows(dataset, samples, &vec![true; samples.rows.len()], lookback)?;
    let chosen = model_channels(card, channels)?;
    let kept: Vec<usize> = (0..samples.rows.len()).filter(|&i| events.subjects_seen.contains(&samples.rows[i].subject_id)).collect();
    if kept.is_empty() {
        bail!("no label in {} is of a subject with events in {}", labels_dir.display(), dataset.join("data").display());
    }
    let scored: usize = match &episodes {
        Some(e) => kept.iter().map(|&i| e[i].labels.len()).sum(),
        None => kept.len(),
    };
    let without_events = labels.rows.len() - scored;
    if without_events > 0 {
        eprintln!("warning: {without_events} label(s) are of subjects with no event in {} and are not scored", dataset.join("data").display());
    }
    report_counts(&events, &chosen);
    let (sequences, _, _) = tensorise(&events, &kept, &chosen, resolution_minutes);
    let online = episodes.map(|e| {
        kept.iter().map(|&i| e[i].labels.iter().zip(e[i].label_rows(&labels)).map(|(&row, l)| (row, l.time)).collect()).collect()
    });
    Ok(MedsSamples {
        keys: labels.rows.iter().map(|l| (l.subject_id, l.prediction_time)).collect(),
        labels: labels.rows.iter().map(|l| l.value).collect(),
        sequences,
        online,
        without_events,
    })
}

/// A model's channels with the (code, kind) each reads: the card's variables when it lists
/// them (their ranges apply, as in training), else the names' own sources.
fn model_channels(card: &LoadedCard, channels: &[String]) -> Result<Vec<Channel>> {
    let chosen = match &card.card.variables {
        Some(vars) => listed_channels(vars),
        None => channels
            .iter()
            .map(|name| {
                let (_, kind) = channel_source(name, false);
                Channel { var: CardVariable { name: name.clone(), range: None, is_static: kind.is_static() }, kind }
            })
            .collect(),
    };
    let names: Vec<&str> = chosen.iter().map(|c| c.var.name.as_str()).collect();
    if names != channels {
        bail!(
            "the dataset card {} lists channels {:?}, the model has {:?}: use the card the model was trained with",
            card.path.display(),
            names,
            channels
        );
    }
    Ok(chosen)
}

/// The one fold of the dataset's split; each of its three parts must hold a sample.
fn given_fold(subjects: &[i64], split_of: &HashMap<i64, usize>, file: &Path) -> Result<FoldSplit> {
    let (fold, _) = splits::fold_of(subjects, split_of);
    for (part, name) in [(&fold.train, splits::SPLITS[0]), (&fold.val, splits::SPLITS[1]), (&fold.test, splits::SPLITS[2])] {
        if part.is_empty() {
            bail!(
                "{}: no labelled sample is of a `{name}` subject, so that part of the split is empty: \
                 check the labels against the split, or set meds.splits: folds in the card",
                file.display()
            );
        }
    }
    Ok(fold)
}

/// The card's variables, with the (code, kind) each reads.
fn listed_channels(vars: &[CardVariable]) -> Vec<Channel> {
    vars.iter()
        .map(|v| {
            let (_, kind) = channel_source(&v.name, v.is_static);
            Channel { var: CardVariable { is_static: kind.is_static(), ..v.clone() }, kind }
        })
        .collect()
}

/// The `k` keys with the most events in the training split of every fold (ranked by the
/// least count over the folds), ties broken by name; the channels sorted by name.
fn top_channels(events: &WindowedEvents, kept: &[usize], folds: &[FoldSplit], k: usize) -> Vec<Channel> {
    let mut position: HashMap<u32, usize> = HashMap::new();
    for (pos, &i) in kept.iter().enumerate() {
        position.insert(i as u32, pos);
    }
    let mut train_of = vec![0u64; kept.len()]; // bit f: training sample of fold f
    for (f, fold) in folds.iter().enumerate() {
        for &pos in &fold.train {
            train_of[pos] |= 1 << f;
        }
    }
    let mut counts = vec![vec![0u64; folds.len()]; events.keys.len()];
    for r in &events.rows {
        let Some(&pos) = position.get(&r.sample) else { continue };
        let bits = train_of[pos];
        for (f, c) in counts[r.key as usize].iter_mut().enumerate() {
            *c += (bits >> f) & 1;
        }
    }
    let mut ranked: Vec<(u64, String, usize)> = (0..events.keys.len())
        .map(|key| {
            let (code, kind) = &events.keys[key];
            (counts[key].iter().copied().min().unwrap_or(0), channel_name(code, *kind), key)
        })
        .filter(|(n, _, _)| *n > 0)
        .collect();
    ranked.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    let left_out = ranked.len().saturating_sub(k);
    ranked.truncate(k);
    if left_out > 0 {
        eprintln!("note: {left_out} less frequent code channel(s) left out (meds.top_k_codes = {k})");
    }
    ranked.sort_by(|a, b| a.1.cmp(&b.1));
    ranked
        .into_iter()
        .map(|(_, name, key)| {
            let kind = events.keys[key].1;
            Channel { var: CardVariable { name, range: None, is_static: kind.is_static() }, kind }
        })
        .collect()
}

/// Each kept sample's rows as a sequence over `channels` (count channels: events per step;
/// values outside a listed range dropped and counted per channel); also its static values.
fn tensorise(events: &WindowedEvents, kept: &[usize], channels: &[Channel], res: u32) -> (Vec<Sequence>, Vec<Vec<f32>>, Vec<u64>) {
    let want: HashMap<(&str, Kind), usize> =
        channels.iter().enumerate().map(|(c, ch)| ((channel_code(ch), ch.kind), c)).collect();
    let channel_of: Vec<Option<usize>> =
        events.keys.iter().map(|(code, kind)| want.get(&(code.as_str(), *kind)).copied()).collect();
    let mut implausible = vec![0u64; channels.len()];
    let mut by_sample: HashMap<u32, Vec<&EventRow>> = HashMap::new();
    for r in &events.rows {
        by_sample.entry(r.sample).or_default().push(r);
    }
    let d = channels.len();
    let static_channels: Vec<usize> = (0..d).filter(|&c| channels[c].var.is_static).collect();
    let (mut sequences, mut statics) = (Vec::with_capacity(kept.len()), Vec::with_capacity(kept.len()));
    for &i in kept {
        let mut obs: Vec<Observation> = Vec::new();
        let mut counted: HashMap<(u32, usize), f32> = HashMap::new();
        for r in by_sample.get(&(i as u32)).into_iter().flatten() {
            let Some(c) = channel_of[r.key as usize] else { continue };
            if channels[c].kind.is_count() {
                *counted.entry((r.minute as u32 / res, c)).or_default() += 1.0;
            } else if channels[c].var.range.is_none_or(|[lo, hi]| r.value >= lo && r.value <= hi) {
                obs.push(Observation { minute: r.minute, channel: c as u8, value: r.value });
            } else {
                implausible[c] += 1;
            }
        }
        let mut counts: Vec<_> = counted.into_iter().collect();
        counts.sort_by_key(|&((bin, c), _)| (bin, c));
        obs.extend(counts.into_iter().map(|((bin, c), n)| Observation { minute: (bin * res) as u16, channel: c as u8, value: n }));
        statics.push(static_means(&obs, &static_channels));
        sequences.push(sequence_from_observations(i as u32, &obs, d, res));
    }
    (sequences, statics, implausible)
}

fn channel_code(ch: &Channel) -> &str {
    let name = ch.var.name.as_str();
    match ch.kind {
        Kind::Age => BIRTH_CODE,
        Kind::Value | Kind::StaticValue if !name.ends_with(&channel_name("", ch.kind)) => name,
        kind => name.strip_suffix(&channel_name("", kind)).unwrap_or(name),
    }
}

/// Says on stderr what reading dropped.
fn report_counts(events: &WindowedEvents, _channels: &[Channel]) {
    let c = &events.counts;
    eprintln!(
        "MEDS: {} events of {} subjects in {} shard(s); {} outside every labelled window (not kept){}",
        c.events,
        c.subjects,
        events.shards.len(),
        c.outside_windows,
        if c.non_finite > 0 { format!("; {} non-finite numeric_value(s) dropped", c.non_finite) } else { String::new() }
    );
}

/// The data shard paths of a MEDS root (for tools and tests).
pub fn shards(dataset: &Path) -> Result<Vec<PathBuf>> {
    parquet_files(&dataset.join("data"), "MEDS data folder")
}
