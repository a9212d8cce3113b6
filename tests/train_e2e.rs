//! The trainer end to end on small synthetic PhysioNet-format data: resume gives
//! the same result as an uninterrupted run, corrupt checkpoints are reported,
//! a non-finite loss stops with a saved checkpoint, and export + predict gives the
//! probabilities that evaluation computes.

use crate::common;

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use candle_core::Device;
use common::write_synthetic_set;
use odegrud::data::{PrepSettings, PreparedData, Sequence};
use odegrud::train::checkpoint::{load_checkpoint, RunDir};
use odegrud::train::config::ExperimentConfig;
use odegrud::train::evaluate::{card_view, evaluate};
use odegrud::train::export::{export_run, load_exported, read_export_record};
use odegrud::train::predictions::Predictions;
use odegrud::train::inference::predict;
use odegrud::train::session::TrainedModel;
use odegrud::train::run::train;
use odegrud::train::run_outcome::RunSummary;
use odegrud::train::epoch_record::EpochRecord;
use odegrud::train::observer::{Interrupted, TrainObserver};
use odegrud::train::run_start::TrainOptions;
use odegrud::util::stack::with_big_stack;

fn config(kind: &str, run_dir: &Path, extra: &[&str]) -> ExperimentConfig {
    let text = format!(
        "data:\n  set: x\n  problem: mortality\nmodel:\n  kind: {kind}\n  hidden: 8\n  dropout: 0.2\n\
         optimizer:\n  lr: 0.01\ntraining:\n  epochs: 4\n  batch_size: 16\n  patience: 10\n  seed: 3\n\
         output:\n  dir: {}\n",
        run_dir.display()
    );
    let ov: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    ExperimentConfig::from_yaml(&text, "test config", &ov).unwrap()
}

fn data(dir: &Path) -> PreparedData {
    let (records, outcomes) = write_synthetic_set(dir, 120, 5);
    PreparedData::prepare(&records, &outcomes, &PrepSettings::default()).unwrap()
}

fn run_train(cfg: &ExperimentConfig, data: &PreparedData, opts: TrainOptions<'static>) -> anyhow::Result<Option<RunSummary>> {
    // The trainers hand their epochs up to the drawer of curves.svg that the program installs
    // (the CLI and the Python module install the plots' one; so does this test).
    odegrud::plots::run_curves::install();
    let (cfg, data) = (cfg.clone(), data.clone());
    with_big_stack(move || train(&cfg, &data, &RunDir::new(cfg.output.dir.join(cfg.run_name())), opts))
}

fn weights_bits(run: &Path) -> Vec<(String, Vec<u32>)> {
    let ckpt = load_checkpoint(&run.join("last"), &Device::Cpu).unwrap();
    let mut w: Vec<_> = ckpt
        .weights
        .into_iter()
        .map(|(k, v)| (k, v.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|x| x.to_bits()).collect()))
        .collect();
    w.sort();
    w
}

#[test]
fn a_resumed_run_ends_exactly_like_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    for kind in ["grud", "ode_grud"] {
        let a = config(kind, &tmp.path().join("a"), &[]);
        let b = config(kind, &tmp.path().join("b"), &[]);
        let full = run_train(&a, &data, TrainOptions::default()).unwrap().unwrap();
        // "Kill" run b after two epochs, then resume it.
        assert!(run_train(&b, &data, TrainOptions { resume: false, stop_after: Some(2), observer: None }).unwrap().is_none());
        let resumed = run_train(&b, &data, TrainOptions { resume: true, stop_after: None, observer: None }).unwrap().unwrap();
        assert_eq!(full.epochs_run, resumed.epochs_run);
        assert_eq!(full.best_epoch, resumed.best_epoch);
        assert_eq!(full.test.mean_auroc, resumed.test.mean_auroc, "{kind}");
        let (ra, rb) = (a.output.dir.join(a.run_name()), b.output.dir.join(b.run_name()));
        assert_eq!(weights_bits(&ra), weights_bits(&rb), "{kind}: final weights differ");
        let lines = |r: &Path| std::fs::read_to_string(r.join("metrics.jsonl")).unwrap().lines().count();
        assert_eq!(lines(&rb), 4, "metrics.jsonl has one line per epoch");
        for f in ["config.yaml", "model.json", "summary.json", "curves.svg", "best/weights.safetensors"] {
            assert!(rb.join(f).exists(), "{f} missing");
        }
        // A different seed gives a different run (the equality above is not vacuous).
        let c = config(kind, &tmp.path().join("c"), &["training.seed=4"]);
        run_train(&c, &data, TrainOptions::default()).unwrap().unwrap();
        assert_ne!(weights_bits(&c.output.dir.join(c.run_name())), weights_bits(&ra));
    }
}

#[test]
fn observation_dropout_and_the_cosine_schedule_change_the_run_and_resume_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let plain = config("grud", &tmp.path().join("plain"), &[]);
    run_train(&plain, &data, TrainOptions::default()).unwrap().unwrap();
    let plain_weights = weights_bits(&plain.output.dir.join(plain.run_name()));
    let saved = std::fs::read_to_string(plain.output.dir.join(plain.run_name()).join("config.yaml")).unwrap();
    assert!(!saved.contains("obs_dropout") && !saved.contains("schedule"), "defaults are not written out:\n{saved}");
    for option in ["training.obs_dropout=0.3", "optimizer.schedule=cosine"] {
        let a = config("grud", &tmp.path().join("a"), &[option]);
        let b = config("grud", &tmp.path().join("b"), &[option]);
        let full = run_train(&a, &data, TrainOptions::default()).unwrap().unwrap();
        assert!(run_train(&b, &data, TrainOptions { resume: false, stop_after: Some(2), observer: None }).unwrap().is_none());
        let resumed = run_train(&b, &data, TrainOptions { resume: true, stop_after: None, observer: None }).unwrap().unwrap();
        let (ra, rb) = (a.output.dir.join(a.run_name()), b.output.dir.join(b.run_name()));
        assert_eq!(full.test.mean_auroc, resumed.test.mean_auroc, "{option}");
        assert_eq!(weights_bits(&ra), weights_bits(&rb), "{option}: a resumed run draws other thinnings or rates");
        assert_ne!(weights_bits(&ra), plain_weights, "{option} changed nothing");
        let key = option.split_once('=').unwrap().0.rsplit('.').next().unwrap();
        assert!(std::fs::read_to_string(ra.join("config.yaml")).unwrap().contains(key), "{option} is saved with the run");
        std::fs::remove_dir_all(&a.output.dir).unwrap();
        std::fs::remove_dir_all(&b.output.dir).unwrap();
    }
}

/// Asks the run to stop once it has seen `stop_at` batches, and records what it was shown.
struct StopAfterBatches {
    stop_at: usize,
    batches: AtomicUsize,
    epochs: Mutex<Vec<usize>>,
}

impl TrainObserver for StopAfterBatches {
    fn batch(&self, done: usize, total: usize, _epoch: usize, loss: f64) {
        assert!(done <= total && loss.is_finite(), "batch {done} of {total}, loss {loss}");
        self.batches.store(done, Ordering::SeqCst);
    }
    fn epoch(&self, record: &EpochRecord, line: &str) {
        assert!(line.contains("val AUROC"), "{line}");
        self.epochs.lock().unwrap().push(record.epoch);
    }
    fn stop_requested(&self) -> bool {
        self.batches.load(Ordering::SeqCst) >= self.stop_at
    }
}

#[test]
fn a_run_stopped_mid_epoch_by_its_observer_resumes_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let a = config("grud", &tmp.path().join("a"), &[]);
    let b = config("grud", &tmp.path().join("b"), &[]);
    let full = run_train(&a, &data, TrainOptions::default()).unwrap().unwrap();
    let per_epoch = (data.folds[0].train.len()).div_ceil(16);
    assert!(per_epoch >= 2, "the stop must fall inside an epoch");
    // One batch into the second epoch: the first epoch is checkpointed, the second dropped.
    let observer: &'static StopAfterBatches =
        Box::leak(Box::new(StopAfterBatches { stop_at: per_epoch + 1, batches: AtomicUsize::new(0), epochs: Mutex::new(Vec::new()) }));
    let err = run_train(&b, &data, TrainOptions { observer: Some(observer), ..TrainOptions::default() }).unwrap_err();
    let stopped = err.downcast_ref::<Interrupted>().unwrap_or_else(|| panic!("not an Interrupted error: {err:#}"));
    assert_eq!(stopped.epochs_done, 1, "{err}");
    assert!(err.to_string().contains("resume"), "{err}");
    assert_eq!(observer.batches.load(Ordering::SeqCst), per_epoch + 1);
    assert_eq!(*observer.epochs.lock().unwrap(), vec![0]);
    let rb = b.output.dir.join(b.run_name());
    assert_eq!(std::fs::read_to_string(rb.join("metrics.jsonl")).unwrap().lines().count(), 1);
    let resumed = run_train(&b, &data, TrainOptions { resume: true, ..TrainOptions::default() }).unwrap().unwrap();
    assert_eq!(full.test.mean_auroc, resumed.test.mean_auroc);
    assert_eq!(weights_bits(&a.output.dir.join(a.run_name())), weights_bits(&rb), "final weights differ");
}

#[test]
fn an_existing_run_needs_resume_and_the_same_config() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config("gru_mean", &tmp.path().join("r"), &["training.epochs=1"]);
    run_train(&cfg, &data, TrainOptions::default()).unwrap();
    let err = run_train(&cfg, &data, TrainOptions::default()).unwrap_err().to_string();
    assert!(err.contains("--resume"), "{err}");
    let other = config("gru_mean", &tmp.path().join("r"), &["training.epochs=1", "optimizer.lr=0.5"]);
    let err = run_train(&other, &data, TrainOptions { resume: true, stop_after: None, observer: None }).unwrap_err().to_string();
    assert!(err.contains("config differs"), "{err}");
}

#[test]
fn a_corrupt_checkpoint_is_reported_as_corrupt() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config("gru_forward", &tmp.path().join("r"), &[]);
    run_train(&cfg, &data, TrainOptions { resume: false, stop_after: Some(1), observer: None }).unwrap();
    let run = cfg.output.dir.join(cfg.run_name());
    let weights = run.join("last/weights.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&weights, &bytes).unwrap();
    let err = format!("{:#}", run_train(&cfg, &data, TrainOptions { resume: true, stop_after: None, observer: None }).unwrap_err());
    assert!(err.contains("corrupt") && err.contains("weights.safetensors"), "{err}");
    std::fs::write(run.join("last/state.json"), "{ not json").unwrap();
    let err = format!("{:#}", run_train(&cfg, &data, TrainOptions { resume: true, stop_after: None, observer: None }).unwrap_err());
    assert!(err.contains("corrupt") && err.contains("state.json"), "{err}");
}

#[test]
fn a_non_finite_loss_stops_with_a_clear_error_and_saved_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    // A huge learning rate without clipping blows the weights up within a few steps.
    let cfg = config("gru_simple", &tmp.path().join("r"), &["optimizer.lr=1e38", "optimizer.grad_clip=null"]);
    let err = format!("{:#}", run_train(&cfg, &data, TrainOptions::default()).unwrap_err());
    assert!(err.contains("loss became NaN") || err.contains("loss became inf"), "{err}");
    assert!(err.contains("optimizer.lr"), "the message suggests the fix: {err}");
    let run = cfg.output.dir.join(cfg.run_name());
    assert!(run.join("nonfinite/weights.safetensors").exists());
}

#[test]
fn export_then_predict_gives_the_probabilities_evaluate_computes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config("ext_ode_grud", &tmp.path().join("r"), &["training.epochs=2"]);
    let summary = run_train(&cfg, &data, TrainOptions::default()).unwrap().unwrap();
    let run = cfg.output.dir.join(cfg.run_name());
    let file = tmp.path().join("model.safetensors");
    export_run(&run, &file).unwrap();
    // The file's card says which code made it and how the run scored.
    let record = read_export_record(&file).unwrap();
    assert_eq!(record.odegrud_version, env!("CARGO_PKG_VERSION"));
    assert!(!record.git_commit.is_empty());
    assert_eq!(record.trained_with, summary.provenance);
    assert!(summary.provenance.is_some());
    assert_eq!(record.run.as_deref(), Some(cfg.run_name().as_str()));
    assert_eq!(record.test_metrics.unwrap().mean_auroc, summary.test.mean_auroc);

    // The evaluation path: the run's best model on its test fold.
    let trained = TrainedModel::from_run(&run, &Device::Cpu).unwrap();
    let test = &data.folds[0].test;
    let view = card_view(&trained.card, &data.channels).unwrap();
    let seqs: Vec<&Sequence> = test.iter().map(|&i| &data.sequences[i]).collect();
    let want = predict(trained.predictor.neural().expect("a neural run").model.as_ref(), &seqs, 1, &view, 7, &Device::Cpu).unwrap();
    let eval = evaluate(&trained, &data, test, "test".into(), 50).unwrap();
    assert_eq!(eval.n, test.len());
    // `evaluate --predictions` writes what was scored; the trainer wrote the same
    // test-fold predictions into the run folder.
    // (Batched differently from `want`, so equal to float rounding.)
    assert_eq!(eval.predictions.probs.len(), want.len());
    for (a, b) in eval.predictions.probs.iter().zip(&want) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }
    let written = Predictions::read(&run.join("predictions.csv")).unwrap();
    assert_eq!(written.record_ids, eval.predictions.record_ids);
    assert_eq!(written.folds, vec![Some(0); test.len()]);
    assert_eq!(written.labels, eval.predictions.labels);
    for (a, b) in written.probs.iter().zip(&want) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }

    // The predict path: the exported file on the raw record files of the test fold.
    let dir = tmp.path().join("test-records");
    std::fs::create_dir_all(&dir).unwrap();
    for s in &seqs {
        let name = format!("{}.txt", s.record_id);
        std::fs::copy(tmp.path().join("set-x").join(&name), dir.join(&name)).unwrap();
    }
    let (names, rows) = odegrud::cli::predict::predict_files(&file, &dir, false).unwrap();
    assert_eq!(names, vec!["in_hospital_death".to_string()], "the label has the data's name");
    assert_eq!(rows.len(), seqs.len());
    for (i, (id, p)) in rows.iter().enumerate() {
        assert_eq!(*id, seqs[i].record_id);
        assert!((p[0] - want[i]).abs() < 1e-6, "record {id}: predict {} vs evaluate {}", p[0], want[i]);
    }
    // The file is self-contained: loading it needs nothing from the run folder.
    std::fs::remove_dir_all(&run).unwrap();
    assert!(load_exported(&file, &Device::Cpu).is_ok());
    // A damaged model file is an error that names it.
    let bad = tmp.path().join("bad.safetensors");
    std::fs::write(&bad, &std::fs::read(&file).unwrap()[..100]).unwrap();
    let err = format!("{:#}", load_exported(&bad, &Device::Cpu).err().unwrap());
    assert!(err.contains("bad.safetensors"), "{err}");
}
