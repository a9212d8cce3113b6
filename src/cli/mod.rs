//! Command-line front end: one file per subcommand, each a thin wrapper over the library.

pub mod bench_train;
pub mod collect;
pub mod config_args;
pub mod evaluate;
pub mod export;
pub mod features;
pub mod labels;
pub mod parser;
pub mod predict;
pub mod prepare;
pub mod report;
pub mod study_tables;
pub mod study_witness;
pub mod summarize;
pub mod train;
pub mod tune;

pub use parser::{run, Cli, Command};
