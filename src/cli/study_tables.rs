//! `odegrud study-tables`: rebuilds the study tables (rows, paired comparison against
//! GRU-D, pooled out-of-fold AUROC) from the committed run records alone, or with
//! `--check` verifies the committed tables against the records and HEAD.

use std::path::PathBuf;

use anyhow::Result;

use crate::study::record::read_records;
use crate::study::staleness::check;
use crate::study::tables::{build, write};

#[derive(Debug, clap::Args)]
pub struct StudyTablesArgs {
    /// Root of the run records (as `odegrud collect` writes them).
    #[arg(long, default_value = "results/runs")]
    pub runs: PathBuf,
    /// Folder of the tables: <problem>.md and <problem>.json.
    #[arg(long, default_value = "results/study")]
    pub out: PathBuf,
    /// Write nothing; fail when a table differs from its records or a run's commit is stale.
    #[arg(long)]
    pub check: bool,
    /// The git repository whose HEAD `--check` compares commits with.
    #[arg(long, default_value = ".")]
    pub repo: PathBuf,
}

pub fn run(args: StudyTablesArgs) -> Result<()> {
    if args.check {
        let problems = check(&args.repo, &args.runs, &args.out)?;
        println!("study tables up to date for: {}", if problems.is_empty() { "(no runs committed)".to_string() } else { problems.join(", ") });
        return Ok(());
    }
    let records = read_records(&args.runs)?;
    if records.is_empty() {
        anyhow::bail!("no run records under {}: collect some with `odegrud collect --runs checkpoints`", args.runs.display());
    }
    let tables = build(&records)?;
    for path in write(&tables, &args.out)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}
