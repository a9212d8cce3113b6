//! `odegrud features`: the tree model's summary features of one fold as CSV.

use std::path::PathBuf;

use anyhow::Result;

use super::data_args::DataArgs;
use crate::train::config::ExperimentConfig;
use crate::train::feature_table::feature_table_csv;
use crate::train::session::load_data;
use crate::util::atomic::write_atomic;

#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// Experiment config (YAML) whose data, channels and fold are used, e.g. configs/mortality/gbdt.yaml.
    #[arg(long)]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Cross-validation fold (sets training.fold): which records are train, val and test,
    /// and whose training split's z-scores the values use.
    #[arg(long)]
    pub fold: Option<usize>,
    /// Output CSV file (standard output when not given).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: FeaturesArgs) -> Result<()> {
    let mut overrides = args.overrides.clone();
    if let Some(f) = args.fold {
        overrides.push(format!("training.fold={f}"));
    }
    let cfg = ExperimentConfig::load(&args.config, &overrides)?;
    let data = load_data(&cfg, &args.data)?;
    let csv = feature_table_csv(&cfg, &data)?;
    match &args.out {
        Some(path) => {
            write_atomic(path, csv.as_bytes())?;
            eprintln!("wrote {} ({} records)", path.display(), csv.lines().count() - 1);
        }
        None => print!("{csv}"),
    }
    Ok(())
}
