//! A stack of a neural model with the tree model (issue 24's hybrids), in one of two
//! [`StackMode`]s, per task k with a weight `w_k` fitted on the fold's validation split
//! (never its test fold) or fixed by the config:
//! - `mix`: both members are trained on the fold as they would be alone, then
//!   `logit p = w_k logit p_neural + (1 - w_k) logit p_trees`;
//! - `residual`: the trees are trained first, and the neural member learns what they miss:
//!   it is trained with the trees' logit of each record added to its own (out-of-fold
//!   logits on the training split, so it never learns from the trees' fit to its own
//!   labels), then `logit p = w_k logit p_neural + logit p_trees`; `w_k = 0` is the trees alone.
//! Its `model:` section, [`super::config::StackConfig`], lives beside [`super::config::ModelConfig`],
//! which it holds (the neural member) and which holds it.

use serde::{Deserialize, Serialize};

/// How a stack's members are trained and combined (the `mode` key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StackMode {
    /// Members trained alone, logits mixed: `w ln + (1 - w) lt`.
    #[default]
    Mix,
    /// The neural member trained on the trees' residual: `w ln + lt`.
    Residual,
}

impl StackMode {
    pub fn is_mix(&self) -> bool {
        *self == StackMode::Mix
    }

    /// The stacked probability of one record and task in this mode.
    pub fn combine(self, p_neural: f64, p_trees: f64, w: f64) -> f64 {
        match self {
            StackMode::Mix => combine(p_neural, p_trees, w),
            StackMode::Residual => sigmoid(w * logit(p_neural) + logit(p_trees)),
        }
    }
}

/// The weights the trainer tries when `neural_weight` is null.
pub fn weight_grid() -> Vec<f64> {
    (0..=20).map(|i| i as f64 / 20.0).collect()
}

/// The stacked probability of one record and task in `mix` mode.
pub fn combine(p_neural: f64, p_trees: f64, w: f64) -> f64 {
    sigmoid(w * logit(p_neural) + (1.0 - w) * logit(p_trees))
}

/// log(p / (1 - p)), finite for p in [0, 1] (clamped to 1e-12 from the ends).
pub fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    (p / (1.0 - p)).ln()
}

pub fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ends_of_the_grid_are_the_members_themselves() {
        for (a, b) in [(0.1, 0.7), (0.9, 0.2), (0.5, 0.5)] {
            assert!((combine(a, b, 1.0) - a).abs() < 1e-12);
            assert!((combine(a, b, 0.0) - b).abs() < 1e-12);
        }
    }

    #[test]
    fn a_residual_stack_adds_the_logits_and_its_zero_weight_is_the_trees() {
        for (a, b) in [(0.1, 0.7), (0.9, 0.2), (0.5, 0.5), (0.3, 0.3)] {
            assert!((StackMode::Residual.combine(a, b, 0.0) - b).abs() < 1e-12);
            let sum = sigmoid(logit(a) + logit(b));
            assert!((StackMode::Residual.combine(a, b, 1.0) - sum).abs() < 1e-12);
            assert_eq!(StackMode::Mix.combine(a, b, 0.3), combine(a, b, 0.3));
        }
        // Two members that each say 0.7 make the residual stack surer than either.
        assert!(StackMode::Residual.combine(0.7, 0.7, 1.0) > 0.84);
    }
}
