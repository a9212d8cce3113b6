//! What a recurrent model hands its head: the state after the last step (the models of
//! MODELS.md), or that state beside the mean and the maximum of the states over every
//! real step (`readout: pooled`), so the head sees the whole window at once, as the
//! trees' summary features do (issue 24: admission values and extremes carry much of
//! their lead on mortality, docs/gbdt.md); or that state beside the summary statistics
//! themselves (`readout: summary`, [`batch_summary`]).

use candle_core::{Result, Tensor};
use serde::{Deserialize, Serialize};

use crate::data::batch::Batch;
use super::window_summary::summary_width;
pub use super::window_summary::batch_summary;

/// `model.readout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Readout {
    /// h at each sequence's last step, (B, H).
    #[default]
    Last,
    /// [h_last, mean_t h_t, max_t h_t] over the sequence's real steps, (B, 3H).
    Pooled,
    /// [h_last, the window's summary statistics of the input], (B, H + 8D + 3).
    Summary,
}

impl Readout {
    /// For `skip_serializing_if`: configs saved before the key existed read back as written.
    pub fn is_last(&self) -> bool {
        *self == Readout::Last
    }

    /// The head's input width for hidden size `hidden` over `channels` input channels.
    pub fn width(&self, hidden: usize, channels: usize) -> usize {
        match self {
            Readout::Last => hidden,
            Readout::Pooled => 3 * hidden,
            Readout::Summary => hidden + summary_width(channels),
        }
    }
}

/// `states` (T, B, H), the state after every step, a padding step repeating the state
/// before it -> (B, 3H): the last state, the mean over each sequence's real steps, and the
/// maximum (over all T, which is the maximum over the real steps since padding repeats one).
pub fn pool_states(states: &Tensor, batch: &Batch) -> Result<Tensor> {
    let (steps, size, _) = states.dims3()?;
    let last = states.get(steps - 1)?;
    let mask: Vec<f32> = (0..steps).flat_map(|t| batch.lengths.iter().map(move |&l| if t < l { 1.0 } else { 0.0 })).collect();
    let mask = Tensor::from_vec(mask, (steps, size, 1), states.device())?.to_dtype(states.dtype())?;
    let counts: Vec<f32> = batch.lengths.iter().map(|&l| l.max(1) as f32).collect();
    let counts = Tensor::from_vec(counts, (size, 1), states.device())?.to_dtype(states.dtype())?;
    let mean = states.broadcast_mul(&mask)?.sum(0)?.broadcast_div(&counts)?;
    let max = states.max(0)?;
    Tensor::cat(&[&last, &mean, &max], 1)
}
