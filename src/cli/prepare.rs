//! `odegrud prepare`: read PhysioNet records and outcomes, tensorise them, write the HDF5
//! cache and print the report.

use super::data_args::DataArgs;
use crate::data::{PrepSettings, PreparedData};
use crate::train::config::ExperimentConfig;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct PrepareArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// An experiment config whose `data.dir` names the data folder (below the flags, above PHYSIONET_DIR).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which set to look for in a data folder: a, b, c, ...
    #[arg(long, default_value = "a")]
    pub set: String,
    /// The HDF5 cache to write (reused when it was built from the same inputs and settings).
    #[arg(long)]
    pub out: PathBuf,
    /// Time resolution of the steps, 1 to 60 minutes.
    #[arg(long, default_value_t = 60)]
    pub resolution_minutes: u32,
    /// Seed of the stratified folds.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of folds.
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// Skip and count malformed lines instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The `data.dir` of an experiment config (relative to the working directory, as in `train`).
pub fn config_data_dir(path: &Path) -> Result<Option<PathBuf>> {
    Ok(ExperimentConfig::load(path, &[])?.data.dir)
}

pub fn run(args: PrepareArgs) -> Result<()> {
    let config_dir = match &args.config {
        Some(c) => config_data_dir(c)?,
        None => None,
    };
    let paths = args.data.resolve(config_dir.as_deref(), &args.set)?;
    let settings = PrepSettings {
        resolution_minutes: args.resolution_minutes,
        seed: args.seed,
        n_folds: args.folds,
        lenient: args.lenient,
        ..PrepSettings::default()
    };
    let data = PreparedData::load_or_prepare(&paths.records, &paths.outcomes, &args.out, &settings)?;
    let text = if args.json {
        format!("{}\n", serde_json::to_string_pretty(&data.report)?)
    } else {
        format!("{}cache: {}\n", data.report.to_text(), args.out.display())
    };
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()), // e.g. `| head`
        r => r.context("writing the report to stdout"),
    }
}
