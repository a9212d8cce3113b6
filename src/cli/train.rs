//! `odegrud train`: trains one model on one fold from a YAML config.

use std::path::PathBuf;

use anyhow::Result;

use super::config_args::ConfigArgs;
use crate::data::DataArgs;
use crate::train::checkpoint::RunDir;
use crate::train::run_start::check_can_start;
use crate::train::session::load_data;
use crate::train::run::train;
use crate::train::run_start::TrainOptions;
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Seed of initialisation, dropout and shuffling (sets training.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Parent folder of the run folder (sets output.dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Prepare the config's data cache (or check that it is current), then stop: no run
    /// folder is made. Scripts run it once before parallel runs that share the cache.
    #[arg(long, conflicts_with = "resume")]
    pub prepare_only: bool,
    #[command(flatten)]
    pub data: DataArgs,
}

impl TrainArgs {
    /// The flags besides `--config`, `--set` and `--fold` that change the config, as
    /// overrides (so the saved config records them).
    fn more_overrides(&self) -> Vec<String> {
        let mut all = Vec::new();
        if let Some(s) = self.seed {
            all.push(format!("training.seed={s}"));
        }
        if let Some(o) = &self.out {
            all.push(format!("output.dir={}", o.display()));
        }
        all
    }
}

pub fn run(args: TrainArgs) -> Result<()> {
    let cfg = args.cfg.load(&args.more_overrides())?;
    if args.prepare_only {
        let data = load_data(&cfg, &args.data)?;
        eprintln!("data ready: {} records, {} folds (--prepare-only: nothing trained)", data.sequences.len(), data.folds.len());
        return Ok(());
    }
    let run = RunDir::new(cfg.output.dir.join(cfg.run_name()));
    // Before the data is prepared: a refused run builds no cache (train checks again under the lock).
    check_can_start(&run, args.resume)?;
    let data = load_data(&cfg, &args.data)?;
    eprintln!("run folder: {}", run.root.display());
    let opts = TrainOptions { resume: args.resume, ..TrainOptions::default() };
    let summary = with_big_stack(move || train(&cfg, &data, &run, opts))?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
