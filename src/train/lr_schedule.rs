//! The learning rate over the epochs (`optimizer.schedule`).
//!
//! A function of the epoch alone, so a resumed run steps with the rate an uninterrupted
//! one would have used (the trainer sets it at the start of each epoch).

use serde::{Deserialize, Serialize};

/// How `optimizer.lr` changes from epoch to epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// `lr` in every epoch.
    #[default]
    Constant,
    /// Cosine annealing without restarts (Loshchilov and Hutter 2017): epoch e of E
    /// (`training.epochs`) uses lr * (1 + cos(pi e / E)) / 2, from lr at epoch 0 towards 0.
    /// Early stopping may end the run before the rate gets low; E sets the horizon.
    Cosine,
}

impl LrSchedule {
    pub fn is_constant(&self) -> bool {
        *self == LrSchedule::Constant
    }

    /// The rate of 0-based `epoch` out of `epochs`, from the base rate `lr`.
    pub fn lr_at(&self, lr: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            LrSchedule::Constant => lr,
            LrSchedule::Cosine => {
                let progress = epoch.min(epochs) as f64 / epochs.max(1) as f64;
                lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_starts_at_lr_halves_at_mid_horizon_and_never_rises() {
        let s = LrSchedule::Cosine;
        assert_eq!(s.lr_at(1e-3, 0, 20), 1e-3);
        assert!((s.lr_at(1e-3, 10, 20) - 5e-4).abs() < 1e-15);
        let rates: Vec<f64> = (0..=25).map(|e| s.lr_at(1e-3, e, 20)).collect();
        assert!(rates.windows(2).all(|w| w[1] <= w[0]), "{rates:?}");
        assert!(rates[20].abs() < 1e-18 && rates[25] == rates[20], "past the horizon the rate stays at its end");
    }

    #[test]
    fn constant_is_lr_in_every_epoch() {
        assert!((0..50).all(|e| LrSchedule::Constant.lr_at(3e-4, e, 20) == 3e-4));
    }
}
