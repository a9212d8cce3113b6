//! A disk that fills while a command writes its output (issue 38, defect 6): every atomic
//! writer (the HDF5 cache, MEDS parquet and CSV predictions, exported model files, the HTML
//! report, the feature table, a run's summary) fails with one message naming the
//! file and the cause, leaves no temporary file beside it, and leaves an earlier file at
//! that path as it was. The write error is injected (`util::atomic::FAULT_ENV`, honoured
//! by debug builds) after the temporary file is written, where a full disk would stop it.
//! Seen failing with `write_via_temp`'s removal of the temporary file taken out.

use crate::common;
use crate::meds::{cohort, write_dataset};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use odegrud::util::atomic::FAULT_ENV;

const NO_SPACE: &str = "No space left on device";

fn odegrud(args: &[&str], fail_writes_to: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_odegrud"));
    cmd.args(args).env_remove("PHYSIONET_DIR").env_remove(FAULT_ENV);
    if let Some(name) = fail_writes_to {
        cmd.env(FAULT_ENV, name);
    }
    cmd.output().unwrap()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Files of `dir` whose names say they are temporary (what a failed write must not leave).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

/// Runs `args` with writes to `target` failing, and checks what the user and the disk see:
/// an error naming `target` with the cause said once, no temporary file, and the file
/// that was at `target` before (if any) unchanged.
fn assert_fails_cleanly(args: &[&str], target: &Path) {
    let before = std::fs::read(target).ok();
    let name = target.file_name().unwrap().to_str().unwrap();
    let o = odegrud(args, Some(name));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let err = stderr.split_once("error: ").map_or("", |(_, e)| e); // after the progress lines
    assert!(!o.status.success(), "{args:?} succeeded with writes to {name} failing: {err}");
    assert!(err.contains(&format!("cannot write {}", target.display())), "{args:?}: the message names the file: {err}");
    assert_eq!(err.matches(NO_SPACE).count(), 1, "{args:?}: the cause is said once: {err}");
    assert_eq!(err.matches(&target.display().to_string()).count(), 1, "{args:?}: the file is named once: {err}");
    assert_eq!(temporaries(target.parent().unwrap()), Vec::<String>::new(), "{args:?}: a temporary file was left");
    assert_eq!(std::fs::read(target).ok(), before, "{args:?}: the earlier {name} was changed");
}

/// A MEDS cohort, its prepared cache and a 2-epoch GRU-D run `r` trained on it.
struct Trained {
    tmp: tempfile::TempDir,
    card: String,
    config: String,
}

impl Trained {
    fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let (events, labels) = cohort(40);
        let card = write_dataset(&tmp.path().join("meds"), &events, &labels, 2, "").display().to_string();
        let config = tmp.path().join("grud.yaml");
        let cache = tmp.path().join("c.h5");
        let text = common::tiny_grud_config_text(tmp.path(), 2, 2)
            .replace("  set: x\n  problem: mortality\n", &format!("  card: {card}\n  problem: card\n  cache: {}\n", cache.display()));
        std::fs::write(&config, text).unwrap();
        let config = config.display().to_string();
        ok(&odegrud(&["train", "--config", &config], None));
        Trained { tmp, card, config }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.tmp.path().join(name)
    }

    fn run(&self) -> String {
        self.path("r").display().to_string()
    }
}

#[test]
fn a_full_disk_leaves_no_temporary_and_no_changed_file_and_says_so_once() {
    let t = Trained::new();
    let s = |p: &Path| p.display().to_string();
    let run = t.run();

    // The cache: a fresh path, then over an existing cache built with other settings (one
    // with the same settings is read, not written).
    let cache = t.path("p.h5");
    assert_fails_cleanly(&["prepare", "--card", &t.card, "--out", &s(&cache)], &cache);
    assert!(!cache.exists());
    ok(&odegrud(&["prepare", "--card", &t.card, "--out", &s(&cache)], None));
    assert_fails_cleanly(&["prepare", "--card", &t.card, "--out", &s(&cache), "--seed", "9"], &cache);

    // Predictions, parquet (meds-evaluation's schema) and CSV, each over a good earlier file.
    for name in ["p.parquet", "p.csv"] {
        let preds = t.path(name);
        let args = ["evaluate", "--run", &run, "--bootstrap", "20", "--predictions", &s(&preds)];
        ok(&odegrud(&args, None));
        assert_fails_cleanly(&args, &preds);
    }

    // The exported model file, and the report.
    let model = t.path("m.safetensors");
    assert_fails_cleanly(&["export", "--run", &run, "--out", &s(&model)], &model);
    let report = t.path("rep.html");
    assert_fails_cleanly(&["report", "--runs", &run, "--out", &s(&report), "--bootstrap", "20"], &report);

    // A table: the trees' features.
    let table = t.path("f.csv");
    assert_fails_cleanly(&["features", "--config", &t.config, "--out", &s(&table)], &table);

    // A run whose summary cannot be written fails, naming it, and leaves no temporary file.
    let summary = t.path("r2").join("summary.json");
    let o = odegrud(&["train", "--config", &t.config, "--set", "output.run_name=r2"], Some("summary.json"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains(&format!("cannot write {}", summary.display())), "{err}");
    assert_eq!(err.matches(NO_SPACE).count(), 1, "{err}");
    assert_eq!(temporaries(&t.path("r2")), Vec::<String>::new());
}
