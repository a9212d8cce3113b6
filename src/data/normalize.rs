//! z-score statistics per channel over the observed entries of a training split.

use super::tensorize::Sequence;
use super::PreparedData;

/// Per-channel mean and standard deviation (population, over observed entries).
#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normalizer {
    /// Fits on the observed entries of `data.sequences[i]` for `i` in `indices` only.
    /// A channel never observed gets mean 0; a std below 1e-6 becomes 1.0.
    pub fn fit(data: &PreparedData, indices: &[usize]) -> Self {
        Self::fit_sequences(indices.iter().map(|&i| &data.sequences[i]), data.num_channels())
    }

    /// Fits on the observed entries of the given sequences (D channels each).
    pub fn fit_sequences<'a>(seqs: impl IntoIterator<Item = &'a Sequence>, d: usize) -> Self {
        let mut n = vec![0f64; d];
        let mut sum = vec![0f64; d];
        let mut sq = vec![0f64; d];
        for s in seqs {
            for (c, v) in (0..s.len()).flat_map(|t| s.step(t)) {
                let v = v as f64;
                n[c] += 1.0;
                sum[c] += v;
                sq[c] += v * v;
            }
        }
        let mut mean = vec![0f32; d];
        let mut std = vec![1f32; d];
        for c in 0..d {
            if n[c] > 0.0 {
                let mu = sum[c] / n[c];
                let var = (sq[c] / n[c] - mu * mu).max(0.0);
                mean[c] = mu as f32;
                let sd = var.sqrt() as f32;
                std[c] = if sd < 1e-6 { 1.0 } else { sd };
            }
        }
        Self { mean, std }
    }

    /// `(v - mean[c]) / std[c]`.
    pub fn apply(&self, c: usize, v: f32) -> f32 {
        (v - self.mean[c]) / self.std[c]
    }
}
