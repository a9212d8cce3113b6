//! `odegrud tune`: random search (optionally successive halving) over config keys,
//! selected on the validation splits inside the training folds (docs/tune.md).

use std::path::PathBuf;

use anyhow::Result;

use crate::data::DataArgs;
use crate::train::session::load_data;
use crate::tune::{Mode, Plan, SearchSpace, SearchSpec};
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    /// Base experiment config (YAML), e.g. configs/mortality/grud.yaml.
    #[arg(long)]
    pub config: PathBuf,
    /// Override a base config value for every trial: --set training.epochs=20 (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Search space (YAML): config keys to distributions, e.g. configs/tune/grud_mortality.yaml.
    #[arg(long)]
    pub space: PathBuf,
    /// Number of trials (give every model of a comparison the same number).
    #[arg(long)]
    pub trials: usize,
    /// Seed of the trials' values (training uses the base config's training.seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Folds each trial trains on (with --halving, rung r uses the first eta^r of them).
    #[arg(long, value_delimiter = ',', default_value = "0,1,2,3,4")]
    pub folds: Vec<usize>,
    /// Successive halving with this factor (at least 2); absent: every trial on every fold.
    #[arg(long, value_name = "ETA")]
    pub halving: Option<usize>,
    /// Output folder: tune.json, results/, runs/, trials.jsonl, summary.md, best.yaml.
    #[arg(long)]
    pub out: PathBuf,
    /// Run this trial alone (a Slurm array task), on the folds of --rung.
    #[arg(long, conflicts_with_all = ["summarize", "plan"])]
    pub trial: Option<usize>,
    /// With --trial: the rung to run (0 first; later rungs need every run of the one before).
    #[arg(long, default_value_t = 0, requires = "trial")]
    pub rung: usize,
    /// Train nothing: rebuild trials.jsonl, summary.md and best.yaml from the finished runs.
    #[arg(long, conflicts_with = "plan")]
    pub summarize: bool,
    /// Train nothing: check every trial's config, prepare the data cache, write tune.json
    /// and print each trial's values (run it once before submitting a Slurm array).
    #[arg(long)]
    pub plan: bool,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: TuneArgs) -> Result<()> {
    let spec = SearchSpec {
        base_config: args.config.clone(),
        base_overrides: args.overrides.clone(),
        space: SearchSpace::load(&args.space)?,
        trials: args.trials,
        seed: args.seed,
        folds: args.folds.clone(),
        eta: args.halving,
        out: args.out.clone(),
    };
    let plan = Plan::new(spec)?;
    let mode = match (args.trial, args.summarize || args.plan) {
        (Some(trial), _) => Mode::Trial { trial, rung: args.rung },
        (None, true) => Mode::Summarize,
        (None, false) => Mode::All,
    };
    if args.plan {
        print_plan(&plan);
    }
    let data = load_data(&plan.data_config(), &args.data)?;
    with_big_stack(move || crate::tune::run(&plan, &data, mode))
}

/// One line per trial: its number and values, then the rungs.
fn print_plan(plan: &Plan) {
    for t in &plan.trials {
        println!("trial {}\t{}", t.id, crate::tune::space::override_strings(&t.values).join(" "));
    }
    for r in 0..plan.schedule.rungs() {
        println!("rung {r}\t{} trials on folds {:?}", plan.schedule.trials_at(r), plan.folds_at(r));
    }
}
