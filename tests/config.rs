//! Experiment configs: every shipped config loads; unknown keys, wrong types and
//! bad combinations are errors that name the file and the key.

use std::path::Path;

use odegrud::models::{
    EncoderKind, ExtOdeGrudConfig, GrudConfig, ImputedGruConfig, IntervalMode, LatentOdeConfig, ModelConfig, ModelKind,
    OdeGrudConfig, OdeRnnConfig,
};
use odegrud::ode::{Method, SolverConfig};
use odegrud::util::serde_fields::field_names;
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
    for problem in ["mortality", "multitask", "mortality_online", "aki_online"] {
        for entry in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(problem)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "yaml") {
                let cfg = ExperimentConfig::load(&path, &[]).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                assert_eq!(cfg.data.problem.name(), problem, "{}", path.display());
                // The file stem is the model label, so run folders never collide; a variant row
                // (`<label>_tuned`, `<label>_pooled`, issue 24) keeps its runs in an output folder of its own.
                let stem = path.file_stem().unwrap().to_str().unwrap();
                if let Some(variant) = ["tuned", "pooled"].into_iter().find(|v| stem.ends_with(&format!("_{v}"))) {
                    assert_eq!(format!("{}_{variant}", cfg.model.label()), stem);
                    let own = Path::new("checkpoints").join(variant);
                    assert_eq!(cfg.output.dir, own, "{}: its default run folders would be the plain row's", path.display());
                } else {
                    assert_eq!(cfg.model.label(), stem);
                }
                n += 1;
            }
        }
    }
    assert!(n >= 28, "only {n} configs found");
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
    assert_eq!(load(BASE, &["model.fused=false"]).unwrap().model, ModelConfig::Grud(GrudConfig { fused: false, ..Default::default() }));
    // `interval` is ODE-GRU-D's alone.
    let gru_mean = BASE.replace("kind: grud", "kind: gru_mean
  interval: gap");
    let err = load(&gru_mean, &[]).unwrap_err();
    assert!(err.contains("model.interval") && err.contains("gru_mean"), "{err}");
}

#[test]
fn resolved_config_round_trips_through_yaml() {
    let cfg = load(BASE, &["optimizer.grad_clip=null", "model.dropout=0.1"]).unwrap();
    let yaml = cfg.to_yaml().unwrap();
    let back = load(&yaml, &[]).unwrap();
    assert_eq!(back, cfg);
    assert_eq!(back.optimizer.grad_clip, None);
}


/// BASE with `model:` replaced by `kind` and the YAML lines `extra` (two-space indented).
fn with_model(kind: &str, extra: &[&str]) -> String {
    let mut model = format!("model:\n  kind: {kind}\n");
    for line in extra {
        model.push_str(&format!("  {line}\n"));
    }
    BASE.replace("model:\n  kind: grud\n", &model)
}

/// The resolved `model:` section writes every key of the kind's struct (defaults
/// included) and every key of the solver, so a run folder says exactly what ran.
fn assert_resolved_shows_every_key<T: for<'de> serde::Deserialize<'de>>(cfg: &ExperimentConfig) {
    let value = serde_json::to_value(&cfg.model).unwrap();
    let keys: Vec<&str> = value.as_object().unwrap().keys().map(String::as_str).collect();
    let mut want: Vec<&str> = field_names::<T>().to_vec();
    want.push("kind");
    let (mut got, mut want) = (keys.clone(), want);
    got.sort();
    want.sort();
    assert_eq!(got, want, "resolved model section of kind {}", cfg.model.label());
    if let Some(solver) = value.get("solver") {
        let mut got: Vec<&str> = solver.as_object().unwrap().keys().map(String::as_str).collect();
        let mut want = field_names::<SolverConfig>().to_vec();
        got.sort();
        want.sort();
        assert_eq!(got, want, "resolved solver");
    }
    // And the YAML written with the run reads back to the same config.
    assert_eq!(&load(&cfg.to_yaml().unwrap(), &[]).unwrap(), cfg);
}

/// A key of another kind is refused, naming the key, its line, the kind and the fix.
fn assert_refused(kind: &str, line: &str, key: &str) {
    let err = load(&with_model(kind, &["hidden: 8", line]), &[]).unwrap_err();
    let want = format!("model.{key} (line 6) is not used by kind {kind}; remove it");
    assert!(err.contains("test.yaml") && err.contains(&want), "{err}");
}

#[test]
fn grud_config_defaults_and_keys() {
    let cfg = load(&with_model("grud", &[]), &[]).unwrap();
    assert_eq!(cfg.model, ModelConfig::Grud(GrudConfig { hidden: 64, dropout: 0.3, fused: true, ..Default::default() }));
    // `readout` is written out only when it is not `last`, so configs saved before it read back as written.
    let pooled = load(&with_model("grud", &["readout: pooled"]), &[]).unwrap();
    assert_resolved_shows_every_key::<GrudConfig>(&pooled);
    assert_refused("grud", "solver: {method: rk4}", "solver");
    assert_refused("grud", "interval: gap", "interval");
}

#[test]
fn imputation_baseline_configs_defaults_and_keys() {
    for kind in ["gru_mean", "gru_forward", "gru_simple"] {
        let cfg = load(&with_model(kind, &["hidden: 16"]), &[]).unwrap();
        assert_eq!(cfg.model.kind().name(), kind);
        assert_eq!(cfg.model.label(), kind);
        let want = ImputedGruConfig { hidden: 16, dropout: 0.3, fused: true };
        let got = match &cfg.model {
            ModelConfig::GruMean(c) | ModelConfig::GruForward(c) | ModelConfig::GruSimple(c) => c,
            other => panic!("{kind} parsed as {other:?}"),
        };
        assert_eq!(got, &want);
        assert_resolved_shows_every_key::<ImputedGruConfig>(&cfg);
        assert_refused(kind, "time_scale: 2.0", "time_scale");
    }
}

#[test]
fn ode_grud_config_defaults_and_keys() {
    let cfg = load(&with_model("ode_grud", &[]), &[]).unwrap();
    let want = OdeGrudConfig {
        hidden: 64,
        dropout: 0.3,
        solver: SolverConfig::bounded(Method::Rk4, 1.0),
        interval: IntervalMode::Gap,
        time_scale: 1.0,
        fused: true,
    };
    assert_eq!(cfg.model, ModelConfig::OdeGrud(want));
    assert_resolved_shows_every_key::<OdeGrudConfig>(&cfg);
    assert_refused("ode_grud", "latent_dim: 4", "latent_dim");
    assert_refused("ode_grud", "ode_units: 4", "ode_units");
    let err = load(&with_model("ode_grud", &["time_scale: -1.0"]), &[]).unwrap_err();
    assert!(err.contains("model.time_scale = -1 must be positive"), "{err}");
    let err = load(&with_model("ode_grud", &["interval: sometimes"]), &[]).unwrap_err();
    assert!(err.contains("model.interval (line 5)") && err.contains("sometimes"), "{err}");
}

#[test]
fn ext_ode_grud_config_defaults_and_keys() {
    let cfg = load(&with_model("ext_ode_grud", &["interval: unit", "fused: false"]), &[]).unwrap();
    let want = ExtOdeGrudConfig {
        hidden: 64,
        dropout: 0.3,
        solver: SolverConfig::bounded(Method::Rk4, 1.0),
        interval: IntervalMode::Unit,
        time_scale: 1.0,
        fused: false,
    };
    assert_eq!(cfg.model, ModelConfig::ExtOdeGrud(want));
    assert_resolved_shows_every_key::<ExtOdeGrudConfig>(&cfg);
    assert_refused("ext_ode_grud", "encoder: rnn", "encoder");
    let err = load(&with_model("ext_ode_grud", &["solver: {method: rk4, stepz: 2}"]), &[]).unwrap_err();
    assert!(err.contains("model.solver.stepz (line 5)") && err.contains("unknown field"), "{err}");
}

#[test]
fn ode_rnn_config_defaults_and_keys() {
    let cfg = load(&with_model("ode_rnn", &[]), &[]).unwrap();
    let want = OdeRnnConfig {
        hidden: 64,
        dropout: 0.3,
        solver: SolverConfig::bounded(Method::Rk4, 1.0),
        time_scale: 48.0,
        ode_units: None,
        fused: true,
    };
    assert_eq!(cfg.model, ModelConfig::OdeRnn(want));
    assert_resolved_shows_every_key::<OdeRnnConfig>(&cfg);
    // `null` (the hidden size) is written out, not left implicit.
    assert!(cfg.to_yaml().unwrap().contains("ode_units: null"));
    assert_refused("ode_rnn", "interval: gap", "interval");
    let err = load(&with_model("ode_rnn", &["ode_units: 0"]), &[]).unwrap_err();
    assert!(err.contains("model.ode_units must be at least 1"), "{err}");
}

#[test]
fn latent_ode_config_defaults_variants_and_keys() {
    let cfg = load(&with_model("latent_ode", &[]), &[]).unwrap();
    let want = LatentOdeConfig {
        hidden: 64,
        dropout: 0.0,
        solver: SolverConfig::bounded(Method::Rk4, 1.0),
        time_scale: 48.0,
        ode_units: None,
        latent_dim: 20,
        encoder: EncoderKind::Rnn,
        poisson: false,
        obs_std: 0.5,
        ce_weight: 100.0,
        kl_warmup_epochs: 10,
        fused: true,
    };
    assert_eq!(cfg.model, ModelConfig::LatentOde(want));
    assert_resolved_shows_every_key::<LatentOdeConfig>(&cfg);
    assert_eq!(cfg.run_name(), "mortality-latent_ode_rnn-fold0-seed0");
    for (extra, label) in [
        (&["encoder: rnn"][..], "latent_ode_rnn"),
        (&["encoder: ode"][..], "latent_ode_ode"),
        (&["encoder: ode", "poisson: true"][..], "latent_ode_poisson"),
    ] {
        assert_eq!(load(&with_model("latent_ode", extra), &[]).unwrap().model.label(), label);
    }
    assert_refused("latent_ode", "interval: gap", "interval");
    // It has no dropout layer: a non-zero dropout would be silently ignored, so it is refused.
    let err = load(&with_model("latent_ode", &["dropout: 0.3"]), &[]).unwrap_err();
    assert!(err.contains("model.dropout = 0.3") && err.contains("latent_ode"), "{err}");
    let err = load(&with_model("latent_ode", &["obs_std: 0.0"]), &[]).unwrap_err();
    assert!(err.contains("model.obs_std = 0 must be positive"), "{err}");
}

#[test]
fn model_kind_must_be_given() {
    let err = load(&BASE.replace("  kind: grud\n", "  hidden: 8\n"), &[]).unwrap_err();
    assert!(err.contains("test.yaml") && err.contains("model.kind is missing") && err.contains("latent_ode"), "{err}");
}

#[test]
fn every_kind_round_trips_and_its_tag_is_its_name() {
    for kind in ModelKind::ALL {
        let cfg = ModelConfig::plain(kind, 8);
        assert_eq!(cfg.kind(), kind);
        let json = serde_json::to_value(&cfg).unwrap();
        assert_eq!(json["kind"], kind.name(), "{kind:?}");
        assert_eq!(serde_json::from_value::<ModelConfig>(json).unwrap(), cfg);
        // The trees have no hidden size; the stack's is its neural member's (GRU-D's).
        assert_eq!(cfg.hidden(), if kind == ModelKind::Gbdt { 0 } else { 8 }, "{kind:?}");
        assert_eq!(cfg.solver().is_some(), kind.name().contains("ode"), "{kind:?}");
        cfg.validate().unwrap();
    }
}
