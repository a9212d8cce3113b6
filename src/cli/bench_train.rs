//! `odegrud bench-train`: training throughput of a config, as one JSON line.
//!
//! Memory: loading and preparing a data set can peak above what training itself needs
//! (set-a at 1-minute resolution: about 400 MiB), which would hide the training's peak.
//! So the process's peak RSS is reset once the data are loaded, where the kernel allows
//! it, and the line reports `rss_at_start_mib` (resident then), `peak_rss_mib` (the peak
//! since) and `training_rss_mib` (their difference: what the training added).

use std::path::PathBuf;

use anyhow::Result;

use crate::data::DataArgs;
use crate::train::bench::measure_throughput;
use crate::train::config::ExperimentConfig;
use crate::train::session::load_data;
use crate::util::mem::{current_rss_bytes, reset_peak_rss};
use crate::util::stack::with_big_stack;

const MIB: f64 = 1024.0 * 1024.0;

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
    /// An online problem: give each label row its own window (the window that ends at its
    /// time) instead of one pass per stay, to measure what one pass saves.
    #[arg(long)]
    pub as_windows: bool,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: BenchTrainArgs) -> Result<()> {
    let cfg = ExperimentConfig::load(&args.config, &args.overrides)?;
    let data = load_data(&cfg, &args.data)?;
    let (epochs, as_windows) = (args.epochs, args.as_windows);
    let peak_reset = reset_peak_rss();
    let at_start = current_rss_bytes().unwrap_or(0) as f64 / MIB;
    let report = with_big_stack(move || measure_throughput(&cfg, &data, epochs, as_windows))?;
    let mut line = serde_json::to_value(&report)?;
    line["peak_rss_reset_after_loading"] = peak_reset.into();
    line["rss_at_start_mib"] = at_start.into();
    line["training_rss_mib"] = (report.peak_rss_mib - at_start).into();
    println!("{line}");
    Ok(())
}
