//! `odegrud collect`: copies finished run folders into the committed study records
//! `results/runs/<problem>/<entry>/fold<k>-seed<s>/` (summary, config, test predictions).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::study::record::collect_run;

#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// Run folders, or folders holding run folders (every subfolder with a summary.json).
    #[arg(long, required = true, num_args = 1..)]
    pub runs: Vec<PathBuf>,
    /// Root of the committed records.
    #[arg(long, default_value = "results/runs")]
    pub out: PathBuf,
}

pub fn run(args: CollectArgs) -> Result<()> {
    let mut folders = Vec::new();
    for path in &args.runs {
        if path.join("summary.json").is_file() {
            folders.push(path.clone());
            continue;
        }
        let mut found: Vec<PathBuf> = std::fs::read_dir(path)
            .with_context(|| format!("cannot list {} (a run folder or a folder of run folders)", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("summary.json").is_file())
            .collect();
        found.sort();
        folders.extend(found);
    }
    if folders.is_empty() {
        bail!("no finished run (a folder with summary.json) in {:?}", args.runs);
    }
    for f in &folders {
        let dir = collect_run(f, &args.out)?;
        println!("{} -> {}", f.display(), dir.display());
    }
    eprintln!("collected {} runs into {}", folders.len(), args.out.display());
    Ok(())
}
