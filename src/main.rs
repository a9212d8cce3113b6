//! The `odegrud` command line: a thin entry point over the library's parser and dispatcher
//! ([`odegrud::cli::Cli`], [`odegrud::cli::run`]).

use clap::Parser;
use odegrud::cli::{run, Cli};

fn main() {
    if let Err(err) = run(Cli::parse()) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
