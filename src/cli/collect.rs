//! `odegrud collect`: copies finished run folders into the committed study records
//! `results/runs/<problem>/<entry>/fold<k>-seed<s>/` (summary, config, test predictions).
//!
//! All or nothing: every record is built and checked before the first is written, so a
//! bad run folder leaves the records as they were. Two run folders of one record are
//! refused (which one is the study's?), and so is a record that already exists with
//! other contents, unless `--replace` is given.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::study::record::{record_of_run, PendingRecord, RecordChange};

/// At most this many records are listed in a refusal.
const LISTED: usize = 10;

#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// Run folders, or folders holding run folders (every subfolder with a summary.json).
    #[arg(long, required = true, num_args = 1..)]
    pub runs: Vec<PathBuf>,
    /// Root of the committed records.
    #[arg(long, default_value = "results/runs")]
    pub out: PathBuf,
    /// Replace records that already exist with other contents (say, a run retrained at a
    /// newer commit); without it such a record is refused and nothing is written.
    #[arg(long)]
    pub replace: bool,
}

/// The run folders `paths` name: each a run folder or a folder of run folders.
fn run_folders(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut folders = Vec::new();
    for path in paths {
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
        bail!("no finished run (a folder with summary.json) in {:?}", paths);
    }
    Ok(folders)
}

/// True when `a` and `b` are the same folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// Refuses two run folders that map to one record: only one of them could survive.
fn refuse_shared_records(records: &[PendingRecord]) -> Result<()> {
    for (i, r) in records.iter().enumerate() {
        if let Some(first) = records[..i].iter().find(|f| f.dir == r.dir) {
            if same_folder(&first.run, &r.run) {
                bail!("{} is given twice (it is the record {}): give each run folder once", r.run.display(), r.dir.display());
            }
            bail!(
                "{} and {} are both the record {} (same problem, entry, fold and seed): collect only the one the study should keep; nothing was written",
                first.run.display(),
                r.run.display(),
                r.dir.display()
            );
        }
    }
    Ok(())
}

/// The refusal of records that exist with other contents, listing (some of) them.
fn refuse_changes(changed: &[(&PendingRecord, Vec<&str>)]) -> Result<()> {
    let mut lines: Vec<String> = changed
        .iter()
        .take(LISTED)
        .map(|(r, files)| format!("  {} (differs in {}; from {})", r.dir.display(), files.join(", "), r.run.display()))
        .collect();
    if changed.len() > LISTED {
        lines.push(format!("  and {} more", changed.len() - LISTED));
    }
    bail!(
        "{} record(s) already exist with other contents and would change:\n{}\nnothing was written: pass --replace to replace them, or collect into another --out",
        changed.len(),
        lines.join("\n")
    )
}

pub fn run(args: CollectArgs) -> Result<()> {
    let folders = run_folders(&args.runs)?;
    let records = folders.iter().map(|f| record_of_run(f, &args.out)).collect::<Result<Vec<_>>>()?;
    refuse_shared_records(&records)?;
    let changes = records.iter().map(|r| r.change()).collect::<Result<Vec<_>>>()?;
    let changed: Vec<(&PendingRecord, Vec<&str>)> = records
        .iter()
        .zip(&changes)
        .filter_map(|(r, c)| match c {
            RecordChange::Differs(files) => Some((r, files.clone())),
            _ => None,
        })
        .collect();
    if !changed.is_empty() && !args.replace {
        refuse_changes(&changed)?;
    }
    for (r, change) in records.iter().zip(&changes) {
        match change {
            RecordChange::Unchanged => println!("{} -> {} (unchanged)", r.run.display(), r.dir.display()),
            RecordChange::New => {
                r.write()?;
                println!("{} -> {}", r.run.display(), r.dir.display());
            }
            RecordChange::Differs(files) => {
                r.write()?;
                eprintln!("replaced {} (it differed in {}) with {}", r.dir.display(), files.join(", "), r.run.display());
                println!("{} -> {} (replaced)", r.run.display(), r.dir.display());
            }
        }
    }
    let unchanged = changes.iter().filter(|c| **c == RecordChange::Unchanged).count();
    eprintln!(
        "collected {} runs into {} ({} new, {} replaced, {unchanged} unchanged)",
        records.len(),
        args.out.display(),
        records.len() - unchanged - changed.len(),
        changed.len()
    );
    Ok(())
}
