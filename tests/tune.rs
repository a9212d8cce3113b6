//! `odegrud tune` on the shipped synthetic dataset (datasets/synthetic, configs/synthetic):
//! the whole command end to end (trials file, resumability, the tuned config loads as a
//! train config), successive halving run whole and as array tasks, and selection that
//! never reads a test fold (flipping the test fold's labels changes no score).

use std::path::{Path, PathBuf};
use std::process::Command;

use odegrud::data::PreparedData;
use odegrud::train::config::ExperimentConfig;
use odegrud::train::session::load_data;
use odegrud::tune::record::TrialLine;
use odegrud::tune::{Mode, Plan, SearchSpace, SearchSpec};
use odegrud::util::stack::with_big_stack;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn odegrud(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).current_dir(root()).args(args).output().unwrap()
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn read_trials(out: &Path) -> Vec<TrialLine> {
    let text = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Modification times of every run's summary.json under `out/runs`.
fn summary_times(out: &Path) -> Vec<(PathBuf, std::time::SystemTime)> {
    let mut found = Vec::new();
    for trial in std::fs::read_dir(out.join("runs")).unwrap() {
        for run in std::fs::read_dir(trial.unwrap().path()).unwrap() {
            let p = run.unwrap().path().join("summary.json");
            found.push((p.clone(), std::fs::metadata(&p).unwrap().modified().unwrap()));
        }
    }
    found.sort();
    found
}

const GRUD_SPACE: &str = "optimizer.lr: {log_uniform: [1.0e-3, 1.0e-2]}\nmodel.hidden: {choice: [4, 8]}\ntraining.batch_size: {int: [32, 64]}\n";

#[test]
fn tune_end_to_end_writes_trials_resumes_and_its_best_config_trains() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.yaml");
    std::fs::write(&space, GRUD_SPACE).unwrap();
    let out = tmp.path().join("tune");
    let (s, o) = (space.to_str().unwrap(), out.to_str().unwrap());
    let args = [
        "tune", "--config", "configs/synthetic/grud.yaml", "--set", "training.epochs=2", "--set", "training.max_batches_per_epoch=2",
        "--space", s, "--trials", "3", "--seed", "1", "--folds", "0", "--out", o,
    ];
    let first = odegrud(&args);
    assert!(first.status.success(), "{}", stderr(&first));
    let trials = read_trials(&out);
    assert_eq!(trials.iter().map(|t| t.trial).collect::<Vec<_>>(), vec![0, 1, 2]);
    for t in &trials {
        assert_eq!(t.overrides.keys().collect::<Vec<_>>(), vec!["model.hidden", "optimizer.lr", "training.batch_size"]);
        assert_eq!((t.folds.clone(), t.seed, t.runs.len()), (vec![0], 0, 1));
        let score = t.score.unwrap();
        assert!(score > 0.0 && score < 1.0 && t.wall_seconds > 0.0, "{t:?}");
        assert!(t.runs[0].join("summary.json").is_file(), "{t:?}");
    }
    assert_ne!(trials[0].overrides, trials[1].overrides, "trials differ");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert_eq!(summary.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| rank")).count(), 3, "{summary}");

    // The best trial's config loads with train's loader and holds its values and the base's --set.
    let best = trials.iter().max_by(|a, b| a.score.unwrap().total_cmp(&b.score.unwrap()).then(b.trial.cmp(&a.trial))).unwrap();
    let cfg = ExperimentConfig::load(&out.join("best.yaml"), &[]).unwrap();
    assert_eq!(serde_json::json!(cfg.optimizer.lr), best.overrides["optimizer.lr"]);
    assert_eq!(serde_json::json!(cfg.model.hidden()), best.overrides["model.hidden"]);
    assert_eq!(serde_json::json!(cfg.training.batch_size), best.overrides["training.batch_size"]);
    assert_eq!((cfg.training.epochs, cfg.training.fold, cfg.output.dir.clone()), (2, 0, PathBuf::from("checkpoints")));
    let base = ExperimentConfig::load(&root().join("configs/synthetic/grud.yaml"), &[]).unwrap();
    assert_eq!((cfg.data.clone(), cfg.model.kind()), (base.data.clone(), base.model.kind()));

    // A rerun trains nothing and changes nothing.
    let times = summary_times(&out);
    let again = odegrud(&args);
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(stderr(&again).matches("finished before").count(), 3, "{}", stderr(&again));
    assert!(!stderr(&again).contains("epoch "), "nothing trained: {}", stderr(&again));
    assert_eq!(summary_times(&out), times);
    assert_eq!(read_trials(&out), trials);

    // A run without a result (as a kill leaves it) is run again, to the same score.
    std::fs::remove_file(out.join("results/trial-0001-fold-0.json")).unwrap();
    let third = odegrud(&args);
    assert!(third.status.success(), "{}", stderr(&third));
    assert!(stderr(&third).contains("tune: trial 1/3 fold 0"), "{}", stderr(&third));
    assert_eq!(stderr(&third).matches("finished before").count(), 2, "{}", stderr(&third));
    assert_eq!(read_trials(&out)[1].score, trials[1].score);
    // Its time is the total (issue 38): the epochs before the "kill" count, and are said apart.
    let result: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results/trial-0001-fold-0.json")).unwrap()).unwrap();
    let metrics = std::fs::read_to_string(trials[1].runs[0].join("metrics.jsonl")).unwrap();
    let epoch_seconds: f64 = metrics.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["seconds"].as_f64().unwrap()).sum();
    assert!(epoch_seconds > 0.0, "{metrics}");
    assert_eq!(result["resumed_after_seconds"].as_f64(), Some(epoch_seconds), "{result}");
    assert!(result["wall_seconds"].as_f64().unwrap() > epoch_seconds, "{result}");

    // Another search in the same folder is refused, naming what differs.
    let mut more = args.to_vec();
    more[10] = "4";
    let refused = odegrud(&more);
    assert!(!refused.status.success());
    assert!(stderr(&refused).contains("--trials was 3, now 4"), "{}", stderr(&refused));
}

#[test]
fn tune_refuses_an_unknown_key_before_any_training() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.yaml");
    std::fs::write(&space, "optimizer.lr: {log_uniform: [1.0e-3, 1.0e-2]}\nmodel.hiden: {choice: [4, 8]}\n").unwrap();
    let out = tmp.path().join("tune");
    let res = odegrud(&["tune", "--config", "configs/synthetic/grud.yaml", "--space", space.to_str().unwrap(), "--trials", "2", "--out", out.to_str().unwrap()]);
    assert!(!res.status.success());
    let err = stderr(&res);
    assert!(err.contains("key `model.hiden`") && err.contains("configs/synthetic/grud.yaml") && err.contains("hidden"), "{err}");
    assert!(!out.exists(), "nothing was written");
}

/// The trees on the synthetic dataset (seconds per run), with `data.card` absolute.
fn trees_spec(out: &Path, trials: usize, folds: Vec<usize>, eta: Option<usize>) -> SearchSpec {
    let space = "model.num_leaves: {int: [3, 15]}\nmodel.learning_rate: {log_uniform: [0.03, 0.3]}\nmodel.min_data_in_leaf: {choice: [5, 20, 40]}\n";
    SearchSpec {
        base_config: root().join("configs/synthetic/gbdt.yaml"),
        base_overrides: vec![
            format!("data.card={}", root().join("datasets/synthetic/synthetic.card.yaml").display()),
            "model.num_iterations=60".into(),
            "model.early_stopping_rounds=10".into(),
        ],
        space: SearchSpace::from_yaml(space, "trees-space.yaml").unwrap(),
        trials,
        seed: 3,
        folds,
        eta,
        out: out.to_path_buf(),
    }
}

fn load(plan: &Plan) -> PreparedData {
    load_data(&plan.data_config(), &Default::default()).unwrap()
}

fn run(plan: &Plan, data: &PreparedData, mode: Mode) -> anyhow::Result<()> {
    let (plan, data) = (plan.clone(), data.clone());
    with_big_stack(move || odegrud::tune::run(&plan, &data, mode))
}

/// (trial, folds, score) of every trial: what a search decided, without paths and times.
fn decided(out: &Path) -> Vec<(usize, Vec<usize>, Option<f64>, usize)> {
    read_trials(out).into_iter().map(|t| (t.trial, t.folds, t.score, t.rung)).collect()
}

#[test]
fn halving_promotes_the_best_and_array_tasks_equal_the_whole_search() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let plan = Plan::new(trees_spec(&whole, 5, vec![0, 1], Some(2))).unwrap();
    assert_eq!((plan.schedule.rungs(), plan.schedule.trials_at(1)), (2, 3));
    let data = load(&plan);
    run(&plan, &data, Mode::All).unwrap();
    let trials = read_trials(&whole);
    let mut by_fold0: Vec<(usize, f64)> = trials.iter().map(|t| (t.trial, t.val_auroc[0].unwrap())).collect();
    by_fold0.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let promoted: Vec<usize> = by_fold0.iter().take(3).map(|p| p.0).collect();
    for t in &trials {
        let up = promoted.contains(&t.trial);
        assert_eq!(t.folds, if up { vec![0, 1] } else { vec![0] }, "trial {}: promoted {up}", t.trial);
        assert_eq!(t.rung, up as usize);
    }
    let best = ExperimentConfig::load(&whole.join("best.yaml"), &[]).unwrap();
    let best_trial = trials.iter().filter(|t| t.rung == 1).max_by(|a, b| a.score.unwrap().total_cmp(&b.score.unwrap()).then(b.trial.cmp(&a.trial))).unwrap();
    assert_eq!(serde_json::to_value(&best).unwrap()["model"]["num_leaves"], best_trial.overrides["model.num_leaves"]);

    // As a Slurm array: rung 1 before rung 0 has finished is refused, naming what is missing.
    let tasks = tmp.path().join("tasks");
    let plan_t = Plan::new(trees_spec(&tasks, 5, vec![0, 1], Some(2))).unwrap();
    let err = run(&plan_t, &data, Mode::Trial { trial: 0, rung: 1 }).unwrap_err();
    assert!(format!("{err:#}").contains("missing: trial 0 fold 0"), "{err:#}");
    for trial in 0..5 {
        run(&plan_t, &data, Mode::Trial { trial, rung: 0 }).unwrap();
    }
    assert!(!tasks.join("best.yaml").exists(), "no tuned config before the last rung has finished");
    for trial in 0..5 {
        run(&plan_t, &data, Mode::Trial { trial, rung: 1 }).unwrap();
    }
    run(&plan_t, &data, Mode::Summarize).unwrap();
    assert_eq!(decided(&tasks), decided(&whole));
    assert_eq!(std::fs::read_to_string(tasks.join("best.yaml")).unwrap(), std::fs::read_to_string(whole.join("best.yaml")).unwrap());
}

#[test]
fn selection_never_reads_the_test_fold() {
    let tmp = tempfile::tempdir().unwrap();
    let plain = tmp.path().join("plain");
    let plan = Plan::new(trees_spec(&plain, 4, vec![0], None)).unwrap();
    let data = load(&plan);
    run(&plan, &data, Mode::All).unwrap();

    // The same search on data whose fold-0 test labels are flipped.
    let mut flipped = data.clone();
    for &i in &data.folds[0].test {
        for y in &mut flipped.labels[i] {
            *y = 1.0 - *y;
        }
    }
    let other = tmp.path().join("flipped");
    let plan_f = Plan::new(trees_spec(&other, 4, vec![0], None)).unwrap();
    run(&plan_f, &flipped, Mode::All).unwrap();
    assert_eq!(decided(&other), decided(&plain), "scores and ranking are the same");
    assert_eq!(std::fs::read_to_string(other.join("best.yaml")).unwrap(), std::fs::read_to_string(plain.join("best.yaml")).unwrap());
    // ... while the test fold's AUROC, which the search does not read, did change.
    let test_auroc = |out: &Path| {
        let run = &read_trials(out)[0].runs[0];
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        s["test"]["mean_auroc"].as_f64().unwrap()
    };
    let (a, b) = (test_auroc(&plain), test_auroc(&other));
    assert!((a + b - 1.0).abs() < 1e-9 && (a - b).abs() > 0.05, "flipped labels flip the test AUROC: {a} {b}");
}

#[test]
fn the_slurm_script_runs_the_search_rung_by_rung_like_one_call() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.yaml");
    std::fs::write(&space, "model.num_leaves: {int: [3, 15]}\nmodel.learning_rate: {log_uniform: [0.03, 0.3]}\n").unwrap();
    let flags = |out: &Path| -> Vec<String> {
        ["--config", "configs/synthetic/gbdt.yaml", "--set", "model.num_iterations=40", "--space", space.to_str().unwrap(), "--trials", "4", "--folds", "0,1,2", "--halving", "2", "--out", out.to_str().unwrap()]
            .map(String::from)
            .to_vec()
    };
    let whole = tmp.path().join("whole");
    let mut args = vec!["tune".to_string()];
    args.extend(flags(&whole));
    let res = odegrud(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(res.status.success(), "{}", stderr(&res));

    let slurm = tmp.path().join("slurm");
    let arrays = tmp.path().join("arrays");
    let res = Command::new("bash")
        .current_dir(root())
        .arg("scripts/tune_slurm.sh")
        .arg(&slurm)
        .args(flags(&arrays))
        .args(["--", "--partition=cpu"])
        .env("ODEGRUD", env!("CARGO_BIN_EXE_odegrud"))
        .output()
        .unwrap();
    assert!(res.status.success(), "{}", stderr(&res));
    let submit = std::fs::read_to_string(slurm.join("submit.sh")).unwrap();
    assert_eq!(submit.matches("sbatch --parsable").count(), 3 + 1, "rungs 1, 2, 3 folds of 3, then the summary: {submit}");
    assert!(std::fs::read_to_string(slurm.join("rung-1.sbatch")).unwrap().contains("#SBATCH --array=0-3"));
    // Each task as Slurm would start it, rung after rung, then the summary.
    for rung in 0..3 {
        for task in 0..4 {
            let job = Command::new("bash").arg(slurm.join(format!("rung-{rung}.sbatch"))).env("SLURM_ARRAY_TASK_ID", task.to_string()).output().unwrap();
            assert!(job.status.success(), "rung {rung} task {task}: {}", stderr(&job));
        }
    }
    let job = Command::new("bash").arg(slurm.join("summarize.sbatch")).output().unwrap();
    assert!(job.status.success(), "{}", stderr(&job));
    assert_eq!(decided(&arrays), decided(&whole));
    assert_eq!(std::fs::read_to_string(arrays.join("best.yaml")).unwrap(), std::fs::read_to_string(whole.join("best.yaml")).unwrap());
}

#[test]
fn a_trial_whose_training_fails_is_recorded_ranked_last_and_not_rerun() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.yaml");
    // Seed 1 draws max_steps 1000, 1, 1000: dopri5 gives up after one step in trial 1.
    std::fs::write(&space, "model.solver.max_steps: {choice: [1, 1000]}\nmodel.hidden: {choice: [4]}\n").unwrap();
    let out = tmp.path().join("tune");
    let args = [
        "tune", "--config", "configs/synthetic/ode_grud.yaml", "--set", "model.solver={method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}",
        "--set", "training.epochs=1", "--set", "training.max_batches_per_epoch=2", "--space", space.to_str().unwrap(),
        "--trials", "3", "--seed", "1", "--folds", "0", "--out", out.to_str().unwrap(),
    ];
    let res = odegrud(&args);
    assert!(res.status.success(), "one failed trial does not stop the search: {}", stderr(&res));
    let trials = read_trials(&out);
    assert_eq!(trials[1].overrides["model.solver.max_steps"], 1);
    assert_eq!((trials[1].score, trials[1].folds.clone()), (None, vec![0]));
    assert!(trials[1].errors[0].contains("max_steps"), "{:?}", trials[1].errors);
    assert!(trials[0].score.is_some() && trials[2].score.is_some());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let last = summary.lines().last().unwrap();
    assert!(last.starts_with("| 3 | 1 |") && last.contains("failed"), "{summary}");
    assert_eq!(ExperimentConfig::load(&out.join("best.yaml"), &[]).unwrap().model.solver().unwrap().max_steps, 1000);
    let again = odegrud(&args);
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(stderr(&again).matches("finished before").count(), 3, "{}", stderr(&again));
}

#[test]
fn a_trial_rung_or_fold_outside_the_search_is_said_inclusively_before_anything_is_written() {
    // Issue 38, defect 8: the messages said `0..2` (Rust's end-exclusive range).
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("search");
    let plan = Plan::new(trees_spec(&out, 2, vec![0], None)).unwrap();
    let data = load(&plan);
    let e = format!("{:#}", run(&plan, &data, Mode::Trial { trial: 2, rung: 0 }).unwrap_err());
    assert!(e.contains("--trial 2: the search has 2 trial(s) (--trials 2): the trial must be 0 or 1"), "{e}");
    let e = format!("{:#}", run(&plan, &data, Mode::Trial { trial: 0, rung: 1 }).unwrap_err());
    assert!(e.contains("--rung 1: the search has 1 rung(s): the rung must be 0"), "{e}");
    // (The prepared data's cache is the data loader's, written before the search starts.)
    let written: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).filter(|n| n != "cache").collect();
    assert!(written.is_empty(), "a refused call wrote {written:?} in {}", out.display());
    let folds = data.folds.len();
    let plan = Plan::new(trees_spec(&out, 2, vec![folds], None)).unwrap();
    let e = format!("{:#}", run(&plan, &data, Mode::All).unwrap_err());
    assert!(e.contains(&format!("a fold must be 0 to {} (inclusive)", folds - 1)) && !e.contains(".."), "{e}");
}
