//! The tree model against damaged model text and out-of-range parameters (issue 38):
//! model text that would crash LightGBM's parser is refused before it reaches the
//! library (NUL, truncation, garbage, an empty text, a tree that loops), every integer
//! parameter is range-checked when the config is read, and a booster that predicts one
//! value for every training record is an error, not an AUROC of 0.5.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use odegrud::models::gbdt::gbdt::booster_key;
use odegrud::models::gbdt::{Gbdt, GbdtConfig, SummaryFeatures, Table};
use odegrud::train::config::ExperimentConfig;

/// One channel's summary features (11 columns) for `n` records; the label follows column 1.
fn table_data(n: usize, seed: u64) -> (SummaryFeatures, Vec<f32>, Vec<f32>) {
    let features = SummaryFeatures::new(vec!["A".into()], vec![false]);
    let f = features.width();
    let mut rng = odegrud::util::rng::Rng::derive(seed, "gbdt-bad-input");
    let x: Vec<f32> = (0..n * f).map(|_| rng.normal() as f32).collect();
    let y: Vec<f32> = (0..n).map(|i| (x[i * f + 1] + 0.5 * rng.normal() as f32 > 0.0) as u8 as f32).collect();
    (features, x, y)
}

fn small_config() -> GbdtConfig {
    GbdtConfig { num_iterations: 20, early_stopping_rounds: 5, min_data_in_leaf: 5, ..GbdtConfig::default() }
}

fn train(cfg: &GbdtConfig) -> anyhow::Result<Gbdt> {
    let (features, x, y) = table_data(300, 1);
    let (_, vx, vy) = table_data(100, 2);
    Gbdt::train(cfg, features, &Table { x: &x, labels: &y, tasks: 1 }, &Table { x: &vx, labels: &vy, tasks: 1 }, 7, 1)
}

/// The weights of a trained model with task 0's model text replaced by `text`.
fn with_text(weights: &HashMap<String, Tensor>, text: &[u8]) -> HashMap<String, Tensor> {
    let mut w = weights.clone();
    w.insert(booster_key(0), Tensor::from_vec(text.to_vec(), text.len(), &Device::Cpu).unwrap());
    w
}

fn load_error(weights: &HashMap<String, Tensor>, text: &[u8]) -> String {
    match Gbdt::from_weights(&with_text(weights, text), &["A".to_string()], 1) {
        Ok(_) => panic!("damaged model text loaded: {:?}", String::from_utf8_lossy(&text[..text.len().min(80)])),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn damaged_model_text_is_refused_before_it_reaches_lightgbm() {
    let weights = train(&small_config()).unwrap().to_weights().unwrap();
    let text: Vec<u8> = weights[&booster_key(0)].to_vec1().unwrap();
    let s = String::from_utf8(text.clone()).unwrap();
    Gbdt::from_weights(&with_text(&weights, &text), &["A".to_string()], 1).expect("the model's own text loads");
    // A NUL byte: lightgbm3 unwrapped its C string and panicked.
    let mut nul = text.clone();
    nul[text.len() / 2] = 0;
    let e = load_error(&weights, &nul);
    assert!(e.contains("`booster.0` is not a usable LightGBM model") && e.contains("NUL byte"), "{e}");
    assert!(load_error(&weights, b"").contains("the model text is empty"));
    let e = load_error(&weights, b"garbage without a single key or line end");
    assert!(e.contains("does not begin with LightGBM's `tree` line"), "{e}");
    for cut in [10, s.find("\nTree=0").unwrap() + 8, s.find("end of trees").unwrap() + 3] {
        let e = load_error(&weights, &text[..cut]);
        assert!(e.contains("truncated") || e.contains("tree 0"), "cut at {cut}: {e}");
    }
    // A tree line without `=`: LightGBM's parser would scan past the end of the text.
    let e = load_error(&weights, s.replacen("num_leaves=", "num_leaves ", 1).as_bytes());
    assert!(e.contains("tree 0") && e.contains("not `key=value`"), "{e}");
    // Without `tree_sizes` (LightGBM then reads the trees in turn), tree 0's first value
    // of `key` replaced by `value`.
    let unsized_text: String = s.lines().filter(|l| !l.starts_with("tree_sizes=")).map(|l| format!("{l}\n")).collect();
    Gbdt::from_weights(&with_text(&weights, unsized_text.as_bytes()), &["A".to_string()], 1).expect("loads without tree_sizes");
    let first_value_set = |key: &str, value: &str| {
        let line = unsized_text.lines().find(|l| l.starts_with(key)).unwrap();
        let rest = line[key.len()..].split_once(' ').map(|(_, r)| format!(" {r}")).unwrap_or_default();
        unsized_text.replacen(line, &format!("{key}{value}{rest}"), 1)
    };
    // A child pointing back up the tree: prediction would loop forever.
    let e = load_error(&weights, first_value_set("left_child=", "0").as_bytes());
    assert!(e.contains("node 0's `left_child` is 0, outside the tree or above the node"), "{e}");
    // A split on a feature the model does not have.
    let e = load_error(&weights, first_value_set("split_feature=", "99").as_bytes());
    assert!(e.contains("splits on feature 99"), "{e}");
    // A size in `tree_sizes` that points past a tree.
    let sizes = s.lines().find(|l| l.starts_with("tree_sizes=")).unwrap();
    let e = load_error(&weights, s.replacen(sizes, &format!("{sizes}0"), 1).as_bytes());
    assert!(e.contains("`tree_sizes` gives"), "{e}");
    // Every single-byte change to printable garbage is an error or loads, never a crash.
    let mut rng = odegrud::util::rng::Rng::derive(3, "gbdt-text-mutations");
    for _ in 0..300 {
        let mut m = text.clone();
        let at = (rng.uniform() * m.len() as f64) as usize % m.len();
        m[at] = b" =\n.-0123456789abcxyzTE"[(rng.uniform() * 23.0) as usize % 23];
        let _ = Gbdt::from_weights(&with_text(&weights, &m), &["A".to_string()], 1).and_then(|g| g.predict_features(&vec![0.0; 11]));
    }
}

fn gbdt_config_error(model: &str) -> String {
    let text = format!("data:\n  set: a\n  problem: mortality\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\nmodel:\n  kind: gbdt\n{model}");
    match ExperimentConfig::from_yaml(&text, "t.yaml", &[]) {
        Ok(_) => panic!("accepted: {model}"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn tree_parameters_beyond_their_ranges_are_refused_when_the_config_is_read() {
    for (key, value, range) in [
        ("num_leaves", "4294967311", "2 to 131072"),
        ("num_leaves", "2147483648", "2 to 131072"),
        ("max_depth", "4294967300", "1 to 2147483647"),
        ("min_data_in_leaf", "4294967296", "0 to 2147483647"),
        ("bagging_freq", "2147483648", "0 to 2147483647"),
        ("num_iterations", "10000000000", "1 to 1000000"),
        ("early_stopping_rounds", "0", "1 to 1000000"),
    ] {
        let e = gbdt_config_error(&format!("  {key}: {value}\n"));
        assert!(e.contains(&format!("model.{key} = {value} is outside its range: it must be {range}")), "{key}: {e}");
    }
    let e = gbdt_config_error("  lambda_l2: .inf\n");
    assert!(e.contains("lambda_l2") && e.contains("finite"), "{e}");
    let e = gbdt_config_error("  learning_rate: 0\n");
    assert!(e.contains("model.learning_rate = 0 must be in (0, 1]"), "{e}");
}

#[test]
fn a_booster_that_predicts_one_value_for_every_record_is_an_error() {
    let e = format!("{:#}", train(&GbdtConfig { lambda_l2: 1e300, ..small_config() }).err().expect("a constant model trained"));
    assert!(e.contains("same probability") && e.contains("constant model") && e.contains("lambda_l2 (now 1e300)"), "{e}");
    train(&GbdtConfig { lambda_l2: 1.0, ..small_config() }).expect("an ordinary penalty trains");
}
