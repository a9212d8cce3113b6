//! The `model:` section of an experiment config: `kind` picks one typed config, and
//! each kind's struct (beside its model: [`GrudConfig`] in `grud/grud.rs`, ...) holds
//! that model's options with their defaults. A key the kind does not have is refused
//! with its name, the kind and the kind's keys; the serialised config (saved with each
//! run) writes every option out, defaults included.

use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer, Serialize};

pub use super::grud::gru::ImputedGruConfig;
pub use super::grud::grud::GrudConfig;
pub use super::ode::ext_ode_grud::ExtOdeGrudConfig;
pub use super::ode::latent_ode::{EncoderKind, LatentOdeConfig};
pub use super::ode::ode_grud::{IntervalMode, OdeGrudConfig};
pub use super::ode::ode_rnn::OdeRnnConfig;
pub use super::gbdt::GbdtConfig;
pub use super::stack::StackMode;
use crate::ode::SolverConfig;
use crate::util::serde_fields::field_names;

/// Which model a config builds (the `kind` key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Grud,
    GruMean,
    GruForward,
    GruSimple,
    OdeGrud,
    ExtOdeGrud,
    OdeRnn,
    LatentOde,
    Gbdt,
    Stack,
}

impl ModelKind {
    /// Every kind, in the order of MODELS.md, then the tree model and the stack of issue 24.
    pub const ALL: [ModelKind; 10] = [
        ModelKind::Grud,
        ModelKind::GruMean,
        ModelKind::GruForward,
        ModelKind::GruSimple,
        ModelKind::OdeGrud,
        ModelKind::ExtOdeGrud,
        ModelKind::OdeRnn,
        ModelKind::LatentOde,
        ModelKind::Gbdt,
        ModelKind::Stack,
    ];

    /// The name configs use (`kind: ode_grud`).
    pub fn name(&self) -> &'static str {
        match self {
            ModelKind::Grud => "grud",
            ModelKind::GruMean => "gru_mean",
            ModelKind::GruForward => "gru_forward",
            ModelKind::GruSimple => "gru_simple",
            ModelKind::OdeGrud => "ode_grud",
            ModelKind::ExtOdeGrud => "ext_ode_grud",
            ModelKind::OdeRnn => "ode_rnn",
            ModelKind::LatentOde => "latent_ode",
            ModelKind::Gbdt => "gbdt",
            ModelKind::Stack => "stack",
        }
    }

    /// Whether the kind is a candle module trained by gradient descent (all but the
    /// tree model and the stack, which holds one).
    pub fn is_neural(&self) -> bool {
        !matches!(self, ModelKind::Gbdt | ModelKind::Stack)
    }
}

/// The `model:` section: one variant per kind, tagged by `kind` (the three GRU
/// imputation baselines share one body and so one config).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ModelConfig {
    Grud(GrudConfig),
    GruMean(ImputedGruConfig),
    GruForward(ImputedGruConfig),
    GruSimple(ImputedGruConfig),
    OdeGrud(OdeGrudConfig),
    ExtOdeGrud(ExtOdeGrudConfig),
    OdeRnn(OdeRnnConfig),
    LatentOde(LatentOdeConfig),
    Gbdt(GbdtConfig),
    Stack(StackConfig),
}

/// The model kinds that predict online, as the errors of the others list them.
pub const ONLINE_KINDS: &str = "grud, gru_mean, gru_forward, gru_simple, ode_rnn, ode_grud, ext_ode_grud, gbdt or a stack in mode mix";

impl ModelConfig {
    pub fn kind(&self) -> ModelKind {
        match self {
            ModelConfig::Grud(_) => ModelKind::Grud,
            ModelConfig::GruMean(_) => ModelKind::GruMean,
            ModelConfig::GruForward(_) => ModelKind::GruForward,
            ModelConfig::GruSimple(_) => ModelKind::GruSimple,
            ModelConfig::OdeGrud(_) => ModelKind::OdeGrud,
            ModelConfig::ExtOdeGrud(_) => ModelKind::ExtOdeGrud,
            ModelConfig::OdeRnn(_) => ModelKind::OdeRnn,
            ModelConfig::LatentOde(_) => ModelKind::LatentOde,
            ModelConfig::Gbdt(_) => ModelKind::Gbdt,
            ModelConfig::Stack(_) => ModelKind::Stack,
        }
    }

    /// Hidden size H (every neural kind has one; the stack's is its neural member's,
    /// the tree model's 0).
    pub fn hidden(&self) -> usize {
        match self {
            ModelConfig::Grud(c) => c.hidden,
            ModelConfig::GruMean(c) | ModelConfig::GruForward(c) | ModelConfig::GruSimple(c) => c.hidden,
            ModelConfig::OdeGrud(c) => c.hidden,
            ModelConfig::ExtOdeGrud(c) => c.hidden,
            ModelConfig::OdeRnn(c) => c.hidden,
            ModelConfig::LatentOde(c) => c.hidden,
            ModelConfig::Gbdt(_) => 0,
            ModelConfig::Stack(c) => c.neural.hidden(),
        }
    }

    /// The ODE solver, for the kinds that integrate one.
    pub fn solver(&self) -> Option<&SolverConfig> {
        match self {
            ModelConfig::OdeGrud(c) => Some(&c.solver),
            ModelConfig::ExtOdeGrud(c) => Some(&c.solver),
            ModelConfig::OdeRnn(c) => Some(&c.solver),
            ModelConfig::LatentOde(c) => Some(&c.solver),
            ModelConfig::Stack(c) => c.neural.solver(),
            ModelConfig::Gbdt(_) => None,
            ModelConfig::Grud(_) | ModelConfig::GruMean(_) | ModelConfig::GruForward(_) | ModelConfig::GruSimple(_) => None,
        }
    }

    /// Whether the model predicts at label times inside a stay from one pass (an online
    /// problem); `Err` says why not and what to use instead.
    pub fn predicts_online(&self) -> Result<(), String> {
        match self {
            ModelConfig::Grud(c) if c.readout != crate::models::layers::readout::Readout::Last => Err(
                "model.readout pooled or summary reads the whole stay, so it cannot predict online: use `readout: last`".into(),
            ),
            ModelConfig::Grud(_) | ModelConfig::GruMean(_) | ModelConfig::GruForward(_) | ModelConfig::GruSimple(_) => Ok(()),
            ModelConfig::OdeGrud(_) | ModelConfig::ExtOdeGrud(_) | ModelConfig::OdeRnn(_) => Ok(()),
            ModelConfig::LatentOde(_) => Err("model kind latent_ode cannot predict online: its encoder reads the stay backwards \
                 from its last observation, so it would see the future of every label time inside the stay; \
                 use ode_rnn (its forward-in-time counterpart), grud or a GRU baseline"
                .into()),
            // The trees read a row of features at each label time (online_features.rs).
            ModelConfig::Gbdt(_) => Ok(()),
            // A mixing stack combines its members' predictions row by row, so it predicts
            // online when its neural member does.
            ModelConfig::Stack(c) if c.mode == StackMode::Mix => c.neural.predicts_online().map_err(|e| format!("the stack's neural member: {e}")),
            ModelConfig::Stack(_) => Err(format!(
                "a stack in mode residual does not predict online: its neural member trains on the trees' logit of \
                 each record, and offsets per label row are not built; use `mode: mix` (online problems run with {ONLINE_KINDS})"
            )),
        }
    }

    /// Checks the values; the error names the key and a valid range.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            ModelConfig::Grud(c) => c.validate(),
            ModelConfig::GruMean(c) | ModelConfig::GruForward(c) | ModelConfig::GruSimple(c) => c.validate(),
            ModelConfig::OdeGrud(c) => c.validate(),
            ModelConfig::ExtOdeGrud(c) => c.validate(),
            ModelConfig::OdeRnn(c) => c.validate(),
            ModelConfig::LatentOde(c) => c.validate(),
            ModelConfig::Gbdt(c) => c.validate(),
            ModelConfig::Stack(c) => c.validate(),
        }
    }

    /// A name for run folders and tables: the kind, and for the Latent ODE its variant
    /// (`latent_ode_rnn`, `latent_ode_ode`, `latent_ode_poisson`).
    pub fn label(&self) -> String {
        match self {
            ModelConfig::LatentOde(c) => c.variant_label().into(),
            ModelConfig::Stack(c) if c.mode == StackMode::Residual => format!("residual_{}", c.neural.label()),
            ModelConfig::Stack(c) => format!("stack_{}", c.neural.label()),
            other => other.kind().name().into(),
        }
    }

    /// The default config of `kind` with hidden size `hidden` and no dropout (tests, benchmarks).
    pub fn plain(kind: ModelKind, hidden: usize) -> Self {
        match kind {
            ModelKind::Grud => ModelConfig::Grud(GrudConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::GruMean => ModelConfig::GruMean(ImputedGruConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::GruForward => ModelConfig::GruForward(ImputedGruConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::GruSimple => ModelConfig::GruSimple(ImputedGruConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::OdeGrud => ModelConfig::OdeGrud(OdeGrudConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::ExtOdeGrud => ModelConfig::ExtOdeGrud(ExtOdeGrudConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::OdeRnn => ModelConfig::OdeRnn(OdeRnnConfig { hidden, dropout: 0.0, ..Default::default() }),
            ModelKind::LatentOde => ModelConfig::LatentOde(LatentOdeConfig { hidden, ..Default::default() }),
            ModelKind::Gbdt => ModelConfig::Gbdt(GbdtConfig::default()),
            ModelKind::Stack => ModelConfig::Stack(StackConfig::over(ModelConfig::plain(ModelKind::Grud, hidden))),
        }
    }
}

/// Reads `kind`, then the other keys into that kind's struct. (serde's internally
/// tagged enums do the same, but their errors name neither the section nor the kind.)
/// The YAML parser places an error at the `model:` section; the message adds the
/// line of the key at fault.
impl<'de> Deserialize<'de> for ModelConfig {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut section = deserializer.deserialize_map(SectionVisitor)?;
        let kind = section.keys.remove("kind").ok_or_else(|| {
            let names: Vec<&str> = ModelKind::ALL.iter().map(ModelKind::name).collect();
            D::Error::custom(format!("model.kind is missing: one of {}", names.join(", ")))
        })?;
        let kind = ModelKind::deserialize(kind).map_err(|e| D::Error::custom(format!("model.kind: {e}")))?;
        ModelConfig::from_section(kind, section).map_err(D::Error::custom)
    }
}

/// The keys of a `model:` section and, when read from YAML, the line of each.
struct Section {
    keys: serde_json::Map<String, serde_json::Value>,
    lines: std::collections::HashMap<String, u64>,
}

impl Section {
    /// ` (line N)` for `key` when its line is known.
    fn at(&self, key: &str) -> String {
        self.lines.get(key).map(|line| format!(" (line {line})")).unwrap_or_default()
    }
}

struct SectionVisitor;

impl<'de> serde::de::Visitor<'de> for SectionVisitor {
    type Value = Section;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a `model:` section (a mapping with `kind` and the kind's options)")
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Section, A::Error> {
        let mut section = Section { keys: serde_json::Map::new(), lines: Default::default() };
        // A spanned key carries its line from YAML; other sources (JSON, `--set`) give line 0.
        while let Some(key) = map.next_key::<serde_saphyr::Spanned<String>>()? {
            let value = map.next_value::<serde_json::Value>()?;
            if key.referenced.line() > 0 {
                section.lines.insert(key.value.clone(), key.referenced.line());
            }
            if section.keys.insert(key.value.clone(), value).is_some() {
                return Err(A::Error::custom(format!("model.{} is given twice", key.value)));
            }
        }
        Ok(section)
    }
}

impl ModelConfig {
    /// The config of `kind` from the section's other keys.
    fn from_section(kind: ModelKind, section: Section) -> Result<Self, String> {
        Ok(match kind {
            ModelKind::Grud => ModelConfig::Grud(parse_kind(kind, section)?),
            ModelKind::GruMean => ModelConfig::GruMean(parse_kind(kind, section)?),
            ModelKind::GruForward => ModelConfig::GruForward(parse_kind(kind, section)?),
            ModelKind::GruSimple => ModelConfig::GruSimple(parse_kind(kind, section)?),
            ModelKind::OdeGrud => ModelConfig::OdeGrud(parse_kind(kind, section)?),
            ModelKind::ExtOdeGrud => ModelConfig::ExtOdeGrud(parse_kind(kind, section)?),
            ModelKind::OdeRnn => ModelConfig::OdeRnn(parse_kind(kind, section)?),
            ModelKind::LatentOde => ModelConfig::LatentOde(parse_kind(kind, section)?),
            ModelKind::Gbdt => ModelConfig::Gbdt(parse_kind(kind, section)?),
            ModelKind::Stack => ModelConfig::Stack(parse_kind(kind, section)?),
        })
    }
}

/// The section as the config struct `T` of `kind`: a key `T` does not have is
/// refused (naming the kind's keys), other errors name the key path under `model.`.
fn parse_kind<T: DeserializeOwned>(kind: ModelKind, section: Section) -> Result<T, String> {
    let allowed = field_names::<T>();
    if let Some(key) = section.keys.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(format!(
            "model.{key}{} is not used by kind {}; remove it (its keys: kind, {})",
            section.at(key),
            kind.name(),
            allowed.join(", ")
        ));
    }
    let at = |path: &serde_path_to_error::Path| {
        let top = path.iter().next().map(|segment| segment.to_string()).unwrap_or_default();
        section.at(&top)
    };
    serde_path_to_error::deserialize(serde_json::Value::Object(section.keys.clone())).map_err(|e| {
        // An error of the section as a whole (a missing key) has the empty path ".".
        let path = e.path().to_string();
        let key = if path == "." { String::new() } else { format!(".{path}") };
        format!("model{key}{}: {}", at(e.path()), e.inner())
    })
}

/// Default hidden size H.
pub(crate) fn default_hidden() -> usize {
    64
}

/// Default dropout before the output layer.
pub(crate) fn default_dropout() -> f64 {
    0.3
}

/// `fused` is on unless a config turns it off.
pub(crate) fn default_fused() -> bool {
    true
}

/// The ODE models' default solver: rk4 with steps of at most one model time unit
/// (what `solver: {method: rk4}` gives; see [`SolverConfig::max_step`]).
pub(crate) fn default_solver() -> SolverConfig {
    SolverConfig::bounded(crate::ode::Method::Rk4, 1.0)
}

/// The checks every kind shares: hidden size and dropout.
pub(crate) fn check_hidden_and_dropout(hidden: usize, dropout: f64) -> Result<(), String> {
    if hidden == 0 {
        return Err("model.hidden must be at least 1 (try 64)".into());
    }
    if !(0.0..1.0).contains(&dropout) {
        return Err(format!("model.dropout = {dropout} must be in [0, 1) (try 0.3)"));
    }
    Ok(())
}

/// The solver's own checks, under `model.solver`.
pub(crate) fn check_solver(solver: &SolverConfig) -> Result<(), String> {
    solver.validate().map_err(|e| format!("model.solver: {e}"))
}

/// `model.ode_units`, where set, must be at least 1.
pub(crate) fn check_ode_units(ode_units: Option<usize>) -> Result<(), String> {
    match ode_units {
        Some(0) => Err("model.ode_units must be at least 1, or null for the hidden size".into()),
        _ => Ok(()),
    }
}

/// `model.<key>` must be a positive finite number.
pub(crate) fn check_positive(key: &str, value: f64) -> Result<(), String> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(format!("model.{key} = {value} must be positive"))
    }
}

/// `model:` of kind `stack`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StackConfig {
    /// The neural member: a `model:` section of any neural kind (`{kind: grud, ...}`).
    pub neural: Box<ModelConfig>,
    /// The tree member's settings (the `gbdt` kind's keys, its defaults).
    #[serde(default)]
    pub trees: GbdtConfig,
    /// The neural member's weight in every task; null (the default): fitted per task on
    /// the validation split over the grid 0, 0.05, ..., 1.
    #[serde(default)]
    pub neural_weight: Option<f64>,
    /// `mix` (the default): members trained alone, logits mixed; `residual`: the neural
    /// member trained on what the trees miss ([`crate::models::stack`]). Not written out
    /// when `mix`, so the configs saved before the key existed read back as written.
    #[serde(default, skip_serializing_if = "StackMode::is_mix")]
    pub mode: StackMode,
    /// `residual` only: the training split is cut into this many parts, and each part's
    /// tree logits (the neural member's offsets) come from boosters trained on the others.
    #[serde(default = "default_inner_folds", skip_serializing_if = "is_default_inner_folds")]
    pub inner_folds: usize,
}

fn default_inner_folds() -> usize {
    5
}

fn is_default_inner_folds(k: &usize) -> bool {
    *k == default_inner_folds()
}

impl StackConfig {
    /// The stack of `neural` with the default trees and fitted weights.
    pub fn over(neural: ModelConfig) -> Self {
        Self { neural: Box::new(neural), trees: GbdtConfig::default(), neural_weight: None, mode: StackMode::Mix, inner_folds: default_inner_folds() }
    }

    pub fn validate(&self) -> Result<(), String> {
        if !self.neural.kind().is_neural() {
            return Err(format!("model.neural.kind = {} must be a neural kind (grud, ode_grud, ...)", self.neural.kind().name()));
        }
        self.neural.validate().map_err(|e| e.replacen("model.", "model.neural.", 1))?;
        self.trees.validate().map_err(|e| e.replacen("model.", "model.trees.", 1))?;
        if self.mode == StackMode::Residual && self.inner_folds < 2 {
            return Err(format!("model.inner_folds = {} must be at least 2 (the parts of the training split whose tree logits come from the others)", self.inner_folds));
        }
        match self.neural_weight {
            Some(w) if !(0.0..=1.0).contains(&w) => Err(format!("model.neural_weight = {w} must be in [0, 1], or null to fit it")),
            _ => Ok(()),
        }
    }
}
