//! Experiment configs: every shipped config loads; unknown keys, wrong types and
//! bad combinations are errors that name the file and the key.

use std::path::Path;

use odegrud::models::{GrudConfig, ModelConfig, ModelKind};
use odegrud::train::config::{ExperimentConfig, Problem};

const BASE: &str = "\
data:
  problem: mortality
model:
  kind: grud
optimizer:
  lr: 0.001
training:
  epochs: 3
";

fn load(text: &str, overrides: &[&str]) -> Result<ExperimentConfig, String> {
    let ov: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    ExperimentConfig::from_yaml(text, "test.yaml", &ov).map_err(|e| format!("{e:#}"))
}

#[test]
fn every_shipped_config_loads_and_validates() {
    let mut n = 0;
    for problem in ["mortality", "multitask"] {
        for entry in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(problem)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "yaml") {
                let cfg = ExperimentConfig::load(&path, &[]).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                assert_eq!(cfg.data.problem.name(), problem, "{}", path.display());
                // The file stem is the model label, so run folders never collide.
                assert_eq!(cfg.model.label(), path.file_stem().unwrap().to_str().unwrap());
                n += 1;
            }
        }
    }
    assert!(n >= 20, "only {n} configs found");
}

#[test]
fn defaults_fill_missing_keys() {
    let cfg = load(BASE, &[]).unwrap();
    assert_eq!(cfg.model.kind(), ModelKind::Grud);
    assert_eq!(cfg.model.hidden(), 64);
    assert_eq!(cfg.training.batch_size, 64);
    assert_eq!(cfg.data.resolution_minutes, 60);
    assert_eq!(cfg.optimizer.weight_decay, 0.0);
    assert_eq!(cfg.run_name(), "mortality-grud-fold0-seed0");
}

#[test]
fn unknown_key_names_the_key_and_the_file() {
    let err = load(&BASE.replace("lr: 0.001", "lrr: 0.001"), &[]).unwrap_err();
    assert!(err.contains("test.yaml") && err.contains("lrr"), "{err}");
    let err = load(&format!("{BASE}bogus_section:\n  a: 1\n"), &[]).unwrap_err();
    assert!(err.contains("bogus_section"), "{err}");
}

#[test]
fn wrong_type_is_an_error() {
    let err = load(&BASE.replace("epochs: 3", "epochs: three"), &[]).unwrap_err();
    assert!(err.contains("test.yaml"), "{err}");
    let err = load(&BASE.replace("kind: grud", "kind: transformer"), &[]).unwrap_err();
    assert!(err.contains("transformer"), "{err}");
}

#[test]
fn set_overrides_values_and_rejects_unknown_keys() {
    let cfg = load(BASE, &["optimizer.lr=5e-4", "training.fold=3", "model.hidden=16"]).unwrap();
    assert_eq!(cfg.optimizer.lr, 5e-4);
    assert_eq!(cfg.training.fold, 3);
    assert_eq!(cfg.model.hidden(), 16);
    let err = load(BASE, &["optimizer.lrr=1"]).unwrap_err();
    assert!(err.contains("lrr") && err.contains("optimizer"), "{err}");
    let err = load(BASE, &["nosection.key=1"]).unwrap_err();
    assert!(err.contains("nosection"), "{err}");
    let err = load(BASE, &["training.epochs=many"]).unwrap_err();
    assert!(err.contains("training.epochs"), "{err}");
    let err = load(BASE, &["optimizer.lr"]).unwrap_err();
    assert!(err.contains("section.key=value"), "{err}");
}

#[test]
fn multitask_with_icutype_as_input_is_refused() {
    let text = BASE.replace("problem: mortality", "problem: multitask");
    let err = load(&text, &[]).unwrap_err();
    assert!(err.contains("ICUType"), "{err}");
    let ok = load(&text, &["data.exclude_channels=[ICUType]"]).unwrap();
    assert_eq!(ok.data.problem, Problem::Multitask);
}

#[test]
fn model_keys_are_checked_against_the_kind() {
    let err = load(BASE, &["model.solver={method: rk4}"]).unwrap_err();
    assert!(err.contains("model.solver") && err.contains("grud"), "{err}");
    let ode = BASE.replace("kind: grud", "kind: ode_grud\n  solver: {method: dopri5}");
    let err = load(&ode, &[]).unwrap_err();
    assert!(err.contains("rtol"), "{err}");
    let ode = BASE.replace("kind: grud", "kind: ode_grud\n  solver: {method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}\n  interval: unit");
    assert!(load(&ode, &[]).is_ok());
    let err = load(BASE, &["model.dropout=1.5"]).unwrap_err();
    assert!(err.contains("model.dropout"), "{err}");
    let err = load(BASE, &["data.resolution_minutes=90"]).unwrap_err();
    assert!(err.contains("resolution_minutes"), "{err}");
    // `fused` is GRU-D's alone.
    assert_eq!(load(BASE, &["model.fused=false"]).unwrap().model, ModelConfig::Grud(GrudConfig { fused: false, ..Default::default() }));
    let gru_mean = BASE.replace("kind: grud", "kind: gru_mean
  fused: true");
    let err = load(&gru_mean, &[]).unwrap_err();
    assert!(err.contains("model.fused") && err.contains("gru_mean"), "{err}");
}

#[test]
fn resolved_config_round_trips_through_yaml() {
    let cfg = load(BASE, &["optimizer.grad_clip=null", "model.dropout=0.1"]).unwrap();
    let yaml = cfg.to_yaml().unwrap();
    let back = load(&yaml, &[]).unwrap();
    assert_eq!(back, cfg);
    assert_eq!(back.optimizer.grad_clip, None);
}

