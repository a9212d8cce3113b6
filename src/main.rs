//! The `odegrud` command line: a thin dispatcher over the library.

use clap::{Parser, Subcommand};
use odegrud::cli;

#[derive(Parser)]
#[command(name = "odegrud", version, about = "GRU-D and neural-ODE classifiers for PhysioNet 2012")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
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
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
