//! Inference: probabilities for a set of sequences, in batches sorted by length
//! (less padding), returned in the caller's order.

use anyhow::Result;
use candle_core::Device;

use super::loss::probabilities;
use crate::data::batch::ChannelView;
use crate::data::Sequence;
use crate::models::{batch_for, Classifier, ForwardCtx};
use crate::util::rng::Rng;

/// Probabilities (N, K) row-major for `seqs`, in the order given.
pub fn predict(
    model: &dyn Classifier,
    seqs: &[&Sequence],
    tasks: usize,
    view: &ChannelView,
    batch_size: usize,
    device: &Device,
) -> Result<Vec<f64>> {
    let mut order: Vec<usize> = (0..seqs.len()).collect();
    order.sort_by_key(|&i| seqs[i].len());
    let mut out = vec![0f64; seqs.len() * tasks];
    let dummy_labels = vec![vec![0f32; tasks]; batch_size];
    let mut rng = Rng::new(0); // unused: dropout is off at inference
    for chunk in order.chunks(batch_size) {
        let batch_seqs: Vec<&Sequence> = chunk.iter().map(|&i| seqs[i]).collect();
        let batch = batch_for(model, &batch_seqs, &dummy_labels[..chunk.len()], view, device)?;
        let mut ctx = ForwardCtx { train: false, rng: &mut rng, epoch: 0 };
        let logits = model.forward(&batch, &mut ctx)?.logits;
        let probs = probabilities(&logits)?;
        for (row, &i) in chunk.iter().enumerate() {
            out[i * tasks..(i + 1) * tasks].copy_from_slice(&probs[row * tasks..(row + 1) * tasks]);
        }
    }
    if let Some(bad) = out.iter().position(|p| !p.is_finite()) {
        anyhow::bail!("the model produced a non-finite probability for sequence {}", bad / tasks);
    }
    Ok(out)
}
