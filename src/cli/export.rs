//! `odegrud export`: one self-contained model file from a run folder.

use std::path::PathBuf;

use anyhow::Result;

use crate::train::export::export_run;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Run folder written by `odegrud train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Output .safetensors file (weights + model card in the metadata).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: ExportArgs) -> Result<()> {
    export_run(&args.run, &args.out)?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
