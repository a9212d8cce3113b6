//! Online trees (issue 36): the features at every label time, computed in one pass per
//! stay, against a from-scratch computation on the window that ends there; nothing after
//! a label time reaches its row or the trees' prediction; `odegrud train` of `gbdt` on an
//! online problem predicts every label row, and its saved model predicts them again.

use crate::common;

use std::path::Path;
use std::process::Command;

use common::write_synthetic_set;
use odegrud::data::batch::ChannelView;
use odegrud::data::online::steps_seen;
use odegrud::data::Sequence;
use odegrud::models::gbdt::online_features::{ONLINE_SERIES_STATS, WINDOW_HOURS};
use odegrud::models::gbdt::{Gbdt, GbdtConfig, OnlineFeatures, Table};
use odegrud::util::rng::Rng;

/// Data channels of the random sequences: 0..5 series, 5 and 6 statics (observed at 0 h).
const D: usize = 7;

/// `n` sequences on a grid of `res` minutes over 60 hours: each step observes a random
/// subset of the series (values of several scales, ties included), the statics at 0 h.
fn random_sequences(n: usize, res: u32, seed: u64) -> Vec<Sequence> {
    let mut rng = Rng::new(seed);
    let bins = 60 * 60 / res as usize;
    (0..n)
        .map(|i| {
            let mut s = Sequence::empty(i as u32 + 1, D);
            let density = 0.05 + 0.5 * rng.uniform();
            for b in 0..bins {
                let mut obs = Vec::new();
                for c in 0..5 {
                    if rng.uniform() < density {
                        // Rounded values give ties, which the deques must keep right.
                        obs.push((c, (rng.normal() * 4.0).round() as f32 * (1.0 + c as f32)));
                    }
                }
                if b == 0 {
                    obs.push((5, 40.0 + rng.below(50) as f32));
                    obs.push((6, rng.below(2) as f32));
                }
                if !obs.is_empty() || b == 0 {
                    s.push_step((b as f64 * res as f64 / 60.0) as f32, obs);
                }
            }
            s
        })
        .collect()
}

/// A view reading channels 6, 0, 3, 5, 1, 4 (2 left out), with z-scores.
fn view() -> ChannelView {
    ChannelView { columns: vec![6, 0, 3, 5, 1, 4], mean: vec![0.5, 1.0, -2.0, 60.0, 0.0, 3.0], std: vec![0.5, 2.0, 4.0, 15.0, 1.0, 0.25] }
}

fn features(res: u32) -> OnlineFeatures {
    let names = ["Gender", "A", "D", "Age", "B", "E"].map(String::from).to_vec();
    OnlineFeatures::new(names, vec![true, false, false, true, false, false], res)
}

/// Label times of a stay: every hour 1..=48 for some stays, irregular ones (whole minutes,
/// gaps longer than a day, times before any step is seen) for others.
fn label_times(i: usize, rng: &mut Rng) -> Vec<f32> {
    if i.is_multiple_of(2) {
        return (1..=48).map(|h| h as f32).collect();
    }
    let mut t = 0.0f64;
    let mut out = Vec::new();
    while t < 58.0 {
        let most = if rng.uniform() < 0.1 { 1800 } else { 180 };
        t += (1 + rng.below(most)) as f64 / 60.0;
        out.push(t as f32);
    }
    out
}

/// The row at `t` from scratch: every statistic recomputed from the window
/// `seq.first_steps(steps_seen(seq, t, res))`, one observation list per channel.
fn brute_force_row(f: &OnlineFeatures, seq: &Sequence, t: f32, view: &ChannelView, res: u32) -> Vec<f32> {
    let window = seq.first_steps(steps_seen(seq, t, res));
    let mut row = Vec::new();
    for (j, &c) in view.columns.iter().enumerate() {
        let obs: Vec<(f32, f32)> = (0..window.len())
            .filter_map(|s| window.value(s, c).map(|v| (window.times[s], (v - view.mean[j]) / view.std[j])))
            .collect();
        if f.static_mask()[j] {
            row.push(obs.last().map_or(f32::NAN, |o| o.1));
            continue;
        }
        let stats = |o: &[(f32, f32)]| -> [f32; 3] {
            if o.is_empty() {
                return [f32::NAN; 3];
            }
            let mean = o.iter().map(|x| x.1 as f64).sum::<f64>() / o.len() as f64;
            let min = o.iter().map(|x| x.1).fold(f32::INFINITY, f32::min);
            let max = o.iter().map(|x| x.1).fold(f32::NEG_INFINITY, f32::max);
            [mean as f32, min, max]
        };
        let all = stats(&obs);
        let (last, since) = obs.last().map_or((f32::NAN, f32::NAN), |&(s, z)| (z, t - s));
        row.extend([obs.len() as f32, all[0], all[1], all[2], last, since]);
        for w in WINDOW_HOURS {
            // The steps whose bin lies in [t - w, t): those starting at t - w or later.
            let inside: Vec<(f32, f32)> = obs.iter().copied().filter(|&(s, _)| s as f64 + 1e-6 >= t as f64 - w).collect();
            row.extend(stats(&inside));
        }
    }
    row.push(t);
    row
}

fn same(a: f32, b: f32, tol: f32) -> bool {
    (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn features_at_every_label_time_are_those_of_the_window_that_ends_there() {
    let mut rng = Rng::new(11);
    for res in [60, 30, 7] {
        let seqs = random_sequences(24, res, res as u64);
        let refs: Vec<&Sequence> = seqs.iter().collect();
        let times: Vec<Vec<f32>> = (0..seqs.len()).map(|i| label_times(i, &mut rng)).collect();
        let (f, v) = (features(res), view());
        let width = f.width();
        assert_eq!(width, 4 * ONLINE_SERIES_STATS.len() + 2 + 1);
        let names = f.names();
        assert_eq!(names.len(), width);
        assert_eq!((names[0].as_str(), names[1].as_str(), names[7].as_str(), names[width - 1].as_str()), ("Gender", "A.count", "A.mean_6h", "label_hours"));
        let x = f.matrix(&refs, &times, &v).unwrap();
        let mut r = 0;
        let mut windows_used = 0;
        for (seq, ts) in seqs.iter().zip(&times) {
            for &t in ts {
                let want = brute_force_row(&f, seq, t, &v, res);
                let got = &x[r * width..(r + 1) * width];
                for (k, (&g, &w)) in got.iter().zip(&want).enumerate() {
                    // Means are sums that the sliding windows add and subtract: f64 rounding only.
                    let tol = if names[k].contains("mean") { 1e-5 } else { 0.0 };
                    assert!(same(g, w, tol), "res {res}, record {}, t = {t}: {} is {g}, from scratch {w}", seq.record_id, names[k]);
                }
                // Count the rows where a window differs from the expanding statistics (else
                // the windows would be tested on nothing).
                windows_used += (want[2] != want[7] && !want[7].is_nan()) as usize;
                r += 1;
            }
        }
        assert_eq!(r * width, x.len());
        assert!(windows_used > 50, "res {res}: only {windows_used} rows whose 6-hour mean differs from the stay's");
    }
}

/// `seqs` with every event from `cut` hours on changed: values moved, some steps deleted,
/// a step added; the steps before `cut` as they are.
fn changed_after(seqs: &[Sequence], cut: f32, rng: &mut Rng) -> Vec<Sequence> {
    seqs.iter()
        .map(|s| {
            let mut c = Sequence::empty(s.record_id, D);
            for t in 0..s.len() {
                if s.times[t] < cut {
                    c.push_step(s.times[t], s.step(t).collect::<Vec<_>>());
                } else if rng.uniform() < 0.7 {
                    c.push_step(s.times[t], s.step(t).map(|(ch, v)| (ch, v * -2.0 + 7.0)).collect::<Vec<_>>());
                }
            }
            c.push_step(70.0, [(0, 50.0), (1, -50.0)]);
            c
        })
        .collect()
}

#[test]
fn nothing_at_or_after_a_label_time_reaches_its_row_or_the_trees_prediction() {
    let res = 60;
    let seqs = random_sequences(60, res, 3);
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let times: Vec<Vec<f32>> = vec![(1..=48).map(|h| h as f32).collect(); seqs.len()];
    let (f, v) = (features(res), view());
    let width = f.width();
    let x = f.matrix(&refs, &times, &v).unwrap();
    // Trees that read the recent values: label a row by its channel A's last value.
    let a_last = 1 + 4;
    let y: Vec<f32> = x.chunks(width).map(|row| (row[a_last] > 0.0) as u8 as f32).collect();
    let cfg = GbdtConfig { num_iterations: 30, min_data_in_leaf: 5, ..GbdtConfig::default() };
    let table = Table { x: &x, labels: &y, tasks: 1 };
    let trees = Gbdt::train(&cfg, f.clone(), &table, &table, 1, 1).unwrap();
    let before = trees.predict_features(&x).unwrap();
    let all_times: Vec<f32> = times.concat();
    let mut rng = Rng::new(5);
    for cut in (2..=47).step_by(3).map(|h| h as f32) {
        let changed = changed_after(&seqs, cut, &mut rng);
        let refs: Vec<&Sequence> = changed.iter().collect();
        let x2 = f.matrix(&refs, &times, &v).unwrap();
        let after = trees.predict_features(&x2).unwrap();
        let mut moved_later = false;
        for (r, &t) in all_times.iter().enumerate() {
            let (a, b) = (&x[r * width..(r + 1) * width], &x2[r * width..(r + 1) * width]);
            if t <= cut {
                assert!(a.iter().zip(b).all(|(p, q)| same(*p, *q, 0.0)), "row at t = {t} changed after events from {cut} h on changed");
                assert_eq!(before[r], after[r], "the prediction at t = {t} moved after events from {cut} h on changed");
            } else {
                moved_later |= before[r] != after[r];
            }
        }
        assert!(moved_later, "the changes from {cut} h on should move some later prediction (else this tests nothing)");
    }
}

fn odegrud(args: &[&str], paths: &[&Path]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_odegrud"));
    cmd.args(args);
    for p in paths {
        cmd.arg(p);
    }
    cmd.output().unwrap()
}

fn ok(out: &std::process::Output, what: &str) -> String {
    assert!(out.status.success(), "{what}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `odegrud evaluate` of an online run on its own data (`data`: records and outcomes):
/// its test fold's `rows` label rows, to the AUROC of the run's `summary`, with intervals
/// by resampling stays.
fn evaluate_scores_the_run(run: &Path, data: [&Path; 2], rows: usize, summary: &serde_json::Value) {
    let eval = ok(
        &odegrud(&["evaluate", "--json", "--bootstrap", "20", "--run"], &[run, Path::new("--records"), data[0], Path::new("--outcomes"), data[1]]),
        "evaluate",
    );
    let eval: serde_json::Value = serde_json::from_str(&eval).unwrap();
    assert_eq!(eval["n"].as_u64(), Some(rows as u64), "{eval}");
    let (a, b) = (eval["auroc"].as_f64().unwrap(), summary["test"]["tasks"]["in_hospital_death"]["auroc"].as_f64().unwrap());
    assert!((a - b).abs() < 1e-9, "evaluate {a} vs the run's {b}");
}

/// `odegrud train` of `gbdt` on `mortality_online` (synthetic set-a-format records): one
/// prediction per test label row, the online block in the summary; `features` lists one
/// row per label row; the saved model re-scores to the same predictions (`--resume` of
/// the finished run) and its exported file loads as a model on online features.
#[test]
fn an_online_tree_run_predicts_every_label_row_and_its_saved_model_again() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 60, 4);
    let config = tmp.path().join("online-trees.yaml");
    let yaml = "data:\n  set: x\n  problem: mortality_online\nmodel:\n  kind: gbdt\n  num_iterations: 40\n  min_data_in_leaf: 10\n\
                optimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n";
    std::fs::write(&config, yaml).unwrap();
    let out = tmp.path().join("runs");
    let data: [&Path; 2] = [&records, &outcomes];
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--config", config.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        args.extend(["--records", records.to_str().unwrap(), "--outcomes", outcomes.to_str().unwrap()]);
        ok(&odegrud(&args, &[]), "train");
    };
    train(&[]);
    let run = out.join("mortality_online-gbdt-fold0-seed0");
    let csv = std::fs::read_to_string(run.join("predictions.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("record_id,fold,time,label_in_hospital_death,prob_in_hospital_death"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let stays: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[0]).collect();
    assert!(stays.len() >= 5, "{} test stays", stays.len());
    assert_eq!(rows.len(), 48 * stays.len(), "one prediction per test stay and hour");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["model"], "gbdt");
    assert_eq!(summary["test"]["tasks"]["in_hospital_death"]["n"].as_u64(), Some(rows.len() as u64), "{summary}");
    assert!(summary["online"].is_object(), "the online block: {summary}");
    // The saved model scores the test rows again from its checkpoint, to the same numbers.
    std::fs::rename(run.join("predictions.csv"), tmp.path().join("first.csv")).unwrap();
    train(&["--resume"]);
    assert_eq!(std::fs::read_to_string(run.join("predictions.csv")).unwrap(), csv, "the saved model re-scores to the same predictions");

    // `evaluate` of the run (its own test fold, the data it trained on) scores the same rows
    // to the same AUROC, with intervals by resampling stays.
    evaluate_scores_the_run(&run, data, rows.len(), &summary);

    // The feature table of the same fold: one row per label row, with its time.
    let table = ok(&odegrud(&["features", "--config"], &[&config, Path::new("--records"), data[0], Path::new("--outcomes"), data[1]]), "features");
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], ["record_id", "time", "split", "label_in_hospital_death"]);
    assert!(header.contains(&"HR.mean_6h") && header.contains(&"Age") && header.last() == Some(&"label_hours"), "{header:?}");
    let body: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(body.iter().all(|r| r.len() == header.len()));
    let test_rows: Vec<&Vec<&str>> = body.iter().filter(|r| r[2] == "test").collect();
    assert_eq!(test_rows.len(), rows.len(), "the table's test rows are the run's");
    for (row, p) in test_rows.iter().zip(&rows) {
        assert_eq!((row[0], row[1]), (p[0], p[2]), "the table's test rows in the predictions' order");
    }
    // The features move within a stay: HR's count grows over the hours.
    let hr_count = header.iter().position(|h| *h == "HR.count").unwrap();
    let first: Vec<&str> = test_rows.iter().filter(|r| r[0] == rows[0][0]).map(|r| r[hr_count]).collect();
    assert!(first.iter().any(|c| *c != first[0]), "HR.count is the same at every hour of record {}: {first:?}", rows[0][0]);

    // The exported file loads as a tree model on online features and predicts a stay.
    let model = tmp.path().join("trees.safetensors");
    ok(&odegrud(&["export", "--run"], &[&run, Path::new("--out"), &model]), "export");
    let loaded = odegrud::train::export::load_exported(&model, &candle_core::Device::Cpu).unwrap();
    let odegrud::train::predictor::Predictor::Trees(trees) = &loaded.predictor else { panic!("a tree model") };
    assert!(trees.features.is_online(), "the exported model reads online features");
    let record = records.join(format!("{}.txt", stays.iter().next().unwrap()));
    let predicted = ok(&odegrud(&["predict", "--json", "--model"], &[&model, Path::new("--record"), &record]), "predict");
    assert!(predicted.contains("in_hospital_death"), "{predicted}");
}

#[test]
fn a_damaged_online_marker_is_a_named_error() {
    let res = 60;
    let seqs = random_sequences(30, res, 8);
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let times: Vec<Vec<f32>> = vec![(1..=24).map(|h| h as f32).collect(); seqs.len()];
    let f = features(res);
    let x = f.matrix(&refs, &times, &view()).unwrap();
    let y: Vec<f32> = x.chunks(f.width()).map(|row| (row[1] > 3.0) as u8 as f32).collect();
    let cfg = GbdtConfig { num_iterations: 5, min_data_in_leaf: 5, ..GbdtConfig::default() };
    let table = Table { x: &x, labels: &y, tasks: 1 };
    let trees = Gbdt::train(&cfg, f.clone(), &table, &table, 1, 1).unwrap();
    let weights = trees.to_weights().unwrap();
    let channels: Vec<String> = f.names().into_iter().filter(|n| !n.contains('.') && n != "label_hours").collect();
    assert_eq!(channels, ["Gender", "Age"], "the statics' names are their channels'");
    let names = ["Gender", "A", "D", "Age", "B", "E"].map(String::from).to_vec();
    let loaded = Gbdt::from_weights(&weights, &names, 1).unwrap();
    assert_eq!(loaded.features, trees.features, "the saved model reads the features it was trained on");
    let with = |t: candle_core::Tensor| {
        let mut w = weights.clone();
        w.insert("online_features".into(), t);
        Gbdt::from_weights(&w, &names, 1).err().map(|e| format!("{e:#}")).unwrap_or_default()
    };
    let cpu = candle_core::Device::Cpu;
    for bad in [
        candle_core::Tensor::from_vec(vec![0u32], 1, &cpu).unwrap(),
        candle_core::Tensor::from_vec(vec![60u32, 60], 2, &cpu).unwrap(),
        candle_core::Tensor::from_vec(vec![60f32], 1, &cpu).unwrap(),
    ] {
        let err = with(bad);
        assert!(err.contains("online_features") && err.contains("corrupt"), "{err}");
    }
    // Without its marker the boosters read more columns than stay summaries give: refused.
    let mut stripped = weights.clone();
    stripped.remove("online_features");
    let err = format!("{:#}", Gbdt::from_weights(&stripped, &names, 1).err().expect("refused"));
    assert!(err.contains("features") && err.contains("damaged"), "{err}");
    // Label times that do not increase are refused by name, not computed wrongly.
    let err = format!("{:#}", f.matrix(&refs[..1], &[vec![2.0, 1.0]], &view()).unwrap_err());
    assert!(err.contains("label times must increase"), "{err}");
}

/// The (time, prob) rows of a run's predictions.csv, keyed by record id.
fn prediction_rows(run: &Path) -> Vec<(String, String, f64)> {
    let csv = std::fs::read_to_string(run.join("predictions.csv")).unwrap();
    csv.lines().skip(1).map(|l| {
        let c: Vec<&str> = l.split(',').collect();
        (c[0].to_string(), c[2].to_string(), c[4].parse().unwrap())
    }).collect()
}

/// A mixing stack on an online problem: its weight is fitted on the validation label
/// rows (so its validation AUROC is at least either member's, the grid's ends being the
/// members), every test label row is its members' predictions mixed by its weight, and
/// `evaluate` scores the run to its AUROC. A residual stack is refused by name.
#[test]
fn an_online_stack_mixes_its_members_at_every_label_row() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 60, 5);
    let data: [&Path; 2] = [&records, &outcomes];
    let config = tmp.path().join("online-stack.yaml");
    let yaml = |model: &str| {
        format!(
            "data:\n  set: x\n  problem: mortality_online\nmodel:\n  kind: stack\n{model}  neural: {{kind: grud, hidden: 8}}\n  \
             trees: {{num_iterations: 30, min_data_in_leaf: 10}}\noptimizer:\n  lr: 0.01\ntraining:\n  epochs: 2\n  batch_size: 16\n"
        )
    };
    let train = |model: &str, name: &str| {
        std::fs::write(&config, yaml(model)).unwrap();
        let out = tmp.path().join(name);
        let args = ["train", "--config", config.to_str().unwrap(), "--out", out.to_str().unwrap(), "--records", records.to_str().unwrap(), "--outcomes", outcomes.to_str().unwrap()];
        (odegrud(&args, &[]), out.join("mortality_online-stack_grud-fold0-seed0"))
    };
    let summary_of = |run: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap() };

    let (out, fitted) = train("", "fitted");
    ok(&out, "train the online stack");
    let val_auroc = |run: &Path| summary_of(run)["best_val_auroc"].as_f64().unwrap();
    let (stack_val, members) = (val_auroc(&fitted), [val_auroc(&fitted.join("neural")), val_auroc(&fitted.join("trees"))]);
    assert!(members.iter().all(|m| stack_val >= m - 1e-9), "validation AUROC: stack {stack_val}, members {members:?}");

    // A fixed weight between the ends, so that the mix below is of both members.
    let (out, run) = train("  neural_weight: 0.5\n", "fixed");
    ok(&out, "train the online stack with a fixed weight");
    let summary = summary_of(&run);
    assert_eq!(summary["neural_weight"][0].as_f64(), Some(0.5), "{summary}");
    let (stack, neural, trees) = (prediction_rows(&run), prediction_rows(&run.join("neural")), prediction_rows(&run.join("trees")));
    assert_eq!(stack.len() % 48, 0, "48 label rows per test stay");
    assert!(stack.len() >= 5 * 48, "{} test rows", stack.len());
    assert_eq!((stack.len(), neural.len()), (trees.len(), trees.len()), "the members predict the stack's rows");
    for ((s, n), t) in stack.iter().zip(&neural).zip(&trees) {
        assert_eq!((&s.0, &s.1), (&n.0, &n.1), "the members' rows in the stack's order");
        assert_eq!((&s.0, &s.1), (&t.0, &t.1), "the members' rows in the stack's order");
        let mixed = odegrud::models::stack::combine(n.2, t.2, 0.5);
        assert!((s.2 - mixed).abs() < 1e-6, "row {} at {} h: stack {} vs the mix of {} and {} = {mixed}", s.0, s.1, s.2, n.2, t.2);
    }
    // The members disagree somewhere, or the identity above shows nothing about the mix.
    assert!(neural.iter().zip(&trees).any(|(n, t)| (n.2 - t.2).abs() > 1e-3));
    evaluate_scores_the_run(&run, data, stack.len(), &summary);

    let (refused, _) = train("  mode: residual\n", "residual");
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains("mode: mix") && err.contains("residual"), "{err}");
}
