//! `odegrud bench-train`: training throughput of a config, as one JSON line.

use std::path::PathBuf;

use anyhow::Result;

use super::data_args::DataArgs;
use crate::train::bench::measure_throughput;
use crate::train::config::ExperimentConfig;
use crate::train::session::load_data;
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct BenchTrainArgs {
    /// Experiment config (YAML).
    #[arg(long)]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Epochs to time.
    #[arg(long, default_value_t = 2)]
    pub epochs: usize,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: BenchTrainArgs) -> Result<()> {
    let cfg = ExperimentConfig::load(&args.config, &args.overrides)?;
    let data = load_data(&cfg, &args.data)?;
    let epochs = args.epochs;
    let report = with_big_stack(move || measure_throughput(&cfg, &data, epochs))?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
