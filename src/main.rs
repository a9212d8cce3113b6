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
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Prepare(args) => cli::prepare::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
