//! `odegrud summarize`: run folders carry the seed, several seeds pool into one row,
//! and an existing results table keeps the rows of entries it was not asked about.

use std::path::Path;

use odegrud::cli::summarize::{run, SummarizeArgs};
use odegrud::train::report::read_rows;

/// A finished run's summary.json with the given test AUROC.
fn write_run(runs: &Path, folder: &str, model: &str, fold: usize, seed: u64, auroc: f64) {
    let dir = runs.join(folder);
    std::fs::create_dir_all(&dir).unwrap();
    let metrics = format!(r#"{{"auroc":{auroc},"auprc":0.5,"accuracy":0.8,"brier":0.1,"n":100,"positives":14}}"#);
    let json = format!(
        r#"{{"run":"{folder}","model":"{model}","problem":"mortality","fold":{fold},"seed":{seed},"epochs_run":3,"best_epoch":1,
        "best_val_auroc":0.8,"test":{{"tasks":{{"in_hospital_death":{metrics}}},"mean_auroc":{auroc},"mean_auprc":0.5}},
        "mean_epoch_seconds":1.0,"train_samples_per_sec":10.0,"peak_rss_mib":100.0,"mean_epoch_nfe":0.0}}"#
    );
    std::fs::write(dir.join("summary.json"), json).unwrap();
}

fn args(runs: &Path, out: &Path, entries: &[&str], seeds: &[u64], replace: bool) -> SummarizeArgs {
    SummarizeArgs {
        problem: "mortality".into(),
        entries: entries.iter().map(|s| s.to_string()).collect(),
        folds: vec![0, 1],
        seeds: seeds.to_vec(),
        runs: runs.to_path_buf(),
        out: out.to_path_buf(),
        command: "test".into(),
        update: false,
        replace,
    }
}

#[test]
fn seeds_pool_into_one_row_and_other_rows_are_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let (runs, out) = (tmp.path().join("runs"), tmp.path().join("results/mortality"));
    // grud: two folds x two seeds; seed 0's fold 1 is an older, seedless folder.
    write_run(&runs, "mortality-grud-fold0-seed0", "grud", 0, 0, 0.80);
    write_run(&runs, "mortality-grud-fold1", "grud", 1, 0, 0.82);
    write_run(&runs, "mortality-grud-fold0-seed1", "grud", 0, 1, 0.84);
    write_run(&runs, "mortality-grud-fold1-seed1", "grud", 1, 1, 0.86);
    write_run(&runs, "mortality-gru_mean-fold0-seed0", "gru_mean", 0, 0, 0.70);
    run(args(&runs, &out, &["grud", "gru_mean"], &[0, 1], false)).unwrap();
    let rows = read_rows(&out.with_extension("json"), "mortality").unwrap();
    assert_eq!(rows[0].auroc.len(), 4, "every fold and seed of grud");
    assert!((rows[0].auroc_mean - 0.83).abs() < 1e-12);
    assert_eq!(rows[0].seeds, vec![0, 0, 1, 1]);
    let md = std::fs::read_to_string(out.with_extension("md")).unwrap();
    assert!(md.contains("| grud | 2 × 2 seeds |"), "{md}");

    // Summarising grud alone again (new numbers) replaces its row and keeps gru_mean's.
    write_run(&runs, "mortality-grud-fold0-seed0", "grud", 0, 0, 0.90);
    run(args(&runs, &out, &["grud"], &[0], false)).unwrap();
    let rows = read_rows(&out.with_extension("json"), "mortality").unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["grud", "gru_mean"]);
    assert!((rows[0].auroc_mean - 0.86).abs() < 1e-12, "{}", rows[0].auroc_mean);

    // --replace rewrites the table from the given entries alone.
    run(args(&runs, &out, &["grud"], &[0], true)).unwrap();
    assert_eq!(read_rows(&out.with_extension("json"), "mortality").unwrap().len(), 1);
}

#[test]
fn a_fold_or_seed_given_twice_is_refused_naming_the_flag_and_the_value() {
    let tmp = tempfile::tempdir().unwrap();
    let (runs, out) = (tmp.path().join("runs"), tmp.path().join("results/mortality"));
    write_run(&runs, "mortality-grud-fold0-seed0", "grud", 0, 0, 0.80);
    write_run(&runs, "mortality-grud-fold1-seed0", "grud", 1, 0, 0.82);
    let mut twice = args(&runs, &out, &["grud"], &[0], false);
    twice.folds = vec![0, 0, 0, 1];
    let err = format!("{:#}", run(twice).unwrap_err());
    assert!(err.contains("--folds") && err.contains("0 more than once"), "{err}");
    let err = format!("{:#}", run(args(&runs, &out, &["grud"], &[0, 0], false)).unwrap_err());
    assert!(err.contains("--seeds") && err.contains("0 more than once"), "{err}");
    assert!(!out.with_extension("json").exists() && !out.with_extension("md").exists(), "nothing written");
}
