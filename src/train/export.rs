//! A self-contained model file: the best weights of a run plus its [`ModelCard`]
//! (config, channel names, normalisation) in the safetensors metadata, readable by
//! `odegrud predict` and by Python's `safetensors` (`safe_open(...).metadata()`).

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use candle_core::Device;

use super::checkpoint::{safetensors_bytes, ModelCard};
use super::session::TrainedModel;
use crate::util::atomic::write_atomic;

/// Metadata key of the JSON model card.
pub const CARD_KEY: &str = "odegrud.card";
/// Metadata key of the format tag.
pub const FORMAT_KEY: &str = "odegrud.format";
/// Current format tag.
pub const FORMAT: &str = "odegrud-model-v1";

/// Writes the run's best model to `out` (atomically).
pub fn export_run(run: &Path, out: &Path) -> Result<()> {
    let model = TrainedModel::from_run(run, &Device::Cpu)?;
    let weights = model.instance.snapshot()?;
    let mut meta = HashMap::new();
    meta.insert(CARD_KEY.to_string(), serde_json::to_string(&model.card)?);
    meta.insert(FORMAT_KEY.to_string(), FORMAT.to_string());
    write_atomic(out, &safetensors_bytes(&weights, Some(meta))?)
}

/// Loads a file written by [`export_run`].
pub fn load_exported(path: &Path, device: &Device) -> Result<TrainedModel> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read model file {}", path.display()))?;
    let card = read_card(&bytes).with_context(|| format!("{} is not an odegrud model file", path.display()))?;
    let weights = candle_core::safetensors::load_buffer(&bytes, device)
        .with_context(|| format!("{} is corrupt: its tensors do not load", path.display()))?;
    TrainedModel::from_parts(card, &weights, device).with_context(|| format!("loading {}", path.display()))
}

fn read_card(bytes: &[u8]) -> Result<ModelCard> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).context("not a safetensors file (truncated or corrupt?)")?;
    let meta = meta.metadata().clone().unwrap_or_default();
    match meta.get(FORMAT_KEY).map(String::as_str) {
        Some(FORMAT) => {}
        Some(other) => bail!("format `{other}` is not {FORMAT}; re-export it with this version"),
        None => bail!("no `{FORMAT_KEY}` metadata: export it with `odegrud export`"),
    }
    let card = meta.get(CARD_KEY).context("no model card in the metadata")?;
    serde_json::from_str(card).context("its model card does not parse")
}
