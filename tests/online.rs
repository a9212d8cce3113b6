//! Online prediction (issue 36): a prediction at every label time of a stay from one pass.
//! The causal models' prediction at t is the stay-level prediction on the window that ends
//! at t (ODE-RNN's, that window's state evolved to t); nothing after t reaches it; models that cannot predict online are refused by name;
//! a run on set-a-format data writes one prediction per label time.

use crate::common;

use std::process::Command;

use candle_core::{DType, Device};
use common::{identity_view, write_synthetic_set};
use odegrud::data::batch::{Batch, LabelPoints};
use odegrud::data::online::steps_seen;
use odegrud::data::Sequence;
use odegrud::models::{Dims, ForwardCtx, Instance, ModelConfig, ModelKind};
use odegrud::train::config::ExperimentConfig;
use odegrud::util::rng::Rng;

const RES: u32 = 60;

/// `n` sequences over 3 channels with observations in random hours of 0..30 (hour 0 always).
fn random_sequences(n: usize, seed: u64) -> Vec<Sequence> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| {
            let mut s = Sequence::empty(i as u32 + 1, 3);
            for h in 0..30 {
                if h == 0 || rng.uniform() < 0.4 {
                    let mut obs = Vec::new();
                    for c in 0..3 {
                        if rng.uniform() < 0.6 {
                            obs.push((c, rng.normal() as f32));
                        }
                    }
                    s.push_step(h as f32, obs);
                }
            }
            s
        })
        .collect()
}

/// Logits (R, first task) of `inst` at label `times` of each sequence, from one online batch.
fn online_logits(inst: &Instance, seqs: &[Sequence], times: &[Vec<f32>]) -> Vec<f32> {
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let points = LabelPoints::of(&refs, times, RES);
    let rows = vec![vec![0f32]; points.len()];
    let stays = vec![vec![0f32]; seqs.len()];
    let batch = Batch::new(&refs, &stays, &identity_view(3), &Device::Cpu).unwrap().at_label_points(points, &rows).unwrap();
    logits_of(inst, &batch)
}

/// Stay-level logits (B, first task) of `inst` on `seqs`.
fn stay_logits(inst: &Instance, seqs: &[&Sequence]) -> Vec<f32> {
    let stays = vec![vec![0f32]; seqs.len()];
    let batch = Batch::new(seqs, &stays, &identity_view(3), &Device::Cpu).unwrap();
    logits_of(inst, &batch)
}

fn logits_of(inst: &Instance, batch: &Batch) -> Vec<f32> {
    let mut rng = Rng::new(0);
    let mut ctx = ForwardCtx { train: false, rng: &mut rng, epoch: 0 };
    inst.model.forward(batch, &mut ctx).unwrap().logits.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// The causal kinds whose prediction at t reads the state after the last step before t
/// (GRU-D fused and taped, the GRU baselines, ODE-GRU-D fused and taped, Extended).
fn state_reading_models() -> Vec<(String, ModelConfig)> {
    let mut out = Vec::new();
    for kind in [ModelKind::Grud, ModelKind::GruMean, ModelKind::GruForward, ModelKind::GruSimple, ModelKind::OdeGrud, ModelKind::ExtOdeGrud] {
        out.push((kind.name().to_string(), ModelConfig::plain(kind, 6)));
    }
    let mut taped = ModelConfig::plain(ModelKind::Grud, 6);
    if let ModelConfig::Grud(c) = &mut taped {
        c.fused = false;
    }
    out.push(("grud (taped)".into(), taped));
    let mut taped = ModelConfig::plain(ModelKind::OdeGrud, 6);
    if let ModelConfig::OdeGrud(c) = &mut taped {
        c.fused = false;
    }
    out.push(("ode_grud (taped)".into(), taped));
    out
}

/// ODE-RNN with `hours` per ODE time unit (48 by default), fused or taped.
fn ode_rnn(time_scale: f64, fused: bool) -> ModelConfig {
    let mut cfg = ModelConfig::plain(ModelKind::OdeRnn, 6);
    if let ModelConfig::OdeRnn(c) = &mut cfg {
        c.time_scale = time_scale;
        c.fused = fused;
    }
    cfg
}

/// Every causal kind: those above and ODE-RNN, which evolves its state to the label time.
fn online_models() -> Vec<(String, ModelConfig)> {
    let mut out = state_reading_models();
    out.push(("ode_rnn".into(), ode_rnn(48.0, true)));
    out.push(("ode_rnn (taped)".into(), ode_rnn(48.0, false)));
    out
}

fn hours(range: std::ops::RangeInclusive<u32>) -> Vec<f32> {
    range.map(|h| h as f32).collect()
}

#[test]
fn the_prediction_at_t_is_the_one_on_the_window_that_ends_at_t() {
    // ODE-RNN with an ODE time unit of 10^9 hours barely moves between its last step and t,
    // so it too reads the window's state (its evolution to t is the next test's).
    let mut models = state_reading_models();
    models.push(("ode_rnn (time barely moves)".into(), ode_rnn(1e9, true)));
    let seqs = random_sequences(5, 1);
    let times: Vec<Vec<f32>> = (0..seqs.len()).map(|i| hours(1..=34).into_iter().map(|t| t - 0.5 * (i % 2) as f32).collect()).collect();
    for (name, cfg) in models {
        let inst = Instance::new(&cfg, &Dims { channels: 3, tasks: 1 }, 4, &Device::Cpu).unwrap();
        let online = online_logits(&inst, &seqs, &times);
        let mut r = 0;
        for (seq, ts) in seqs.iter().zip(&times) {
            // Every window of this stay in one stay-level batch (each its own sequence).
            let windows: Vec<Sequence> = ts.iter().map(|&t| seq.first_steps(steps_seen(seq, t, RES).max(1))).collect();
            let refs: Vec<&Sequence> = windows.iter().collect();
            let stay = stay_logits(&inst, &refs);
            for (j, &t) in ts.iter().enumerate() {
                if steps_seen(seq, t, RES) == 0 {
                    r += 1;
                    continue; // no step before t: the initial state, which no window has
                }
                let (a, b) = (online[r], stay[j]);
                assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{name}: record {} at t = {t}: online {a}, window {b}", seq.record_id);
                r += 1;
            }
        }
        assert_eq!(r, online.len());
    }
}

#[test]
fn ode_rnn_evolves_its_state_from_the_last_step_to_the_label_time() {
    // One observation at hour 0, labels every half hour after it: the window is the same
    // for every label, so only the evolution over the hours since that step moves the
    // prediction; with a time unit of 10^9 hours it does not move.
    let mut seq = Sequence::empty(1, 3);
    seq.push_step(0.0, [(0, 1.5), (2, -0.5)]);
    let times = vec![(2..=20).map(|k| k as f32 * 0.5).collect::<Vec<f32>>()];
    for fused in [true, false] {
        let logits = |time_scale: f64| {
            let inst = Instance::new(&ode_rnn(time_scale, fused), &Dims { channels: 3, tasks: 1 }, 8, &Device::Cpu).unwrap();
            online_logits(&inst, std::slice::from_ref(&seq), &times)
        };
        let (moving, still) = (logits(2.0), logits(1e9));
        let spread = |v: &[f32]| v.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b)) - v.iter().fold(f32::INFINITY, |a, &b| a.min(b));
        assert!(spread(&still) < 1e-5, "fused {fused}: {still:?}");
        assert!(spread(&moving) > 1e-3, "fused {fused}: the state should evolve between 1 h and 10 h: {moving:?}");
        assert!((moving[0] - still[0]).abs() > 1e-5, "fused {fused}: an hour's evolution moves the first prediction");
    }
}

/// `seqs` with every event after `cut` hours changed: values moved, some steps deleted, a
/// step added at 40 h. Steps whose bin ends by `cut` stay as they are.
fn changed_after(seqs: &[Sequence], cut: f32, rng: &mut Rng) -> Vec<Sequence> {
    seqs.iter()
        .map(|s| {
            let mut c = Sequence::empty(s.record_id, 3);
            for t in 0..s.len() {
                let time = s.times[t];
                if time + 1.0 <= cut {
                    c.push_step(time, s.step(t).collect::<Vec<_>>());
                } else if rng.uniform() < 0.7 {
                    c.push_step(time, s.step(t).map(|(ch, v)| (ch, v + 3.0)).collect::<Vec<_>>());
                }
            }
            c.push_step(40.0, [(0, 5.0), (2, -5.0)]);
            c
        })
        .collect()
}

#[test]
fn nothing_after_a_label_time_reaches_its_prediction() {
    let seqs = random_sequences(4, 2);
    let times: Vec<Vec<f32>> = vec![hours(1..=31); seqs.len()];
    let all_times: Vec<f32> = times.iter().flatten().copied().collect();
    let mut rng = Rng::new(9);
    for (name, cfg) in online_models() {
        let inst = Instance::new(&cfg, &Dims { channels: 3, tasks: 1 }, 5, &Device::Cpu).unwrap();
        let before = online_logits(&inst, &seqs, &times);
        for cut in (2..=28).map(|h| h as f32) {
            let after = online_logits(&inst, &changed_after(&seqs, cut, &mut rng), &times);
            let mut moved_later = false;
            for ((&t, a), b) in all_times.iter().zip(&before).zip(&after) {
                if t <= cut {
                    assert!((a - b).abs() <= 1e-6, "{name}: the prediction at t = {t} moved from {a} to {b} after events past {cut} h changed");
                } else {
                    moved_later |= (a - b).abs() > 1e-4;
                }
            }
            assert!(moved_later, "{name}: the changes after {cut} h should move some later prediction (else this tests nothing)");
        }
    }
}

#[test]
fn first_steps_is_the_sequence_built_step_by_step() {
    for seq in random_sequences(3, 6) {
        for n in [1, 2, seq.len() / 2, seq.len(), seq.len() + 3] {
            let mut want = Sequence::empty(seq.record_id, seq.num_channels());
            for t in 0..n.min(seq.len()) {
                want.push_step(seq.times[t], seq.step(t).collect::<Vec<_>>());
            }
            assert_eq!(seq.first_steps(n), want, "record {}, n = {n}", seq.record_id);
        }
    }
}

#[test]
fn an_earlier_label_time_never_sees_more() {
    for seq in random_sequences(3, 3) {
        let mut last = 0;
        for k in 0..=400 {
            let t = k as f32 * 0.1;
            let seen = steps_seen(&seq, t, RES);
            assert!(seen >= last, "record {}: {seen} steps at t = {t}, {last} earlier", seq.record_id);
            // Every seen step's bin ends by t, and the next step's does not.
            assert!(seen == 0 || seq.times[seen - 1] + 1.0 <= t + 1e-4);
            assert!(seen == seq.len() || seq.times[seen] + 1.0 > t);
            last = seen;
        }
    }
}

fn config_error(yaml: &str) -> String {
    format!("{:#}", ExperimentConfig::from_yaml(yaml, "test.yaml", &[]).unwrap_err())
}

#[test]
fn online_problems_refuse_models_that_cannot_predict_online() {
    let with = |problem: &str, model: &str| format!("data:\n  set: a\n  problem: {problem}\nmodel:\n  kind: {model}\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n");
    let latent = config_error(&with("aki_online", "latent_ode"));
    assert!(latent.contains("latent_ode") && latent.contains("backwards") && latent.contains("grud"), "{latent}");
    // A mixing stack predicts online when its neural member does; a residual one does not.
    let stack = |model: &str| format!("data:\n  set: a\n  problem: mortality_online\nmodel:\n  kind: stack\n{model}optimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n");
    ExperimentConfig::from_yaml(&stack("  neural: {kind: grud}\n"), "t.yaml", &[]).unwrap_or_else(|e| panic!("stack: {e:#}"));
    let residual = config_error(&stack("  mode: residual\n  neural: {kind: grud}\n"));
    assert!(residual.contains("data.problem = mortality_online") && residual.contains("residual") && residual.contains("mode: mix"), "{residual}");
    let member = config_error(&stack("  neural: {kind: grud, readout: pooled}\n"));
    assert!(member.contains("neural member") && member.contains("readout: last"), "{member}");
    let pooled = config_error("data:\n  set: a\n  problem: aki_online\nmodel:\n  kind: grud\n  readout: pooled\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n");
    assert!(pooled.contains("readout") && pooled.contains("last"), "{pooled}");
    for kind in ["grud", "gru_mean", "gru_forward", "gru_simple", "ode_rnn", "ode_grud", "ext_ode_grud", "gbdt"] {
        ExperimentConfig::from_yaml(&with("aki_online", kind), "t.yaml", &[]).unwrap_or_else(|e| panic!("{kind}: {e:#}"));
    }
}

/// `odegrud train` of GRU-D on `mortality_online` (synthetic set-a-format records):
/// `predictions.csv` has a row per stay and hour, and the metrics are over all of them;
/// the ODE models' online runs do the same.
#[test]
fn an_online_run_predicts_every_hour_of_every_test_stay() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 60, 4);
    let config = tmp.path().join("online.yaml");
    let yaml = "data:\n  set: x\n  problem: mortality_online\nmodel:\n  kind: grud\n  hidden: 8\noptimizer:\n  lr: 0.01\n\
                training:\n  epochs: 2\n  batch_size: 16\n";
    std::fs::write(&config, yaml).unwrap();
    let out = tmp.path().join("runs");
    let train = |sets: &[String]| {
        let result = Command::new(env!("CARGO_BIN_EXE_odegrud"))
            .args(["train", "--config"])
            .arg(&config)
            .args(sets.iter().flat_map(|s| ["--set", s.as_str()]))
            .arg("--records")
            .arg(&records)
            .arg("--outcomes")
            .arg(&outcomes)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(result.status.success(), "{sets:?}: {}", String::from_utf8_lossy(&result.stderr));
    };
    train(&[]);
    let run = out.join("mortality_online-grud-fold0-seed0");
    let csv = std::fs::read_to_string(run.join("predictions.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("record_id,fold,time,label_in_hospital_death,prob_in_hospital_death"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let stays: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(rows.len(), 48 * stays.len(), "48 hourly rows per test stay");
    for stay in &stays {
        let hours: Vec<f32> = rows.iter().filter(|r| r[0] == *stay).map(|r| r[2].parse().unwrap()).collect();
        assert_eq!(hours, (1..=48).map(|h| h as f32).collect::<Vec<_>>(), "record {stay}");
    }
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["problem"], "mortality_online");
    assert_eq!(summary["test"]["tasks"]["in_hospital_death"]["n"].as_u64(), Some(rows.len() as u64), "{summary}");

    for kind in ["ode_rnn", "ode_grud", "ext_ode_grud"] {
        train(&[format!("model.kind={kind}"), "training.epochs=1".into()]);
        let csv = std::fs::read_to_string(out.join(format!("mortality_online-{kind}-fold0-seed0/predictions.csv"))).unwrap();
        assert_eq!(csv.lines().count() - 1, rows.len(), "{kind}: one row per test stay and hour, as GRU-D's");
    }

    // The report draws the online run's AUROC by hour and a few stays' risk over the hours.
    let html = tmp.path().join("report.html");
    let report = Command::new(env!("CARGO_BIN_EXE_odegrud")).args(["report", "--bootstrap", "20", "--runs"]).arg(&out).arg("--out").arg(&html).output().unwrap();
    assert!(report.status.success(), "{}", String::from_utf8_lossy(&report.stderr));
    let page = std::fs::read_to_string(&html).unwrap();
    for picture in ["mortality_online-auroc-by-hour", "mortality_online-trajectories"] {
        assert!(page.contains(&format!("data-picture=\"{picture}\"")), "no {picture} in the report");
    }
    assert!(page.contains("(survived)") || page.contains("(died)"), "the trajectories name their stays' outcomes");
    // ... with a dot where a stay's new observations arrive (read from the runs' cache).
    let figure = &page[page.find("data-picture=\"mortality_online-trajectories\"").unwrap()..];
    let figure = &figure[..figure.find("</figure>").unwrap()];
    assert!(figure.contains("a dot marks an hour whose prediction reads new observations"), "{figure}");
    assert!(figure.matches("<circle").count() >= 4, "the synthetic stays observe something in their first hours: {figure}");
    let _ = DType::F32;
}
