//! The tree model (issue 24): its summary features against hand computations, its
//! boosters through checkpoints and exported files, and the stack of GRU-D with it, end to
//! end through the `odegrud` binary on a synthetic set.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{identity_view, sequence, write_synthetic_set};
use odegrud::models::gbdt::SummaryFeatures;
use odegrud::models::stack::combine;
use odegrud::models::ModelConfig;
use odegrud::train::config::ExperimentConfig;

fn close(a: f32, b: f32) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-6
}

#[test]
fn summary_features_are_the_statistics_of_each_channels_observations() {
    // Channel 0 a series (observed at 0 h, 1 h, 3 h), channel 1 never observed, channel 2 static.
    let seq = sequence(
        7,
        &[(0.0, vec![Some(2.0), None, Some(40.0)]), (1.0, vec![Some(-1.0), None, None]), (3.0, vec![Some(5.0), None, None])],
    );
    let features = SummaryFeatures::new(vec!["A".into(), "B".into(), "Age".into()], vec![false, false, true]);
    assert_eq!(features.width(), 8 + 8 + 1 + 3);
    let names = features.names();
    assert_eq!(&names[..3], ["A.count", "A.first", "A.last"]);
    assert_eq!(names[16], "Age");
    assert_eq!(&names[17..], ["steps", "observations", "span_hours"]);
    let x = features.matrix(&[&seq], &identity_view(3));
    let (mean, var) = (2.0f32, ((0.0f32).powi(2) + 9.0 + 9.0) / 3.0);
    let want_a = [3.0, 2.0, 5.0, -1.0, 5.0, mean, var.sqrt(), 3.0];
    for (i, (&got, want)) in x[..8].iter().zip(want_a).enumerate() {
        assert!(close(got, want), "{}: {got} != {want}", names[i]);
    }
    assert_eq!(x[8], 0.0, "a never observed channel counts 0");
    assert!(x[9..16].iter().all(|v| v.is_nan()), "and is missing otherwise: {:?}", &x[9..16]);
    assert_eq!(x[16], 40.0, "a static channel is its value");
    assert_eq!(&x[17..], [3.0, 4.0, 3.0], "steps, observations, span");
}

#[test]
fn summary_features_use_the_views_columns_and_z_scores() {
    let seq = sequence(1, &[(0.0, vec![Some(10.0), Some(3.0)]), (2.0, vec![Some(14.0), None])]);
    // The view reads channel 1 then channel 0, with means 1 and 10 and stds 2 and 4.
    let view = odegrud::data::batch::ChannelView { columns: vec![1, 0], mean: vec![1.0, 10.0], std: vec![2.0, 4.0] };
    let features = SummaryFeatures::new(vec!["B".into(), "A".into()], vec![false, false]);
    let x = features.matrix(&[&seq], &view);
    assert!(close(x[1], 1.0), "B.first = (3 - 1) / 2, got {}", x[1]);
    assert!(close(x[8 + 1], 0.0) && close(x[8 + 2], 1.0), "A.first, A.last = 0, 1: {:?}", &x[8..16]);
    assert!(close(x[8 + 7], 2.0), "A.last_hours = 2");
}

#[test]
fn tree_and_stack_configs_refuse_what_they_do_not_use() {
    let base = "data:\n  set: a\n  problem: mortality\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n";
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: gbdt\n  hidden: 8\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("model.hidden"), "{err:#}");
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: gbdt\n  feature_fraction: 1.5\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("model.feature_fraction = 1.5"), "{err:#}");
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  neural: {{kind: gbdt}}\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("must be a neural kind"), "{err:#}");
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  neural: {{kind: grud}}\n  neural_weight: 2\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("model.neural_weight = 2"), "{err:#}");
    let ok = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  neural: {{kind: grud, hidden: 8}}\n"), "t.yaml", &[]).unwrap();
    assert_eq!(ok.model.label(), "stack_grud");
    let ModelConfig::Stack(s) = &ok.model else { panic!("a stack") };
    assert_eq!(s.neural.hidden(), 8);
}

fn odegrud(cwd: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).current_dir(cwd).args(args).output().unwrap()
}

fn ok(out: &std::process::Output, what: &str) -> String {
    assert!(out.status.success(), "{what}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Test-fold probabilities by record id from a run's predictions.csv (its last column).
fn predictions(run: &Path) -> Vec<(u32, f64)> {
    let text = std::fs::read_to_string(run.join("predictions.csv")).unwrap();
    text.lines().skip(1).map(|l| {
        let cells: Vec<&str> = l.split(',').collect();
        (cells[0].parse().unwrap(), cells.last().unwrap().parse().unwrap())
    }).collect()
}

/// `odegrud predict --model MODEL --record RECORDS` in `cwd`, by record id.
fn predicted(cwd: &Path, model: &Path, records: &str) -> std::collections::HashMap<u32, f64> {
    let printed = ok(&odegrud(cwd, &["predict", "--model", model.to_str().unwrap(), "--record", records]), "predict");
    printed
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            (c[0].parse().unwrap(), c[1].parse().unwrap())
        })
        .collect()
}

fn write_config(dir: &Path, name: &str, model: &str) -> PathBuf {
    let path = dir.join(format!("{name}.yaml"));
    let yaml = format!("data:\n  set: x\n  problem: mortality\n{model}optimizer:\n  lr: 0.01\ntraining:\n  epochs: 3\n  batch_size: 16\n  patience: 10\n");
    std::fs::write(&path, yaml).unwrap();
    path
}

#[test]
fn a_tree_run_trains_evaluates_exports_and_predicts_like_a_neural_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 160, 3);
    let (r, o) = (records.to_str().unwrap(), outcomes.to_str().unwrap());
    let out = tmp.path().join("runs");
    let cfg = write_config(tmp.path(), "gbdt", "model:\n  kind: gbdt\n  num_iterations: 60\n  early_stopping_rounds: 10\n  min_data_in_leaf: 5\n");
    let c = cfg.to_str().unwrap();
    let o_dir = out.to_str().unwrap();
    let summary = ok(&odegrud(tmp.path(), &["train", "--config", c, "--records", r, "--outcomes", o, "--out", o_dir]), "train");
    let summary: serde_json::Value = serde_json::from_str(&summary).unwrap();
    let auroc = summary["test"]["mean_auroc"].as_f64().unwrap();
    assert!(auroc > 0.8, "the trees learn the synthetic signal (heart rate, GCS): test AUROC {auroc}");
    let rounds = summary["boosting_rounds"][0].as_u64().unwrap();
    assert!((1..=60).contains(&rounds), "{summary}");
    let run = out.join("mortality-gbdt-fold0-seed0");
    for f in ["config.yaml", "model.json", "best/weights.safetensors", "last/state.json", "metrics.jsonl", "curves.svg", "predictions.csv"] {
        assert!(run.join(f).exists(), "{f}");
    }
    // A second train refuses the finished run; --resume scores it again, to the same numbers.
    let again = odegrud(tmp.path(), &["train", "--config", c, "--records", r, "--outcomes", o, "--out", o_dir]);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--resume"));
    let resumed: serde_json::Value =
        serde_json::from_str(&ok(&odegrud(tmp.path(), &["train", "--config", c, "--records", r, "--outcomes", o, "--out", o_dir, "--resume"]), "resume")).unwrap();
    assert_eq!(resumed["test"], summary["test"]);
    // evaluate gives the run's own test score; export + predict give its predictions.
    let run_s = run.to_str().unwrap();
    let eval: serde_json::Value = serde_json::from_str(&ok(&odegrud(tmp.path(), &["evaluate", "--run", run_s, "--json", "--records", r, "--outcomes", o]), "evaluate")).unwrap();
    assert_eq!(eval["auroc"].as_f64().unwrap(), auroc);
    let model = tmp.path().join("gbdt.safetensors");
    ok(&odegrud(tmp.path(), &["export", "--run", run_s, "--out", model.to_str().unwrap()]), "export");
    let by_id = predicted(tmp.path(), &model, r);
    for (id, p) in predictions(&run) {
        assert!((by_id[&id] - p).abs() < 1e-6, "record {id}: predict {} against the run's {p}", by_id[&id]);
    }
    // A damaged booster text in the exported file is refused, not used.
    let mut bytes = std::fs::read(&model).unwrap();
    let at = bytes.windows(5).position(|w| w == b"Tree=").expect("the booster text is in the file");
    bytes[at] = b'X';
    std::fs::write(&model, &bytes).unwrap();
    let broken = odegrud(tmp.path(), &["predict", "--model", model.to_str().unwrap(), "--record", r]);
    assert!(!broken.status.success(), "a damaged booster must not predict");
    // features: one row per record, split and label beside the trees' columns.
    let table = ok(&odegrud(tmp.path(), &["features", "--config", c, "--records", r, "--outcomes", o, "--fold", "0"]), "features");
    let header: Vec<&str> = table.lines().next().unwrap().split(',').collect();
    assert_eq!(&header[..3], ["record_id", "split", "label_in_hospital_death"]);
    assert!(header.contains(&"HR.mean") && header.contains(&"Age"), "{header:?}");
    assert_eq!(table.lines().count(), 161);
    let tests = table.lines().filter(|l| l.split(',').nth(1) == Some("test")).count();
    assert_eq!(tests, predictions(&run).len(), "the test split is the run's test fold");
}

/// The tree settings of the stack tests: few rounds, small leaves, for 160 records.
const SMALL_TREES: &str = "    num_iterations: 40\n    early_stopping_rounds: 10\n    min_data_in_leaf: 5\n";

/// Trains a stack (`model`: its `model:` section) and GRU-D alone (hidden 8, as the stack's
/// member) on one synthetic set in `tmp`: the stack's summary, the runs' folder, the records.
fn train_stack_beside_grud(tmp: &Path, model: &str) -> (serde_json::Value, PathBuf, PathBuf) {
    let (records, outcomes) = write_synthetic_set(tmp, 160, 4);
    let (r, o) = (records.to_str().unwrap(), outcomes.to_str().unwrap());
    let out = tmp.join("runs");
    let o_dir = out.to_str().unwrap();
    let stack = write_config(tmp, "stack", model);
    let grud = write_config(tmp, "grud", "model:\n  kind: grud\n  hidden: 8\n");
    let summary = ok(&odegrud(tmp, &["train", "--config", stack.to_str().unwrap(), "--records", r, "--outcomes", o, "--out", o_dir]), "train the stack");
    ok(&odegrud(tmp, &["train", "--config", grud.to_str().unwrap(), "--records", r, "--outcomes", o, "--out", o_dir]), "train GRU-D");
    (serde_json::from_str(&summary).unwrap(), out, records)
}

/// Exported, the run predicts what it scored.
fn assert_export_predicts_the_run(tmp: &Path, run: &Path, records: &Path) {
    let model = tmp.join("stack.safetensors");
    ok(&odegrud(tmp, &["export", "--run", run.to_str().unwrap(), "--out", model.to_str().unwrap()]), "export");
    let by_id = predicted(tmp, &model, records.to_str().unwrap());
    for (id, p) in predictions(run) {
        assert!((by_id[&id] - p).abs() < 1e-6, "record {id}");
    }
}

#[test]
fn a_stack_is_its_members_mixed_by_its_weight() {
    let tmp = tempfile::tempdir().unwrap();
    // A fixed weight away from 0.5, so that a mix the wrong way round shows (the fit itself
    // is tested in src/train/trees_trainer.rs).
    let (summary, out, records) =
        train_stack_beside_grud(tmp.path(), &format!("model:\n  kind: stack\n  neural: {{kind: grud, hidden: 8}}\n  neural_weight: 0.3\n  trees:\n{SMALL_TREES}"));
    let run = out.join("mortality-stack_grud-fold0-seed0");
    let w = summary["neural_weight"][0].as_f64().unwrap();
    assert_eq!(w, 0.3, "{summary}");
    // The neural member is GRU-D trained alone, to the bit.
    assert_eq!(predictions(&run.join("neural")), predictions(&out.join("mortality-grud-fold0-seed0")));
    // The stack's test probabilities are its members' mixed by the weight.
    let (nn, tr, st) = (predictions(&run.join("neural")), predictions(&run.join("trees")), predictions(&run));
    for ((a, b), s) in nn.iter().zip(&tr).zip(&st) {
        assert_eq!((a.0, b.0), (s.0, s.0));
        assert!((combine(a.1, b.1, w) - s.1).abs() < 1e-8, "record {}: {} from {} and {}", s.0, s.1, a.1, b.1);
    }
    assert_export_predicts_the_run(tmp.path(), &run, &records);
}

/// The `train_loss` of each epoch in a run's metrics.jsonl.
fn train_losses(run: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["train_loss"].as_f64().unwrap()).collect()
}

#[test]
fn a_residual_stack_trains_its_neural_member_on_the_trees_logits() {
    let tmp = tempfile::tempdir().unwrap();
    // Weight 1 fixed: the stack is the neural member's logit plus the trees'.
    let (summary, out, records) = train_stack_beside_grud(
        tmp.path(),
        &format!("model:\n  kind: stack\n  mode: residual\n  inner_folds: 3\n  neural: {{kind: grud, hidden: 8}}\n  neural_weight: 1.0\n  trees:\n{SMALL_TREES}"),
    );
    assert_eq!(summary["model"], "residual_grud", "{summary}");
    let run = out.join("mortality-residual_grud-fold0-seed0");
    // The same GRU-D, seed and batches, so only the trees' logits in the loss make the
    // member's first epoch differ from GRU-D's alone; the trees learn the synthetic signal,
    // so with their logits the loss starts lower.
    let (member, plain) = (train_losses(&run.join("neural")), train_losses(&out.join("mortality-grud-fold0-seed0")));
    assert!(member[0] < plain[0] - 0.02, "member {member:?}, GRU-D alone {plain:?}");
    // The member's own scores are of the sum too: its test predictions are the stack's, and
    // both are its logits plus the trees' member's.
    let (nn, tr, st) = (predictions(&run.join("neural")), predictions(&run.join("trees")), predictions(&run));
    assert!(nn.iter().zip(&st).all(|(a, s)| a.0 == s.0 && (a.1 - s.1).abs() < 1e-6), "the member scores the sum the stack predicts");
    assert!(st.iter().zip(&tr).any(|(s, t)| (s.1 - t.1).abs() > 1e-3), "the neural member moves the trees' probabilities");
    assert_export_predicts_the_run(tmp.path(), &run, &records);
}

#[test]
fn a_residual_stack_needs_two_inner_folds() {
    let base = "data:\n  set: a\n  problem: mortality\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n";
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  mode: residual\n  inner_folds: 1\n  neural: {{kind: grud}}\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("model.inner_folds = 1"), "{err:#}");
    let err = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  mode: boosted\n  neural: {{kind: grud}}\n"), "t.yaml", &[]).unwrap_err();
    assert!(format!("{err:#}").contains("boosted"), "{err:#}");
    // A mix stack's saved config has neither key, as before they existed.
    let mix = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  neural: {{kind: grud}}\n"), "t.yaml", &[]).unwrap();
    let yaml = mix.to_yaml().unwrap();
    assert!(!yaml.lines().any(|l| l.starts_with("  mode:") || l.starts_with("  inner_folds:")), "{yaml}");
    let residual = ExperimentConfig::from_yaml(&format!("{base}model:\n  kind: stack\n  mode: residual\n  neural: {{kind: grud}}\n"), "t.yaml", &[]).unwrap();
    assert!(residual.to_yaml().unwrap().lines().any(|l| l == "  mode: residual"));
    assert_eq!(residual.model.label(), "residual_grud");
}
