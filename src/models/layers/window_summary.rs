//! Per-channel statistics of the whole window (count, first, last, min, max, mean, std,
//! hours of the last observation): the trees' summary features ([`crate::models::gbdt::features`])
//! and, read from a batch, the extra input of GRU-D's `readout: summary` head (issue 24's
//! hybrid: the summary features beside the final hidden state).

use candle_core::{Result, Tensor};

use crate::data::batch::Batch;

/// The statistics of one time-series channel, in column order.
pub const SERIES_STATS: [&str; 8] = ["count", "first", "last", "min", "max", "mean", "std", "last_hours"];

/// The statistics of the whole stay, after the channels' columns.
pub const STAY_STATS: [&str; 3] = ["steps", "observations", "span_hours"];

/// Running statistics of one channel's observations (f64 sums: a stay has thousands).
#[derive(Debug, Clone, Copy)]
pub struct ChannelStats {
    count: usize,
    first: f32,
    /// The last value pushed (NaN before the first): a static channel's feature.
    pub last: f32,
    min: f32,
    max: f32,
    sum: f64,
    sum_sq: f64,
    last_hours: f32,
}

impl Default for ChannelStats {
    fn default() -> Self {
        let nan = f32::NAN;
        Self { count: 0, first: nan, last: nan, min: nan, max: nan, sum: 0.0, sum_sq: 0.0, last_hours: nan }
    }
}

impl ChannelStats {
    /// Adds the observation `z` (z-scored) made `hours` after admission.
    pub fn push(&mut self, z: f32, hours: f32) {
        if self.count == 0 {
            (self.first, self.min, self.max) = (z, z, z);
        }
        self.count += 1;
        self.last = z;
        self.min = self.min.min(z);
        self.max = self.max.max(z);
        self.sum += z as f64;
        self.sum_sq += (z as f64) * (z as f64);
        self.last_hours = hours;
    }

    /// The [`SERIES_STATS`] values; NaN for all but `count` when nothing was pushed.
    pub fn series(&self) -> [f32; 8] {
        let (mean, std) = if self.count == 0 {
            (f32::NAN, f32::NAN)
        } else {
            let n = self.count as f64;
            let mean = self.sum / n;
            // Clamped: rounding can make the difference of sums slightly negative.
            (mean as f32, (self.sum_sq / n - mean * mean).max(0.0).sqrt() as f32)
        };
        [self.count as f32, self.first, self.last, self.min, self.max, mean, std, self.last_hours]
    }
}

/// Width of [`batch_summary`] for D channels: 8 per channel and 3 for the stay.
pub fn summary_width(channels: usize) -> usize {
    channels * SERIES_STATS.len() + STAY_STATS.len()
}

/// Hours per unit of the hour-valued columns: a neural head wants inputs near unit scale.
const HOURS_SCALE: f32 = 24.0;

/// (B, 8D + 3) the window's statistics of each sequence of `batch` (its real steps only),
/// scaled for a neural head: values and spreads stay z-scores, an unobserved channel's
/// statistics are 0 (the training mean; its `count` of 0 says why), counts become
/// ln(1 + count) and hours are in days. Data, not a function of any weight.
pub fn batch_summary(batch: &Batch) -> Result<Tensor> {
    let (size, channels) = (batch.size(), batch.channels());
    let host = |v: &[Tensor]| v.iter().map(|t| t.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()).collect::<Result<Vec<_>>>();
    let (x, m, time) = (host(&batch.x)?, host(&batch.m)?, host(&batch.time)?);
    let width = summary_width(channels);
    let mut out = vec![0f32; size * width];
    for (b, row) in out.chunks_mut(width).enumerate() {
        let mut stats = vec![ChannelStats::default(); channels];
        let (mut steps, mut observations) = (0usize, 0usize);
        let len = batch.lengths[b].min(x.len());
        for t in 0..len {
            let mut any = false;
            for (j, s) in stats.iter_mut().enumerate() {
                if m[t][b * channels + j] != 0.0 {
                    s.push(x[t][b * channels + j], time[t][b]);
                    observations += 1;
                    any = true;
                }
            }
            steps += any as usize;
        }
        for (s, cols) in stats.iter().zip(row.chunks_mut(SERIES_STATS.len())) {
            let v = s.series();
            cols[0] = v[0].ln_1p();
            cols[1..7].copy_from_slice(&v[1..7]);
            cols[7] = v[7] / HOURS_SCALE;
            for c in cols.iter_mut().filter(|c| c.is_nan()) {
                *c = 0.0;
            }
        }
        let span = if len == 0 { 0.0 } else { time[len - 1][b] };
        row[channels * SERIES_STATS.len()..].copy_from_slice(&[(steps as f32).ln_1p(), (observations as f32).ln_1p(), span / HOURS_SCALE]);
    }
    Tensor::from_vec(out, (size, width), batch.x[0].device())?.to_dtype(batch.x[0].dtype())
}
