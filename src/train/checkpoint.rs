//! Run folders and checkpoints.
//!
//! A run folder `checkpoints/<run>/` holds:
//! - `config.yaml`: the resolved experiment config;
//! - `model.json`: the [`ModelCard`] (config, input channels, normalisation, sizes);
//! - `last/` and `best/`: checkpoints, each `weights.safetensors` (+ `optimizer.safetensors`
//!   and the `metrics.jsonl` history in `last/`) and `state.json` ([`TrainerState`] with the
//!   SHA-256 of each file);
//! - `metrics.jsonl` (one line per epoch; a copy of `last/metrics.jsonl`), `summary.json`,
//!   `curves.svg`; `train.lock` while a run owns the folder (see [`super::lock`]).
//!
//! A checkpoint is written into a fresh `<name>.tmp/` folder and swapped in with
//! renames, so a crash leaves either the old or the new checkpoint, never a mix;
//! a file whose checksum does not match is reported as corrupt.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::config::ExperimentConfig;
use super::training_data::TrainingData;
use crate::models::Dims;
use crate::util::atomic::{sha256_hex, write_atomic};

/// Everything besides the weights that is needed to use a trained model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelCard {
    pub config: ExperimentConfig,
    /// Model input channels, in column order.
    pub channels: Vec<String>,
    /// z-score mean per input channel (from the training split only).
    pub mean: Vec<f32>,
    /// z-score std per input channel.
    pub std: Vec<f32>,
    pub dims: Dims,
    pub task_names: Vec<String>,
    /// The data the model was trained on (absent in cards from older versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<TrainingData>,
    /// The version, commit (and dirty flag) and command line that started the run
    /// (absent in cards from older versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<super::provenance::Provenance>,
    /// A card-trained model's dataset card as it was at training (the file's text): what
    /// `predict` and `evaluate` read, so the model does not depend on the card file later
    /// (absent for PhysioNet models and in cards from older versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_card: Option<String>,
}

/// Where the loop stands; saved with every checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrainerState {
    /// Epochs completed.
    pub epochs_done: usize,
    /// Epoch (0-based) of the best validation AUROC so far.
    pub best_epoch: Option<usize>,
    pub best_val_auroc: f64,
    pub epochs_since_best: usize,
    pub adam_step: u64,
    /// True once early stopping or the epoch budget ended training.
    pub finished: bool,
    /// SHA-256 of each file in the checkpoint folder, by file name.
    #[serde(default)]
    pub files: BTreeMap<String, String>,
}

impl TrainerState {
    pub fn fresh() -> Self {
        Self {
            epochs_done: 0,
            best_epoch: None,
            best_val_auroc: f64::NEG_INFINITY,
            epochs_since_best: 0,
            adam_step: 0,
            finished: false,
            files: BTreeMap::new(),
        }
    }
}

/// A loaded checkpoint.
pub struct Checkpoint {
    pub weights: HashMap<String, Tensor>,
    pub optimizer: Option<HashMap<String, Tensor>>,
    pub state: TrainerState,
    /// Other files saved with the checkpoint (e.g. `metrics.jsonl`), checksum-verified.
    pub extra: BTreeMap<String, Vec<u8>>,
}

/// Paths inside a run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    pub fn config(&self) -> PathBuf {
        self.root.join("config.yaml")
    }
    pub fn card(&self) -> PathBuf {
        self.root.join("model.json")
    }
    pub fn last(&self) -> PathBuf {
        self.root.join("last")
    }
    pub fn best(&self) -> PathBuf {
        self.root.join("best")
    }
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }
    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }
    pub fn curves(&self) -> PathBuf {
        self.root.join("curves.svg")
    }

    /// Whether a `last` checkpoint exists (or its backup from an interrupted swap).
    pub fn has_checkpoint(&self) -> bool {
        self.last().join("state.json").exists() || backup_of(&self.last()).join("state.json").exists()
    }

    /// The results of training this folder holds, by name: what a run writes once it has
    /// a checkpoint (`metrics.jsonl`, `curves.svg`, `summary.json`, `predictions.csv`) and a
    /// `best/` of more than the first epoch. (A `best/` of the first epoch alone, with no
    /// `last/`, is what a run killed before its first `last/` swap leaves: it is redone.)
    pub fn results(&self) -> Vec<String> {
        let mut found: Vec<String> = ["metrics.jsonl", "curves.svg", "summary.json", "predictions.csv"]
            .iter()
            .filter(|n| self.root.join(n).exists())
            .map(|n| n.to_string())
            .collect();
        let best_epochs = [self.best(), backup_of(&self.best())]
            .iter()
            .filter_map(|d| std::fs::read_to_string(d.join("state.json")).ok())
            .filter_map(|t| serde_json::from_str::<TrainerState>(&t).ok())
            .map(|s| s.epochs_done)
            .max();
        if best_epochs.is_some_and(|e| e > 1) {
            found.push("best/".into());
        }
        found
    }

    pub fn write_card(&self, card: &ModelCard) -> Result<()> {
        write_atomic(&self.card(), serde_json::to_string_pretty(card)?.as_bytes())
    }

    pub fn read_card(&self) -> Result<ModelCard> {
        read_card(&self.card())
    }
}

/// Reads a `model.json`; the error names the file.
pub fn read_card(path: &Path) -> Result<ModelCard> {
    let text = std::fs::read_to_string(path).with_context(|| {
        format!("cannot read {}: is this a run folder made by `odegrud train`?", path.display())
    })?;
    serde_json::from_str(&text).with_context(|| format!("{} is corrupt or from another version", path.display()))
}

fn backup_of(dir: &Path) -> PathBuf {
    dir.with_extension("old")
}

/// Serialises named tensors to safetensors bytes with optional string metadata, the same
/// bytes for the same inputs.
pub fn safetensors_bytes(tensors: &HashMap<String, Tensor>, metadata: Option<HashMap<String, String>>) -> Result<Vec<u8>> {
    let mut sorted: Vec<(&String, &Tensor)> = tensors.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(b.0));
    let with_metadata = metadata.is_some();
    let bytes = safetensors::serialize(sorted, metadata).context("cannot serialise tensors")?;
    // The crate writes the metadata map in its hash order, which changes from call to call:
    // two exports of one run differed. Without metadata its header is already deterministic,
    // and it is left as it is (content checksums and checkpoints hash those bytes).
    if with_metadata {
        sorted_header(&bytes)
    } else {
        Ok(bytes)
    }
}

/// `bytes` (a safetensors file) with its JSON header rewritten with every object's keys in
/// sorted order, padded with spaces to 8 bytes as the format asks. Readers find tensors by
/// their offsets, so the order of the header's entries carries no meaning.
fn sorted_header(bytes: &[u8]) -> Result<Vec<u8>> {
    const LEN: usize = 8;
    let n = u64::from_le_bytes(bytes[..LEN].try_into().expect("8 bytes")) as usize;
    // serde_json's Map is a BTreeMap (no `preserve_order`): parsing sorts every object.
    let header: serde_json::Value = serde_json::from_slice(&bytes[LEN..LEN + n]).context("the safetensors header is not JSON")?;
    let mut text = serde_json::to_vec(&header)?;
    text.resize(text.len().div_ceil(LEN) * LEN, b' ');
    let mut out = Vec::with_capacity(LEN + text.len() + bytes.len() - LEN - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[LEN + n..]);
    Ok(out)
}

/// Writes a checkpoint folder atomically (see the module docs).
pub fn save_checkpoint(
    dir: &Path,
    weights: &HashMap<String, Tensor>,
    optimizer: Option<&HashMap<String, Tensor>>,
    state: &TrainerState,
) -> Result<()> {
    save_checkpoint_with(dir, weights, optimizer, state, &[])
}

/// As [`save_checkpoint`], with `extra` files (name, bytes) in the same atomic swap.
pub fn save_checkpoint_with(
    dir: &Path,
    weights: &HashMap<String, Tensor>,
    optimizer: Option<&HashMap<String, Tensor>>,
    state: &TrainerState,
    extra: &[(&str, &[u8])],
) -> Result<()> {
    let tmp = dir.with_extension("tmp");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    // Not create_dir_all: a run folder deleted under a live run is not recreated by its next
    // checkpoint (the run stops instead; see `RunLock::ensure_held`).
    std::fs::create_dir(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut state = state.clone();
    state.files.clear();
    let mut files = vec![("weights.safetensors", safetensors_bytes(weights, None)?)];
    if let Some(opt) = optimizer {
        files.push(("optimizer.safetensors", safetensors_bytes(opt, None)?));
    }
    let extra = extra.iter().map(|(n, b)| (*n, b.to_vec()));
    for (name, bytes) in files.into_iter().chain(extra) {
        write_atomic(&tmp.join(name), &bytes)?;
        state.files.insert(name.to_string(), sha256_hex(&bytes));
    }
    write_atomic(&tmp.join("state.json"), serde_json::to_string_pretty(&state)?.as_bytes())?;
    swap_in(&tmp, dir)
}

/// Replaces `dir` by `tmp`: dir -> dir.old, tmp -> dir, remove dir.old.
fn swap_in(tmp: &Path, dir: &Path) -> Result<()> {
    let old = backup_of(dir);
    if old.exists() {
        std::fs::remove_dir_all(&old)?;
    }
    if dir.exists() {
        std::fs::rename(dir, &old)?;
    }
    std::fs::rename(tmp, dir)?;
    if old.exists() {
        std::fs::remove_dir_all(&old)?;
    }
    Ok(())
}

/// Loads and verifies a checkpoint folder. A missing folder falls back to the
/// backup an interrupted swap leaves; a checksum mismatch is reported as corrupt.
pub fn load_checkpoint(dir: &Path, device: &Device) -> Result<Checkpoint> {
    let asked = dir;
    let dir = if dir.join("state.json").exists() || !backup_of(dir).join("state.json").exists() {
        dir.to_path_buf()
    } else {
        backup_of(dir)
    };
    let state_path = dir.join("state.json");
    let text = std::fs::read_to_string(&state_path).with_context(|| {
        format!("no checkpoint at {}: the file is missing (and there is no backup {})", state_path.display(), backup_of(asked).display())
    })?;
    let state: TrainerState = serde_json::from_str(&text)
        .with_context(|| format!("checkpoint {} is corrupt: state.json does not parse", dir.display()))?;
    let weights = load_verified(&dir, "weights.safetensors", &state, device)?
        .with_context(|| format!("checkpoint {} is corrupt: weights.safetensors is missing", dir.display()))?;
    let optimizer = load_verified(&dir, "optimizer.safetensors", &state, device)?;
    let mut extra = BTreeMap::new();
    for name in state.files.keys().filter(|n| !n.ends_with(".safetensors")) {
        extra.insert(name.clone(), read_verified(&dir, name, &state)?.expect("listed in state.files"));
    }
    Ok(Checkpoint { weights, optimizer, state, extra })
}

fn load_verified(dir: &Path, name: &str, state: &TrainerState, device: &Device) -> Result<Option<HashMap<String, Tensor>>> {
    let Some(bytes) = read_verified(dir, name, state)? else {
        return Ok(None);
    };
    let tensors = candle_core::safetensors::load_buffer(&bytes, device)
        .with_context(|| format!("checkpoint {} is corrupt: {name} is not a safetensors file", dir.display()))?;
    Ok(Some(tensors))
}

/// The bytes of a checkpoint file listed in `state.files`, checked against its sha256.
fn read_verified(dir: &Path, name: &str, state: &TrainerState) -> Result<Option<Vec<u8>>> {
    let Some(expected) = state.files.get(name) else {
        return Ok(None);
    };
    let path = dir.join(name);
    let bytes = std::fs::read(&path).with_context(|| format!("checkpoint {} is corrupt: cannot read {name}", dir.display()))?;
    let got = sha256_hex(&bytes);
    if &got != expected {
        bail!(
            "checkpoint {} is corrupt: {name} has sha256 {got}, state.json recorded {expected}; \
             retrain (delete the run folder) or restore the file",
            dir.display()
        );
    }
    Ok(Some(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safetensors_bytes_with_metadata_are_the_same_bytes_each_time_and_read_back() {
        let device = Device::Cpu;
        let tensors: HashMap<String, Tensor> = (0..4)
            .map(|i| (format!("w{i}"), Tensor::new(&[i as f32, 1.5, -2.0][..], &device).unwrap()))
            .collect();
        // Each HashMap has its own hash seed: without sorting, the metadata's order varies.
        let metadata = || -> HashMap<String, String> { (0..12).map(|i| (format!("key{i}"), format!("value {i}"))).collect() };
        let first = safetensors_bytes(&tensors, Some(metadata())).unwrap();
        for _ in 0..8 {
            assert!(safetensors_bytes(&tensors, Some(metadata())).unwrap() == first, "the bytes changed between calls");
        }
        assert_eq!((u64::from_le_bytes(first[..8].try_into().unwrap()) % 8), 0, "the header is padded to 8 bytes");
        let (_, meta) = safetensors::SafeTensors::read_metadata(&first).unwrap();
        assert_eq!(meta.metadata().clone().unwrap(), metadata());
        let back = candle_core::safetensors::load_buffer(&first, &device).unwrap();
        for (name, t) in &tensors {
            assert_eq!(back[name].to_vec1::<f32>().unwrap(), t.to_vec1::<f32>().unwrap(), "{name}");
        }
        // Without metadata the crate's own bytes are kept (checksums of older files still hold).
        let plain = safetensors_bytes(&tensors, None).unwrap();
        let mut by_name: Vec<(&String, &Tensor)> = tensors.iter().collect();
        by_name.sort_by(|a, b| a.0.cmp(b.0));
        assert!(plain == safetensors::serialize(by_name, None).unwrap());
    }
}
