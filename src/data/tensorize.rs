//! One record -> one irregular sequence (times and the observed entries of each step;
//! delta and x_last follow) at a time resolution.

use super::channels::{self, NUM_CHANNELS};
use super::record::{Observation, ParsedRecord};
use anyhow::{bail, Result};

/// One patient's irregular sequence: its steps' times and, per step, only the entries
/// observed there (channel and value). Sparse because a step observes few of the D
/// channels: at a 1-minute grid PhysioNet's steps observe about 5 of 41, so dense (L, D)
/// values and mask took five times the memory (docs/data.md). Dense (L, D) row-major
/// arrays, as the cache stores them, come from [`Self::dense`] (PhysioNet: D = 41; a
/// dataset card: its number of variables, at most 256).
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub record_id: u32,
    /// (L,) hours since admission, strictly increasing; bin start = bin * resolution / 60.
    pub times: Vec<f32>,
    /// (L + 1,): step t's observations are entries `starts[t]..starts[t + 1]`.
    starts: Vec<u32>,
    /// Each observation's channel, ascending within a step.
    channels: Vec<u8>,
    /// Each observation's raw value in natural units (the mean of a bin's values).
    values: Vec<f32>,
    /// Number of channels D.
    width: u16,
}

/// What a sequence carries forward from its observations, (L, D) each: GRU-D's delta
/// (eq. 4: hours since the channel was last observed, 0 at step 0) and the last observed
/// raw value at or before each step (NaN where never observed yet).
#[derive(Debug, Clone, PartialEq)]
pub struct Carried {
    pub delta: Vec<f32>,
    pub x_last: Vec<f32>,
}

/// Most channels a sequence can have (observations store a channel in one byte).
pub const MAX_CHANNELS: usize = 256;

impl Sequence {
    /// A sequence with no steps yet over `d` channels; [`Self::push_step`] adds them.
    /// Panics if `d` exceeds [`MAX_CHANNELS`] (the readers check it first).
    pub fn empty(record_id: u32, d: usize) -> Self {
        assert!(d <= MAX_CHANNELS, "a sequence has at most {MAX_CHANNELS} channels, got {d}");
        Self { record_id, times: Vec::new(), starts: vec![0], channels: Vec::new(), values: Vec::new(), width: d as u16 }
    }

    /// Appends a step at `time` (hours) observing `(channel, value)` pairs, channels
    /// ascending and below D.
    pub fn push_step(&mut self, time: f32, observed: impl IntoIterator<Item = (usize, f32)>) {
        let mut previous = None;
        for (c, v) in observed {
            debug_assert!(c < self.num_channels() && previous < Some(c), "channel {c} out of order or range");
            previous = Some(c);
            self.channels.push(c as u8);
            self.values.push(v);
        }
        self.times.push(time);
        self.starts.push(self.channels.len() as u32);
    }

    /// A sequence from dense (L, D) row-major values and mask (1 observed, 0 not), as the
    /// cache stores them; values where the mask is 0 are dropped.
    pub fn from_dense(record_id: u32, times: &[f32], x: &[f32], m: &[u8], d: usize) -> Result<Self> {
        if d == 0 || d > MAX_CHANNELS {
            bail!("record {record_id}: {d} channels, expected 1 to {MAX_CHANNELS}");
        }
        if x.len() != times.len() * d || m.len() != x.len() {
            bail!("record {record_id}: {} values and {} mask entries for {} steps of {d} channels", x.len(), m.len(), times.len());
        }
        if let Some(bad) = m.iter().find(|&&v| v > 1) {
            bail!("record {record_id}: mask value {bad}, expected 0 or 1");
        }
        let mut seq = Self::empty(record_id, d);
        for (t, &time) in times.iter().enumerate() {
            let row = t * d..(t + 1) * d;
            seq.push_step(time, (0..d).filter(|&c| m[row.start + c] != 0).map(|c| (c, x[row.start + c])));
        }
        Ok(seq)
    }

    /// Number of steps L (at least 1).
    pub fn len(&self) -> usize {
        self.times.len()
    }
    /// Never true: a sequence always has its t = 0 step. (Present for clippy's sake.)
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
    /// Number of channels D.
    pub fn num_channels(&self) -> usize {
        self.width as usize
    }
    /// The sequence of this one's first `n` steps (all of them when `n` exceeds its length):
    /// the window a stay-level prediction at a time inside the stay reads.
    pub fn first_steps(&self, n: usize) -> Self {
        let n = n.min(self.len());
        let end = self.starts[n] as usize;
        Self {
            record_id: self.record_id,
            times: self.times[..n].to_vec(),
            starts: self.starts[..=n].to_vec(),
            channels: self.channels[..end].to_vec(),
            values: self.values[..end].to_vec(),
            width: self.width,
        }
    }
    /// Number of observed entries over all steps.
    pub fn observation_count(&self) -> usize {
        self.values.len()
    }
    /// The `(channel, raw value)` pairs observed at step `t`, channels ascending.
    pub fn step(&self, t: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let span = self.starts[t] as usize..self.starts[t + 1] as usize;
        self.channels[span.clone()].iter().map(|&c| c as usize).zip(self.values[span].iter().copied())
    }
    /// The raw value of channel `c` at step `t`, `None` where unobserved.
    pub fn value(&self, t: usize, c: usize) -> Option<f32> {
        self.step(t).find(|&(k, _)| k == c).map(|(_, v)| v)
    }
    /// Dense (L, D) row-major raw values (0.0 where unobserved) and mask (1 observed, 0 not).
    pub fn dense(&self) -> (Vec<f32>, Vec<u8>) {
        let d = self.num_channels();
        let (mut x, mut m) = (vec![0f32; self.len() * d], vec![0u8; self.len() * d]);
        for t in 0..self.len() {
            for (c, v) in self.step(t) {
                x[t * d + c] = v;
                m[t * d + c] = 1;
            }
        }
        (x, m)
    }
    /// True when any of PhysioNet's 37 time series is observed at some step (D = 41 only).
    pub fn has_series(&self) -> bool {
        self.channels.iter().any(|&c| (c as usize) < channels::NUM_SERIES)
    }
    /// Delta and the last observed values at every step, from the times and observations.
    /// Computed when a batch is built rather than kept: at a 1-minute grid they would be
    /// most of the data's memory.
    pub fn carried(&self) -> Carried {
        let (l, d) = (self.len(), self.num_channels());
        let mut delta = vec![0f32; l * d];
        let mut x_last = vec![f32::NAN; l * d];
        let mut seen_before = vec![false; d];
        for t in 0..l {
            if t > 0 {
                let gap = self.times[t] - self.times[t - 1];
                for c in 0..d {
                    let (k, prev) = (t * d + c, (t - 1) * d + c);
                    delta[k] = if seen_before[c] { gap } else { gap + delta[prev] };
                    x_last[k] = x_last[prev];
                }
            }
            seen_before.fill(false);
            for (c, v) in self.step(t) {
                x_last[t * d + c] = v;
                seen_before[c] = true;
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
    let mut seq = Sequence::empty(record_id, d);
    let mut step = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let bin = keyed[i].0 / d as u32;
        while i < keyed.len() && keyed[i].0 / d as u32 == bin {
            let key = keyed[i].0;
            let mut sum = 0f64;
            let mut n = 0u32;
            while i < keyed.len() && keyed[i].0 == key {
                sum += keyed[i].1 as f64;
                n += 1;
                i += 1;
            }
            step.push(((key % d as u32) as usize, (sum / n as f64) as f32));
        }
        seq.push_step((bin * res) as f32 / 60.0, step.drain(..));
    }
    if seq.is_empty() {
        seq.push_step(0.0, []);
    }
    seq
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

/// Per static channel, the mean of its values in `obs` (NaN if none).
pub(super) fn static_means(obs: &[Observation], static_channels: &[usize]) -> Vec<f32> {
    static_channels
        .iter()
        .map(|&c| {
            let (mut sum, mut n) = (0f64, 0u32);
            for o in obs.iter().filter(|o| o.channel as usize == c) {
                sum += o.value as f64;
                n += 1;
            }
            if n > 0 {
                (sum / n as f64) as f32
            } else {
                f32::NAN
            }
        })
        .collect()
}
