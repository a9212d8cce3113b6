//! Loading what a command needs from a config: the prepared data (through the
//! HDF5 cache) and a trained model from a run folder.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;

use super::checkpoint::{load_checkpoint, ModelCard, RunDir};
use super::config::ExperimentConfig;
use crate::data::dataset_card::{check_resolution, LoadedCard};
use crate::data::source::{file_sha256, records_checksum};
use crate::data::{long_format, DataArgs, InputChecksums, PrepSettings, PreparedData};
use super::predictor::Predictor;

/// The cache file a config uses: `data.cache`, or one named by its settings (and card)
/// in `<output.dir>/cache/`, beside the run folders (so `train --out DIR` writes nothing
/// into the current folder).
pub fn cache_path(cfg: &ExperimentConfig) -> PathBuf {
    cfg.data.cache.clone().unwrap_or_else(|| {
        let dir = cfg.output.dir.join("cache");
        if let Some(card) = &cfg.data.card {
            let stem = card.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            return dir.join(format!(
                "card-{}-{}min-split{}.h5",
                stem.trim_end_matches(".card"),
                cfg.data.resolution_minutes,
                cfg.data.split_seed
            ));
        }
        dir.join(format!(
            "set-{}-{}min-split{}.h5",
            cfg.data.set, cfg.data.resolution_minutes, cfg.data.split_seed
        ))
    })
}

/// The run's config with its default cache (`<output.dir>/cache/`) beside the run folder
/// where it is now, when it is no longer where `output.dir` says: a run folder moved after
/// training is scored through the cache that moved with it, and nothing is written at the
/// old place (which may not exist on this machine). A config naming `data.cache` keeps it.
pub fn config_where_run_is(cfg: &ExperimentConfig, run: &Path) -> ExperimentConfig {
    let mut cfg = cfg.clone();
    let moved = match (cfg.output.dir.join(cfg.run_name()).canonicalize(), run.canonicalize()) {
        (Ok(recorded), Ok(now)) => recorded != now,
        _ => true,
    };
    if moved && cfg.data.cache.is_none() {
        cfg.output.dir = run.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    }
    cfg
}

/// The preparation settings a config implies.
pub fn prep_settings(cfg: &ExperimentConfig) -> PrepSettings {
    PrepSettings {
        resolution_minutes: cfg.data.resolution_minutes,
        seed: cfg.data.split_seed,
        lenient: cfg.data.lenient,
        ..PrepSettings::default()
    }
}

/// Prepared data for a config, through its cache (rebuilt when inputs or settings changed).
/// A config with `data.card` reads that long-format dataset (the data flags do not apply).
pub fn load_data(cfg: &ExperimentConfig, flags: &DataArgs) -> Result<PreparedData> {
    load_data_with(cfg, flags, load_card(cfg)?)
}

/// As [`load_data`], with the dataset card given (a trained model's own copy, see
/// [`model_dataset_card`]) instead of read from the config's `data.card`.
pub fn load_data_with(cfg: &ExperimentConfig, flags: &DataArgs, card: Option<LoadedCard>) -> Result<PreparedData> {
    let cache = cache_path(cfg);
    if let Some(parent) = cache.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    if let Some(card) = card {
        if flags.data_dir.is_some() || flags.records.is_some() || flags.outcomes.is_some() {
            anyhow::bail!("the config reads the dataset card {}: its files are named there, not by --data-dir/--records/--outcomes", card.path.display());
        }
        return long_format::load_or_prepare_card(&card, &cache, &prep_settings(cfg));
    }
    let paths = flags.resolve(cfg.data.dir.as_deref(), &cfg.data.set)?;
    PreparedData::load_or_prepare(&paths.records, &paths.outcomes, &cache, &prep_settings(cfg))
}

/// The checksums of the inputs [`load_data`] would read for a config, with `card` as its
/// dataset card (the config's, or a model's own copy), and where they are, computed without
/// preparing anything (so a command can refuse other data before it builds, or replaces, a cache).
pub fn input_checksums(cfg: &ExperimentConfig, flags: &DataArgs, card: Option<&LoadedCard>) -> Result<(InputChecksums, String)> {
    if let Some(card) = card {
        return Ok((long_format::card_checksums(&card)?, format!("the dataset card {}", card.path.display())));
    }
    let paths = flags.resolve(cfg.data.dir.as_deref(), &cfg.data.set)?;
    let checksums = InputChecksums { records_sha256: records_checksum(&paths.records)?, outcomes_sha256: file_sha256(&paths.outcomes)? };
    Ok((checksums, format!("{} and {}", paths.records.display(), paths.outcomes.display())))
}

/// The config's dataset card, read and checked against the config's resolution.
pub fn load_card(cfg: &ExperimentConfig) -> Result<Option<LoadedCard>> {
    let Some(path) = &cfg.data.card else { return Ok(None) };
    let card = LoadedCard::load(path)?;
    check_resolution(&card, cfg.data.resolution_minutes, "the config's data.resolution_minutes (60 when not given)")?;
    Ok(Some(card))
}

/// The config's dataset card as text, for the model to carry (see [`ModelCard::dataset_card`]).
pub fn dataset_card_text(cfg: &ExperimentConfig) -> Result<Option<String>> {
    Ok(match load_card(cfg)? {
        Some(card) => Some(String::from_utf8(card.bytes).context("the dataset card is not UTF-8 text")?),
        None => None,
    })
}

/// The dataset card a trained model reads its input with: its own copy, taken at training,
/// so that an edited, moved or missing card file changes nothing (a card file at the
/// config's `data.card` that differs is said on stderr). A model from before the copy
/// reads the file, with a warning. `model` names the model in messages.
pub fn model_dataset_card(card: &ModelCard, model: &str) -> Result<Option<LoadedCard>> {
    let Some(path) = &card.config.data.card else { return Ok(None) };
    let Some(text) = &card.dataset_card else {
        eprintln!(
            "warning: {model} does not carry its dataset card (trained by an older version): reading {}; \
             retrain it for a model that does not depend on the card file",
            path.display()
        );
        return load_card(&card.config);
    };
    let stored = LoadedCard::from_bytes(path, text.as_bytes().to_vec()).with_context(|| format!("the dataset card {model} carries"))?;
    if let Ok(on_disk) = std::fs::read(path) {
        if on_disk != stored.bytes {
            eprintln!(
                "warning: the dataset card {} differs from the one {model} was trained with: using the model's own copy \
                 (the edited card would need a new training run)",
                path.display()
            );
        }
    }
    Ok(Some(stored))
}

/// A trained model: its card and the best weights of a run folder (any kind).
pub struct TrainedModel {
    pub card: ModelCard,
    pub predictor: Predictor,
}

impl TrainedModel {
    /// Loads `run/model.json` and `run/best/`; refuses a folder a live `train` holds.
    pub fn from_run(run: &Path, device: &Device) -> Result<Self> {
        super::lock::ensure_not_locked(run, "read its model")?;
        let run = RunDir::new(run);
        let card = run.read_card()?;
        let ckpt = load_checkpoint(&run.best(), device)?;
        Self::from_parts(card, &ckpt.weights, device).with_context(|| format!("loading {}", run.best().display()))
    }

    /// Builds the card's model and sets its weights.
    pub fn from_parts(card: ModelCard, weights: &std::collections::HashMap<String, candle_core::Tensor>, device: &Device) -> Result<Self> {
        // A hand-edited card must not reach the model (or the tensoriser) with bad values.
        card.config.validate().map_err(|e| anyhow::anyhow!("the model's config is invalid: {e}"))?;
        if card.channels.is_empty() {
            anyhow::bail!("the model card lists no input channel: the file is corrupt");
        }
        if card.mean.len() != card.channels.len() || card.std.len() != card.channels.len() || card.dims.channels != card.channels.len() {
            anyhow::bail!("the model card's channels, normalisation and sizes disagree: the file is corrupt");
        }
        if card.task_names.len() != card.dims.tasks {
            // Columns of probabilities would be printed under the wrong names.
            anyhow::bail!(
                "the model card names {} tasks for a model of {}: the file is corrupt",
                card.task_names.len(),
                card.dims.tasks
            );
        }
        let predictor = Predictor::from_weights(&card.config.model, &card.dims, &card.channels, weights, device)?;
        // The features a tree model reads follow from the problem it was trained for.
        predictor.ensure_features_of(card.config.data.problem, "the model's weights")?;
        Ok(Self { card, predictor })
    }

    /// (N, K) probabilities row-major for `seqs` through `view` (see [`Predictor::predict`]).
    pub fn predict(&self, seqs: &[&crate::data::Sequence], view: &crate::data::batch::ChannelView) -> Result<Vec<f64>> {
        self.predictor.predict(seqs, self.card.dims.tasks, view, self.card.config.training.eval_batch_size, &Device::Cpu)
    }

    /// An online model's (R, K) probabilities at `times[i]` (hours) of each `seqs[i]`, in
    /// sequence order, then time order.
    pub fn predict_at_label_times(
        &self,
        seqs: &[&crate::data::Sequence],
        times: &[Vec<f32>],
        view: &crate::data::batch::ChannelView,
        resolution_minutes: u32,
    ) -> Result<Vec<f64>> {
        let batch = self.card.config.training.eval_batch_size;
        self.predictor.predict_at_label_times(seqs, times, self.card.dims.tasks, view, resolution_minutes, batch, &Device::Cpu)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cache_follows_the_output_folder_unless_set() {
        let yaml = "data:\n  set: a\n  problem: mortality\nmodel:\n  kind: grud\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n";
        let cfg = ExperimentConfig::from_yaml(yaml, "test", &["output.dir=/tmp/runs-x".into()]).unwrap();
        assert_eq!(cache_path(&cfg), PathBuf::from("/tmp/runs-x/cache/set-a-60min-split0.h5"));
        let cfg = ExperimentConfig::from_yaml(yaml, "test", &[]).unwrap();
        assert_eq!(cache_path(&cfg), PathBuf::from("checkpoints/cache/set-a-60min-split0.h5"));
        let cfg = ExperimentConfig::from_yaml(yaml, "test", &["data.cache=/elsewhere/c.h5".into()]).unwrap();
        assert_eq!(cache_path(&cfg), PathBuf::from("/elsewhere/c.h5"));
    }
}
