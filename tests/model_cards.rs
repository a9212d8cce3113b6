//! Model cards written before `model:` became one typed config per kind (the fixtures
//! in tests/fixtures/model_cards_pre_typed_config/, made by commit 9e696f8) still load:
//! as a run folder's `model.json`, and as the card of an exported model file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::Device;
use odegrud::models::{EncoderKind, Instance, IntervalMode, ModelConfig};
use odegrud::ode::Method;
use odegrud::train::checkpoint::{read_card, safetensors_bytes, ModelCard};
use odegrud::train::export::{load_exported, CARD_KEY, FORMAT, FORMAT_KEY};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/model_cards_pre_typed_config")
}

fn card(name: &str) -> ModelCard {
    read_card(&fixtures().join(format!("{name}.json"))).unwrap_or_else(|e| panic!("{name}: {e:#}"))
}

/// Every fixture, with the label its run folder had.
const CARDS: [(&str, &str); 13] = [
    ("grud", "grud"),
    ("grud_taped", "grud"),
    ("gru_mean", "gru_mean"),
    ("gru_forward", "gru_forward"),
    ("gru_simple", "gru_simple"),
    ("ode_grud", "ode_grud"),
    ("ode_grud_dopri5", "ode_grud"),
    ("ode_grud_unit", "ode_grud"),
    ("ext_ode_grud", "ext_ode_grud"),
    ("ode_rnn", "ode_rnn"),
    ("latent_ode_rnn", "latent_ode_rnn"),
    ("latent_ode_ode", "latent_ode_ode"),
    ("latent_ode_poisson", "latent_ode_poisson"),
];

#[test]
fn every_old_card_loads_validates_keeps_its_label_and_builds_its_model() {
    let on_disk = std::fs::read_dir(fixtures()).unwrap().filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "json")).count();
    assert_eq!(on_disk, CARDS.len(), "a fixture is not listed here");
    for (name, label) in CARDS {
        let card = card(name);
        card.config.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(card.config.model.label(), label, "{name}");
        assert_eq!(card.config.model.hidden(), 64, "{name}");
        Instance::new(&card.config.model, &card.dims, 0, &Device::Cpu).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn old_cards_keep_their_values_and_take_todays_defaults_for_keys_they_lack() {
    // The old cards left out unset options; they read as today's defaults.
    let ModelConfig::Grud(grud) = card("grud").config.model else { panic!("grud") };
    assert!(grud.fused, "an absent `fused` is the default, true");
    assert_eq!(grud.dropout, 0.3);
    let ModelConfig::Grud(taped) = card("grud_taped").config.model else { panic!("grud_taped") };
    assert!(!taped.fused);
    // The solver's fields one by one: keys added to SolverConfig later take their defaults.
    let ModelConfig::OdeGrud(ode) = card("ode_grud_dopri5").config.model else { panic!("ode_grud_dopri5") };
    let s = &ode.solver;
    assert_eq!((s.method, s.rtol, s.atol, s.max_steps, s.min_step), (Method::Dopri5, Some(1e-3), Some(1e-4), 10_000, 1e-10));
    assert_eq!(ode.interval, IntervalMode::Gap);
    assert!(ode.fused);
    let ModelConfig::OdeGrud(unit) = card("ode_grud_unit").config.model else { panic!("ode_grud_unit") };
    assert_eq!((unit.interval, unit.solver.method, unit.solver.steps), (IntervalMode::Unit, Method::Rk4, 1));
    let ModelConfig::OdeRnn(rnn) = card("ode_rnn").config.model else { panic!("ode_rnn") };
    assert_eq!((rnn.ode_units, rnn.time_scale), (Some(64), 48.0));
    let ModelConfig::LatentOde(lat) = card("latent_ode_poisson").config.model else { panic!("latent_ode_poisson") };
    assert_eq!((lat.encoder, lat.poisson, lat.latent_dim, lat.ce_weight), (EncoderKind::Ode, true, 20, 100.0));
    // The rest of the card is untouched by the model section's new shape.
    let c = card("latent_ode_poisson");
    assert_eq!(c.channels, ["HR", "Temp"]);
    assert_eq!(c.config.training.epochs, 40);
}

#[test]
fn an_exported_model_with_an_old_card_loads() {
    for (name, _) in CARDS {
        let text = std::fs::read_to_string(fixtures().join(format!("{name}.json"))).unwrap();
        let card: ModelCard = serde_json::from_str(&text).unwrap();
        // Weights of the card's model; the card itself goes in exactly as the old code wrote it.
        let weights = Instance::new(&card.config.model, &card.dims, 7, &Device::Cpu).unwrap().snapshot().unwrap();
        let meta = HashMap::from([(CARD_KEY.to_string(), text), (FORMAT_KEY.to_string(), FORMAT.to_string())]);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("model.safetensors");
        std::fs::write(&file, safetensors_bytes(&weights, Some(meta)).unwrap()).unwrap();
        let loaded = load_exported(&file, &Device::Cpu).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(loaded.card, card, "{name}");
        let got = loaded.predictor.weights().unwrap();
        for (key, w) in &weights {
            assert_eq!(got[key].flatten_all().unwrap().to_vec1::<f32>().unwrap(), w.flatten_all().unwrap().to_vec1::<f32>().unwrap(), "{name}: {key}");
        }
    }
}
