//! One record -> one irregular sequence (times, x, m; delta and x_last follow) at a time resolution.

use super::channels::{self, NUM_CHANNELS};
use super::record::{Observation, ParsedRecord};
use anyhow::{bail, Result};

/// One patient's irregular sequence. All per-step arrays are (L, D) row-major (PhysioNet:
/// D = 41; a dataset card: its number of variables).
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub record_id: u32,
    /// (L,) hours since admission, strictly increasing; bin start = bin * resolution / 60.
    pub times: Vec<f32>,
    /// Raw values in natural units (the mean of a bin's values), 0.0 where unobserved.
    pub x: Vec<f32>,
    /// 1 observed, 0 not: one byte a value, since with x it is all a sequence keeps
    /// (GRU-D's delta and last values follow from times, x and m: [`Self::carried`]).
    pub m: Vec<u8>,
}

/// What a sequence carries forward from its observations, (L, D) each: GRU-D's delta
/// (eq. 4: hours since the channel was last observed, 0 at step 0) and the last observed
/// raw value at or before each step (NaN where never observed yet).
#[derive(Debug, Clone, PartialEq)]
pub struct Carried {
    pub delta: Vec<f32>,
    pub x_last: Vec<f32>,
}

impl Sequence {
    /// Number of steps L (at least 1).
    pub fn len(&self) -> usize {
        self.times.len()
    }
    /// Never true: a sequence always has its t = 0 step. (Present for clippy's sake.)
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
    /// True when value `k` (step-major, `t * D + c`) is observed.
    pub fn observed(&self, k: usize) -> bool {
        self.m[k] != 0
    }
    /// True when any of PhysioNet's 37 time series is observed at some step (D = 41 only).
    pub fn has_series(&self) -> bool {
        self.m.chunks_exact(NUM_CHANNELS).any(|row| row[..channels::NUM_SERIES].iter().any(|&v| v != 0))
    }
    /// Number of channels D.
    pub fn num_channels(&self) -> usize {
        self.x.len() / self.len().max(1)
    }
    /// Delta and the last observed values at every step, from times, x and m. Computed
    /// when a batch is built rather than kept: at a 1-minute grid they would be half of
    /// the data's memory.
    pub fn carried(&self) -> Carried {
        let (l, d) = (self.len(), self.num_channels());
        let mut delta = vec![0f32; l * d];
        let mut x_last = vec![f32::NAN; l * d];
        for t in 0..l {
            for c in 0..d {
                let k = t * d + c;
                if t > 0 {
                    let gap = self.times[t] - self.times[t - 1];
                    let prev = (t - 1) * d + c;
                    delta[k] = if self.observed(prev) { gap } else { gap + delta[prev] };
                    x_last[k] = x_last[prev];
                }
                if self.observed(k) {
                    x_last[k] = self.x[k];
                }
            }
        }
        Carried { delta, x_last }
    }
}

/// The time resolution must be 1 to 60 minutes.
pub fn check_resolution(resolution_minutes: u32) -> Result<()> {
    if !(1..=60).contains(&resolution_minutes) {
        bail!("time resolution must be 1 to 60 minutes, got {resolution_minutes}");
    }
    Ok(())
}

/// Tensorises one parsed record: a measurement at minute t goes to bin floor(t / res);
/// values of one channel in one bin are averaged; the steps are the bins with any
/// observation. A record with nothing observed gets one step at t = 0 with an all-zero
/// mask. Panics if `resolution_minutes` is not in 1..=60 (see [`check_resolution`]).
pub fn sequence_from_record(rec: &ParsedRecord, resolution_minutes: u32) -> Sequence {
    sequence_from_observations(rec.record_id, &rec.obs, NUM_CHANNELS, resolution_minutes)
}

/// Tensorises observations of `d` channels (every `channel` below `d`) by the rules of
/// [`sequence_from_record`]; the long-format reader uses this too. Observations of one
/// channel in one bin are averaged in the order given.
pub fn sequence_from_observations(record_id: u32, obs: &[Observation], d: usize, resolution_minutes: u32) -> Sequence {
    assert!((1..=60).contains(&resolution_minutes), "time resolution must be 1 to 60 minutes, got {resolution_minutes}");
    let res = resolution_minutes;
    // key = bin * D + channel; sorting groups bins in time order and channels within.
    let mut keyed: Vec<(u32, f32)> =
        obs.iter().map(|o| ((o.minute as u32 / res) * d as u32 + o.channel as u32, o.value)).collect();
    keyed.sort_by_key(|k| k.0);
    let mut bins: Vec<u32> = Vec::new();
    let mut x: Vec<f32> = Vec::new();
    let mut m: Vec<u8> = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let key = keyed[i].0;
        let (bin, c) = (key / d as u32, (key % d as u32) as usize);
        let mut sum = 0f64;
        let mut n = 0u32;
        while i < keyed.len() && keyed[i].0 == key {
            sum += keyed[i].1 as f64;
            n += 1;
            i += 1;
        }
        if bins.last() != Some(&bin) {
            bins.push(bin);
            x.resize(x.len() + d, 0.0);
            m.resize(m.len() + d, 0);
        }
        let row = (bins.len() - 1) * d;
        x[row + c] = (sum / n as f64) as f32;
        m[row + c] = 1;
    }
    if bins.is_empty() {
        bins.push(0);
        x.resize(d, 0.0);
        m.resize(d, 0);
    }
    let times: Vec<f32> = bins.iter().map(|&b| (b * res) as f32 / 60.0).collect();
    Sequence { record_id, times, x, m }
}

/// The static descriptors [Age, Gender, Height, ICUType] of a record in natural units,
/// NaN where not recorded (the mean if a record gives one more than once).
pub fn statics_of(rec: &ParsedRecord) -> [f32; 4] {
    let mut sum = [0f64; 4];
    let mut n = [0u32; 4];
    for o in &rec.obs {
        let c = o.channel as usize;
        if c >= channels::NUM_SERIES {
            sum[c - channels::NUM_SERIES] += o.value as f64;
            n[c - channels::NUM_SERIES] += 1;
        }
    }
    std::array::from_fn(|i| if n[i] > 0 { (sum[i] / n[i] as f64) as f32 } else { f32::NAN })
}
