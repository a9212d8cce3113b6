//! Inference: probabilities for a set of sequences, in batches sorted by length
//! (less padding), returned in the caller's order; an online model's at every label time.

use anyhow::Result;
use candle_core::Device;

use super::loss::probabilities;
use crate::data::batch::{ChannelView, LabelPoints};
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

/// An online model's probabilities at label times: `times[i]` (hours, increasing) of each
/// sequence `seqs[i]`, (R, K) row-major in sequence order, then time order. One pass per
/// sequence ([`LabelPoints`]); batches sorted by length as in [`predict`].
#[allow(clippy::too_many_arguments)]
pub fn predict_at_label_times(
    model: &dyn Classifier,
    seqs: &[&Sequence],
    times: &[Vec<f32>],
    tasks: usize,
    view: &ChannelView,
    resolution_minutes: u32,
    batch_size: usize,
    device: &Device,
) -> Result<Vec<f64>> {
    // Where each sequence's rows start in the output.
    let starts: Vec<usize> = times.iter().scan(0, |acc, t| {
        let start = *acc;
        *acc += t.len();
        Some(start)
    }).collect();
    let total: usize = times.iter().map(Vec::len).sum();
    let mut order: Vec<usize> = (0..seqs.len()).collect();
    order.sort_by_key(|&i| seqs[i].len());
    let mut out = vec![0f64; total * tasks];
    let mut rng = Rng::new(0); // unused: dropout is off at inference
    for chunk in order.chunks(batch_size) {
        let batch_seqs: Vec<&Sequence> = chunk.iter().map(|&i| seqs[i]).collect();
        let batch_times: Vec<Vec<f32>> = chunk.iter().map(|&i| times[i].clone()).collect();
        let points = LabelPoints::of(&batch_seqs, &batch_times, resolution_minutes);
        let rows = vec![vec![0f32; tasks]; points.len()];
        let stays = vec![vec![0f32; tasks]; chunk.len()];
        let batch = batch_for(model, &batch_seqs, &stays, view, device)?.at_label_points(points, &rows)?;
        let mut ctx = ForwardCtx { train: false, rng: &mut rng, epoch: 0 };
        let probs = probabilities(&model.forward(&batch, &mut ctx)?.logits)?;
        let mut row = 0;
        for &i in chunk {
            let n = times[i].len() * tasks;
            out[starts[i] * tasks..starts[i] * tasks + n].copy_from_slice(&probs[row..row + n]);
            row += n;
        }
    }
    if let Some(bad) = out.iter().position(|p| !p.is_finite()) {
        anyhow::bail!("the model produced a non-finite probability at label row {}", bad / tasks);
    }
    Ok(out)
}
