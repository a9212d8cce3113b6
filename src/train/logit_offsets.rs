//! Per-record logit offsets: what a residual stack's neural member is trained on top of
//! ([`crate::models::stack::StackMode::Residual`]). The member's logits are added to
//! its records' offsets before the loss in training and before scoring on the
//! validation and test splits, so early stopping and the member's own test scores
//! judge the sum, the thing the stack predicts.

use std::collections::HashMap;

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};

use crate::models::stack::{logit, sigmoid};

/// K logits per record index of the prepared data.
#[derive(Debug, Clone, Default)]
pub struct LogitOffsets {
    tasks: usize,
    by_record: HashMap<usize, Vec<f32>>,
}

impl LogitOffsets {
    pub fn new(tasks: usize) -> Self {
        Self { tasks, by_record: HashMap::new() }
    }

    /// Sets the offsets of the records `idx` from their (N, K) row-major probabilities.
    pub fn insert_probabilities(&mut self, idx: &[usize], probs: &[f64]) {
        for (row, &i) in idx.iter().enumerate() {
            let p = &probs[row * self.tasks..(row + 1) * self.tasks];
            self.by_record.insert(i, p.iter().map(|&p| logit(p) as f32).collect());
        }
    }

    fn row(&self, i: usize) -> Result<&[f32]> {
        self.by_record.get(&i).map(Vec::as_slice).with_context(|| format!("no logit offset for record index {i}: the residual stack computes one for every record of the fold"))
    }

    /// The (B, K) offsets of the batch `idx`, in its order.
    pub fn batch(&self, idx: &[usize], device: &Device) -> Result<Tensor> {
        let mut flat = Vec::with_capacity(idx.len() * self.tasks);
        for &i in idx {
            flat.extend_from_slice(self.row(i)?);
        }
        Ok(Tensor::from_vec(flat, (idx.len(), self.tasks), device)?)
    }

    /// `probs` ((N, K) row-major, of the records `idx`) with each logit moved by its offset.
    pub fn shift_probabilities(&self, idx: &[usize], probs: &[f64]) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(probs.len());
        for (row, &i) in idx.iter().enumerate() {
            let offsets = self.row(i)?;
            for (t, &p) in probs[row * self.tasks..(row + 1) * self.tasks].iter().enumerate() {
                out.push(sigmoid(logit(p) + offsets[t] as f64));
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_follow_their_records_not_the_batch_order() {
        let mut off = LogitOffsets::new(2);
        off.insert_probabilities(&[7, 3], &[0.5, 0.9, 0.2, 0.5]);
        let b: Vec<Vec<f32>> = off.batch(&[3, 7], &Device::Cpu).unwrap().to_vec2().unwrap();
        assert!((b[0][0] - (0.25f32).ln()).abs() < 1e-6 && b[0][1].abs() < 1e-6, "{b:?}");
        assert!(b[1][0].abs() < 1e-6 && (b[1][1] - (9.0f32).ln()).abs() < 1e-5, "{b:?}");
        // Shifting a probability of 0.5 (logit 0) gives the offset's own probability.
        let shifted = off.shift_probabilities(&[3, 7], &[0.5, 0.5, 0.5, 0.5]).unwrap();
        for (got, want) in shifted.iter().zip([0.2, 0.5, 0.5, 0.9]) {
            assert!((got - want).abs() < 1e-6, "{shifted:?}");
        }
        let err = off.batch(&[3, 4], &Device::Cpu).unwrap_err().to_string();
        assert!(err.contains("record index 4"), "{err}");
    }
}
