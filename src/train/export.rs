//! A self-contained model file: the best weights of a run plus its [`ModelCard`]
//! (config, channel names, normalisation) in the safetensors metadata, readable by
//! `odegrud predict` and by Python's `safetensors` (`safe_open(...).metadata()`).
//! The card in the file also records where the model came from ([`ExportRecord`]):
//! the odegrud version and git commit that exported it and that trained it, and the
//! run's test metrics.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use sha2::{Digest, Sha256};

use serde::{Deserialize, Serialize};

use super::checkpoint::{safetensors_bytes, ModelCard, RunDir};
use super::metrics::TaskMetrics;
use super::provenance::Provenance;
use super::report::read_summary;
use super::session::TrainedModel;
use super::outputs::ensure_replaceable;
use crate::util::atomic::{remove_stale_temps, write_atomic};

/// Metadata key of the JSON model card.
pub const CARD_KEY: &str = "odegrud.card";
/// Metadata key of the format tag.
pub const FORMAT_KEY: &str = "odegrud.format";
/// Current format tag.
pub const FORMAT: &str = "odegrud-model-v1";
/// Metadata key of the sha256 over the card and the weights ([`content_sha256`]).
pub const CHECKSUM_KEY: &str = "odegrud.sha256";

/// What the exported card adds to the run's [`ModelCard`] (extra keys of its JSON,
/// which the loader ignores).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExportRecord {
    /// odegrud version and git commit of the binary that exported the file.
    pub odegrud_version: String,
    pub git_commit: String,
    /// The same for the binary that trained the run (absent for runs from before it was recorded).
    pub trained_with: Option<Provenance>,
    /// The run folder name and its test metrics (from `summary.json`).
    pub run: Option<String>,
    pub test_metrics: Option<TaskMetrics>,
}

impl ExportRecord {
    /// The record of exporting the run in `run` now.
    pub fn of_run(run: &Path) -> Result<Self> {
        let summary_path = RunDir::new(run).summary();
        let summary = if summary_path.exists() { Some(read_summary(&summary_path)?) } else { None };
        let here = Provenance::current();
        Ok(Self {
            odegrud_version: here.odegrud_version,
            git_commit: here.git_commit,
            trained_with: summary.as_ref().and_then(|s| s.provenance.clone()),
            run: summary.as_ref().map(|s| s.run.clone()),
            test_metrics: summary.map(|s| s.test),
        })
    }
}

/// The card JSON of an exported file: the [`ModelCard`] fields plus the [`ExportRecord`] fields.
pub fn card_json(card: &ModelCard, record: &ExportRecord) -> Result<String> {
    let mut value = serde_json::to_value(card)?;
    let extra = serde_json::to_value(record)?;
    if let (Some(obj), Some(extra)) = (value.as_object_mut(), extra.as_object()) {
        obj.extend(extra.clone());
    }
    Ok(serde_json::to_string(&value)?)
}

/// The [`ExportRecord`] stored in a model file written by [`export_run`].
pub fn read_export_record(path: &Path) -> Result<ExportRecord> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read model file {}", path.display()))?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).with_context(|| format!("{} is not a safetensors file", path.display()))?;
    let card = meta.metadata().as_ref().and_then(|m| m.get(CARD_KEY)).with_context(|| format!("{} has no model card", path.display()))?;
    serde_json::from_str(card).with_context(|| format!("{}: the model card has no export record (exported by an older odegrud?)", path.display()))
}

/// Writes the run's best model to `out` (atomically), with [`content_sha256`] in its metadata.
/// `out` may replace only a model file (never a run's own files); temporary files a killed
/// export left beside it are removed.
pub fn export_run(run: &Path, out: &Path) -> Result<()> {
    ensure_replaceable(out, "a model file", &[], is_model_file, "--out")?;
    remove_stale_temps(out, "odegrud export");
    let model = TrainedModel::from_run(run, &Device::Cpu)?;
    warn_if_unfinished(run);
    let weights = model.predictor.weights()?;
    let card = card_json(&model.card, &ExportRecord::of_run(run)?)?;
    let mut meta = HashMap::new();
    meta.insert(CHECKSUM_KEY.to_string(), content_sha256(&card, &weights)?);
    meta.insert(CARD_KEY.to_string(), card);
    meta.insert(FORMAT_KEY.to_string(), FORMAT.to_string());
    write_atomic(out, &safetensors_bytes(&weights, Some(meta))?)
}

/// An unfinished run exports its best weights so far, with no test metrics: said on stderr.
fn warn_if_unfinished(run: &Path) {
    if !RunDir::new(run).summary().exists() {
        eprintln!(
            "warning: {} is unfinished (no summary.json): the model file holds its best weights so far and no test \
             metrics; export it again once training has ended (`odegrud train ... --resume`)",
            run.display()
        );
    }
}

/// Whether the file at `path` is a model file written by [`export_run`] (of any format
/// version), which a new export may replace.
pub fn is_model_file(path: &Path) -> bool {
    let Ok(bytes) = std::fs::read(path) else { return false };
    safetensors::SafeTensors::read_metadata(&bytes)
        .is_ok_and(|(_, meta)| meta.metadata().as_ref().is_some_and(|m| m.contains_key(FORMAT_KEY)))
}

/// sha256 over a tag, the card's JSON text and the weights serialised without metadata
/// (names sorted, so the same tensors give the same bytes): any changed byte of a tensor,
/// a tensor's name or shape, or of the card (a channel name, a normalisation value, the
/// task names) changes it.
pub fn content_sha256(card_json: &str, weights: &HashMap<String, Tensor>) -> Result<String> {
    let mut h = Sha256::new();
    h.update(b"odegrud-model\0");
    h.update((card_json.len() as u64).to_le_bytes());
    h.update(card_json.as_bytes());
    h.update(safetensors_bytes(weights, None)?);
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Loads a file written by [`export_run`], verifying its checksum. A file exported before
/// the checksum existed still loads, with a warning that it cannot be checked.
pub fn load_exported(path: &Path, device: &Device) -> Result<TrainedModel> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read model file {}", path.display()))?;
    load_exported_bytes(&bytes, path, device)
}

/// [`load_exported`] of the file's `bytes`, already read from `path` (named in errors).
pub fn load_exported_bytes(bytes: &[u8], path: &Path, device: &Device) -> Result<TrainedModel> {
    let meta = read_metadata(bytes).with_context(|| format!("{} is not an odegrud model file", path.display()))?;
    let weights = candle_core::safetensors::load_buffer(bytes, device)
        .with_context(|| format!("{} is corrupt: its tensors do not load", path.display()))?;
    verify(path, &meta, &weights)?;
    let card: ModelCard = serde_json::from_str(&meta.card)
        .with_context(|| format!("{} is not an odegrud model file: its model card does not parse", path.display()))?;
    TrainedModel::from_parts(card, &weights, device).with_context(|| format!("loading {}", path.display()))
}

/// What [`load_exported`] reads from the metadata: the card's JSON and the checksum.
struct ModelMetadata {
    card: String,
    sha256: Option<String>,
}

fn read_metadata(bytes: &[u8]) -> Result<ModelMetadata> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).context("not a safetensors file (truncated or corrupt?)")?;
    let meta = meta.metadata().clone().unwrap_or_default();
    match meta.get(FORMAT_KEY).map(String::as_str) {
        Some(FORMAT) => {}
        Some(other) => bail!("format `{other}` is not {FORMAT}; re-export it with this version"),
        None => bail!("no `{FORMAT_KEY}` metadata: export it with `odegrud export`"),
    }
    let card = meta.get(CARD_KEY).context("no model card in the metadata")?.clone();
    Ok(ModelMetadata { card, sha256: meta.get(CHECKSUM_KEY).cloned() })
}

/// Refuses a file whose card or weights no longer give the checksum it was exported with.
fn verify(path: &Path, meta: &ModelMetadata, weights: &HashMap<String, Tensor>) -> Result<()> {
    let Some(expected) = &meta.sha256 else {
        eprintln!(
            "warning: {} carries no checksum (exported by an older odegrud): a damaged or edited file cannot be \
             recognised; export it again from its run folder (`odegrud export`) to add one",
            path.display()
        );
        return Ok(());
    };
    let got = content_sha256(&meta.card, weights)?;
    if &got != expected {
        bail!(
            "{} is corrupt: its weights or model card changed since export (sha256 {got}, the file records {expected}); \
             export it again from its run folder or restore the file",
            path.display()
        );
    }
    Ok(())
}
