//! `odegrud features`: the tree model's summary features of one fold as CSV.

use std::path::PathBuf;

use anyhow::Result;

use super::config_args::ConfigArgs;
use crate::data::DataArgs;
use crate::train::feature_table::feature_table_csv;
use crate::train::session::load_data;
use crate::util::atomic::write_atomic;

#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The config whose data, channels and fold (`--fold`: which records are train, val
    /// and test, and whose training split's z-scores the values use) are read.
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Output CSV file (standard output when not given).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: FeaturesArgs) -> Result<()> {
    let cfg = args.cfg.load(&[])?;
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
