//! `odegrud prepare`: read PhysioNet records and outcomes (or a dataset card's long-format
//! tables), tensorise them, write the HDF5 cache and print the report.

use crate::data::dataset_card::{check_resolution, LoadedCard};
use crate::data::{long_format, DataArgs, PrepSettings, PreparedData};
use crate::train::config::ExperimentConfig;
use anyhow::{Context, Result};
use std::path::PathBuf;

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
    /// Time resolution of the steps, 1 to 60 minutes [default: the card's, else 60].
    #[arg(long)]
    pub resolution_minutes: Option<u32>,
    /// A dataset card (YAML) describing a long-format dataset, instead of PhysioNet files.
    #[arg(long, conflicts_with_all = ["data_dir", "records", "outcomes"])]
    pub card: Option<PathBuf>,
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

pub fn run(args: PrepareArgs) -> Result<()> {
    let config = args.config.as_deref().map(|c| ExperimentConfig::load(c, &[])).transpose()?;
    let card_path = args.card.clone().or_else(|| config.as_ref().and_then(|c| c.data.card.clone()));
    let card = card_path.as_deref().map(LoadedCard::load).transpose()?;
    let resolution_minutes = args.resolution_minutes.or(card.as_ref().and_then(|c| c.card.resolution_minutes)).unwrap_or(60);
    let settings = PrepSettings {
        resolution_minutes,
        seed: args.seed,
        n_folds: args.folds,
        lenient: args.lenient,
        ..PrepSettings::default()
    };
    let data = match &card {
        Some(card) => {
            check_resolution(card, resolution_minutes, "--resolution-minutes")?;
            long_format::load_or_prepare_card(card, &args.out, &settings)?
        }
        None => {
            let config_dir = config.as_ref().and_then(|c| c.data.dir.clone());
            let paths = args.data.resolve(config_dir.as_deref(), &args.set)?;
            PreparedData::load_or_prepare(&paths.records, &paths.outcomes, &args.out, &settings)?
        }
    };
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
