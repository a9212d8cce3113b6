//! Ensembles as artifacts (issue 24, `src/ensemble/`): `export --run A --run B ...` writes
//! one file whose `predict` is the mean of its members' probabilities (a GRU-D, one reading
//! its pooled states and the trees included), `evaluate --run A --run B` scores that mean on a fold's test records,
//! and what cannot be an ensemble (members reading other data, runs of other test folds, a
//! run given twice, a damaged file) is refused with the reason. Synthetic dataset, seconds.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{failed, ok};
use odegrud::cli::predict::predict_files;
use odegrud::train::metrics::auroc;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn odegrud(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).args(args).current_dir(cwd).env_remove("PHYSIONET_DIR").output().unwrap()
}


/// A 2-epoch run of `configs/synthetic/<model>.yaml` (hidden 8) at `fold`, `seed`, in `dir/runs`.
fn train(dir: &Path, model: &str, fold: usize, seed: u64, extra: &[&str]) -> PathBuf {
    let cfg = root().join(format!("configs/synthetic/{model}.yaml")).display().to_string();
    let card = root().join("datasets/synthetic/synthetic.card.yaml").display().to_string();
    let mut sets = vec![format!("data.card={card}"), "data.cache=c.h5".into(), "training.epochs=2".into()];
    if model != "gbdt" {
        sets.push("model.hidden=8".into());
    }
    sets.extend(extra.iter().map(|s| s.to_string()));
    let (fold_s, seed_s) = (fold.to_string(), seed.to_string());
    let mut args = vec!["train", "--config", cfg.as_str(), "--out", "runs", "--fold", &fold_s, "--seed", &seed_s];
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    ok(&odegrud(dir, &args));
    let run = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("summary.json").is_file())
        .max_by_key(|p| std::fs::metadata(p.join("summary.json")).unwrap().modified().unwrap())
        .unwrap();
    // Each run gets its own name, so that later runs of the same model do not replace it.
    let named = dir.join(format!("{model}-f{fold}-s{seed}{}", if extra.is_empty() { "" } else { "-x" }));
    std::fs::rename(&run, &named).unwrap();
    named
}

fn export(dir: &Path, runs: &[&Path], out: &str) -> Output {
    let mut args = vec!["export".to_string()];
    for r in runs {
        args.extend(["--run".to_string(), r.display().to_string()]);
    }
    args.extend(["--out".to_string(), out.to_string()]);
    odegrud(dir, &args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// (record id, probabilities) of `model` on the shipped observations.
fn predictions(dir: &Path, model: &str) -> Vec<(u32, Vec<f64>)> {
    predict_files(&dir.join(model), &root().join("datasets/synthetic/observations.csv.gz"), false).unwrap().1
}

/// The probabilities of an `evaluate --predictions` file, by row.
fn evaluated(path: &Path) -> (Vec<u32>, Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut header = text.lines().next().unwrap().split(',');
    let first_prob = header.position(|c| c.starts_with("prob_")).unwrap();
    let (mut ids, mut labels, mut probs) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        ids.push(cells[0].parse().unwrap());
        labels.push(cells[2].parse().unwrap());
        probs.push(cells[first_prob].parse().unwrap());
    }
    (ids, labels, probs)
}

#[test]
fn an_ensemble_file_predicts_the_mean_of_its_members_and_evaluate_scores_the_mean_of_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let (a, b) = (train(t, "grud", 0, 0, &[]), train(t, "grud", 0, 1, &[]));
    let trees = train(t, "gbdt", 0, 0, &[]);
    let pooled = train(t, "grud", 0, 0, &["model.readout=pooled"]);
    assert!(std::fs::read_to_string(pooled.join("config.yaml")).unwrap().contains("readout: pooled"));
    let files = ["a.safetensors", "b.safetensors", "t.safetensors", "p.safetensors"];
    for (run, file) in [&a, &b, &trees, &pooled].into_iter().zip(files) {
        ok(&export(t, &[run], file));
    }
    let said = export(t, &[&a, &b, &trees, &pooled], "e.safetensors");
    ok(&said);
    assert!(String::from_utf8_lossy(&said.stderr).contains("an ensemble of 4 runs"));
    let singles: Vec<_> = files.iter().map(|f| predictions(t, f)).collect();
    let pe = predictions(t, "e.safetensors");
    assert_eq!(pe.len(), 400);
    let mut farthest = 0f64;
    for (i, e) in pe.iter().enumerate() {
        let (a, b, tr, p) = (&singles[0][i], &singles[1][i], &singles[2][i], &singles[3][i]);
        assert!(e.0 == a.0 && a.0 == b.0 && b.0 == tr.0 && tr.0 == p.0);
        for k in 0..e.1.len() {
            let mean = (a.1[k] + b.1[k] + tr.1[k] + p.1[k]) / 4.0;
            assert!((e.1[k] - mean).abs() < 1e-12, "record {}: ensemble {} vs the members' mean {mean}", e.0, e.1[k]);
            farthest = farthest.max((e.1[k] - a.1[k]).abs());
        }
    }
    assert!(farthest > 1e-3, "the members should disagree somewhere, else the check is vacuous");

    // evaluate: the seeds of fold 0 on fold 0's test records, the mean of their probabilities.
    let (ra, rb) = (a.display().to_string(), b.display().to_string());
    let eval = |runs: &[&str], csv: &str| {
        let mut args = vec!["evaluate"];
        for r in runs {
            args.extend(["--run", r]);
        }
        args.extend(["--bootstrap", "20", "--json", "--predictions", csv]);
        serde_json::from_str::<serde_json::Value>(&ok(&odegrud(t, &args))).unwrap()
    };
    eval(&[&ra], "pa.csv");
    eval(&[&rb], "pb.csv");
    let both = eval(&[&ra, &rb], "pe.csv");
    let ((ids_a, labels, prob_a), (ids_b, _, prob_b), (ids_e, labels_e, prob_e)) =
        (evaluated(&t.join("pa.csv")), evaluated(&t.join("pb.csv")), evaluated(&t.join("pe.csv")));
    assert!(ids_a == ids_e && ids_b == ids_e && labels == labels_e && !ids_e.is_empty());
    let mean: Vec<f64> = prob_a.iter().zip(&prob_b).map(|(x, y)| (x + y) / 2.0).collect();
    for (e, m) in prob_e.iter().zip(&mean) {
        assert!((e - m).abs() < 1e-8, "ensemble {e} vs mean {m}");
    }
    let task = both["tasks"].as_object().unwrap().keys().next().unwrap().clone();
    let reported = both["tasks"][&task]["auroc"].as_f64().unwrap();
    let expected = auroc(&prob_e.iter().copied().collect::<Vec<_>>(), &labels_e).unwrap();
    assert!((reported - expected).abs() < 1e-12, "{reported} vs {expected}");
    assert!(both["scored"].as_str().unwrap().contains("the mean of 2 runs' probabilities"), "{both}");
}

#[test]
fn what_cannot_be_an_ensemble_is_refused_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let (a, b) = (train(t, "grud", 0, 0, &[]), train(t, "grud", 0, 1, &[]));
    let other_fold = train(t, "grud", 1, 0, &[]);
    let fewer_inputs = train(t, "grud", 0, 2, &["data.exclude_channels=[HR]"]);
    let e = failed(&export(t, &[&a, &fewer_inputs], "x.safetensors"));
    assert!(e.contains("differ in their input channels") && e.contains("must read the same data"), "{e}");
    let e = failed(&export(t, &[&a, &a], "x.safetensors"));
    assert!(e.contains("is given twice"), "{e}");
    assert!(!t.join("x.safetensors").exists(), "a refused export writes nothing");
    // Runs of two folds have two test folds: no shared records to score.
    let (ra, rf) = (a.display().to_string(), other_fold.display().to_string());
    let e = failed(&odegrud(t, &["evaluate", "--run", &ra, "--run", &ra, "--bootstrap", "20"]));
    assert!(e.contains("is given twice"), "{e}");
    let e = failed(&odegrud(t, &["evaluate", "--run", &ra, "--run", &rf, "--bootstrap", "20"]));
    assert!(e.contains("test fold 0") && e.contains("test fold 1") && e.contains("every member is scored on"), "{e}");
    // The folds' models together are an ensemble for new data, and a damaged file is refused.
    ok(&export(t, &[&a, &b, &other_fold], "folds.safetensors"));
    assert_eq!(predictions(t, "folds.safetensors").len(), 400);
    let mut bytes = std::fs::read(t.join("folds.safetensors")).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40;
    std::fs::write(t.join("damaged.safetensors"), &bytes).unwrap();
    let obs = root().join("datasets/synthetic/observations.csv.gz").display().to_string();
    let e = failed(&odegrud(t, &["predict", "--model", "damaged.safetensors", "--record", &obs]));
    assert!(e.contains("damaged.safetensors is corrupt") && e.contains("export it again"), "{e}");
}
