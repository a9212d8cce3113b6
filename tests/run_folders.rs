//! Run folders and the files commands write (issue 25, round two, run items): a finished
//! run is never overwritten, output paths replace only odegrud's own files, a run name is
//! one path component, a deleted live run folder stops its run, a moved run folder
//! resumes, temporary files of `export` and `report` are cleaned, commands check before
//! they build a cache, and unfinished or damaged runs are said to be so.
//! Small synthetic PhysioNet-format data; the CLI tests spawn the built binary.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{dead_pid, write_synthetic_set};
use odegrud::data::{PrepSettings, PreparedData};
use odegrud::train::checkpoint::RunDir;
use odegrud::train::config::ExperimentConfig;
use odegrud::train::run::train;
use odegrud::train::run_outcome::RunSummary;
use odegrud::train::run_start::TrainOptions;
use odegrud::util::atomic::write_atomic;
use odegrud::util::stack::with_big_stack;

/// The binary under test: this build's, or `ODEGRUD_TEST_BIN` (to run the suite against
/// another build, such as the one before a fix).
fn bin() -> String {
    std::env::var("ODEGRUD_TEST_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_odegrud").to_string())
}

fn config_text(run_parent: &Path, epochs: usize) -> String {
    common::tiny_grud_config_text(run_parent, epochs, 10000)
}

fn config(run_parent: &Path, extra: &[&str]) -> ExperimentConfig {
    let ov: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    ExperimentConfig::from_yaml(&config_text(run_parent, 3), "test config", &ov).unwrap()
}

fn run_train(cfg: &ExperimentConfig, data: &PreparedData, opts: TrainOptions<'static>) -> anyhow::Result<Option<RunSummary>> {
    let (cfg, data) = (cfg.clone(), data.clone());
    with_big_stack(move || train(&cfg, &data, &RunDir::new(cfg.output.dir.join(cfg.run_name())), opts))
}

fn odegrud(cwd: &Path, args: &[&str]) -> Output {
    Command::new(bin()).args(args).current_dir(cwd).env_remove("PHYSIONET_DIR").output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A temporary folder with 80 synthetic records (`set-x/`, `Outcomes-x.txt`) and a
/// config `c.yaml` training into `runs/r` for `epochs` epochs.
struct Setup {
    tmp: tempfile::TempDir,
}

impl Setup {
    fn new(epochs: usize) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        write_synthetic_set(tmp.path(), 80, 5);
        std::fs::write(tmp.path().join("c.yaml"), config_text(&tmp.path().join("runs"), epochs)).unwrap();
        Self { tmp }
    }
    fn dir(&self) -> &Path {
        self.tmp.path()
    }
    fn run(&self) -> PathBuf {
        self.dir().join("runs/r")
    }
    fn p(&self, rel: &str) -> String {
        self.dir().join(rel).display().to_string()
    }
    /// `odegrud train` with the config, the data flags and `extra`.
    fn train(&self, extra: &[&str]) -> Output {
        let (c, r, o) = (self.p("c.yaml"), self.p("set-x"), self.p("Outcomes-x.txt"));
        let mut args = vec!["train", "--config", &c, "--records", &r, "--outcomes", &o];
        args.extend_from_slice(extra);
        odegrud(self.dir(), &args)
    }
    fn ok(&self, o: Output) -> Output {
        assert!(o.status.success(), "{}", stderr(&o));
        o
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

// Item 14: a run name is one path component.

#[test]
fn a_run_name_is_one_path_component() {
    let s = Setup::new(1);
    // `--out` two folders down, so that `../../escape` would land inside the test's folder.
    let out = s.p("x/runs");
    for name in ["../../escape", "a/b", "..", "."] {
        let o = s.train(&["--out", &out, "--set", &format!("output.run_name={name}")]);
        assert!(!o.status.success(), "{name} accepted");
        let e = stderr(&o);
        assert!(e.contains("output.run_name") && e.contains("one folder name"), "{e}");
    }
    assert!(!s.dir().join("escape").exists(), "the run folder went outside --out");
    assert!(!s.dir().join("x/runs/a").exists());
}

// Item 5: a finished run whose last/ is gone is not overwritten.

#[test]
fn a_finished_run_whose_last_checkpoint_is_gone_is_not_overwritten() {
    let s = Setup::new(2);
    s.ok(s.train(&[]));
    let run = s.run();
    std::fs::remove_dir_all(run.join("last")).unwrap();
    let before: Vec<Vec<u8>> = ["summary.json", "predictions.csv", "best/weights.safetensors", "model.json"].iter().map(|f| read(&run.join(f))).collect();
    let o = s.train(&["--set", "model.hidden=4"]);
    assert!(!o.status.success(), "a finished run was overwritten");
    let e = stderr(&o);
    assert!(e.contains("summary.json") && e.contains("output.run_name"), "{e}");
    let after: Vec<Vec<u8>> = ["summary.json", "predictions.csv", "best/weights.safetensors", "model.json"].iter().map(|f| read(&run.join(f))).collect();
    assert!(before == after, "the run's files were changed");
}

// Item 20: commands check before they build a cache.

#[test]
fn nothing_to_resume_and_a_refused_evaluate_build_no_cache() {
    let s = Setup::new(1);
    let o = s.train(&["--resume"]);
    assert!(!o.status.success() && stderr(&o).contains("nothing to resume"), "{}", stderr(&o));
    let cache = s.dir().join("runs/cache/set-x-60min-split0.h5");
    assert!(!cache.exists(), "--resume with nothing to resume prepared the data first");

    s.ok(s.train(&[]));
    let cached = read(&cache);
    let other = s.dir().join("other");
    write_synthetic_set(&other, 100, 9);
    let o = odegrud(s.dir(), &["evaluate", "--run", &s.p("runs/r"), "--data-dir", other.to_str().unwrap(), "--bootstrap", "20"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("not trained on this data"), "{}", stderr(&o));
    assert!(read(&cache) == cached, "a refused evaluate rebuilt the run's cache from the other data");
}

// Item 19: a moved run folder resumes.

#[test]
fn a_moved_run_folder_resumes_and_ends_like_an_unmoved_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 80, 5);
    let data = PreparedData::prepare(&records, &outcomes, &PrepSettings::default()).unwrap();
    let whole = run_train(&config(&tmp.path().join("whole"), &[]), &data, TrainOptions::default()).unwrap().unwrap();
    run_train(&config(&tmp.path().join("runs1"), &[]), &data, TrainOptions { resume: false, stop_after: Some(1), observer: None }).unwrap();
    std::fs::rename(tmp.path().join("runs1"), tmp.path().join("rf")).unwrap();
    let resume = TrainOptions { resume: true, stop_after: None, observer: None };
    let moved = run_train(&config(&tmp.path().join("rf"), &[]), &data, resume).unwrap().unwrap();
    assert_eq!(serde_json::to_value(&moved.test).unwrap(), serde_json::to_value(&whole.test).unwrap());
    assert_eq!(moved.best_epoch, whole.best_epoch);
    assert_eq!(read(&tmp.path().join("rf/r/last/weights.safetensors")), read(&tmp.path().join("whole/r/last/weights.safetensors")));
    // A genuinely different config is still refused.
    let err = format!("{:#}", run_train(&config(&tmp.path().join("rf"), &["model.hidden=4"]), &data, resume).unwrap_err());
    assert!(err.contains("model.hidden: 8 -> 4") && !err.contains("output.dir"), "{err}");
}

// Item 16: temporary files of export and report.

#[test]
fn export_and_report_remove_stale_temporaries_and_a_failed_write_leaves_none() {
    let s = Setup::new(1);
    s.ok(s.train(&[]));
    let dead = dead_pid();
    let (model, page) = (s.dir().join("m.safetensors"), s.dir().join("rep.html"));
    let stale = [s.dir().join(format!(".m.safetensors.tmp-{dead}")), s.dir().join(format!(".rep.html.tmp-{dead}"))];
    for t in &stale {
        std::fs::write(t, b"half").unwrap();
    }
    s.ok(odegrud(s.dir(), &["export", "--run", &s.p("runs/r"), "--out", model.to_str().unwrap()]));
    s.ok(odegrud(s.dir(), &["report", "--runs", &s.p("runs"), "--out", page.to_str().unwrap(), "--bootstrap", "20"]));
    for t in &stale {
        assert!(!t.exists(), "{} left behind", t.display());
    }
    // A write that fails (here: the target is a folder, as a full disk fails a write) removes its temporary file.
    let blocked = s.dir().join("blocked");
    std::fs::create_dir(&blocked).unwrap();
    std::fs::write(blocked.join("x"), b"x").unwrap();
    assert!(write_atomic(&blocked, b"data").is_err());
    let left: Vec<String> = std::fs::read_dir(s.dir()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).filter(|n| n.contains(".tmp-")).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

// Item 6: output paths replace only odegrud's own files.

#[test]
fn output_paths_replace_only_files_odegrud_recognises_as_its_own() {
    let s = Setup::new(1);
    s.ok(s.train(&[]));
    let run = s.run();
    let (r, o) = (s.p("set-x"), s.p("Outcomes-x.txt"));
    let notes = s.dir().join("notes.txt");
    std::fs::write(&notes, b"my notes").unwrap();
    let foreign = s.dir().join("someone_elses.h5");
    hdf5::File::create(&foreign).unwrap().new_attr::<u32>().create("x").unwrap().write_scalar(&7u32).unwrap();
    let foreign_bytes = read(&foreign);
    let refused = |args: &[&str], file: &Path, want: &[u8]| {
        let out = odegrud(s.dir(), args);
        assert!(!out.status.success(), "{args:?} replaced {}", file.display());
        let e = stderr(&out);
        assert!(e.contains(&file.file_name().unwrap().to_string_lossy().into_owned()) && !e.contains("panicked"), "{e}");
        assert!(read(file) == want, "{args:?} changed {}", file.display());
    };
    refused(&["prepare", "--records", &r, "--outcomes", &o, "--out", notes.to_str().unwrap()], &notes, b"my notes");
    refused(&["prepare", "--records", &r, "--outcomes", &o, "--out", foreign.to_str().unwrap()], &foreign, &foreign_bytes);
    let summary = run.join("summary.json");
    let summary_bytes = read(&summary);
    let mut other = vec!["--set", "output.run_name=r2"];
    let cache_set = format!("data.cache={}", summary.display());
    other.extend(["--set", &cache_set]);
    let (c, rr, oo) = (s.p("c.yaml"), s.p("set-x"), s.p("Outcomes-x.txt"));
    let mut args = vec!["train", "--config", &c, "--records", &rr, "--outcomes", &oo];
    args.extend(other);
    refused(&args, &summary, &summary_bytes);
    let card = run.join("model.json");
    let card_bytes = read(&card);
    refused(&["evaluate", "--run", &s.p("runs/r"), "--records", &r, "--outcomes", &o, "--bootstrap", "20", "--predictions", card.to_str().unwrap()], &card, &card_bytes);
    let weights = run.join("best/weights.safetensors");
    let weights_bytes = read(&weights);
    refused(&["export", "--run", &s.p("runs/r"), "--out", weights.to_str().unwrap()], &weights, &weights_bytes);
    refused(&["report", "--runs", &s.p("runs"), "--out", summary.to_str().unwrap(), "--bootstrap", "20"], &summary, &summary_bytes);

    // Its own kinds are replaced: a cache, a predictions file (the run's own too), a model file, a report.
    let cache = s.dir().join("c.h5");
    let model = s.dir().join("m.safetensors");
    let page = s.dir().join("rep.html");
    let preds = run.join("predictions.csv");
    for _ in 0..2 {
        s.ok(odegrud(s.dir(), &["prepare", "--records", &r, "--outcomes", &o, "--out", cache.to_str().unwrap()]));
        s.ok(odegrud(s.dir(), &["evaluate", "--run", &s.p("runs/r"), "--records", &r, "--outcomes", &o, "--bootstrap", "20", "--predictions", preds.to_str().unwrap()]));
        s.ok(odegrud(s.dir(), &["export", "--run", &s.p("runs/r"), "--out", model.to_str().unwrap()]));
        s.ok(odegrud(s.dir(), &["report", "--runs", &s.p("runs"), "--out", page.to_str().unwrap(), "--bootstrap", "20"]));
    }
}

// Item 10: deleting a live run's folder stops the run.

#[test]
fn a_live_runs_folder_deleted_and_recreated_stops_the_run() {
    let s = Setup::new(100_000);
    let (c, r, o) = (s.p("c.yaml"), s.p("set-x"), s.p("Outcomes-x.txt"));
    let mut child = Command::new(bin())
        .args(["train", "--config", &c, "--records", &r, "--outcomes", &o])
        .current_dir(s.dir())
        .env_remove("PHYSIONET_DIR")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let run = s.run();
    let start = std::time::Instant::now();
    while !run.join("last/state.json").exists() {
        assert!(start.elapsed().as_secs() < 120, "the run wrote no checkpoint");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // Moved away first, as the live run keeps writing into it while `rm -r` walks it.
    let gone = s.dir().join("gone");
    std::fs::rename(&run, &gone).unwrap();
    // Run B starts a moment later (it reads its data first).
    std::thread::sleep(std::time::Duration::from_millis(300));
    std::fs::create_dir_all(&run).unwrap();
    let _ = std::fs::remove_dir_all(&gone);
    std::fs::write(run.join("mine.txt"), b"B's file").unwrap();
    std::fs::write(run.join("train.lock"), b"B's lock").unwrap();
    let status = common::wait_at_most(&mut child, 60);
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    let status = status.unwrap_or_else(|| panic!("the run kept training after its folder was deleted: {}", err.lines().last().unwrap_or("")));
    assert!(!status.success());
    assert!(err.contains("was deleted or replaced"), "{err}");
    let mut names: Vec<String> = std::fs::read_dir(&run).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, vec!["mine.txt".to_string(), "train.lock".to_string()], "the stopped run wrote into (or removed from) the recreated folder");
}

// Item 9 and item 20's messages: a damaged best/ and an unfinished run are said to be so.

#[test]
fn report_warns_about_damaged_weights_and_export_and_report_name_unfinished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 80, 5);
    let data = PreparedData::prepare(&records, &outcomes, &PrepSettings::default()).unwrap();
    let cfg = config(&tmp.path().join("runs"), &[]);
    run_train(&cfg, &data, TrainOptions { resume: false, stop_after: Some(1), observer: None }).unwrap();
    let run = tmp.path().join("runs/r");
    let r = run.to_str().unwrap();
    let model = tmp.path().join("m.safetensors");
    let o = odegrud(tmp.path(), &["export", "--run", r, "--out", model.to_str().unwrap()]);
    assert!(o.status.success() && stderr(&o).contains("unfinished"), "{}", stderr(&o));
    let page = tmp.path().join("rep.html");
    let o = odegrud(tmp.path(), &["report", "--runs", r, "--out", page.to_str().unwrap(), "--bootstrap", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = String::from_utf8(read(&page)).unwrap();
    assert!(html.contains("unfinished") && !html.contains("trained before"), "an unfinished run called old");

    let weights = run.join("best/weights.safetensors");
    let mut bytes = read(&weights);
    let n = bytes.len();
    bytes[n - 3] ^= 0xff;
    std::fs::write(&weights, bytes).unwrap();
    let o = odegrud(tmp.path(), &["report", "--runs", r, "--out", page.to_str().unwrap(), "--bootstrap", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("warning") && e.contains("corrupt") && e.contains("weights.safetensors"), "no warning on stderr: {e}");
    let html = String::from_utf8(read(&page)).unwrap();
    assert!(html.contains("is corrupt"), "the report does not say the weights are corrupt");
}
