//! The study pipeline without training: synthetic finished run folders are collected
//! into run records, the tables (rows, paired comparison against GRU-D, pooled
//! out-of-fold AUROC) are rebuilt from the records alone, and the staleness check fails
//! on a table that no longer matches its records, on a run trained by a commit whose
//! code differs from HEAD, and on a dirty build. Also: the committed study tables of
//! this repository are up to date, and the Slurm array runs exactly the local runner's runs.

use std::path::{Path, PathBuf};
use std::process::Command;

use odegrud::cli::collect::{run as collect, CollectArgs};
use odegrud::study::record::{collect_run, read_records};
use odegrud::study::staleness::check;
use odegrud::study::tables::{build, markdown, table_paths, write};
use odegrud::study::witness::{witness_against_baseline, witness_run};
use odegrud::train::metrics::{binary_metrics, TaskMetrics};
use odegrud::train::predictions::Predictions;
use odegrud::train::provenance::Provenance;
use odegrud::train::run_outcome::RunSummary;
use odegrud::util::rng::Rng;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Records of fold `fold`: 100 ids, every fifth a death (the same for every model and seed).
fn fold_records(fold: usize) -> (Vec<u32>, Vec<f64>) {
    let ids = (0..100).map(|i| 1000 * (fold as u32 + 1) + i).collect();
    let labels = (0..100).map(|i| (i % 5 == 0) as u8 as f64).collect();
    (ids, labels)
}

/// A finished run folder `<runs>/mortality-<entry>-fold<k>-seed<s>` whose model
/// separates the classes with `strength`, trained by `commit`, with `epochs_run` of a cap of 5.
pub(crate) fn write_run(runs: &Path, entry: &str, fold: usize, seed: u64, strength: f64, commit: &str, epochs_run: usize) -> PathBuf {
    let name = format!("mortality-{entry}-fold{fold}-seed{seed}");
    let dir = runs.join(&name);
    std::fs::create_dir_all(&dir).unwrap();
    let (ids, labels) = fold_records(fold);
    let mut rng = Rng::new(fold as u64 * 100 + seed * 10 + strength.to_bits() % 7);
    let probs: Vec<f64> = labels.iter().map(|&y| 1.0 / (1.0 + (-(y * strength + rng.normal())).exp())).collect();
    let probs: Vec<f64> = probs.iter().map(|p| (p * 1e9).round() / 1e9).collect();
    let m = binary_metrics(&probs, &labels).unwrap();
    let predictions = Predictions { tasks: vec!["in_hospital_death".into()], record_ids: ids, folds: vec![Some(fold); 100], labels, probs, times: None };
    predictions.write(&dir.join("predictions.csv")).unwrap();
    let summary = RunSummary {
        run: name.clone(),
        model: entry.into(),
        problem: "mortality".into(),
        fold,
        seed,
        epochs_run,
        best_epoch: Some(0),
        best_val_auroc: 0.8,
        test: TaskMetrics { mean_auroc: m.auroc, mean_auprc: m.auprc, tasks: vec![("in_hospital_death".into(), m)] },
        mean_epoch_seconds: 1.0,
        train_samples_per_sec: 100.0,
        peak_rss_mib: 100.0,
        mean_epoch_nfe: 0.0,
        provenance: Some(Provenance {
            odegrud_version: "0.1.0".into(),
            git_commit: commit.into(),
            git_dirty: commit.ends_with("-dirty"),
            command: format!("odegrud train --config configs/mortality/{entry}.yaml --fold {fold} --seed {seed} --set output.run_name={name}"),
        }),
        boosting_rounds: None,
        neural_weight: None,
        online: None,
    };
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary).unwrap()).unwrap();
    let config = std::fs::read_to_string(repo_root().join("configs/mortality/grud.yaml")).unwrap().replace("epochs: 40", "epochs: 5");
    std::fs::write(dir.join("config.yaml"), config).unwrap();
    dir
}

fn git(repo: &Path, args: &[&str]) -> String {
    let out = Command::new("git").arg("-C").arg(repo).args(args).output().expect("git runs");
    assert!(out.status.success(), "git {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A scratch git repository with two commits that differ in src/train/: (repo, old, new).
fn scratch_repo(dir: &Path) -> (PathBuf, String, String) {
    let repo = dir.join("repo");
    std::fs::create_dir_all(repo.join("src/train")).unwrap();
    git(&repo, &["init", "-q"]);
    std::fs::write(repo.join("src/train/trainer.rs"), "// old\n").unwrap();
    std::fs::write(repo.join("README.md"), "old\n").unwrap();
    std::fs::write(repo.join("Cargo.lock"), lock_file("0.11.1", "4.5.0")).unwrap();
    git(&repo, &["add", "-A"]);
    git(&repo, &["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "old"]);
    let old = git(&repo, &["rev-parse", "HEAD"]);
    std::fs::write(repo.join("src/train/trainer.rs"), "// new\n").unwrap();
    git(&repo, &["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "new training code"]);
    let mid = git(&repo, &["rev-parse", "HEAD"]);
    // A later commit that touches only docs: runs made at `mid` stay current.
    std::fs::write(repo.join("README.md"), "new\n").unwrap();
    git(&repo, &["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "docs only"]);
    (repo, old, mid)
}

/// A Cargo.lock of candle-core (a numeric crate) and clap (not one) at these versions.
fn lock_file(candle: &str, clap: &str) -> String {
    format!(
        "version = 4\n\n[[package]]\nname = \"candle-core\"\nversion = \"{candle}\"\ndependencies = [\n \"half 2.7.1\",\n]\n\n[[package]]\nname = \"clap\"\nversion = \"{clap}\"\n"
    )
}

/// Commits `text` as the scratch repository's Cargo.lock and returns the new HEAD.
fn commit_lock(repo: &Path, text: &str, message: &str) -> String {
    std::fs::write(repo.join("Cargo.lock"), text).unwrap();
    git(repo, &["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", message]);
    git(repo, &["rev-parse", "HEAD"])
}

/// Run folders of grud (strength 1) and a better model (strength 3), folds 0-1 x seeds 0-1,
/// trained by `commit`, collected into `<dir>/runs`; returns the records root.
fn collected(dir: &Path, commit: &str) -> PathBuf {
    let folders = dir.join("checkpoints");
    let records = dir.join("runs");
    for (entry, strength) in [("grud", 1.0), ("ode_grud", 3.0)] {
        for fold in 0..2 {
            for seed in 0..2 {
                let epochs = if entry == "ode_grud" && seed == 0 { 5 } else { 3 };
                collect_run(&write_run(&folders, entry, fold, seed, strength, commit, epochs), &records).unwrap();
            }
        }
    }
    records
}

/// A scratch study: the repository of [`scratch_repo`] with its two commits, and the
/// records and tables of [`collected`] runs.
pub(crate) struct Scratch {
    pub(crate) repo: PathBuf,
    pub(crate) old: String,
    pub(crate) mid: String,
    pub(crate) records: PathBuf,
    pub(crate) tables: PathBuf,
}

/// A scratch study whose runs were made at the commit `made_at(old, mid)` names, tables written.
pub(crate) fn scratch_with_tables(dir: &Path, made_at: impl Fn(&str, &str) -> String) -> Scratch {
    let (repo, old, mid) = scratch_repo(dir);
    let records = collected(dir, &made_at(&old, &mid));
    let tables = dir.join("study");
    write(&build(&read_records(&records).unwrap()).unwrap(), &tables).unwrap();
    Scratch { repo, old, mid, records, tables }
}

#[test]
fn tables_paired_and_pooled_are_rebuilt_from_the_collected_records_alone() {
    let dir = tempfile::tempdir().unwrap();
    let (repo, _, current) = scratch_repo(dir.path());
    let records = collected(dir.path(), &current);
    assert!(records.join("mortality/grud/fold1-seed0/predictions.csv").is_file());
    let csv = std::fs::read_to_string(records.join("mortality/grud/fold1-seed0/predictions.csv")).unwrap();
    assert!(csv.starts_with("record_id,fold,seed,label_in_hospital_death,prob_in_hospital_death\n2000,1,0,1,"), "{csv}");
    let all = read_records(&records).unwrap();
    assert_eq!(all.len(), 8);
    let tables = build(&all).unwrap();
    assert_eq!(tables.len(), 1);
    let t = &tables[0];
    assert_eq!(t.rows.iter().map(|r| r.entry.as_str()).collect::<Vec<_>>(), ["grud", "ode_grud"]);
    let (grud, better) = (&t.rows[0], &t.rows[1]);
    assert_eq!((grud.auroc.len(), grud.pooled.records, grud.epoch_cap), (4, 200, 5));
    // ode_grud: 2 of 4 runs hit the cap of 5 (> 1/3, flagged); grud: none.
    assert_eq!((better.cap_hits, better.cap_flag, grud.cap_hits, grud.cap_flag), (2, true, 0, false));
    assert!(better.pooled.lo < better.pooled.auroc && better.pooled.auroc < better.pooled.hi);
    assert_eq!(grud.commits, vec![current.clone()]);
    assert_eq!(grud.commands.len(), 4);
    let paired = &t.paired[0];
    assert_eq!((paired.entry.as_str(), paired.pairs), ("ode_grud", 4));
    let mean_diff = better.auroc_mean - grud.auroc_mean;
    assert!((paired.difference - mean_diff).abs() < 1e-12, "{} against {mean_diff}", paired.difference);
    assert!(paired.difference > 0.1 && paired.lo > 0.0 && paired.p_value < 0.01, "{paired:?}");
    let (d, lo, _, p) = paired.delong.unwrap();
    assert!(d > 0.1 && lo > 0.0 && p < 0.01, "{:?}", paired.delong);
    let md = markdown(t);
    assert!(md.contains("| ode_grud | 4 | 2 × 2 |") && md.contains("2/4 of 5 ⚠"), "{md}");
    assert!(md.contains(&format!("- grud: `odegrud train --config configs/mortality/grud.yaml --fold 0 --seed 0")), "{md}");

    let tables_dir = dir.path().join("study");
    write(&tables, &tables_dir).unwrap();
    assert_eq!(check(&repo, &records, &tables_dir).unwrap(), vec!["mortality".to_string()]);
}

#[test]
fn a_table_that_does_not_match_its_records_fails_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let Scratch { repo, records, tables: tables_dir, .. } = scratch_with_tables(dir.path(), |_, mid| mid.to_string());
    let (md, _) = table_paths(&tables_dir, "mortality");
    let text = std::fs::read_to_string(&md).unwrap();
    let edited = text.replacen("| grud | 4 |", "| grud | 5 |", 1);
    assert_ne!(text, edited);
    std::fs::write(&md, edited).unwrap();
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("mortality.md does not match the run records"), "{err}");
    // A table with no records behind it is not current either.
    write(&build(&read_records(&records).unwrap()).unwrap(), &tables_dir).unwrap();
    std::fs::copy(&md, tables_dir.join("multitask.md")).unwrap();
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("multitask.md is not made from the run records"), "{err}");
}

#[test]
fn a_row_trained_by_an_older_commit_or_a_dirty_tree_is_stale() {
    let dir = tempfile::tempdir().unwrap();
    let Scratch { repo, old, records, tables: tables_dir, .. } = scratch_with_tables(dir.path(), |old, _| old.to_string());
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains(&format!("row grud: commit {old} differs from HEAD in src/train/trainer.rs")), "{err}");

    let dirty = tempfile::tempdir().unwrap();
    let Scratch { repo, records, tables: tables_dir, .. } = scratch_with_tables(dirty.path(), |_, mid| format!("{mid}-dirty"));
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("uncommitted changes"), "{err}");
}

/// Another version of a numeric crate in Cargo.lock (candle, its kernels, LightGBM) makes a
/// row stale for the staleness check and the runner alike; another version of any other
/// crate does not.
#[test]
fn a_row_is_stale_when_heads_lock_holds_other_versions_of_the_numeric_crates() {
    let dir = tempfile::tempdir().unwrap();
    let Scratch { repo, mid, records, tables: tables_dir, .. } = scratch_with_tables(dir.path(), |_, mid| mid.to_string());
    let runner_equal = |a: &str, b: &str| {
        let lib = repo_root().join("scripts/study_lib.sh");
        let text = format!("source '{}'; study_code_equal {a} {b} '' && echo same || echo differs", lib.display());
        let out = Command::new("bash").args(["-c", &text]).current_dir(&repo).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    let clap_bumped = commit_lock(&repo, &lock_file("0.11.1", "4.6.0"), "another clap");
    assert_eq!(check(&repo, &records, &tables_dir).unwrap(), vec!["mortality".to_string()]);
    assert_eq!(runner_equal(&mid, &clap_bumped), "same");

    let candle_bumped = commit_lock(&repo, &lock_file("0.12.0", "4.6.0"), "another candle");
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(
        err.contains(&format!("commit {mid} locks other versions of the numeric crates than HEAD in Cargo.lock (candle-core 0.11.1 there, candle-core 0.12.0 at HEAD)")),
        "{err}"
    );
    assert_eq!(runner_equal(&mid, &candle_bumped), "differs");
}

/// The runner's numeric crates are the staleness check's: every crate of this repository's
/// Cargo.lock, and near misses.
#[test]
fn the_runner_and_the_staleness_check_agree_on_the_numeric_crates() {
    let lock = std::fs::read_to_string(repo_root().join("Cargo.lock")).unwrap();
    let mut names: Vec<String> = lock.lines().filter_map(|l| l.strip_prefix("name = ")).map(|n| n.trim_matches('"').to_string()).collect();
    names.extend(["candle", "gemmx", "pulpit", "half2", "lightgbm", "xcandle-core"].map(String::from));
    let text = format!("source scripts/study_lib.sh; for n in {}; do study_is_numeric_crate \"$n\" && echo \"$n\"; done; true", names.join(" "));
    let out = Command::new("bash").args(["-c", &text]).current_dir(repo_root()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let by_shell: Vec<&str> = std::str::from_utf8(&out.stdout).unwrap().lines().collect();
    let by_rust: Vec<&str> = names.iter().map(String::as_str).filter(|n| odegrud::study::staleness::is_numeric_crate(n)).collect();
    assert_eq!(by_shell, by_rust);
    for numeric in ["candle-core", "candle-nn", "gemm", "gemm-f32", "pulp", "half", "lightgbm3-sys"] {
        assert!(by_rust.contains(&numeric), "{numeric} is locked here and changes the numbers");
    }
    assert!(!by_rust.contains(&"clap") && !by_rust.contains(&"gemmx") && !by_rust.contains(&"candle"));
}

#[test]
fn runs_without_provenance_or_with_a_foreign_name_are_not_collected() {
    let dir = tempfile::tempdir().unwrap();
    let run = write_run(&dir.path().join("c"), "grud", 0, 0, 1.0, "abc", 3);
    let path = run.join("summary.json");
    let mut summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    summary["run"] = "my-run".into();
    std::fs::write(&path, summary.to_string()).unwrap();
    let err = format!("{:#}", collect_run(&run, &dir.path().join("runs")).unwrap_err());
    assert!(err.contains("my-run") && err.contains("<problem>-<entry>-fold<k>-seed<s>"), "{err}");
    let obj = summary.as_object_mut().unwrap();
    obj.remove("git_commit");
    obj.remove("odegrud_version");
    std::fs::write(&path, summary.to_string()).unwrap();
    let err = format!("{:#}", collect_run(&run, &dir.path().join("runs")).unwrap_err());
    assert!(err.contains("records no commit"), "{err}");
}

fn collect_args(runs: &[&Path], out: &Path, replace: bool) -> CollectArgs {
    CollectArgs { runs: runs.iter().map(|p| p.to_path_buf()).collect(), out: out.to_path_buf(), replace }
}

/// Every file under `dir` with its contents (empty when `dir` does not exist).
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries {
            let path = e.unwrap().path();
            if path.is_dir() {
                out.extend(tree(&path));
            } else {
                out.push((path.clone(), std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn collect_refuses_two_run_folders_of_one_record_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_run(&dir.path().join("a"), "grud", 0, 0, 1.0, "abc", 3);
    let b = write_run(&dir.path().join("b"), "grud", 0, 0, 2.0, "abc", 3);
    let records = dir.path().join("runs");
    let err = format!("{:#}", collect(collect_args(&[&a, &b], &records, false)).unwrap_err());
    assert!(err.contains(&a.display().to_string()) && err.contains(&b.display().to_string()), "{err}");
    assert!(err.contains("mortality/grud/fold0-seed0"), "{err}");
    assert!(tree(&records).is_empty(), "nothing written");
    let err = format!("{:#}", collect(collect_args(&[&a, &b], &records, true)).unwrap_err());
    assert!(err.contains("are both the record"), "--replace does not choose between them: {err}");
}

#[test]
fn collect_refuses_to_change_an_existing_record_without_replace() {
    let dir = tempfile::tempdir().unwrap();
    let run = write_run(&dir.path().join("c"), "grud", 0, 0, 1.0, "abc", 3);
    let records = dir.path().join("runs");
    collect(collect_args(&[&run], &records, false)).unwrap();
    let before = tree(&records);
    collect(collect_args(&[&run], &records, false)).expect("the same run again changes nothing");
    assert_eq!(tree(&records), before);
    let config = std::fs::read_to_string(run.join("config.yaml")).unwrap().replace("epochs: 5", "epochs: 7");
    std::fs::write(run.join("config.yaml"), config).unwrap();
    let err = format!("{:#}", collect(collect_args(&[&run], &records, false)).unwrap_err());
    assert!(err.contains("mortality/grud/fold0-seed0") && err.contains("differs in config.yaml") && err.contains("--replace"), "{err}");
    assert_eq!(tree(&records), before, "a refused collect writes nothing");
    collect(collect_args(&[&run], &records, true)).unwrap();
    let record = records.join("mortality/grud/fold0-seed0/config.yaml");
    assert!(std::fs::read_to_string(record).unwrap().contains("epochs: 7"), "--replace replaces it");
}

#[test]
fn collect_is_all_or_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let parent = dir.path().join("c");
    write_run(&parent, "grud", 0, 0, 1.0, "abc", 3);
    let broken = write_run(&parent, "grud", 1, 0, 1.0, "abc", 3);
    std::fs::remove_file(broken.join("config.yaml")).unwrap();
    let records = dir.path().join("runs");
    let err = format!("{:#}", collect(collect_args(&[&parent], &records, false)).unwrap_err());
    assert!(err.contains("config.yaml"), "{err}");
    assert!(tree(&records).is_empty(), "the good run before the broken one is not written either: {:?}", tree(&records));
}

/// Rewrites the JSON file at `path` with `edit` applied.
pub(crate) fn edit_json(path: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let mut value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut value);
    std::fs::write(path, serde_json::to_string_pretty(&value).unwrap()).unwrap();
}

/// The error of reading the records of a scratch study after `edit` of its record
/// `mortality/<entry>/fold0-seed0` (the record folder is passed); the records are
/// read back fine before the edit.
fn error_after_edit(entry: &str, edit: impl Fn(&Path)) -> (String, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (_, _, current) = scratch_repo(dir.path());
    let records = collected(dir.path(), &current);
    read_records(&records).expect("the records as collected are consistent");
    let record = records.join("mortality").join(entry).join("fold0-seed0");
    edit(&record);
    let err = format!("{:#}", read_records(&records).unwrap_err());
    (err, record.strip_prefix(dir.path()).unwrap().to_path_buf())
}

#[test]
fn a_summary_whose_metrics_its_predictions_do_not_give_is_refused_naming_both_values() {
    // The mean AUROC the table's column is made of, edited to 0.99.
    let (err, record) = error_after_edit("grud", |r| edit_json(&r.join("summary.json"), |s| s["test"]["mean_auroc"] = 0.99.into()));
    assert!(err.contains(&record.join("summary.json").display().to_string()) && err.contains("mean test AUROC is 0.99"), "{err}");
    assert!(err.contains("predictions.csv gives 0."), "{err}");
    // The task's AUROC alone.
    let (err, _) = error_after_edit("grud", |r| {
        edit_json(&r.join("summary.json"), |s| s["test"]["tasks"]["in_hospital_death"]["auroc"] = 0.99.into())
    });
    assert!(err.contains("test AUROC of in_hospital_death is 0.99"), "{err}");
    // Flipped probabilities: the summary's AUROC stays, the predictions' is 1 - it.
    let (err, record) = error_after_edit("ode_grud", |r| {
        let path = r.join("predictions.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let mut out = format!("{}\n", lines.next().unwrap());
        for line in lines {
            let (head, p) = line.rsplit_once(',').unwrap();
            out.push_str(&format!("{head},{:.9}\n", 1.0 - p.parse::<f64>().unwrap()));
        }
        std::fs::write(&path, out).unwrap();
    });
    assert!(
        err.contains(&record.join("summary.json").display().to_string()) && err.contains("test AUROC of in_hospital_death is 0.9"),
        "{err}"
    );
    assert!(err.contains(&record.join("predictions.csv").display().to_string()) && err.contains("gives 0.0"), "{err}");
}

#[test]
fn a_summary_whose_model_is_not_its_entrys_is_refused() {
    let (err, record) = error_after_edit("ode_grud", |r| edit_json(&r.join("summary.json"), |s| s["model"] = "grud".into()));
    assert!(
        err.contains(&record.join("summary.json").display().to_string())
            && err.contains("model `grud` does not match the entry `ode_grud`"),
        "{err}"
    );
    // A resolution entry or a control of a model is that model's.
    let dir = tempfile::tempdir().unwrap();
    let run = write_run(&dir.path().join("c"), "grud_res10min", 0, 0, 1.0, "abc", 3);
    edit_json(&run.join("summary.json"), |s| s["model"] = "grud".into());
    collect_run(&run, &dir.path().join("runs")).unwrap();
    assert_eq!(read_records(&dir.path().join("runs")).unwrap()[0].summary.model, "grud");
}

/// The repository's own committed study tables match results/runs/ and were trained
/// at a commit whose code equals HEAD's (with no runs committed, no table may exist).
#[test]
fn the_committed_study_tables_are_current() {
    let root = repo_root();
    if let Err(e) = check(&root, &root.join("results/runs"), &root.join("results/study")) {
        panic!("{e:#}");
    }
}

fn script(args: &[&str], envs: &[(&str, &str)]) -> String {
    let out = Command::new("bash").args(args).current_dir(repo_root()).envs(envs.iter().copied()).output().expect("bash runs");
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn the_slurm_array_runs_exactly_the_local_runners_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("checkpoints");
    let out_s = out.to_str().unwrap();
    let records = dir.path().join("records");
    let env = [("OUT", out_s), ("RECORDS", records.to_str().unwrap())];
    let local = script(&["scripts/study.sh", "--list"], &env);
    let lines: Vec<&str> = local.lines().collect();
    // 14 models (10 neural, GRU-D pooled, the trees, the two stacks) x 2 problems x 5 folds x 3 seeds, the
    // control's 15, the two tuned mortality rows' 30, the ablation's 3 x 2 x 5.
    assert_eq!(lines.len(), 420 + 15 + 30 + 30, "{local}");
    assert!(lines.iter().all(|l| l.contains(" training.epochs=60 training.patience=10")), "one budget for every run");
    assert!(local.contains("mortality-ode_grud_control-fold4-seed2 configs/mortality/ablations/ode_grud_control.yaml 4 2 "));
    assert!(local.contains("mortality-grud_tuned-fold4-seed2 configs/mortality/grud_tuned.yaml 4 2 ") && !local.contains("multitask-grud_tuned"));
    assert!(local.contains("mortality-ext_ode_grud_res1min-fold0-seed0 configs/mortality/ext_ode_grud.yaml 0 0 training.epochs=60 training.patience=10 data.resolution_minutes=1"));
    // A run finished at HEAD's code is skipped by both runners; one that older (here
    // unknown) code left is not finished for this study.
    let finished = |run: &str, commit: &str| {
        std::fs::create_dir_all(out.join(run)).unwrap();
        std::fs::write(out.join(run).join("summary.json"), format!("{{\"git_commit\": \"{commit}\"}}")).unwrap();
    };
    finished("multitask-grud-fold2-seed1", &git_output(&["rev-parse", "HEAD"]));
    finished("multitask-grud-fold3-seed1", "0000000000000000000000000000000000000000");
    let local = script(&["scripts/study.sh", "--list"], &env);
    assert_eq!(local.lines().count(), 494);
    assert!(!local.contains("multitask-grud-fold2-seed1 ") && local.contains("multitask-grud-fold3-seed1 "));
    let slurm_dir = dir.path().join("slurm");
    script(&["scripts/study_slurm.sh", slurm_dir.to_str().unwrap(), "--partition=cpu"], &env);
    assert_eq!(std::fs::read_to_string(slurm_dir.join("runs.txt")).unwrap(), local);
    let sbatch = std::fs::read_to_string(slurm_dir.join("study.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --array=1-494\n") && sbatch.contains("#SBATCH --partition=cpu\n"), "{sbatch}");
    assert!(sbatch.contains("exec scripts/study.sh --run $line"), "{sbatch}");
    // A task of a finished run does nothing (the same skip-finished logic).
    let line = "multitask-grud-fold2-seed1 configs/multitask/grud.yaml 2 1 training.epochs=60";
    let words: Vec<&str> = std::iter::once("scripts/study.sh").chain(std::iter::once("--run")).chain(line.split(' ')).collect();
    let skipped = Command::new("bash").args(&words).current_dir(repo_root()).envs(env).env("ODEGRUD", "/nonexistent").output().unwrap();
    assert!(skipped.status.success() && String::from_utf8_lossy(&skipped.stderr).contains("skip multitask-grud-fold2-seed1 (finished)"));
    // A task of the older code's run sets that folder aside (nothing lost) and trains the
    // run again (here the training itself fails: ODEGRUD does not exist).
    let line = "multitask-grud-fold3-seed1 configs/multitask/grud.yaml 3 1 training.epochs=60";
    let words: Vec<&str> = std::iter::once("scripts/study.sh").chain(std::iter::once("--run")).chain(line.split(' ')).collect();
    let run = Command::new("bash").args(&words).current_dir(repo_root()).envs(env).env("ODEGRUD", "/nonexistent").output().unwrap();
    let aside = out.join("older/multitask-grud-fold3-seed1-at-0000000000000000000000000000000000000000/summary.json");
    assert!(aside.is_file() && !out.join("multitask-grud-fold3-seed1/summary.json").exists(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains("FAILED multitask-grud-fold3-seed1"));
}

fn git_output(args: &[&str]) -> String {
    let out = Command::new("git").args(args).current_dir(repo_root()).output().unwrap();
    assert!(out.status.success(), "git {args:?}");
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A later session without the run folders goes on from the committed records: a record
/// made by a clean commit whose code equals HEAD's counts as finished; a dirty one, or one
/// whose model/data/solver/training code differs from HEAD's, is trained again.
#[test]
fn committed_current_records_count_as_finished_and_stale_ones_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let (out, records) = (dir.path().join("checkpoints"), dir.path().join("records"));
    let env = [("OUT", out.to_str().unwrap()), ("RECORDS", records.to_str().unwrap())];
    let head = git_output(&["rev-parse", "HEAD"]);
    // An older commit whose model code differs from HEAD's: the repository's first one
    // (in a shallow clone that is HEAD itself, and only the unknown commit below is tried).
    let root = git_output(&["rev-list", "--max-parents=0", "HEAD"]);
    let root_is_older = root.lines().next() != Some(head.as_str());
    let record = |entry: &str, fold: usize, commit: &str| {
        let d = records.join("mortality").join(entry).join(format!("fold{fold}-seed0"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("summary.json"), format!("{{\n  \"provenance\": {{\n    \"git_commit\": \"{commit}\"\n  }}\n}}\n")).unwrap();
    };
    record("grud", 0, &head);
    record("grud", 1, &format!("{head}-dirty"));
    record("grud", 2, "0000000000000000000000000000000000000000");
    if root_is_older {
        record("ode_grud", 0, root.lines().next().unwrap());
    }
    record("ode_grud_res10min", 3, &head);
    let local = script(&["scripts/study.sh", "--list"], &env);
    assert_eq!(local.lines().count(), 495 - 2, "{local}");
    for finished in ["mortality-grud-fold0-seed0 ", "mortality-ode_grud_res10min-fold3-seed0 "] {
        assert!(!local.contains(finished), "{finished} has a current record");
    }
    for pending in ["mortality-grud-fold1-seed0 ", "mortality-grud-fold2-seed0 ", "mortality-ode_grud-fold0-seed0 "] {
        assert!(local.contains(pending), "{pending} has a dirty, unknown or stale record and must be trained again");
    }
}

/// After a code change a row stays current when a witness, retrained at a commit whose code
/// equals HEAD's, reproduced one of its runs exactly and each of its runs that stopped at
/// the epoch cap is witnessed too; a witness that differs, or one made by code that differs
/// from HEAD's, vouches for nothing.
#[test]
fn a_stale_row_is_current_when_a_witness_at_heads_code_reproduces_one_of_its_runs() {
    let dir = tempfile::tempdir().unwrap();
    let Scratch { repo, old, mid, records, tables: tables_dir } = scratch_with_tables(dir.path(), |old, _| old.to_string());
    let witness = |name: &str, entry: &str, strength: f64, commit: &str, epochs: usize| {
        witness_run(&repo, &write_run(&dir.path().join(name), entry, 0, 0, strength, commit, epochs), &records).unwrap()
    };
    let (w, diffs) = witness("w1", "grud", 1.0, &mid, 3);
    assert!(w.same && diffs.is_empty() && w.record_commit == old && w.witness_commit == mid, "{w:?} {diffs:?}");
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(!err.contains("row grud:") && err.contains("row ode_grud:") && err.contains("scripts/study.sh --witness"), "{err}");

    let (w, diffs) = witness("w2", "ode_grud", 2.0, &mid, 4);
    assert!(!w.same, "a different model is no witness");
    assert!(diffs.iter().any(|d| d.contains("predictions")) && diffs.iter().any(|d| d.starts_with("epochs_run: 5 in the record, 4 now")), "{diffs:?}");
    // A witness at code other than HEAD's is refused (a checkout moved under the study?) and
    // writes nothing; its line, written by hand, vouches for nothing either.
    let at_old = write_run(&dir.path().join("w3"), "ode_grud", 0, 0, 3.0, &old, 5);
    let lines_before = std::fs::read_to_string(records.join("witnesses.tsv")).unwrap();
    let err = format!("{:#}", witness_run(&repo, &at_old, &records).unwrap_err());
    assert!(err.contains("whose code is not HEAD's") && err.contains("odegrud study-witness --run"), "{err}");
    assert_eq!(std::fs::read_to_string(records.join("witnesses.tsv")).unwrap(), lines_before, "a refused witness writes no verdict");
    std::fs::write(records.join("witnesses.tsv"), format!("{lines_before}mortality\tode_grud\tfold0-seed0\t{old}\t{old}\tsame\n")).unwrap();
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("row ode_grud:"), "neither a differing witness nor one at stale code vouches: {err}");

    // ode_grud's seed-0 runs stopped at the epoch cap (5 of 5): each needs its own witness.
    witness("w4", "ode_grud", 3.0, &mid, 5);
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("row ode_grud: its run fold1-seed0 stopped at the epoch cap") && !err.contains("fold0-seed0"), "{err}");
    let (w, _) = witness_run(&repo, &write_run(&dir.path().join("w6"), "ode_grud", 1, 0, 3.0, &mid, 5), &records).unwrap();
    assert!(w.same && w.run == "fold1-seed0");
    check(&repo, &records, &tables_dir).unwrap();
    let dirty = write_run(&dir.path().join("w5"), "grud", 0, 0, 1.0, &format!("{mid}-dirty"), 3);
    let err = format!("{:#}", witness_run(&repo, &dirty, &records).unwrap_err());
    assert!(err.contains("uncommitted code"), "{err}");
}

/// On a machine whose kernels round differently from the records', a paired witness
/// stands in for the record: the same run trained here by the baseline's code and by
/// HEAD's. Its verdict extends the chain record -> witness -> (code-equal) baseline ->
/// HEAD; a baseline at code the records are not current at vouches for nothing, and the
/// shell runner reads the chain alike.
#[test]
fn a_paired_witness_on_another_machine_chains_the_records_to_heads_code() {
    let dir = tempfile::tempdir().unwrap();
    let Scratch { repo, mid, records, tables: tables_dir, .. } = scratch_with_tables(dir.path(), |old, _| old.to_string());
    // The earlier machine's witnesses: both entries reproduced at `mid` (ode_grud's capped runs each).
    for (name, entry, strength, fold, epochs) in [("a", "grud", 1.0, 0, 3), ("b", "ode_grud", 3.0, 0, 5), ("c", "ode_grud", 3.0, 1, 5)] {
        let (w, _) = witness_run(&repo, &write_run(&dir.path().join(name), entry, fold, 0, strength, &mid, epochs), &records).unwrap();
        assert!(w.same);
    }
    check(&repo, &records, &tables_dir).unwrap();
    // docs-only commit (code as `mid`), then a code change at HEAD: every row stale again.
    let docs = git(&repo, &["rev-parse", "HEAD"]);
    std::fs::write(repo.join("src/train/trainer.rs"), "// newer\n").unwrap();
    git(&repo, &["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "newer training code"]);
    let head = git(&repo, &["rev-parse", "HEAD"]);
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("row grud:") && err.contains("row ode_grud:"), "{err}");
    // Here a witness against the record differs (another CPU's rounding: strength 1.5) ...
    let (w, _) = witness_run(&repo, &write_run(&dir.path().join("d"), "grud", 0, 0, 1.5, &head, 3), &records).unwrap();
    assert!(!w.same);
    // ... but the run trained here at the baseline `docs` (code = mid's) and at HEAD agree.
    let pair = |name: &str, entry: &str, fold: usize, strength: f64, head_strength: f64, base: &str, epochs: usize| {
        let b = write_run(&dir.path().join(format!("{name}-base")), entry, fold, 0, strength, base, epochs);
        let h = write_run(&dir.path().join(format!("{name}-head")), entry, fold, 0, head_strength, &head, epochs);
        witness_against_baseline(&repo, &h, &b, &records).unwrap()
    };
    let (w, diffs) = pair("e", "grud", 0, 1.5, 1.5, &docs, 3);
    assert!(w.same && diffs.is_empty() && w.record_commit == docs && w.witness_commit == head, "{w:?} {diffs:?}");
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(!err.contains("row grud:") && err.contains("row ode_grud:"), "{err}");
    // A pair that differs vouches for nothing; one from a baseline at the records' stale
    // ancestry... `old` is where the records were made, so it chains too; HEAD against HEAD
    // (no baseline of older code) does not.
    let (w, _) = pair("f", "ode_grud", 0, 3.0, 3.2, &docs, 5);
    assert!(!w.same);
    let (w, _) = pair("g", "ode_grud", 0, 3.0, 3.0, &head, 5);
    assert!(w.same);
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("row ode_grud:"), "a HEAD-against-HEAD pair shows nothing about the old code: {err}");
    // Paired witnesses of ode_grud's first run and of its capped fold-1 run: current.
    pair("h", "ode_grud", 0, 3.0, 3.0, &docs, 5);
    let err = format!("{:#}", check(&repo, &records, &tables_dir).unwrap_err());
    assert!(err.contains("its run fold1-seed0 stopped at the epoch cap"), "{err}");
    pair("i", "ode_grud", 1, 3.0, 3.0, &docs, 5);
    check(&repo, &records, &tables_dir).unwrap();
    // The shell runner follows the same chain.
    let lib = repo_root().join("scripts/study_lib.sh");
    let shell = |run: &str| {
        let text = format!("source {}; study_record_is_current {} {run} && echo current || echo stale", lib.display(), records.display());
        let out = Command::new("bash").args(["-c", &text]).current_dir(&repo).output().unwrap();
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    assert_eq!(shell("mortality-grud-fold1-seed1"), "current");
    assert_eq!(shell("mortality-ode_grud-fold1-seed0"), "current");
    let tsv = std::fs::read_to_string(records.join("witnesses.tsv")).unwrap();
    let without: String = tsv.lines().filter(|l| !l.contains(&format!("fold1-seed0\t{docs}"))).map(|l| format!("{l}\n")).collect();
    std::fs::write(records.join("witnesses.tsv"), without).unwrap();
    assert_eq!(shell("mortality-ode_grud-fold1-seed0"), "stale", "a capped run needs its own pair");
    assert_eq!(shell("mortality-ode_grud-fold0-seed1"), "current");
    // A baseline of another run is refused.
    let b = write_run(&dir.path().join("j-base"), "grud", 1, 0, 1.0, &docs, 3);
    let h = write_run(&dir.path().join("j-head"), "grud", 0, 0, 1.0, &head, 3);
    let err = format!("{:#}", witness_against_baseline(&repo, &h, &b, &records).unwrap_err());
    assert!(err.contains("train the same run twice"), "{err}");
}

/// The shell runner reads the witnesses as the staleness check does: a stale record counts
/// as finished when a witness at HEAD's code reproduced its entry (a run that stopped at the
/// epoch cap: itself); the witness runs to train are one per stale entry and each capped
/// run, none for an entry a witness already found changed.
#[test]
fn the_runner_trusts_a_witness_at_heads_code_and_plans_one_witness_per_stale_entry() {
    let dir = tempfile::tempdir().unwrap();
    let (repo, old, mid) = scratch_repo(dir.path());
    let records = dir.path().join("records");
    for fold in [0, 1] {
        let d = records.join(format!("mortality/ode_grud/fold{fold}-seed0"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("summary.json"), format!("{{\n  \"git_commit\": \"{old}\"\n}}\n")).unwrap();
    }
    let lines = "mortality-ode_grud-fold0-seed0 c 0 0\nmortality-ode_grud-fold1-seed0 c 1 0\nmortality-grud-fold0-seed0 c 0 0";
    let shell = |body: &str| {
        let lib = repo_root().join("scripts/study_lib.sh");
        let text = format!("source {}; R={}; {body}", lib.display(), records.display());
        let out = Command::new("bash").args(["-c", &text]).current_dir(&repo).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    let current = "study_record_is_current $R mortality-ode_grud-fold1-seed0 && echo current || echo stale";
    assert_eq!(shell(current), "stale");
    assert_eq!(shell(&format!("study_witness_runs $R \"{lines}\"")), "mortality-ode_grud-fold0-seed0 c 0 0", "one witness per stale entry, none without a record");
    let tsv = |rows: &[(&str, &str)]| {
        let body: String = rows.iter().map(|(commit, verdict)| format!("mortality\tode_grud\tfold0-seed0\t{old}\t{commit}\t{verdict}\n")).collect();
        std::fs::write(records.join("witnesses.tsv"), format!("problem\tentry\trun\trecord_commit\twitness_commit\tverdict\n{body}")).unwrap();
    };
    tsv(&[(&old, "same")]);
    assert_eq!(shell(current), "stale", "a witness at stale code vouches for nothing");
    tsv(&[(&mid, "differs")]);
    assert_eq!(shell(current), "stale");
    assert_eq!(shell(&format!("study_witness_runs $R \"{lines}\"")), "", "the entry changed: no second witness");
    tsv(&[(&old, "same"), (&mid, "same")]);
    assert_eq!(shell(current), "current");

    // fold 1 stopped at its epoch cap (2 of 2): only its own witness vouches for it, and it
    // is planned as a witness of its own.
    let fold1 = records.join("mortality/ode_grud/fold1-seed0");
    std::fs::write(fold1.join("summary.json"), format!("{{\n  \"epochs_run\": 2,\n  \"git_commit\": \"{old}\"\n}}\n")).unwrap();
    std::fs::write(fold1.join("config.yaml"), "model:\n  kind: ode_grud\ntraining:\n  epochs: 2\n  patience: 10\n").unwrap();
    assert_eq!(shell(current), "stale", "a capped run needs its own witness");
    let pending = format!("echo \"{lines}\" | while read -r l; do study_record_is_current $R ${{l%% *}} || echo \"$l\"; done");
    assert_eq!(shell(&format!("study_witness_runs $R \"$({pending})\"")), "mortality-ode_grud-fold1-seed0 c 1 0");
    std::fs::write(fold1.join("config.yaml"), "model:\n  kind: ode_grud\ntraining:\n  epochs: 3\n").unwrap();
    assert_eq!(shell(current), "current", "not capped: the entry's witness vouches");
}

/// The runner's idea of "the code that makes a run stale" is the staleness check's.
#[test]
fn the_runner_and_the_staleness_check_watch_the_same_code() {
    let lib = std::fs::read_to_string(repo_root().join("scripts/study_lib.sh")).unwrap();
    let line = lib.lines().find(|l| l.starts_with("STUDY_CODE_PATHS=")).expect("STUDY_CODE_PATHS in study_lib.sh");
    assert_eq!(line, format!("STUDY_CODE_PATHS=\"{}\"", odegrud::study::staleness::CODE_PATHS.join(" ")));
}

/// The runner skips the adjoint-only files for exactly the paths the staleness check does:
/// every file under the code paths, and near misses.
#[test]
fn the_runner_and_the_staleness_check_agree_on_the_adjoint_only_files() {
    let mut paths: Vec<String> = git_output(&["ls-files", "src"]).lines().map(str::to_string).collect();
    paths.extend(["src/ode/adjoint_new.rs", "src/ode/sub/adjoint.rs", "src/models/adjoint.rs", "src/train/x_adjoint.rs", "src/models/ode/x_adjoint.rs"].map(String::from));
    let script_text = format!(
        "source scripts/study_lib.sh; for f in {}; do study_is_adjoint_only \"$f\" && echo \"$f\"; done",
        paths.join(" ")
    );
    let out = Command::new("bash").args(["-c", &script_text]).current_dir(repo_root()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let by_shell: Vec<&str> = std::str::from_utf8(&out.stdout).unwrap().lines().collect();
    let by_rust: Vec<&str> = paths.iter().map(String::as_str).filter(|p| odegrud::study::staleness::is_adjoint_only(p)).collect();
    assert_eq!(by_shell, by_rust);
    assert!(by_rust.contains(&"src/ode/adjoint.rs") && by_rust.contains(&"src/models/ode/x_adjoint.rs") && !by_rust.contains(&"src/train/x_adjoint.rs"));
}

/// The study tables of docs/results.md (the results page the README links) are the committed
/// `results/study/<problem>_summary.md`, verbatim, so that the page cannot drift from the records.
#[test]
fn the_results_page_quotes_the_committed_study_summaries() {
    let root = repo_root();
    let readme = std::fs::read_to_string(root.join("docs/results.md")).unwrap();
    let Ok(dir) = std::fs::read_dir(root.join("results/study")) else { return };
    let mut quoted = 0;
    for e in dir {
        let path = e.unwrap().path();
        if path.to_string_lossy().ends_with("_summary.md") {
            let table = std::fs::read_to_string(&path).unwrap();
            assert!(readme.contains(&table), "docs/results.md does not hold {} verbatim: paste the regenerated table", path.display());
            quoted += 1;
        }
    }
    assert!(quoted > 0 || !root.join("results/runs").is_dir(), "results/runs holds records but results/study has no summary table");
}

/// The runner prepares the caches of the trees' and the stack's runs through their
/// problem's grud.yaml (one cache per data section): their data sections must be
/// the same, or the runs would read another cache than the one prepared.
#[test]
fn the_trees_and_the_stack_read_the_data_their_problems_grud_reads() {
    use odegrud::train::config::ExperimentConfig;
    for problem in ["mortality", "multitask", "synthetic"] {
        let load = |name: &str| ExperimentConfig::load(&repo_root().join(format!("configs/{problem}/{name}.yaml")), &[]).unwrap();
        let grud = load("grud");
        for other in ["gbdt", "stack_grud"] {
            assert_eq!(load(other).data, grud.data, "configs/{problem}/{other}.yaml");
        }
    }
    let lib = std::fs::read_to_string(repo_root().join("scripts/study_lib.sh")).unwrap();
    assert!(lib.contains("kind: (gbdt|stack)") && lib.contains("grud.yaml"), "study_prepare_caches maps them to grud.yaml");
}

/// `STUDY_CARD`: the study's runs read a dataset card (long-format or MEDS) instead of
/// PhysioNet, named `card-ENTRY-...` (the problem odegrud records for card runs, so
/// `collect` files them under records/card/), one cache per resolution beside the card;
/// two problems at once would give two runs one name, and are refused.
#[test]
fn study_card_runs_every_entry_on_the_card_under_the_card_problem() {
    let lib = repo_root().join("scripts/study_lib.sh");
    let run = |env: &str| {
        let text = format!("export {env}; source {}; study_all_runs", lib.display());
        Command::new("bash").args(["-c", &text]).current_dir(repo_root()).output().unwrap()
    };
    let out = run("STUDY_CARD=/data/mimic.card.yaml STUDY_PROBLEMS=mortality STUDY_PARTS='main resolution' STUDY_FOLDS=0 STUDY_SEEDS=0 STUDY_MODELS='grud gbdt' STUDY_RES_MODELS=grud STUDY_RESOLUTIONS=10");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect();
    let names: Vec<&str> = lines.iter().map(|l| l.split(' ').next().unwrap()).collect();
    assert_eq!(names, ["card-grud-fold0-seed0", "card-gbdt-fold0-seed0", "card-grud_res10min-fold0-seed0"]);
    assert!(lines[0].starts_with("card-grud-fold0-seed0 configs/mortality/grud.yaml 0 0 "), "{}", lines[0]);
    for (line, res) in lines.iter().zip([60, 60, 10]) {
        for word in ["data.card=/data/mimic.card.yaml", "data.problem=card", &format!("data.cache=/data/card-{res}min.h5")] {
            assert!(line.split(' ').any(|w| w == word), "{word} in {line}");
        }
    }
    // Without STUDY_CARD the lines are PhysioNet's, as before.
    let plain = run("STUDY_PROBLEMS=mortality STUDY_PARTS=main STUDY_FOLDS=0 STUDY_SEEDS=0 STUDY_MODELS=grud");
    let plain = String::from_utf8_lossy(&plain.stdout).to_string();
    assert!(plain.starts_with("mortality-grud-fold0-seed0 ") && !plain.contains("data.card="), "{plain}");
    let two = run("STUDY_CARD=/data/mimic.card.yaml STUDY_PROBLEMS='mortality multitask' STUDY_PARTS=main");
    assert!(!two.status.success() && String::from_utf8_lossy(&two.stderr).contains("set STUDY_PROBLEMS to one of"));
}
