//! Atomic file writes and content checksums, so a crash never leaves a
//! half-written file and a damaged one is recognised. Every writer of a finished file
//! (predictions, model files, caches, reports, tables) goes through [`write_via_temp`]:
//! a temporary sibling unique to the write (two writers of one path never share it), then
//! a rename. A write that fails (a full disk) removes its temporary file and says once which
//! file could not be written and why; one killed leaves it, for the next writer of the same
//! path to remove ([`remove_stale_temps`]).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{anyhow, Result};
use sha2::{Digest, Sha256};

/// Debug builds only: a write whose target path contains this variable's value fails as a
/// full disk would, after its temporary file is written (the tests' injected write error;
/// release builds ignore it).
pub const FAULT_ENV: &str = "ODEGRUD_FAIL_WRITES";

/// Writes in this process so far: makes each temporary name unique within the process.
static WRITES: AtomicU64 = AtomicU64::new(0);

/// A fresh temporary sibling of `path`: `dir/.name.tmp-<pid>-<n>`, unique to this write.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

/// Writes `bytes` to a temporary sibling, syncs it and renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_via_temp(path, |tmp| {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)?;
        f.sync_all().ok();
        Ok(())
    })
}

/// Lets `write` make the file at a fresh [`temp_path`] of `path`, then renames it over
/// `path`. On any error the temporary file is removed, `path` is left as it was, and the
/// error is one line: "cannot write PATH: CAUSE" (the cause's own chain, each part once).
pub fn write_via_temp(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if path.file_name().is_none() {
        anyhow::bail!("cannot write {}: not a file path (give a path that ends in a file name)", path.display());
    }
    let tmp = temp_path(path);
    let written = write(&tmp).and_then(|()| injected_fault(path)).and_then(|()| Ok(std::fs::rename(&tmp, path)?));
    written.map_err(|e| {
        // Not left for a later run to find: this process is alive, so nothing would remove it.
        let _ = std::fs::remove_file(&tmp);
        anyhow!("cannot write {}: {}", path.display(), cause_once(&e))
    })
}

/// The parts of an error's chain joined by ": ", leaving out a part that repeats the
/// text of the part before it (wrapped I/O errors print their source in their own text).
fn cause_once(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for part in e.chain().map(|c| c.to_string()) {
        if !parts.last().is_some_and(|prev| prev.contains(&part)) {
            parts.push(part);
        }
    }
    parts.join(": ")
}

#[cfg(debug_assertions)]
fn injected_fault(path: &Path) -> Result<()> {
    match std::env::var(FAULT_ENV) {
        Ok(pat) if !pat.is_empty() && path.to_string_lossy().contains(&pat) => {
            Err(std::io::Error::from_raw_os_error(28).into()) // ENOSPC, "No space left on device"
        }
        _ => Ok(()),
    }
}

#[cfg(not(debug_assertions))]
fn injected_fault(_path: &Path) -> Result<()> {
    Ok(())
}

/// Removes the [`stale_temps`] of `path`, saying on stderr what it removed and that an
/// interrupted `command` left it.
pub fn remove_stale_temps(path: &Path, command: &str) {
    for tmp in stale_temps(path) {
        if std::fs::remove_file(&tmp).is_ok() {
            eprintln!("removed {}, left by an interrupted `{command}`", tmp.display());
        }
    }
}

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Temporary siblings of `path` (`.name.tmp-PID-N`, see [`temp_path`]; `.name.tmp-PID`
/// from older versions) whose writer process is no longer running: leftovers of a killed
/// write, safe to remove.
pub fn stale_temps(path: &Path) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.strip_prefix(&prefix)
                .and_then(|rest| rest.split('-').next())
                .and_then(|pid| pid.parse::<u32>().ok())
                .is_some_and(|pid| !crate::util::process::pid_alive(pid))
        })
        .map(|e| e.path())
        .collect();
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writers_of_one_path_at_once_never_share_a_temporary_file() {
        // With one temporary name per process, the threads truncate and rename each
        // other's file ("unable to truncate a file which is already open" in HDF5).
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let texts: Vec<String> = (0..8).map(|k| format!("{k}").repeat(100_000)).collect();
        std::thread::scope(|s| {
            for text in &texts {
                let path = &path;
                s.spawn(move || {
                    write_via_temp(path, |tmp| {
                        std::fs::write(tmp, &text[..50_000])?;
                        std::thread::sleep(std::time::Duration::from_millis(20));
                        let mut f = std::fs::OpenOptions::new().append(true).open(tmp)?;
                        Ok(f.write_all(text[50_000..].as_bytes())?)
                    })
                    .unwrap()
                });
            }
        });
        assert!(texts.contains(&std::fs::read_to_string(&path).unwrap()), "the file is one writer's whole text");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file is left");
    }

    #[test]
    fn a_failed_write_removes_its_temporary_keeps_the_old_file_and_says_the_cause_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("preds.parquet");
        write_atomic(&path, b"good").unwrap();
        let err = write_via_temp(&path, |tmp| {
            std::fs::write(tmp, b"half")?;
            let full = std::io::Error::from_raw_os_error(28);
            Err(anyhow::Error::new(full).context(format!("{}", std::io::Error::from_raw_os_error(28))))
        })
        .unwrap_err();
        let text = format!("{err:#}");
        assert!(text.starts_with(&format!("cannot write {}: ", path.display())), "{text}");
        assert_eq!(text.matches("No space left on device").count(), 1, "{text}");
        assert_eq!(std::fs::read(&path).unwrap(), b"good");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "the temporary file is removed");
    }

    #[test]
    fn a_path_without_a_file_name_is_refused_before_anything_is_written() {
        let err = write_atomic(Path::new("/"), b"x").unwrap_err();
        assert!(format!("{err:#}").contains("not a file path"), "{err:#}");
    }

    #[test]
    fn stale_temporaries_of_dead_writers_are_found_in_both_name_forms() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        let dead = u32::MAX - 7; // no process has this id
        let mine = std::process::id();
        for n in [format!(".m.safetensors.tmp-{dead}"), format!(".m.safetensors.tmp-{dead}-3"), format!(".m.safetensors.tmp-{mine}-0")] {
            std::fs::write(dir.path().join(n), b"").unwrap();
        }
        let found: Vec<String> = stale_temps(&path).iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(found, [format!(".m.safetensors.tmp-{dead}"), format!(".m.safetensors.tmp-{dead}-3")]);
    }
}
