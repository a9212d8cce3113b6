//! `odegrud predict`: probabilities per record from an exported model file.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use candle_core::Device;

use crate::data::channels::channel_names;
use crate::data::{parse_record_bytes, read_records, sequence_from_record, ParsedRecord, RecordFile, Sequence};
use crate::data::long_format;
use crate::data::meds::{self, MedsSamples};
use crate::data::parquet_text::is_parquet;
use crate::train::outputs::ensure_replaceable;
use crate::ensemble::ModelFile;
use crate::train::session::model_dataset_card;
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Model file written by `odegrud export` (an ensemble's: the mean of its members' probabilities).
    #[arg(long)]
    pub model: PathBuf,
    /// A record file (<RecordID>.txt), a folder of them, or a .tar.gz / .tar archive of
    /// them; for a model trained on a dataset card, an observations table in the card's
    /// format (read with the copy of the dataset card the model carries); for a model
    /// trained on a MEDS card, a MEDS dataset root (with --labels).
    #[arg(long)]
    pub record: PathBuf,
    /// MEDS models: the label folder whose rows (subject, prediction time) are scored (a
    /// card with `online: true`: each subject's rows as episodes, one pass each).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// MEDS models: also write the predictions as FILE.parquet in the schema
    /// `meds-evaluation` reads (docs/meds.md).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Models of per-time labels (a card with `online: true`): a table `id, time` in the
    /// card's outcomes layout (label columns, if any, are ignored): one prediction per row,
    /// from the record's events before that time.
    #[arg(long, value_name = "FILE")]
    pub label_times: Option<PathBuf>,
    /// Skip malformed lines and unreadable files (counted on stderr) instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Print JSON lines instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// True when the file starts like a gzip stream or a tar archive.
fn looks_like_archive(path: &Path) -> bool {
    let mut head = [0u8; 265];
    let n = std::fs::File::open(path).and_then(|mut f| std::io::Read::read(&mut f, &mut head)).unwrap_or(0);
    head[..n].starts_with(&[0x1f, 0x8b]) || (n >= 262 && &head[257..262] == b"ustar")
}

/// The records under `path`: one record file, a folder of them, or a .tar.gz / .tar
/// archive (read as `prepare` reads it), sorted by record id. Lenient mode skips (and
/// lists on stderr) malformed lines and files that are not UTF-8, empty or no record.
fn read_inputs(path: &Path, lenient: bool) -> Result<Vec<ParsedRecord>> {
    let usage = "give a record file (.txt), a folder of them, or a .tar.gz / .tar archive of them";
    if path.is_file() && !looks_like_archive(path) {
        if path.extension().is_none_or(|e| e != "txt") {
            anyhow::bail!("{} is neither a record file (.txt) nor an archive: {usage}", path.display());
        }
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        return match parse_record_bytes(&path.display().to_string(), &bytes, lenient)? {
            RecordFile::Record(rec, issues) => {
                if !issues.is_empty() {
                    eprintln!("{}: skipped {} malformed line(s)", path.display(), issues.count());
                }
                Ok(vec![rec])
            }
            RecordFile::Skipped(s) => anyhow::bail!("{}: {}: nothing to predict", s.file, s.reason),
        };
    }
    if !path.exists() {
        anyhow::bail!("cannot read {}: it does not exist; {usage}", path.display());
    }
    let set = read_records(path, lenient)?;
    for issues in &set.issues {
        eprintln!("{}: skipped {} malformed line(s)", issues.file, issues.count());
    }
    if !set.skipped_files.is_empty() {
        eprintln!("skipped {} file(s) that could not be read as records (--lenient)", set.skipped_files.len());
    }
    Ok(set.records)
}

/// The PhysioNet records under `path` (see [`read_inputs`]), tensorised.
fn physionet_sequences(path: &Path, resolution_minutes: u32, lenient: bool) -> Result<Vec<Sequence>> {
    let mut seqs = Vec::new();
    for rec in read_inputs(path, lenient)? {
        if !rec.has_series() {
            eprintln!(
                "warning: {} (record {}) has no time-series value: its probability rests on the descriptors alone",
                rec.name, rec.record_id
            );
        }
        seqs.push(sequence_from_record(&rec, resolution_minutes));
    }
    Ok(seqs)
}

/// Per-record probabilities (record id, K probabilities) for the files under `path`.
pub fn predict_files(model_path: &Path, path: &Path, lenient: bool) -> Result<(Vec<String>, Vec<(u32, Vec<f64>)>)> {
    let model = ModelFile::load(model_path, &Device::Cpu)?;
    predict_with(&model, model_path, path, lenient)
}

/// [`predict_files`] with the model file already loaded (from `model_path`, named in messages).
pub fn predict_with(model: &ModelFile, model_path: &Path, path: &Path, lenient: bool) -> Result<(Vec<String>, Vec<(u32, Vec<f64>)>)> {
    let card = &model.lead().card;
    let (seqs, names) = match model_dataset_card(card, &model_path.display().to_string())? {
        // A model trained on a dataset card reads an observations table in the card's format.
        Some(dataset) if dataset.meds().is_some() => anyhow::bail!(
            "{} was trained on the MEDS card {}: give a MEDS dataset root as --record and its label folder as \
             --labels (docs/meds.md)",
            model_path.display(),
            dataset.path.display()
        ),
        Some(dataset) => {
            let (seqs, skipped) =
                long_format::read_unlabelled(&dataset, path, &card.channels, card.config.data.resolution_minutes, lenient)?;
            if skipped > 0 {
                eprintln!("{}: skipped {skipped} malformed row(s)", path.display());
            }
            (seqs, card.channels.clone())
        }
        None => (physionet_sequences(path, card.config.data.resolution_minutes, lenient)?, channel_names()),
    };
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let k = card.dims.tasks;
    let probs = model.predict(&refs, &names)?;
    let rows = seqs.iter().enumerate().map(|(i, s)| (s.record_id, probs[i * k..(i + 1) * k].to_vec())).collect();
    Ok((card.task_names.clone(), rows))
}

/// One prediction at a label time: record id, time (hours) and K probabilities.
pub type TimedPrediction = (u32, f32, Vec<f64>);

/// An online model's predictions at the label times of `label_times` for the records of the
/// observation table `path` (a model trained on a long-format card with `online: true`).
pub fn predict_at_times_with(model: &ModelFile, model_path: &Path, path: &Path, label_times: &Path, lenient: bool) -> Result<(Vec<String>, Vec<TimedPrediction>)> {
    let card = &model.lead().card;
    let dataset = model_dataset_card(card, &model_path.display().to_string())?;
    if let Some(meds_card) = dataset.as_ref().filter(|c| c.meds().is_some()) {
        bail!(
            "{} was trained on the MEDS card {}: its label times are the rows of a label folder; give it as --labels \
             (with the MEDS dataset root as --record) instead of --label-times",
            model_path.display(),
            meds_card.path.display()
        );
    }
    let Some(dataset) = dataset.filter(|c| c.is_online()) else {
        bail!(
            "{} does not predict at label times (it was not trained on per-time labels of a long-format card, \
             online: true): drop --label-times",
            model_path.display()
        );
    };
    let res = card.config.data.resolution_minutes;
    let (seqs, times, skipped) = long_format::read_unlabelled_at_times(&dataset, path, label_times, &card.channels, res, lenient)?;
    if skipped > 0 {
        eprintln!("skipped {skipped} malformed row(s) (--lenient)");
    }
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let probs = model.predict_at_label_times(&refs, &times, &card.channels)?;
    let k = card.dims.tasks;
    let rows = seqs
        .iter()
        .zip(&times)
        .flat_map(|(s, ts)| ts.iter().map(move |&t| (s.record_id, t)))
        .zip(probs.chunks(k))
        .map(|((id, t), p)| (id, t, p.to_vec()))
        .collect();
    Ok((card.task_names.clone(), rows))
}

/// Scores the label rows of a MEDS dataset with a model trained on a MEDS card: the
/// samples and one probability per scored label row, in [`MedsSamples::scored_rows`]'
/// order (a card with `online: true`: each episode's rows from one pass).
pub fn predict_meds(model: &ModelFile, model_path: &Path, dataset: &Path, labels: &Path) -> Result<(MedsSamples, Vec<f64>)> {
    let card = &model.lead().card;
    let Some(meds_card) = model_dataset_card(card, &model_path.display().to_string())?.filter(|c| c.meds().is_some()) else {
        bail!("{} was not trained on a MEDS card: --labels is for MEDS models (drop it)", model_path.display());
    };
    if card.dims.tasks != 1 {
        bail!("{}: a MEDS model has one task, this one has {}", model_path.display(), card.dims.tasks);
    }
    let samples = meds::read_samples(&meds_card, dataset, labels, &card.channels, card.config.data.resolution_minutes)?;
    let refs: Vec<&Sequence> = samples.sequences.iter().collect();
    let probs = match samples.label_times() {
        Some(times) => model.predict_at_label_times(&refs, &times, &card.channels)?,
        None => model.predict(&refs, &card.channels)?,
    };
    Ok((samples, probs))
}

fn run_meds(args: &PredictArgs, labels: &Path) -> Result<()> {
    if let Some(out) = &args.out {
        if !is_parquet(out) {
            bail!("--out {} : MEDS predictions are parquet; give a path ending in .parquet", out.display());
        }
        ensure_replaceable(out, "a MEDS predictions file", &[], meds::predictions::is_predictions_file, "--out")?;
    }
    let model = ModelFile::load(&args.model, &Device::Cpu)?;
    let (samples, probs) = predict_meds(&model, &args.model, &args.record, labels)?;
    let ids: Vec<u32> = samples.scored_rows().into_iter().map(|i| i as u32).collect();
    if let Some(out) = &args.out {
        // The label rows' values go into `boolean_value` so that meds-evaluation scores the
        // file as it is; the column is all or nothing, so one row without a value leaves it null.
        let truth: Option<Vec<f64>> = ids.iter().map(|&id| samples.labels[id as usize].map(|y| y as u8 as f64)).collect();
        if truth.is_none() && samples.labels.iter().any(Option::is_some) {
            eprintln!("note: some label rows have no boolean_value, so {}'s boolean_value column is left null", out.display());
        }
        meds::predictions::write(out, &samples.keys, &ids, truth.as_deref(), &probs)?;
        eprintln!("wrote {} ({} samples)", out.display(), ids.len());
    }
    let task = &model.lead().card.task_names[0];
    if !args.json {
        println!("subject_id\tprediction_time\t{task}");
    }
    for (id, p) in ids.iter().zip(&probs) {
        let (subject, time) = samples.keys[*id as usize];
        let time = meds::format_time(time);
        if args.json {
            println!("{}", serde_json::json!({"subject_id": subject, "prediction_time": time, "probabilities": {task.as_str(): p}}));
        } else {
            println!("{subject}\t{time}\t{p:.6}");
        }
    }
    Ok(())
}

pub fn run(args: PredictArgs) -> Result<()> {
    if let Some(labels) = args.labels.clone() {
        return with_big_stack(move || run_meds(&args, &labels));
    }
    if args.out.is_some() {
        bail!("--out writes MEDS predictions and needs --labels; for other models, redirect the printed table (or --json)");
    }
    let json = args.json;
    if let Some(times) = args.label_times.clone() {
        let (names, rows) = with_big_stack(move || {
            let model = ModelFile::load(&args.model, &Device::Cpu)?;
            predict_at_times_with(&model, &args.model, &args.record, &times, args.lenient)
        })?;
        print_rows(&names, rows.iter().map(|(id, t, p)| (*id, Some(*t), p.as_slice())), json);
        return Ok(());
    }
    let (names, rows) = with_big_stack(move || predict_files(&args.model, &args.record, args.lenient))?;
    print_rows(&names, rows.iter().map(|(id, p)| (*id, None, p.as_slice())), json);
    Ok(())
}

/// Prints predictions as a table (`record_id`, `time` for predictions at label times, one
/// column per task) or as JSON lines.
fn print_rows<'a>(names: &[String], rows: impl Iterator<Item = (u32, Option<f32>, &'a [f64])>, json: bool) {
    let mut rows = rows.peekable();
    let timed = rows.peek().is_some_and(|r| r.1.is_some());
    if !json {
        println!("record_id\t{}{}", if timed { "time\t" } else { "" }, names.join("\t"));
    }
    for (id, time, p) in rows {
        if json {
            let probs: serde_json::Map<String, serde_json::Value> =
                names.iter().zip(p).map(|(k, v)| (k.clone(), serde_json::json!(v))).collect();
            let line = match time {
                Some(t) => serde_json::json!({"record_id": id, "time": t, "probabilities": probs}),
                None => serde_json::json!({"record_id": id, "probabilities": probs}),
            };
            println!("{line}");
        } else {
            let cells: Vec<String> = p.iter().map(|v| format!("{v:.6}")).collect();
            let time = time.map(|t| format!("{t}\t")).unwrap_or_default();
            println!("{id}\t{time}{}", cells.join("\t"));
        }
    }
}
