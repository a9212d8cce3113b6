//! `odegrud study-witness`: compares a run retrained at a later commit with its committed
//! study record and appends the verdict to `<records>/witnesses.tsv` (see
//! `odegrud::study::witness`); `scripts/study.sh --witness` runs it for every stale entry.

use std::path::PathBuf;

use anyhow::Result;

use crate::study::witness::{witness_against_baseline, witness_run};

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
    /// A paired witness: compare with this run folder, the same run trained on this machine
    /// by a binary built at an earlier clean commit, instead of with the record (for a
    /// machine whose kernels round differently from the records').
    #[arg(long)]
    pub baseline: Option<PathBuf>,
}

pub fn run(args: StudyWitnessArgs) -> Result<()> {
    let (w, diffs) = match &args.baseline {
        Some(baseline) => witness_against_baseline(&args.repo, &args.run, baseline, &args.records)?,
        None => witness_run(&args.repo, &args.run, &args.records)?,
    };
    let against = if args.baseline.is_some() { "the baseline run" } else { "its record" };
    let name = format!("{}-{}-{}", w.problem, w.entry, w.run);
    if w.same {
        println!("{name}: same as {against} (made at {}): its entry's records stay current", short(&w.record_commit));
    } else {
        println!("{name}: differs from {against} (made at {}), so its entry is retrained:\n  {}", short(&w.record_commit), diffs.join("\n  "));
    }
    Ok(())
}

fn short(commit: &str) -> &str {
    &commit[..commit.len().min(7)]
}
