//! The ensemble's file: safetensors whose tensors are each member's under `member<i>.`,
//! with the members' cards (each as a single model's exported card: config, channels, its
//! own normalisation, provenance, test metrics) as a JSON list in the metadata, and one
//! sha256 over that list and every tensor ([`content_sha256`]), checked on load.
//! [`ModelFile::load`] reads this and the single-model file alike (the latter by
//! [`load_exported_bytes`], from the bytes it has read once).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};

use crate::data::Sequence;
use crate::train::checkpoint::{safetensors_bytes, ModelCard, RunDir};
use crate::train::evaluate::card_view;
use crate::train::export::{card_json, content_sha256, is_model_file, load_exported_bytes, ExportRecord, CHECKSUM_KEY, FORMAT_KEY};
use crate::train::outputs::ensure_replaceable;
use crate::train::session::TrainedModel;
use crate::util::atomic::{remove_stale_temps, write_atomic};

/// Format tag of an ensemble file (`odegrud.format`).
pub const ENSEMBLE_FORMAT: &str = "odegrud-ensemble-v1";
/// Metadata key of the members' cards, a JSON list.
pub const MEMBERS_KEY: &str = "odegrud.members";

fn member_prefix(i: usize) -> String {
    format!("member{i}.")
}

/// A loaded model file: one member for a single model's file, several for an ensemble's.
pub struct ModelFile {
    pub members: Vec<TrainedModel>,
}

impl ModelFile {
    /// Loads a file written by `odegrud export` (one run or several), checking its checksum.
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read model file {}", path.display()))?;
        let meta = safetensors::SafeTensors::read_metadata(&bytes)
            .map(|(_, m)| m.metadata().clone().unwrap_or_default())
            .unwrap_or_default();
        if meta.get(FORMAT_KEY).map(String::as_str) != Some(ENSEMBLE_FORMAT) {
            return Ok(Self { members: vec![load_exported_bytes(&bytes, path, device)?] });
        }
        let corrupt = |what: &str| anyhow::anyhow!("{} is corrupt: {what}; export it again from its run folders", path.display());
        let members_json = meta.get(MEMBERS_KEY).ok_or_else(|| corrupt("it has no member cards"))?;
        let weights = candle_core::safetensors::load_buffer(&bytes, device).map_err(|_| corrupt("its tensors do not load"))?;
        let expected = meta.get(CHECKSUM_KEY).ok_or_else(|| corrupt("it carries no checksum"))?;
        if &content_sha256(members_json, &weights)? != expected {
            return Err(corrupt("its weights or member cards changed since export (the checksum differs)"));
        }
        let cards: Vec<ModelCard> = serde_json::from_str(members_json).map_err(|e| corrupt(&format!("its member cards do not parse ({e})")))?;
        let mut members = Vec::with_capacity(cards.len());
        let mut claimed = 0;
        for (i, card) in cards.into_iter().enumerate() {
            let prefix = member_prefix(i);
            let own: HashMap<String, Tensor> =
                weights.iter().filter_map(|(k, v)| k.strip_prefix(&prefix).map(|name| (name.to_string(), v.clone()))).collect();
            claimed += own.len();
            members.push(TrainedModel::from_parts(card, &own, device).with_context(|| format!("{}: member {i}", path.display()))?);
        }
        if claimed != weights.len() {
            return Err(corrupt(&format!("{} of its tensors belong to no member", weights.len() - claimed)));
        }
        let names: Vec<String> = (0..members.len()).map(|i| format!("{}: member {i}", path.display())).collect();
        check_compatible(&members.iter().map(|m| &m.card).collect::<Vec<_>>(), &names)?;
        Ok(Self { members })
    }

    /// The first member: its card says how to read the data (every member reads it alike).
    pub fn lead(&self) -> &TrainedModel {
        &self.members[0]
    }

    /// (N, K) probabilities row-major for `seqs`, whose channels are `channels`: the mean
    /// of the members' probabilities, each through its own normalisation.
    pub fn predict(&self, seqs: &[&Sequence], channels: &[String]) -> Result<Vec<f64>> {
        let probs = self
            .members
            .iter()
            .map(|m| m.predict(seqs, &card_view(&m.card, channels)?))
            .collect::<Result<Vec<_>>>()?;
        super::average::mean_probabilities(&probs)
    }

    /// An online model's (R, K) probabilities at `times[i]` (hours) of each `seqs[i]`
    /// (sequence order, then time order), an ensemble's the mean of its members'.
    pub fn predict_at_label_times(&self, seqs: &[&Sequence], times: &[Vec<f32>], channels: &[String]) -> Result<Vec<f64>> {
        let probs = self
            .members
            .iter()
            .map(|m| {
                let res = m.card.config.data.resolution_minutes;
                m.predict_at_label_times(seqs, times, &card_view(&m.card, channels)?, res)
            })
            .collect::<Result<Vec<_>>>()?;
        super::average::mean_probabilities(&probs)
    }
}

/// Refuses members that would read the data differently or predict different tasks;
/// `names[i]` names member i in the message.
pub fn check_compatible(cards: &[&ModelCard], names: &[String]) -> Result<()> {
    let Some(first) = cards.first() else { bail!("an ensemble needs at least one member") };
    for (card, name) in cards.iter().zip(names).skip(1) {
        let differs = [
            ("tasks", card.task_names != first.task_names),
            ("input channels", card.channels != first.channels),
            ("data.problem", card.config.data.problem != first.config.data.problem),
            ("data.resolution_minutes", card.config.data.resolution_minutes != first.config.data.resolution_minutes),
            ("dataset card", card.dataset_card != first.dataset_card),
        ];
        if let Some((what, _)) = differs.iter().find(|(_, d)| *d) {
            bail!(
                "{name} and {} differ in their {what}: the members of an ensemble must read the same data and \
                 predict the same tasks (train them from one config, changing only --fold, --seed or the model)",
                names[0]
            );
        }
    }
    Ok(())
}

/// The first run folder of `runs` that an earlier entry already names (a member given twice).
pub fn first_repeated(runs: &[PathBuf]) -> Option<&PathBuf> {
    runs.iter().enumerate().find_map(|(i, r)| runs[..i].contains(r).then_some(r))
}

/// Writes the best models of `runs` (finished run folders, at least two) as one ensemble
/// file `out` (atomically; `out` may replace only a model file).
pub fn export_ensemble(runs: &[PathBuf], out: &Path) -> Result<()> {
    if runs.len() < 2 {
        bail!("an ensemble needs at least two runs (give --run once per member); one run exports as a single model");
    }
    if let Some(twice) = first_repeated(runs) {
        bail!("{} is given twice: each run is one member", twice.display());
    }
    ensure_replaceable(out, "a model file", &[], is_model_file, "--out")?;
    remove_stale_temps(out, "odegrud export");
    let (mut models, mut cards, mut weights) = (Vec::new(), Vec::new(), HashMap::new());
    for (i, run) in runs.iter().enumerate() {
        if !RunDir::new(run).summary().exists() {
            bail!("{} is unfinished (no summary.json): finish it (`odegrud train ... --resume`) before it joins an ensemble", run.display());
        }
        let model = TrainedModel::from_run(run, &Device::Cpu).with_context(|| format!("member {i}: {}", run.display()))?;
        cards.push(serde_json::from_str::<serde_json::Value>(&card_json(&model.card, &ExportRecord::of_run(run)?)?)?);
        weights.extend(model.predictor.weights()?.into_iter().map(|(k, v)| (format!("{}{k}", member_prefix(i)), v)));
        models.push(model);
    }
    let names: Vec<String> = runs.iter().map(|r| r.display().to_string()).collect();
    check_compatible(&models.iter().map(|m| &m.card).collect::<Vec<_>>(), &names)?;
    let members_json = serde_json::to_string(&cards)?;
    let mut meta = HashMap::new();
    meta.insert(CHECKSUM_KEY.to_string(), content_sha256(&members_json, &weights)?);
    meta.insert(MEMBERS_KEY.to_string(), members_json);
    meta.insert(FORMAT_KEY.to_string(), ENSEMBLE_FORMAT.to_string());
    write_atomic(out, &safetensors_bytes(&weights, Some(meta))?)
}
