//! Learned decays from trained weights, as curves against hours since a variable was
//! last observed: gamma_x(delta) per input variable, and the hidden decay averaged
//! over the hidden units when only that variable's delta grows (the others at 0).
//!
//! This is the one place that reaches into the models. GRU-D and ODE-GRU-D rebuild
//! their public [`GrudFront`] from the weights; Extended ODE-GRU-D goes through its
//! public [`ExtOdeGruD::decays`], i.e. its own decay ODE solves, so the curves are
//! exactly the decays the model applies.

use std::collections::HashMap;

use anyhow::{Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;

use crate::data::batch::Batch;
use crate::models::grud::grud::GrudFront;
use crate::models::ode::ext_ode_grud::ExtOdeGruD;
use crate::models::{Dims, ModelConfig, ModelKind};

/// Decay curves of one trained model.
#[derive(Debug, Clone)]
pub struct DecayCurves {
    /// The model label (`grud`, `ext_ode_grud`, ...).
    pub model: String,
    /// Hours since the last observation at which the decays are evaluated.
    pub hours: Vec<f64>,
    /// Input variable names, in the model's column order.
    pub channels: Vec<String>,
    /// gamma_x: `input[d][i]` at `hours[i]` for variable `d`.
    pub input: Vec<Vec<f64>>,
    /// Mean over hidden units of gamma_h when only variable `d`'s delta is `hours[i]`.
    pub hidden: Vec<Vec<f64>>,
}

/// Whether [`decay_curves`] can draw this kind of model.
pub fn has_decays(kind: ModelKind) -> bool {
    matches!(kind, ModelKind::Grud | ModelKind::OdeGrud | ModelKind::ExtOdeGrud)
}

/// The delta rows evaluated, (G + D*G, D): first G rows with every variable at hour i
/// (input decays: gamma_x of a variable depends on its own delta only), then for each
/// variable d, G rows with only d's delta at hour i.
fn delta_rows(hours: &[f64], d: usize) -> Vec<f32> {
    let g = hours.len();
    let mut rows = vec![0f32; (g + d * g) * d];
    for (i, &h) in hours.iter().enumerate() {
        rows[i * d..(i + 1) * d].fill(h as f32);
    }
    for var in 0..d {
        for (i, &h) in hours.iter().enumerate() {
            rows[(g + var * g + i) * d + var] = h as f32;
        }
    }
    rows
}

/// A batch of one step whose deltas are `delta` (R, D); everything else is zero.
fn delta_batch(delta: Tensor, tasks: usize) -> candle_core::Result<Batch> {
    let (r, _) = delta.dims2()?;
    let zeros = delta.zeros_like()?;
    let column = Tensor::zeros(r, DType::F32, delta.device())?;
    Ok(Batch {
        x: vec![zeros.clone()],
        m: vec![zeros.clone()],
        x_last_missing: vec![zeros],
        delta: vec![delta],
        gap: vec![column.clone()],
        time: vec![column],
        valid: vec![Tensor::ones((r, 1), DType::F32, &Device::Cpu)?],
        labels: Tensor::zeros((r, tasks), DType::F32, &Device::Cpu)?,
        lengths: vec![1; r],
        record_ids: vec![0; r],
        label_points: None,
    })
}

/// (gamma_x (R, D), gamma_h (R, H)) of the model at the given deltas (R, D).
fn gammas(cfg: &ModelConfig, dims: &Dims, weights: &HashMap<String, Tensor>, delta: Tensor) -> Result<(Tensor, Tensor)> {
    let vb = VarBuilder::from_tensors(weights.clone(), DType::F32, &Device::Cpu);
    Ok(match cfg {
        ModelConfig::Grud(_) | ModelConfig::OdeGrud(_) => {
            let front = GrudFront::new(dims, cfg.hidden(), &vb.pp("front"))?;
            (front.decay_x.gamma(&delta)?, front.decay_h.gamma(&delta)?)
        }
        ModelConfig::ExtOdeGrud(c) => {
            // Step 0 of a one-step batch: a solve from a0 over [0, delta] per row.
            let model = ExtOdeGruD::new(c, dims, vb)?;
            model.decays(&delta_batch(delta, dims.tasks)?, 0)?
        }
        other => anyhow::bail!("model kind {} has no learned decays", other.kind().name()),
    })
}

/// The decay curves of a trained model at `hours`, or `None` for a model without decays.
pub fn decay_curves(
    cfg: &ModelConfig,
    dims: &Dims,
    channels: &[String],
    weights: &HashMap<String, Tensor>,
    hours: &[f64],
) -> Result<Option<DecayCurves>> {
    if !has_decays(cfg.kind()) {
        return Ok(None);
    }
    let (g, d) = (hours.len(), dims.channels);
    let delta = Tensor::from_vec(delta_rows(hours, d), (g + d * g, d), &Device::Cpu)?;
    let weights: HashMap<String, Tensor> =
        weights.iter().map(|(k, v)| Ok((k.clone(), v.to_dtype(DType::F32)?))).collect::<candle_core::Result<_>>()?;
    let (gx, gh) = gammas(cfg, dims, &weights, delta).with_context(|| format!("decays of {}", cfg.label()))?;
    let gx: Vec<Vec<f32>> = gx.to_dtype(DType::F32)?.to_vec2()?;
    let gh_mean: Vec<f32> = gh.to_dtype(DType::F32)?.mean(1)?.to_vec1()?;
    let input = (0..d).map(|var| (0..g).map(|i| gx[i][var] as f64).collect()).collect();
    let hidden = (0..d).map(|var| (0..g).map(|i| gh_mean[g + var * g + i] as f64).collect()).collect();
    Ok(Some(DecayCurves { model: cfg.label(), hours: hours.to_vec(), channels: channels.to_vec(), input, hidden }))
}

/// Hours 0, 1, ..., `max_hours` (the grid the pictures use).
pub fn hour_grid(max_hours: usize) -> Vec<f64> {
    (0..=max_hours).map(|h| h as f64).collect()
}
