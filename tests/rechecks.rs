//! Rechecks of classes fixed in earlier rounds (issue 38, "Recheck with a test each"): a
//! live run folder deleted (not recreated) during training, `collect` on a folder holding
//! half-written runs, `study-tables --check` after a committed summary is edited by hand, a
//! 50 MB field in a long-format table, and a run folder moved after training, then
//! evaluated and exported. Each spawns the built binary on small synthetic data.

use crate::common;
use crate::study::{edit_json, scratch_with_tables, write_run, Scratch};

use common::write_synthetic_set;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The binary under test: this build's, or `ODEGRUD_TEST_BIN` (to run the rechecks
/// against another build).
fn bin() -> String {
    std::env::var("ODEGRUD_TEST_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_odegrud").to_string())
}

fn odegrud(cwd: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .env_remove("PHYSIONET_DIR")
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every file under `dir`, relative to it (empty when `dir` does not exist).
fn files_under(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// A temporary folder with 80 synthetic records (`set-x/`, `Outcomes-x.txt`) and a config
/// `c.yaml` training the tiny GRU-D into `runs/r` for `epochs` epochs.
fn setup(epochs: usize) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    write_synthetic_set(tmp.path(), 80, 5);
    std::fs::write(
        tmp.path().join("c.yaml"),
        common::tiny_grud_config_text(&tmp.path().join("runs"), epochs, 10000),
    )
    .unwrap();
    tmp
}

fn p(dir: &Path, rel: &str) -> String {
    dir.join(rel).display().to_string()
}

/// `odegrud train` of the setup's config on its data.
fn train(dir: &Path) -> Command {
    let mut c = Command::new(bin());
    c.args([
        "train",
        "--config",
        &p(dir, "c.yaml"),
        "--records",
        &p(dir, "set-x"),
        "--outcomes",
        &p(dir, "Outcomes-x.txt"),
    ])
    .current_dir(dir)
    .env_remove("PHYSIONET_DIR");
    c
}

// (a) A live run's folder deleted, and not recreated. `run_folders::a_live_runs_folder_
// deleted_and_recreated_stops_the_run` covers a folder recreated under the run; this is
// the plain `rm -r`. Seen failing with `RunLock::ensure_held` returning Ok(()) at once
// (the checkpoint write's own "No such file or directory" came instead).

#[test]
fn a_live_runs_folder_deleted_stops_the_run_with_a_named_error_and_nothing_is_written_elsewhere() {
    let tmp = setup(100_000);
    let dir = tmp.path();
    let mut child = train(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = dir.join("runs/r");
    let start = Instant::now();
    while !run.join("last/state.json").exists() {
        assert!(
            start.elapsed().as_secs() < 120,
            "the run wrote no checkpoint"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let before: Vec<String> = files_under(&dir.join("runs"))
        .into_iter()
        .filter(|f| !f.starts_with("r/"))
        .collect();
    // `rm -r` of a folder the run keeps writing into: moved away first so that the removal
    // does not race the run's new files, then removed.
    let gone = dir.join("gone");
    std::fs::rename(&run, &gone).unwrap();
    let _ = std::fs::remove_dir_all(&gone);
    let status = common::wait_at_most(&mut child, 60);
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    let status = status.unwrap_or_else(|| {
        panic!(
            "the run kept training after its folder was deleted: {}",
            err.lines().last().unwrap_or("")
        )
    });
    assert!(!status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "run folder {} was deleted or replaced while this run trained in it",
            run.display()
        )),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // Not recreated, and nothing new beside it (the data cache under runs/cache was there before).
    assert!(
        !run.exists(),
        "the stopped run recreated its folder: {:?}",
        files_under(&run)
    );
    assert!(
        !gone.exists() || files_under(&gone).iter().all(|f| !f.contains("summary")),
        "{:?}",
        files_under(&gone)
    );
    assert_eq!(
        files_under(&dir.join("runs")),
        before,
        "the stopped run wrote beside its folder"
    );
}

// (b) `collect` on a folder with half-written runs. `study::collect_is_all_or_nothing`
// covers a finished run without its config.yaml; this is a run without (or with a cut)
// summary.json. Seen failing with `run_folders` in src/cli/collect.rs taking every
// subfolder (the config-only run then failed the collect instead of being skipped).

#[test]
fn collect_skips_a_run_without_summary_and_names_a_cut_or_empty_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let parent = tmp.path().join("checkpoints");
    write_run(&parent, "grud", 0, 0, 1.0, "abc", 3);
    // A run killed before its summary: config, metrics and predictions only.
    let unfinished = write_run(&parent, "grud", 1, 0, 1.0, "abc", 3);
    std::fs::remove_file(unfinished.join("summary.json")).unwrap();
    std::fs::write(unfinished.join("metrics.jsonl"), "{\"epoch\": 0}\n").unwrap();
    let records = tmp.path().join("records");
    let (runs, out) = (parent.display().to_string(), records.display().to_string());
    let o = odegrud(tmp.path(), &["collect", "--runs", &runs, "--out", &out]);
    let (printed, said) = (String::from_utf8_lossy(&o.stdout).into_owned(), stderr(&o));
    assert!(
        o.status.success() && said.contains("collected 1 runs") && !printed.contains("fold1"),
        "{printed}{said}"
    );
    let collected = files_under(&records);
    assert_eq!(
        collected,
        [
            "mortality/grud/fold0-seed0/config.yaml",
            "mortality/grud/fold0-seed0/predictions.csv",
            "mortality/grud/fold0-seed0/summary.json"
        ]
    );
    // Named as given, too: a run folder without summary.json is no finished run.
    let o = odegrud(
        tmp.path(),
        &[
            "collect",
            "--runs",
            unfinished.to_str().unwrap(),
            "--out",
            &out,
        ],
    );
    assert!(
        !o.status.success() && stderr(&o).contains("no finished run (a folder with summary.json)"),
        "{}",
        stderr(&o)
    );
    // A summary cut short (a kill or a full disk mid-write), or empty: named, nothing written.
    for cut in ["half", "empty"] {
        let run = write_run(&parent, "grud", 2, 0, 1.0, "abc", 3);
        let summary = run.join("summary.json");
        let text = std::fs::read(&summary).unwrap();
        std::fs::write(
            &summary,
            if cut == "half" {
                &text[..text.len() / 2]
            } else {
                &[][..]
            },
        )
        .unwrap();
        let o = odegrud(tmp.path(), &["collect", "--runs", &runs, "--out", &out]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{cut} summary collected: {e}");
        assert!(
            e.contains(&format!("{} is not a run summary", summary.display())),
            "{cut}: {e}"
        );
        assert_eq!(
            files_under(&records),
            collected,
            "{cut}: a refused collect wrote records"
        );
        std::fs::remove_dir_all(&run).unwrap();
    }
}

// (c) `study-tables --check` after a committed summary is edited by hand. The library's
// checks have tests (`study::a_summary_whose_metrics_...`, `study::a_table_that_does_not_
// match_its_records_fails_the_check`); this runs the command on a scratch study. Seen
// failing with the table comparison in src/study/staleness.rs `check` skipped.

#[test]
fn study_tables_check_reports_a_hand_edited_summary_as_not_current() {
    let tmp = tempfile::tempdir().unwrap();
    let Scratch {
        repo,
        records,
        tables,
        ..
    } = scratch_with_tables(tmp.path(), |_, mid| mid.to_string());
    let check = || {
        odegrud(
            tmp.path(),
            &[
                "study-tables",
                "--check",
                "--runs",
                records.to_str().unwrap(),
                "--out",
                tables.to_str().unwrap(),
                "--repo",
                repo.to_str().unwrap(),
            ],
        )
    };
    let o = check();
    assert!(
        o.status.success()
            && String::from_utf8_lossy(&o.stdout)
                .contains("study tables up to date for: mortality"),
        "{}",
        stderr(&o)
    );
    let summary = records.join("mortality/grud/fold0-seed0/summary.json");
    let clean = std::fs::read(&summary).unwrap();
    let tables_before = files_under(&tables)
        .into_iter()
        .map(|f| std::fs::read(tables.join(&f)).unwrap())
        .collect::<Vec<_>>();
    // A field the table shows, consistent with the predictions: the tables are not current.
    edit_json(&summary, |s| s["epochs_run"] = 5.into());
    let o = check();
    let e = stderr(&o);
    assert!(!o.status.success(), "an edited summary passed the check");
    assert!(
        e.contains(&format!(
            "{} does not match the run records",
            tables.join("mortality.md").display()
        )) && e.contains("odegrud study-tables"),
        "{e}"
    );
    // A metric its predictions do not give: the record is refused, by name.
    std::fs::write(&summary, &clean).unwrap();
    edit_json(&summary, |s| s["test"]["mean_auroc"] = 0.99.into());
    let o = check();
    let e = stderr(&o);
    assert!(
        !o.status.success()
            && e.contains(&summary.display().to_string())
            && e.contains("mean test AUROC is 0.99"),
        "{e}"
    );
    // --check writes nothing.
    let tables_after = files_under(&tables)
        .into_iter()
        .map(|f| std::fs::read(tables.join(&f)).unwrap())
        .collect::<Vec<_>>();
    assert!(tables_after == tables_before, "--check changed the tables");
    std::fs::write(&summary, &clean).unwrap();
    assert!(check().status.success());
    // A field no table shows leaves the tables current (the check compares what they show).
    edit_json(&summary, |s| s["peak_rss_mib"] = 1.0.into());
    assert!(
        check().status.success(),
        "the tables show peak_rss_mib now: docs/bad_input.md says they do not"
    );
}

// (d) A 50 MB field in a long-format table. `long_format::a_huge_bad_field_is_quoted_in_a_
// few_hundred_bytes` checks the message of a 1 MB field in the library; this runs
// `prepare` on 50 MB and bounds its time and memory. Seen failing with `quoted` in
// src/util/excerpt.rs quoting the whole text (100 MB of stderr), and with the limit at
// 250 MB.

/// The most data memory (heap and anonymous mappings, `ulimit -d`) `prepare` may use here:
/// about 260 MB are needed (the file read whole, 50 MB, and its record parsed, with the
/// copies their growth makes). A limit rather than a measurement: the peak resident size
/// `wait4` reports for a child includes its parent's, the test process's, from before exec.
const DATA_LIMIT_KB: u64 = 400_000;

#[test]
fn a_50_mb_field_in_a_long_table_is_a_named_error_in_seconds_and_bounded_memory() {
    const FIELD: usize = 50_000_000;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let mut obs = String::from("id,time,variable,value\n");
    let mut out = String::from("id,y\n");
    for id in 1..=12 {
        obs += &format!("{id},0.5,HR,{}\n{id},1.5,MAP,{}\n", 70 + id, 60 + id);
        out += &format!("{id},{}\n", id % 2);
    }
    std::fs::write(dir.join("c.card.yaml"), "files: {observations: obs.csv, outcomes: out.csv}\ntime_unit: hours\nwindow_hours: 48\nlabels: [y]\n").unwrap();
    // The field in an observation's value (line 26), then in the last stay's label (line 13).
    let huge = "9".repeat(FIELD) + "x";
    let cases = [
        (
            "obs.csv",
            format!("{obs}3,2,HR,{huge}\n"),
            out.clone(),
            "obs.csv line 26, column \"value\"",
        ),
        (
            "out.csv",
            obs.clone(),
            out.replace("\n12,0\n", &format!("\n12,{huge}\n")),
            "out.csv line 13, column \"y\"",
        ),
    ];
    for (file, obs_text, out_text, names) in cases {
        std::fs::write(dir.join("obs.csv"), &obs_text).unwrap();
        std::fs::write(dir.join("out.csv"), &out_text).unwrap();
        let limited = format!("ulimit -d {DATA_LIMIT_KB} && exec \"$0\" \"$@\"");
        let start = Instant::now();
        let o = Command::new("sh")
            .args([
                "-c",
                &limited,
                &bin(),
                "prepare",
                "--card",
                "c.card.yaml",
                "--out",
                "c.h5",
            ])
            .current_dir(dir)
            .env_remove("PHYSIONET_DIR")
            .output()
            .unwrap();
        let took = start.elapsed();
        let err = stderr(&o);
        // Beyond the limit an allocation fails and the process aborts (exit code 134).
        assert_eq!(
            o.status.code(),
            Some(1),
            "{file} (data memory limited to {DATA_LIMIT_KB} KB): {}",
            &err[..err.len().min(2000)]
        );
        assert!(err.len() < 2000, "{file}: {} bytes of stderr", err.len());
        assert!(
            err.contains(names)
                && err.contains(&format!("(the first 200 of {} bytes)", huge.len())),
            "{file}: {err}"
        );
        assert!(took < Duration::from_secs(20), "{file}: took {took:?}");
        assert!(!dir.join("c.h5").exists(), "{file}: a cache was written");
    }
}

// (e) A run folder moved after training, then evaluated and exported from the new place.
// `run_folders::a_moved_run_folder_resumes_and_ends_like_an_unmoved_one` covers --resume.
// Seen failing before the fix (`train::session::config_where_run_is`): `evaluate
// --data-dir` of the moved run rebuilt the data cache at the old place, `runs/cache/`.

#[test]
fn a_run_folder_moved_after_training_evaluates_and_exports_from_its_new_place() {
    let tmp = setup(2);
    let dir = tmp.path();
    let o = train(dir).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // The test fold, found by the run's own data files, or through its cache (--data-dir).
    let by_files = [
        "--records",
        &p(dir, "set-x"),
        "--outcomes",
        &p(dir, "Outcomes-x.txt"),
    ]
    .map(String::from);
    let by_cache = ["--data-dir".to_string(), p(dir, "")];
    let evaluate = |run: &str, data: &[String]| {
        let mut args = vec!["evaluate", "--run", run, "--bootstrap", "20", "--json"];
        args.extend(data.iter().map(String::as_str));
        let out = ok(odegrud(dir, &args));
        let mut v: serde_json::Value =
            serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
        v.as_object_mut().unwrap().remove("run");
        v
    };
    let before = [
        evaluate(&p(dir, "runs/r"), &by_files),
        evaluate(&p(dir, "runs/r"), &by_cache),
    ];
    ok(odegrud(
        dir,
        &[
            "export",
            "--run",
            &p(dir, "runs/r"),
            "--out",
            &p(dir, "before.safetensors"),
        ],
    ));
    std::fs::rename(dir.join("runs"), dir.join("moved")).unwrap();
    let after = [
        evaluate(&p(dir, "moved/r"), &by_files),
        evaluate(&p(dir, "moved/r"), &by_cache),
    ];
    assert_eq!(after, before, "the moved run scores otherwise");
    ok(odegrud(
        dir,
        &[
            "export",
            "--run",
            &p(dir, "moved/r"),
            "--out",
            &p(dir, "after.safetensors"),
        ],
    ));
    let predict = |model: &str| {
        ok(odegrud(
            dir,
            &[
                "predict",
                "--model",
                &p(dir, model),
                "--record",
                &p(dir, "set-x"),
            ],
        ))
    };
    assert_eq!(predict("after.safetensors"), predict("before.safetensors"));
    assert!(
        !dir.join("runs").exists(),
        "evaluate or export wrote at the old place: {:?}",
        files_under(&dir.join("runs"))
    );
    assert_eq!(
        files_under(&dir.join("moved/cache")).len(),
        1,
        "the cache that moved with the run is the one read"
    );
}
