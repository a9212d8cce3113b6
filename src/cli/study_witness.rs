//! `odegrud study-witness`: compares a run retrained at a later commit with its committed
//! study record and appends the verdict to `<records>/witnesses.tsv` (see
//! `odegrud::study::witness`); `scripts/study.sh --witness` runs it for every stale entry.

use std::path::PathBuf;

use anyhow::Result;

use crate::study::witness::witness_run;

#[derive(Debug, clap::Args)]
pub struct StudyWitnessArgs {
    /// The retrained run folder, named like its record (`<problem>-<entry>-fold<k>-seed<s>`).
    #[arg(long)]
    pub run: PathBuf,
    /// Root of the committed records.
    #[arg(long, default_value = "results/runs")]
    pub records: PathBuf,
    /// The git repository whose HEAD's code the witness must have been trained with.
    #[arg(long, default_value = ".")]
    pub repo: PathBuf,
}

pub fn run(args: StudyWitnessArgs) -> Result<()> {
    let (w, diffs) = witness_run(&args.repo, &args.run, &args.records)?;
    let name = format!("{}-{}-{}", w.problem, w.entry, w.run);
    if w.same {
        println!("{name}: same as its record (made at {}): its entry's records stay current", short(&w.record_commit));
    } else {
        println!("{name}: differs from its record (made at {}), so its entry is retrained:\n  {}", short(&w.record_commit), diffs.join("\n  "));
    }
    Ok(())
}

fn short(commit: &str) -> &str {
    &commit[..commit.len().min(7)]
}
