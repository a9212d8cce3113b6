//! The command line's parser and dispatcher: [`Cli`] is what `odegrud --help` shows (the
//! docs test walks it through `clap::CommandFactory` to check the commands and flags the
//! docs name), [`run`] hands a parsed command to its file in `src/cli/`.

use anyhow::Result;
use clap::{Parser, Subcommand};

use crate::cli;

// The whole command line: `odegrud SUBCOMMAND [FLAGS]` (`//`, not `///`: a doc comment would
// become clap's long help).
#[derive(Parser)]
#[command(name = "odegrud", version, about = "GRU-D and neural-ODE classifiers for PhysioNet 2012")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// The subcommands, in `odegrud --help` order; each doc line is its one-line help.
#[derive(Subcommand)]
pub enum Command {
    /// Read PhysioNet records and outcomes, tensorise them and write the HDF5 cache.
    Prepare(cli::prepare::PrepareArgs),
    /// Train one model on one cross-validation fold from a YAML config.
    Train(cli::train::TrainArgs),
    /// Score a run's best model on its test fold or on another PhysioNet-format set.
    Evaluate(cli::evaluate::EvaluateArgs),
    /// Write a run's best model as one self-contained .safetensors file.
    Export(cli::export::ExportArgs),
    /// The tree model's summary features of one fold as CSV (for other tools).
    Features(cli::features::FeaturesArgs),
    /// An online problem's label rows (record, hour, label) and their counts.
    Labels(cli::labels::LabelsArgs),
    /// Probabilities per record from an exported model.
    Predict(cli::predict::PredictArgs),
    /// Training throughput (samples per second) of a config, as one JSON line.
    BenchTrain(cli::bench_train::BenchTrainArgs),
    /// Results table (mean and std over folds) of finished runs.
    Summarize(cli::summarize::SummarizeArgs),
    /// Copy finished run folders into the committed study records (results/runs/).
    Collect(cli::collect::CollectArgs),
    /// Rebuild the study tables from the committed run records, or --check them.
    StudyTables(cli::study_tables::StudyTablesArgs),
    /// Compare a run retrained at a later commit with its study record (scripts/study.sh --witness).
    StudyWitness(cli::study_witness::StudyWitnessArgs),
    /// Random search (optionally successive halving) over config keys, selected on validation splits.
    Tune(cli::tune::TuneArgs),
    /// One self-contained HTML report (tables and pictures) of a folder of runs or one run.
    Report(cli::report::ReportArgs),
}

/// Runs one parsed command line. The runs it trains draw their `curves.svg` through the
/// plots' drawer, installed here (the trainers hand their epochs up to it).
pub fn run(cli: Cli) -> Result<()> {
    crate::plots::run_curves::install();
    match cli.command {
        Command::Prepare(args) => cli::prepare::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Evaluate(args) => cli::evaluate::run(args),
        Command::Export(args) => cli::export::run(args),
        Command::Predict(args) => cli::predict::run(args),
        Command::Features(args) => cli::features::run(args),
        Command::Labels(args) => cli::labels::run(args),
        Command::BenchTrain(args) => cli::bench_train::run(args),
        Command::Summarize(args) => cli::summarize::run(args),
        Command::Report(args) => cli::report::run(args),
        Command::Tune(args) => cli::tune::run(args),
        Command::Collect(args) => cli::collect::run(args),
        Command::StudyTables(args) => cli::study_tables::run(args),
        Command::StudyWitness(args) => cli::study_witness::run(args),
    }
}
