//! `odegrud summarize`: the results table of finished cross-validation runs.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::train::report::{markdown, merge_rows, read_rows, read_summary, ModelRow};
use crate::util::atomic::write_atomic;

#[derive(Debug, clap::Args)]
pub struct SummarizeArgs {
    /// mortality or multitask.
    #[arg(long)]
    pub problem: String,
    /// Entries: run-name stems; runs are <runs>/<problem>-<entry>-fold<k>/summary.json.
    #[arg(long, value_delimiter = ',', required = true)]
    pub entries: Vec<String>,
    /// Folds to collect (an entry is summarised over those of them that finished; the
    /// table's `folds` column says how many).
    #[arg(long, value_delimiter = ',', default_value = "0,1,2,3,4")]
    pub folds: Vec<usize>,
    /// Folder holding the run folders.
    #[arg(long, default_value = "checkpoints")]
    pub runs: PathBuf,
    /// Writes <out>.md and <out>.json.
    #[arg(long)]
    pub out: PathBuf,
    /// The command that produced the runs, recorded in the table header.
    #[arg(long, default_value = "scripts/reproduce.sh")]
    pub command: String,
    /// Replace only the given entries' rows of the existing <out>.json and keep the
    /// others (whose runs need not be present); each row keeps the command that made it.
    #[arg(long)]
    pub update: bool,
}

pub fn run(args: SummarizeArgs) -> Result<()> {
    let mut rows = Vec::new();
    for entry in &args.entries {
        let mut summaries = Vec::new();
        for k in &args.folds {
            let path = args.runs.join(format!("{}-{entry}-fold{k}", args.problem)).join("summary.json");
            if path.exists() {
                summaries.push(read_summary(&path)?);
            } else {
                eprintln!("warning: {} is missing; {entry} is summarised over the folds that finished", path.display());
            }
        }
        if summaries.is_empty() {
            anyhow::bail!("no finished run of `{entry}` for {} in {}", args.problem, args.runs.display());
        }
        rows.push(ModelRow::from_summaries(entry, &args.problem, &summaries, &args.command));
    }
    if args.update {
        rows = merge_rows(read_rows(&args.out.with_extension("json"), &args.problem)?, rows);
    }
    if let Some(parent) = args.out.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let md = markdown(&args.problem, &rows);
    write_atomic(&args.out.with_extension("md"), md.as_bytes())?;
    write_atomic(&args.out.with_extension("json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    print!("{md}");
    Ok(())
}
