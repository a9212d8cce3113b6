//! `odegrud export`: one self-contained model file from a run folder, or from several
//! an ensemble file whose `predict` averages them ([`crate::ensemble`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::ensemble::export_ensemble;
use crate::train::export::export_run;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Run folder written by `odegrud train`; repeat it (`--run A --run B ...`) for an
    /// ensemble of those runs (finished ones, reading the same data).
    #[arg(long, required = true)]
    pub run: Vec<PathBuf>,
    /// Output .safetensors file (weights + model card in the metadata).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: ExportArgs) -> Result<()> {
    match args.run.as_slice() {
        [one] => export_run(one, &args.out)?,
        runs => export_ensemble(runs, &args.out)?,
    }
    let members = if args.run.len() > 1 { format!(" (an ensemble of {} runs)", args.run.len()) } else { String::new() };
    eprintln!("wrote {}{members}", args.out.display());
    Ok(())
}
