//! The search space of `odegrud tune`: a YAML map from config keys (as `--set` writes
//! them, `optimizer.lr`) to a distribution, checked against the base config before any
//! training, and sampled per trial from the search seed alone.
//!
//! ```yaml
//! optimizer.lr: {log_uniform: [1.0e-4, 3.0e-3]}
//! model.hidden: {choice: [32, 64, 128]}
//! model.dropout: {uniform: [0.0, 0.5]}
//! training.batch_size: {int: [32, 128]}   # both ends included
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::Value;

use crate::train::config::ExperimentConfig;
use crate::util::rng::Rng;

/// How one key's values are drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// One of the listed values, each equally likely.
    Choice(Vec<Value>),
    /// Uniform in [lo, hi].
    Uniform { lo: f64, hi: f64 },
    /// log(value) uniform in [log lo, log hi] (learning rates, regularisation).
    LogUniform { lo: f64, hi: f64 },
    /// An integer in lo..=hi, each equally likely.
    Int { lo: i64, hi: i64 },
}

/// The distribution names a space file may use, for error messages.
const NAMES: &str = "choice: [values], uniform: [lo, hi], log_uniform: [lo, hi], int: [lo, hi]";

/// Config keys a search must not vary, and why (what to do instead).
const RESERVED: [(&str, &str); 5] = [
    ("data.", "the prepared data is read once for the whole search; run one search per data setting"),
    ("output.", "tune places every run folder under --out"),
    ("training.fold", "tune trains every trial on --folds"),
    ("training.seed", "every trial trains with the base config's training.seed (set it with --set)"),
    ("model.kind", "a search tunes one kind; give each kind its own search with the same budget"),
];

/// The keys of a search and their distributions, in key order.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpace {
    pub keys: BTreeMap<String, Distribution>,
    /// The file it was read from, for messages.
    pub origin: String,
}

impl SearchSpace {
    /// Reads a space file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read search space {}", path.display()))?;
        Self::from_yaml(&text, &path.display().to_string())
    }

    /// Parses a space from YAML text; `origin` names it in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self> {
        let root: Value = crate::util::yaml::from_str(text, "search space", origin)?;
        let Value::Object(map) = root else {
            bail!("search space {origin}: expected a map of config keys to distributions, e.g. `optimizer.lr: {{log_uniform: [1.0e-4, 1.0e-2]}}`");
        };
        if map.is_empty() {
            bail!("search space {origin} names no key: add at least one, e.g. `optimizer.lr: {{log_uniform: [1.0e-4, 1.0e-2]}}`");
        }
        let mut keys = BTreeMap::new();
        for (key, spec) in map {
            let dist = parse_distribution(&spec).map_err(|e| anyhow::anyhow!("search space {origin}: key `{key}`: {e}"))?;
            keys.insert(key, dist);
        }
        Ok(Self { keys, origin: origin.into() })
    }

    /// Refuses a key the base config does not have or a search must not vary; the
    /// error names the key and, for an unknown one, the keys of its section.
    pub fn check_against(&self, base: &ExperimentConfig, base_origin: &str) -> Result<()> {
        let tree = serde_json::to_value(base)?;
        for key in self.keys.keys() {
            if let Some((_, why)) = RESERVED.iter().find(|(p, _)| key == p || (p.ends_with('.') && key.starts_with(p))) {
                bail!("search space {}: key `{key}` cannot be tuned: {why}", self.origin);
            }
            check_key(&tree, key).map_err(|e| {
                anyhow::anyhow!("search space {}: key `{key}` is not a key of the config {base_origin} (model kind {}): {e}", self.origin, base.model.kind().name())
            })?;
        }
        Ok(())
    }

    /// Trial `trial`'s values, key by key. Each key has its own stream derived from
    /// (seed, trial, key), so trial K is the same whether it runs alone (`--trial K`)
    /// or in a whole search, and adding a key leaves the other keys' values as they were.
    pub fn sample(&self, seed: u64, trial: usize) -> BTreeMap<String, Value> {
        self.keys
            .iter()
            .map(|(key, dist)| {
                let mut rng = Rng::derive(seed, &format!("tune-trial-{trial}-{key}"));
                (key.clone(), draw(dist, &mut rng))
            })
            .collect()
    }

    /// The space as JSON (recorded in the search's `tune.json`, so a rerun with another
    /// space is recognised).
    pub fn to_json(&self) -> Value {
        let map = self.keys.iter().map(|(k, d)| (k.clone(), distribution_json(d))).collect();
        Value::Object(map)
    }
}

/// `--set` overrides (`key=value`, the value as JSON, which is YAML) for sampled values.
pub fn override_strings(values: &BTreeMap<String, Value>) -> Vec<String> {
    values.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

/// One key's `{name: args}` map.
fn parse_distribution(spec: &Value) -> std::result::Result<Distribution, String> {
    let Some((name, args)) = spec.as_object().filter(|m| m.len() == 1).and_then(|m| m.iter().next()) else {
        return Err(format!("expected one distribution, one of {NAMES}; found {spec}"));
    };
    match name.as_str() {
        "choice" => match args.as_array() {
            Some(values) if !values.is_empty() => Ok(Distribution::Choice(values.clone())),
            _ => Err(format!("choice needs a non-empty list of values, found {args}")),
        },
        "uniform" => {
            let (lo, hi) = float_bounds(name, args)?;
            Ok(Distribution::Uniform { lo, hi })
        }
        "log_uniform" => {
            let (lo, hi) = float_bounds(name, args)?;
            if lo <= 0.0 {
                return Err(format!("log_uniform needs 0 < lo, found lo = {lo}: use uniform for a range that includes 0"));
            }
            Ok(Distribution::LogUniform { lo, hi })
        }
        "int" => {
            let pair = args.as_array().filter(|a| a.len() == 2).map(|a| (a[0].as_i64(), a[1].as_i64()));
            match pair {
                Some((Some(lo), Some(hi))) if lo <= hi => Ok(Distribution::Int { lo, hi }),
                _ => Err(format!("int needs [lo, hi], two integers with lo <= hi, found {args}")),
            }
        }
        other => Err(format!("unknown distribution `{other}`: use one of {NAMES}")),
    }
}

/// `[lo, hi]` as two finite numbers with lo < hi.
fn float_bounds(name: &str, args: &Value) -> std::result::Result<(f64, f64), String> {
    let pair = args.as_array().filter(|a| a.len() == 2).map(|a| (a[0].as_f64(), a[1].as_f64()));
    match pair {
        Some((Some(lo), Some(hi))) if lo.is_finite() && hi.is_finite() && lo < hi => Ok((lo, hi)),
        _ => Err(format!("{name} needs [lo, hi], two numbers with lo < hi, found {args}")),
    }
}

/// Walks a dotted key down the serialised config (which writes every option out,
/// defaults included); the error lists the keys where the walk stopped.
fn check_key(tree: &Value, key: &str) -> std::result::Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 {
        return Err("write section.key, as --set does (e.g. optimizer.lr)".into());
    }
    let mut node = tree;
    for (i, part) in parts.iter().enumerate() {
        let Some(obj) = node.as_object() else {
            return Err(format!("`{}` is a value, not a section", parts[..i].join(".")));
        };
        let Some(next) = obj.get(*part) else {
            let section = if i == 0 { "the config".to_string() } else { format!("`{}`", parts[..i].join(".")) };
            let names: Vec<&str> = obj.keys().map(String::as_str).collect();
            return Err(format!("{section} has no key `{part}`; its keys: {}", names.join(", ")));
        };
        node = next;
    }
    if node.is_object() {
        return Err("it is a section: name one of its keys".into());
    }
    Ok(())
}

/// One value of `dist`. Floats keep 4 significant digits (readable in the trials file
/// and the tuned config; finer steps are below what a search of tens of trials resolves)
/// and stay within the bounds.
fn draw(dist: &Distribution, rng: &mut Rng) -> Value {
    match dist {
        Distribution::Choice(values) => values[rng.below(values.len())].clone(),
        Distribution::Uniform { lo, hi } => float_value(lo + rng.uniform() * (hi - lo), *lo, *hi),
        Distribution::LogUniform { lo, hi } => float_value((lo.ln() + rng.uniform() * (hi.ln() - lo.ln())).exp(), *lo, *hi),
        Distribution::Int { lo, hi } => {
            let span = (hi - lo) as u64 + 1;
            Value::from(lo + (rng.next_u64() % span) as i64)
        }
    }
}

fn float_value(x: f64, lo: f64, hi: f64) -> Value {
    let rounded: f64 = format!("{x:.3e}").parse().unwrap_or(x);
    Value::from(rounded.clamp(lo, hi))
}

fn distribution_json(d: &Distribution) -> Value {
    match d {
        Distribution::Choice(v) => serde_json::json!({ "choice": v }),
        Distribution::Uniform { lo, hi } => serde_json::json!({ "uniform": [lo, hi] }),
        Distribution::LogUniform { lo, hi } => serde_json::json!({ "log_uniform": [lo, hi] }),
        Distribution::Int { lo, hi } => serde_json::json!({ "int": [lo, hi] }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "data:\n  set: a\n  problem: mortality\nmodel:\n  kind: grud\noptimizer:\n  lr: 0.001\ntraining:\n  epochs: 1\n";

    fn space(text: &str) -> SearchSpace {
        SearchSpace::from_yaml(text, "space.yaml").unwrap()
    }

    fn base() -> ExperimentConfig {
        ExperimentConfig::from_yaml(BASE, "base.yaml", &[]).unwrap()
    }

    const ALL_KINDS: &str = "optimizer.lr: {log_uniform: [1.0e-4, 1.0e-2]}\nmodel.hidden: {choice: [16, 32, 64]}\n\
                             model.dropout: {uniform: [0.1, 0.5]}\ntraining.batch_size: {int: [16, 20]}\n";

    #[test]
    fn sampling_is_deterministic_per_seed_and_trial() {
        let s = space(ALL_KINDS);
        assert_eq!(s.sample(7, 3), s.sample(7, 3));
        assert_ne!(s.sample(7, 3), s.sample(7, 4), "trials differ");
        assert_ne!(s.sample(7, 3), s.sample(8, 3), "seeds differ");
        // A key's stream does not depend on the other keys.
        let alone = space("optimizer.lr: {log_uniform: [1.0e-4, 1.0e-2]}\n");
        assert_eq!(alone.sample(7, 3)["optimizer.lr"], s.sample(7, 3)["optimizer.lr"]);
    }

    #[test]
    fn samples_stay_in_bounds_and_cover_them() {
        let s = space(ALL_KINDS);
        let mut hidden = std::collections::BTreeSet::new();
        let mut batch = std::collections::BTreeSet::new();
        let (mut lr_lo, mut lr_hi) = (f64::MAX, 0.0f64);
        for t in 0..400 {
            let v = s.sample(1, t);
            let lr = v["optimizer.lr"].as_f64().unwrap();
            assert!((1e-4..=1e-2).contains(&lr), "lr {lr}");
            lr_lo = lr_lo.min(lr);
            lr_hi = lr_hi.max(lr);
            let dropout = v["model.dropout"].as_f64().unwrap();
            assert!((0.1..=0.5).contains(&dropout), "dropout {dropout}");
            hidden.insert(v["model.hidden"].as_i64().unwrap());
            batch.insert(v["training.batch_size"].as_i64().unwrap());
        }
        assert_eq!(hidden.into_iter().collect::<Vec<_>>(), vec![16, 32, 64]);
        assert_eq!(batch.into_iter().collect::<Vec<_>>(), vec![16, 17, 18, 19, 20], "int ends included");
        // Log-uniform: about as many draws in each decade.
        assert!(lr_lo < 1.2e-4 && lr_hi > 8e-3, "{lr_lo} {lr_hi}");
    }

    #[test]
    fn sampled_overrides_load_into_the_config() {
        let s = space(ALL_KINDS);
        let ovs = override_strings(&s.sample(0, 0));
        let cfg = ExperimentConfig::from_yaml(BASE, "base.yaml", &ovs).unwrap();
        assert_eq!(serde_json::json!(cfg.optimizer.lr), s.sample(0, 0)["optimizer.lr"]);
    }

    #[test]
    fn unknown_and_reserved_keys_are_refused_naming_the_key() {
        let err = space("model.hiden: {choice: [8]}\n").check_against(&base(), "base.yaml").unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("`model.hiden`") && msg.contains("no key `hiden`") && msg.contains("hidden"), "{msg}");
        let err = space("optimiser.lr: {choice: [0.1]}\n").check_against(&base(), "base.yaml").unwrap_err();
        assert!(format!("{err:#}").contains("`optimiser.lr`"), "{err:#}");
        for key in ["training.fold", "data.resolution_minutes", "output.dir", "model.kind", "training.seed"] {
            let err = space(&format!("{key}: {{choice: [1]}}\n")).check_against(&base(), "base.yaml").unwrap_err();
            assert!(format!("{err:#}").contains(&format!("`{key}` cannot be tuned")), "{err:#}");
        }
        space(ALL_KINDS).check_against(&base(), "base.yaml").unwrap();
    }

    #[test]
    fn bad_distributions_are_refused_naming_the_key() {
        for (text, want) in [
            ("optimizer.lr: {log_uniform: [0.0, 1.0]}\n", "0 < lo"),
            ("optimizer.lr: {uniform: [2.0, 1.0]}\n", "lo < hi"),
            ("optimizer.lr: {normal: [0, 1]}\n", "unknown distribution `normal`"),
            ("model.hidden: {choice: []}\n", "non-empty"),
            ("model.hidden: {int: [8.5, 9]}\n", "two integers"),
            ("model.hidden: 8\n", "expected one distribution"),
        ] {
            let err = SearchSpace::from_yaml(text, "space.yaml").unwrap_err();
            let msg = format!("{err:#}");
            assert!(msg.contains("space.yaml") && msg.contains("key `") && msg.contains(want), "{text}: {msg}");
        }
    }
}
