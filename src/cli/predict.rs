//! `odegrud predict`: probabilities per record from an exported model file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;

use crate::data::channels::channel_names;
use crate::data::{parse_record_text, sequence_from_record, Sequence};
use crate::train::evaluate::card_view;
use crate::data::long_format;
use crate::train::export::load_exported;
use crate::train::session::load_card;
use crate::train::inference::predict;
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Model file written by `odegrud export`.
    #[arg(long)]
    pub model: PathBuf,
    /// A record file (<RecordID>.txt) or a folder of them; for a model trained on a dataset
    /// card, an observations table in the card's format (the card is read from the model's config).
    #[arg(long)]
    pub record: PathBuf,
    /// Skip malformed lines (counted on stderr) instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Print JSON lines instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Record files under `path` (itself if a file), sorted by name.
fn record_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("cannot read {}: give a record file or a folder of them", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    if files.is_empty() {
        anyhow::bail!("no .txt record files in {}", path.display());
    }
    Ok(files)
}

/// The PhysioNet record files under `path`, tensorised.
fn physionet_sequences(path: &Path, resolution_minutes: u32, lenient: bool) -> Result<Vec<Sequence>> {
    let mut seqs = Vec::new();
    for file in record_files(path)? {
        let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
        let (rec, issues) = parse_record_text(&file.display().to_string(), &text, lenient)?;
        if !issues.is_empty() {
            eprintln!("{}: skipped {} malformed line(s)", file.display(), issues.count());
        }
        seqs.push(sequence_from_record(&rec, resolution_minutes));
    }
    Ok(seqs)
}

/// Per-record probabilities (record id, K probabilities) for the files under `path`.
pub fn predict_files(model_path: &Path, path: &Path, lenient: bool) -> Result<(Vec<String>, Vec<(u32, Vec<f64>)>)> {
    let model = load_exported(model_path, &Device::Cpu)?;
    let card = &model.card;
    let (seqs, names) = match load_card(&card.config)? {
        // A model trained on a dataset card reads an observations table in the card's format.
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
    let view = card_view(card, &names)?;
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let k = card.dims.tasks;
    let probs = predict(model.instance.model.as_ref(), &refs, k, &view, card.config.training.eval_batch_size, &Device::Cpu)?;
    let rows = seqs.iter().enumerate().map(|(i, s)| (s.record_id, probs[i * k..(i + 1) * k].to_vec())).collect();
    Ok((card.task_names.clone(), rows))
}

pub fn run(args: PredictArgs) -> Result<()> {
    let json = args.json;
    let (names, rows) = with_big_stack(move || predict_files(&args.model, &args.record, args.lenient))?;
    if !json {
        println!("record_id\t{}", names.join("\t"));
    }
    for (id, p) in rows {
        if json {
            let probs: serde_json::Map<String, serde_json::Value> =
                names.iter().zip(&p).map(|(k, v)| (k.clone(), serde_json::json!(v))).collect();
            println!("{}", serde_json::json!({"record_id": id, "probabilities": probs}));
        } else {
            let cells: Vec<String> = p.iter().map(|v| format!("{v:.6}")).collect();
            println!("{id}\t{}", cells.join("\t"));
        }
    }
    Ok(())
}
