//! Finding a MEDS folder's parquet files: a walk of the folder tree that follows links to
//! folders elsewhere, refuses a link back up the tree (a cycle, which would make the walk
//! endless) with an error naming it, and yields each file once by its canonical path, so a
//! link to a sibling shard folder never reads the same shards twice.

use anyhow::{bail, Context, Result};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Every `*.parquet` file under `dir` (or `dir` itself if it is a file), sorted by path;
/// hidden files and folders are skipped. A file reached by two paths (through a link) is
/// listed once, by the path that sorts first.
pub fn parquet_files(dir: &Path, what: &str) -> Result<Vec<PathBuf>> {
    if dir.is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    if !dir.is_dir() {
        bail!("{what} {} does not exist (or is not a folder)", dir.display());
    }
    let mut walk = Walk { found: Vec::new(), folders_done: HashSet::new() };
    let root = canonical(dir)?;
    walk.folder(dir, &mut vec![root])?;
    let mut found = walk.found;
    found.sort();
    let mut seen = HashSet::new();
    found.retain(|(_, canon)| seen.insert(canon.clone()));
    if found.is_empty() {
        bail!("{what} {} holds no .parquet file", dir.display());
    }
    Ok(found.into_iter().map(|(path, _)| path).collect())
}

/// The walk's state: files found (path as reached, canonical path), folders listed.
struct Walk {
    found: Vec<(PathBuf, PathBuf)>,
    /// Canonical folders already listed: a second path to one adds nothing.
    folders_done: HashSet<PathBuf>,
}

impl Walk {
    /// Lists `dir`, whose canonical path ends `chain` (the canonical folders from the root
    /// down to it), and the folders under it.
    fn folder(&mut self, dir: &Path, chain: &mut Vec<PathBuf>) -> Result<()> {
        if !self.folders_done.insert(chain.last().expect("the chain holds dir").clone()) {
            return Ok(());
        }
        let mut entries: Vec<PathBuf> = Vec::new();
        for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
            entries.push(e.with_context(|| format!("cannot list {}", dir.display()))?.path());
        }
        entries.sort();
        for p in entries {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if name.starts_with('.') {
                continue;
            }
            if p.is_dir() {
                let canon = canonical(&p)?;
                if let Some(above) = chain.iter().find(|c| **c == canon) {
                    bail!(
                        "{} links to {}, a folder above it: following it would walk the same folders forever; \
                         remove the link (or point it outside the dataset)",
                        p.display(),
                        above.display()
                    );
                }
                chain.push(canon);
                let walked = self.folder(&p, chain);
                chain.pop();
                walked?;
            } else if name.ends_with(".parquet") {
                let canon = canonical(&p)?;
                self.found.push((p, canon));
            }
        }
        Ok(())
    }
}

fn canonical(p: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(p).with_context(|| format!("cannot resolve {} (a broken link?)", p.display()))
}
