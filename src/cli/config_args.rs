//! The config flags shared by the subcommands that read an experiment config and a fold:
//! `--config`, `--set` and `--fold`.

use std::path::PathBuf;

use anyhow::Result;

use crate::train::config::ExperimentConfig;

#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// Experiment config (YAML), e.g. configs/mortality/grud.yaml.
    #[arg(long)]
    pub config: PathBuf,
    /// Override a config value: --set optimizer.lr=5e-4 (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Cross-validation fold (sets training.fold).
    #[arg(long)]
    pub fold: Option<usize>,
}

impl ConfigArgs {
    /// The `--set` overrides with `--fold` among them (so the saved config records it).
    pub fn overrides(&self) -> Vec<String> {
        let mut all = self.overrides.clone();
        if let Some(f) = self.fold {
            all.push(format!("training.fold={f}"));
        }
        all
    }

    /// The config with these flags and `extra` overrides applied.
    pub fn load(&self, extra: &[String]) -> Result<ExperimentConfig> {
        let mut all = self.overrides();
        all.extend_from_slice(extra);
        ExperimentConfig::load(&self.config, &all)
    }
}
