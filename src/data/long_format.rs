//! Preparing a long-format dataset described by a [`dataset_card`](super::dataset_card):
//! the rows read by `long_tables.rs` become the same [`PreparedData`] the
//! PhysioNet reader makes (same tensoriser, folds, z-scores, cache, report).
//!
//! Bad input (a missing column, a non-numeric id, time or value, a time outside the window,
//! a variable not in the card, a static variable after time 0, a duplicate observation, an
//! unknown id in outcomes) is an error naming the file, line and column; with `lenient` the
//! row is skipped and counted in the report instead. Values outside a variable's range are
//! dropped and counted, as for PhysioNet.

use super::assemble::{assemble, FoldPlan, Parts};
use super::dataset_card::{CardVariable, LoadedCard};
use super::input_coverage::InputCoverage;
use super::long_tables::{hex, read_outcomes, read_rows, Counts, ReadOutcomes, ReadRows, Row, VariableTable};
use super::online::{LabelRow, OnlineLabels};
pub use super::long_tables::VariableSpec;
use super::record::Observation;
use super::tensorize::{check_resolution, sequence_from_observations, static_means};
use super::{cache, split, InputChecksums, PrepSettings, PreparedData, Sequence};
use anyhow::{bail, Context, Result};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// sha256 over the card's bytes and its observation and statics files: what decides the
/// prepared data besides the outcomes (stored in the cache as `records_sha256`).
pub fn card_checksums(card: &LoadedCard) -> Result<InputChecksums> {
    if card.meds().is_some() {
        return super::meds::checksums(card);
    }
    let mut files = vec![card.observations()?];
    files.extend(card.statics()?);
    let outcomes = card.outcomes()?;
    let o = std::fs::read(&outcomes).with_context(|| format!("cannot read {}", outcomes.display()))?;
    Ok(InputChecksums { records_sha256: files_checksum(&card.bytes, &files)?, outcomes_sha256: hex(Sha256::digest(&o)) })
}

/// sha256 over a tag, the card's bytes and each file's length and bytes.
fn files_checksum(card_bytes: &[u8], files: &[PathBuf]) -> Result<String> {
    let mut h = Sha256::new();
    h.update(b"odegrud-dataset-card\0");
    h.update((card_bytes.len() as u64).to_le_bytes());
    h.update(card_bytes);
    for f in files {
        let bytes = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(hex(h.finalize()))
}

/// The variables of a [`VariableSpec::Derived`] card: those observed in the training split
/// of every fold (the folds depend on the labels only, so they are known before the channels).
fn derive_channels(
    table: &VariableTable,
    by_record: &BTreeMap<u32, &[Row]>,
    labelled: &[u32],
    strata: &[bool],
    settings: &PrepSettings,
) -> Result<Vec<u32>> {
    let folds = split::stratified_folds(strata, settings.n_folds, settings.val_fraction_denominator, settings.seed)?;
    let mut keep: Vec<bool> = vec![true; table.vars.len()];
    for f in &folds {
        let mut seen = vec![false; table.vars.len()];
        for &i in &f.train {
            for r in by_record[&labelled[i]].iter() {
                seen[r.var as usize] = true;
            }
        }
        for (k, s) in keep.iter_mut().zip(seen) {
            *k &= s;
        }
    }
    let mut chosen: Vec<u32> = (0..table.vars.len() as u32).filter(|&v| keep[v as usize]).collect();
    let left_out: Vec<&str> = (0..table.vars.len()).filter(|&v| !keep[v]).map(|v| table.vars[v].name.as_str()).collect();
    if !left_out.is_empty() {
        eprintln!(
            "note: {} variable(s) are not observed in the training split of every fold and are left out: {}",
            left_out.len(),
            left_out.join(", ")
        );
    }
    chosen.sort_by(|&a, &b| table.vars[a as usize].name.cmp(&table.vars[b as usize].name));
    if chosen.len() > super::dataset_card::MAX_VARIABLES {
        bail!("{} variables occur in the data; at most {} are supported: list the ones to use under variables:", chosen.len(), super::dataset_card::MAX_VARIABLES);
    }
    Ok(chosen)
}

/// The rows of each known id (none for an id whose rows were all dropped), by id.
fn rows_by_record<'a>(rows: &'a [Row], ids: &HashSet<u32>) -> BTreeMap<u32, &'a [Row]> {
    let mut by_record: BTreeMap<u32, &[Row]> = ids.iter().map(|&id| (id, &[][..])).collect();
    for chunk in rows.chunk_by(|a, b| a.id == b.id) {
        by_record.insert(chunk[0].id, chunk);
    }
    by_record
}

/// One record's rows tensorised over `channels` (variable indices, in channel order); also
/// returns the observations it was made from. A record with none gets one empty step at t = 0.
fn tensorise(id: u32, rows: &[Row], channel_of: &[u16], d: usize, res: u32) -> (Sequence, Vec<Observation>) {
    let obs: Vec<Observation> = rows
        .iter()
        .filter(|r| channel_of[r.var as usize] <= u8::MAX as u16)
        .map(|r| Observation { minute: r.minute, channel: channel_of[r.var as usize] as u8, value: r.value })
        .collect();
    (sequence_from_observations(id, &obs, d, res), obs)
}

/// Variable index -> channel index (above 255: not a channel).
fn channel_map(channels: &[u32], n_vars: usize) -> Vec<u16> {
    let mut channel_of = vec![u8::MAX as u16 + 1; n_vars];
    for (c, &v) in channels.iter().enumerate() {
        channel_of[v as usize] = c as u16;
    }
    channel_of
}

/// The card's variables (or the spec given) as the reader's starting table.
fn spec_of(card: &LoadedCard) -> VariableSpec {
    match &card.card.variables {
        Some(v) => VariableSpec::Listed(v.clone()),
        None => VariableSpec::Derived,
    }
}

/// Reads a dataset card's files and prepares them (no cache).
pub fn prepare_card(card: &LoadedCard, settings: &PrepSettings) -> Result<PreparedData> {
    if card.meds().is_some() {
        return super::meds::prepare(card, settings);
    }
    prepare_files(card, &card.observations()?, card.statics()?.as_deref(), &card.outcomes()?, spec_of(card), settings)
}

/// As [`prepare_card`] for other files in the card's format (e.g. a new cohort scored by
/// `evaluate --records`), with the channels given by `spec`.
pub fn prepare_files(
    card: &LoadedCard,
    observations: &Path,
    statics: Option<&Path>,
    outcomes: &Path,
    spec: VariableSpec,
    settings: &PrepSettings,
) -> Result<PreparedData> {
    check_resolution(settings.resolution_minutes)?;
    let read = read_rows(card, observations, statics, spec, settings.lenient)?;
    report_dropped(card, &read.counts);
    check_model_inputs(card, observations, &read)?;
    let (outs, outcomes_sha) = read_outcomes(card, outcomes, &read.counts.ids, settings.lenient)?;
    let by_record = rows_by_record(&read.rows, &read.counts.ids);
    let (labelled, labels, without_outcome, online) = if card.is_online() {
        timed_labels(card, outcomes, &outs, &by_record, settings.lenient)?
    } else {
        let (labelled, labels, without_outcome) = one_label_per_record(&outs, &by_record);
        (labelled, labels, without_outcome, None)
    };
    if labelled.is_empty() {
        bail!("no record in {} has all of the labels {:?} in {}", observations.display(), card.card.labels, outcomes.display());
    }
    let strata: Vec<bool> = labels.iter().map(|l| l[0] > 0.5).collect();
    let channels: Vec<u32> = match read.table.spec {
        VariableSpec::Derived => derive_channels(&read.table, &by_record, &labelled, &strata, settings)
            .with_context(|| format!("choosing the channels of {}", observations.display()))?,
        _ => (0..read.table.vars.len() as u32).collect(),
    };
    let channel_of = channel_map(&channels, read.table.vars.len());
    let var = |c: usize| &read.table.vars[channels[c] as usize];
    let static_channels: Vec<usize> = (0..channels.len()).filter(|&c| var(c).is_static).collect();
    let mut sequences = Vec::with_capacity(labelled.len());
    let mut static_rows = Vec::with_capacity(labelled.len());
    for id in &labelled {
        let (seq, obs) = tensorise(*id, by_record[id], &channel_of, channels.len(), settings.resolution_minutes);
        static_rows.push(static_means(&obs, &static_channels));
        sequences.push(seq);
    }
    for l in &outs.issues.lines {
        let word = if super::parquet_text::is_parquet(Path::new(&outs.issues.file)) { "row" } else { "line" };
        eprintln!("warning: {} {word} {}: {}, got {:?}; skipped (--lenient)", outs.issues.file, l.line, l.reason, l.content);
    }
    let mut files = vec![observations.to_path_buf()];
    files.extend(statics.map(Path::to_path_buf));
    let records_sha256 = files_checksum(&card.bytes, &files)?;
    let parts = Parts {
        channels: (0..channels.len()).map(|c| var(c).name.clone()).collect(),
        is_static: (0..channels.len()).map(|c| var(c).is_static).collect(),
        sequences,
        folds: FoldPlan::Records,
        labels,
        label_names: card.card.labels.clone(),
        statics: static_rows,
        static_names: static_channels.iter().map(|&c| var(c).name.clone()).collect(),
        outcomes: Vec::new(),
        online: online.map(|rows| OnlineLabels::from_rows(card.card.labels.clone(), rows)),
        implausible: channels.iter().map(|&v| read.implausible[v as usize]).collect(),
        missing: vec![0; channels.len()],
        records_path: observations.display().to_string(),
        outcomes_path: outcomes.display().to_string(),
        record_files: by_record.len(),
        outcome_rows: outs.rows,
        without_outcome,
        without_record: outs.unknown_ids,
        length_of_stay_unknown: 0,
        issues: read.issues,
        skipped_files: Vec::new(),
        outcome_lines_skipped: outs.issues.count(),
        channels_listed_in: card.card.variables.as_ref().map(|_| format!("dataset card {}'s `variables`", card.path.display())),
    };
    assemble(parts, settings, InputChecksums { records_sha256, outcomes_sha256: outcomes_sha })
}

/// The records with all labels and theirs, and those without (one outcome row per id).
fn one_label_per_record(outs: &ReadOutcomes, by_record: &BTreeMap<u32, &[Row]>) -> (Vec<u32>, Vec<Vec<f32>>, Vec<u32>) {
    let (mut labelled, mut labels, mut without_outcome) = (Vec::new(), Vec::new(), Vec::new());
    for &id in by_record.keys() {
        match outs.labels.get(&id) {
            Some(Some(l)) => {
                labelled.push(id);
                labels.push(l.clone());
            }
            _ => without_outcome.push(id),
        }
    }
    (labelled, labels, without_outcome)
}

/// Records with label rows at times (`online: true`): per record its rows (hours), each
/// stay's any-positive as its label, and the records without a row. A label time before
/// the record's first event (statics included) is an error naming the outcomes file and
/// line (with `lenient`, the row is skipped with a warning): a prediction then would read
/// nothing. A time after the last event is valid: the prediction uses what was seen.
#[allow(clippy::type_complexity)]
fn timed_labels(
    card: &LoadedCard,
    outcomes: &Path,
    outs: &ReadOutcomes,
    by_record: &BTreeMap<u32, &[Row]>,
    lenient: bool,
) -> Result<(Vec<u32>, Vec<Vec<f32>>, Vec<u32>, Option<Vec<Vec<LabelRow>>>)> {
    let (mut labelled, mut per_record, mut without_outcome) = (Vec::new(), Vec::new(), Vec::new());
    let hours = |minutes: f64| minutes / 60.0;
    for (&id, rows) in by_record {
        let first_event = rows.iter().map(|r| f64::from_bits(r.time_bits)).fold(f64::INFINITY, f64::min);
        let mut kept = Vec::new();
        for l in outs.timed.get(&id).into_iter().flatten() {
            if l.minutes < first_event - 1e-9 {
                let seen = if first_event.is_finite() { format!("at {} h", hours(first_event)) } else { "it has none".into() };
                let msg = format!(
                    "{} {}: the label time {} h of id {id} is before the record's first event ({seen}): a prediction \
                     then reads nothing; drop the row, or give the record's events from that time on",
                    outcomes.display(),
                    l.place,
                    hours(l.minutes)
                );
                if !lenient {
                    bail!(msg);
                }
                eprintln!("warning: {msg}; skipped (--lenient)");
                continue;
            }
            kept.push(LabelRow { time: hours(l.minutes) as f32, labels: l.labels.clone() });
        }
        if kept.is_empty() {
            without_outcome.push(id);
        } else {
            labelled.push(id);
            per_record.push(kept);
        }
    }
    if outs.rows_dropped > 0 {
        eprintln!(
            "note: {} label row(s) of {} left out (a missing label, or a time outside the window with drop_outside_window)",
            outs.rows_dropped,
            outcomes.display()
        );
    }
    let online = OnlineLabels::from_rows(card.card.labels.clone(), per_record);
    Ok((labelled, online.stay_labels(), without_outcome, Some(online.rows)))
}

/// For a trained model's channels (a fixed spec): refuses a table that shares none of
/// them and says on stderr how many never occur and how many rows were of other variables.
fn check_model_inputs(card: &LoadedCard, observations: &Path, read: &ReadRows) -> Result<()> {
    let VariableSpec::Fixed(vars) = &read.table.spec else { return Ok(()) };
    let channels: Vec<String> = vars.iter().map(|v| v.name.clone()).collect();
    let mut rows_per_channel = vec![0u64; channels.len()];
    for r in &read.rows {
        rows_per_channel[r.var as usize] += 1;
    }
    // Values dropped as implausible were still that channel's rows.
    for (n, dropped) in rows_per_channel.iter_mut().zip(&read.implausible) {
        *n += dropped;
    }
    let coverage = InputCoverage { channels: &channels, rows_per_channel, unknown: &read.counts.not_inputs };
    if let Some(warning) = coverage.check(&observations.display().to_string(), &card.card.columns.variable)? {
        eprintln!("{warning}");
    }
    Ok(())
}

/// Says on stderr how many rows the card's `drop_*` choices left out.
fn report_dropped(card: &LoadedCard, counts: &Counts) {
    if counts.outside_window > 0 {
        eprintln!(
            "note: {} observation row(s) outside the window [0, {} h] dropped (drop_outside_window in {})",
            counts.outside_window,
            card.card.window_hours,
            card.path.display()
        );
    }
    if counts.other_variables > 0 {
        eprintln!(
            "note: {} observation row(s) of variables not in the card dropped (drop_other_variables in {})",
            counts.other_variables,
            card.path.display()
        );
    }
}

/// Tensorised records of an observation file (no outcomes): for `predict`. Channels are
/// `channels` (a model's inputs, by name); rows of other variables are dropped.
pub fn read_unlabelled(card: &LoadedCard, observations: &Path, channels: &[String], resolution_minutes: u32, lenient: bool) -> Result<(Vec<Sequence>, usize)> {
    let (read, n_vars) = read_model_inputs(card, observations, channels, resolution_minutes, lenient)?;
    let channel_of = channel_map(&(0..n_vars as u32).collect::<Vec<_>>(), n_vars);
    let seqs = rows_by_record(&read.rows, &read.counts.ids)
        .into_iter()
        .map(|(id, rows)| tensorise(id, rows, &channel_of, n_vars, resolution_minutes).0)
        .collect();
    Ok((seqs, skipped_rows(&read)))
}

/// As [`read_unlabelled`], for a model of per-time labels (`online: true`): the records
/// that `label_times` (the outcomes table's layout, `id, time`; label columns, if any, are
/// ignored) gives times for, and each one's times in hours, with the checks of training
/// (a time before the record's first event, two rows of one id at one time, a time outside
/// the window). Also the count of skipped rows.
#[allow(clippy::type_complexity)]
pub fn read_unlabelled_at_times(
    card: &LoadedCard,
    observations: &Path,
    label_times: &Path,
    channels: &[String],
    resolution_minutes: u32,
    lenient: bool,
) -> Result<(Vec<Sequence>, Vec<Vec<f32>>, usize)> {
    if !card.is_online() {
        bail!("dataset card {} has no per-time labels (online: true): predict without label times", card.path.display());
    }
    let (read, n_vars) = read_model_inputs(card, observations, channels, resolution_minutes, lenient)?;
    // The label columns are not read: times only.
    let mut times_card = card.clone();
    times_card.card.labels = Vec::new();
    let (outs, _) = read_outcomes(&times_card, label_times, &read.counts.ids, lenient)?;
    let by_record = rows_by_record(&read.rows, &read.counts.ids);
    let (with_times, _, without, rows) = timed_labels(&times_card, label_times, &outs, &by_record, lenient)?;
    if with_times.is_empty() {
        bail!("no record of {} has a label time in {}", observations.display(), label_times.display());
    }
    if !without.is_empty() {
        eprintln!("note: {} record(s) of {} have no label time in {} and are not scored", without.len(), observations.display(), label_times.display());
    }
    let channel_of = channel_map(&(0..n_vars as u32).collect::<Vec<_>>(), n_vars);
    let seqs = with_times.iter().map(|id| tensorise(*id, by_record[id], &channel_of, n_vars, resolution_minutes).0).collect();
    let times = rows.unwrap_or_default().into_iter().map(|r| r.into_iter().map(|l| l.time).collect()).collect();
    Ok((seqs, times, skipped_rows(&read) + outs.issues.count()))
}

/// A model's input rows of an observation file, checked against its channels.
fn read_model_inputs(card: &LoadedCard, observations: &Path, channels: &[String], resolution_minutes: u32, lenient: bool) -> Result<(ReadRows, usize)> {
    check_resolution(resolution_minutes)?;
    let read = read_rows(card, observations, None, fixed_spec(card, channels), lenient)?;
    report_dropped(card, &read.counts);
    check_model_inputs(card, observations, &read)?;
    let n_vars = read.table.vars.len();
    Ok((read, n_vars))
}

fn skipped_rows(read: &ReadRows) -> usize {
    read.issues.iter().map(|i| i.count()).sum()
}

/// A trained model's channels as a [`VariableSpec::Fixed`], with the card's ranges and
/// static flags where it lists the variable.
pub fn fixed_spec(card: &LoadedCard, channels: &[String]) -> VariableSpec {
    let listed: HashMap<&str, &CardVariable> =
        card.card.variables.iter().flatten().map(|v| (v.name.as_str(), v)).collect();
    VariableSpec::Fixed(
        channels
            .iter()
            .map(|n| listed.get(n.as_str()).map(|v| (*v).clone()).unwrap_or(CardVariable { name: n.clone(), range: None, is_static: false }))
            .collect(),
    )
}

/// Uses the HDF5 cache at `cache` if it was built from the same card, files and settings;
/// otherwise prepares and (re)writes it, saying why on stderr.
pub fn load_or_prepare_card(card: &LoadedCard, cache_path: &Path, settings: &PrepSettings) -> Result<PreparedData> {
    check_resolution(settings.resolution_minutes)?;
    cache::ensure_replaceable(cache_path)?;
    if cache_path.exists() {
        let want = card_checksums(card)?;
        let settings = &super::meds::effective_settings(card, settings)?;
        match cache::read_header(cache_path) {
            Ok((s, c)) if s == *settings && c == want => match cache::load(cache_path) {
                Ok(d) => return Ok(d),
                Err(e) => eprintln!("cache {} is unreadable ({e:#}); rebuilding", cache_path.display()),
            },
            Ok(_) => eprintln!("cache {} was built from other inputs/settings; rebuilding", cache_path.display()),
            Err(e) => eprintln!("cache {} is unreadable ({e:#}); rebuilding", cache_path.display()),
        }
    }
    let data = prepare_card(card, settings)?;
    cache::save(&data, cache_path)?; // its error names the cache
    Ok(data)
}
