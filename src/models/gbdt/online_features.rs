//! Per-label-time features of a stay, the online tree model's input: at every label time
//! t of a stay, what YAIB's recipe (and `experiments/online_trees/online_trees.py`, the
//! Python reference) computes from the events before t, over the same sequences, channels
//! and training-split z-scores every other model reads.
//!
//! Per time-series channel (in the view's order), 12 features: `count`, `mean`, `min`,
//! `max` of every observation so far (the expanding window), `last` (the last value) and
//! `hours_since_last` (t minus the time of the last step that observed it), and `mean`,
//! `min`, `max` over the last 6 and the last 24 hours (`mean_6h`, ..., `max_24h`: the
//! steps whose bin lies in [t - w, t)). Per static channel: its value. Then `label_hours`,
//! t itself. A value of a channel not observed (in the window) is NaN, the boosters'
//! missing value, except `count` (0).
//!
//! Causal rule: the row at t reads exactly the steps [`steps_seen`] counts (the bins that
//! end by t), so nothing at or after t reaches it. The rows of a stay come from one pass
//! over its steps ([`StayWriter`]): expanding statistics are running sums, each sliding
//! window keeps a left pointer over the steps (two pointers: steps enter when seen and
//! leave when older than the window) and per channel a monotone deque for its minimum and
//! one for its maximum, so each step is added and removed once per window whatever the
//! number of label times.

use std::collections::VecDeque;

use anyhow::{bail, Result};

use crate::data::batch::ChannelView;
use crate::data::online::steps_seen;
use crate::data::Sequence;
use crate::data::tensorize::MAX_CHANNELS;

/// The features of one time-series channel, in column order.
pub const ONLINE_SERIES_STATS: [&str; 12] =
    ["count", "mean", "min", "max", "last", "hours_since_last", "mean_6h", "min_6h", "max_6h", "mean_24h", "min_24h", "max_24h"];

/// The sliding windows' lengths in hours, in column order (the `_6h` and `_24h` columns).
pub const WINDOW_HOURS: [f64; 2] = [6.0, 24.0];

/// Name of the last column, the label time in hours.
pub const LABEL_HOURS: &str = "label_hours";

/// Tolerance of time comparisons: label times and bin starts are both whole minutes, so
/// a difference below this is rounding (the same as [`steps_seen`]'s).
const TIME_EPS: f64 = 1e-6;

/// Which columns a model's view gives at each label time, which of its channels are
/// static, and the time grid the causal rule reads the steps on.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineFeatures {
    /// (D,) the view's channel names, in model input order.
    channels: Vec<String>,
    /// (D,) true for a static channel (one feature: its value).
    is_static: Vec<bool>,
    /// Bin length of the sequences' steps: a step at s is read from s + bin on.
    resolution_minutes: u32,
}

impl OnlineFeatures {
    /// Features over `channels` (model input order), `is_static[j]` marking channel j
    /// static, of sequences binned at `resolution_minutes`.
    pub fn new(channels: Vec<String>, is_static: Vec<bool>, resolution_minutes: u32) -> Self {
        assert_eq!(channels.len(), is_static.len(), "one static flag per channel");
        Self { channels, is_static, resolution_minutes }
    }

    /// (D,) which channels are static.
    pub fn static_mask(&self) -> &[bool] {
        &self.is_static
    }

    /// The bin length the causal rule reads the steps on.
    pub fn resolution_minutes(&self) -> u32 {
        self.resolution_minutes
    }

    /// Number of columns F.
    pub fn width(&self) -> usize {
        let statics = self.is_static.iter().filter(|&&s| s).count();
        statics + (self.channels.len() - statics) * ONLINE_SERIES_STATS.len() + 1
    }

    /// (F,) column names: `HR.count`, ..., `HR.max_24h`, ..., `Age`, ..., `label_hours`.
    pub fn names(&self) -> Vec<String> {
        let mut names = super::features::channel_columns(&self.channels, &self.is_static, &ONLINE_SERIES_STATS);
        names.push(LABEL_HOURS.into());
        names
    }

    /// The label time at which a stay's every step is seen (the end of its last step's
    /// bin): where a stay-level prediction of the online trees is made.
    pub fn end_of_stay(&self, seq: &Sequence) -> f32 {
        seq.times.last().map_or(0.0, |&s| (s as f64 + self.resolution_minutes as f64 / 60.0) as f32)
    }

    /// (R, F) row-major features of `seqs` at their label `times` (hours, increasing per
    /// sequence), z-scored through `view`: sequence order, then time order.
    pub fn matrix(&self, seqs: &[&Sequence], times: &[Vec<f32>], view: &ChannelView) -> Result<Vec<f32>> {
        if seqs.len() != times.len() {
            bail!("online features: {} sequences but label times for {}", seqs.len(), times.len());
        }
        let f = self.width();
        let rows: usize = times.iter().map(Vec::len).sum();
        let mut out = vec![0f32; rows * f];
        let mut writer = self.writer(view)?;
        let mut start = 0;
        for (seq, ts) in seqs.iter().zip(times) {
            let end = start + ts.len() * f;
            writer.write(seq, ts, &mut out[start..end])?;
            start = end;
        }
        Ok(out)
    }

    /// A writer of stays' rows through `view` (whose width must be D); its scratch is
    /// reused from stay to stay.
    pub fn writer<'a>(&'a self, view: &'a ChannelView) -> Result<StayWriter<'a>> {
        if view.width() != self.channels.len() {
            bail!("online features over {} channels, but the view gives {}", self.channels.len(), view.width());
        }
        let slot = view.slots(MAX_CHANNELS);
        let mut column = Vec::with_capacity(self.channels.len());
        let mut col = 0;
        for &s in &self.is_static {
            column.push(col);
            col += if s { 1 } else { ONLINE_SERIES_STATS.len() };
        }
        Ok(StayWriter { features: self, view, slot, column, state: vec![ChannelState::default(); self.channels.len()] })
    }
}

/// Writes the rows of one stay at a time in one pass (see the module docs).
pub struct StayWriter<'a> {
    features: &'a OnlineFeatures,
    view: &'a ChannelView,
    /// For each data channel, its position in the view (`None`: not read).
    slot: Vec<Option<usize>>,
    /// For each view channel, its first column.
    column: Vec<usize>,
    /// Per view channel, the running statistics of the current stay.
    state: Vec<ChannelState>,
}

/// One channel's statistics so far in a stay.
#[derive(Debug, Clone)]
struct ChannelState {
    count: u32,
    /// f64: a stay can hold thousands of observations of a channel.
    sum: f64,
    min: f32,
    max: f32,
    last: f32,
    last_time: f32,
    windows: [WindowState; 2],
}

impl Default for ChannelState {
    fn default() -> Self {
        let nan = f32::NAN;
        Self { count: 0, sum: 0.0, min: nan, max: nan, last: nan, last_time: nan, windows: Default::default() }
    }
}

/// One channel's statistics over a sliding window: count and sum of the observations in
/// it, and monotone deques of (step, value) whose fronts are its minimum and maximum
/// (each holds the steps not dominated by a later one; step indices increase).
#[derive(Debug, Clone, Default)]
struct WindowState {
    count: u32,
    sum: f64,
    mins: VecDeque<(u32, f32)>,
    maxs: VecDeque<(u32, f32)>,
}

impl WindowState {
    fn clear(&mut self) {
        self.count = 0;
        self.sum = 0.0;
        self.mins.clear();
        self.maxs.clear();
    }

    fn push(&mut self, step: u32, z: f32) {
        self.count += 1;
        self.sum += z as f64;
        while self.mins.back().is_some_and(|&(_, v)| v >= z) {
            self.mins.pop_back();
        }
        self.mins.push_back((step, z));
        while self.maxs.back().is_some_and(|&(_, v)| v <= z) {
            self.maxs.pop_back();
        }
        self.maxs.push_back((step, z));
    }

    /// Removes the observation `z` of `step`, the oldest step still in the window: if a
    /// deque holds it, it is at the front.
    fn pop(&mut self, step: u32, z: f32) {
        self.count -= 1;
        // Exactly 0 when empty, so that no rounding of the sums carries over.
        self.sum = if self.count == 0 { 0.0 } else { self.sum - z as f64 };
        if self.mins.front().is_some_and(|&(s, _)| s == step) {
            self.mins.pop_front();
        }
        if self.maxs.front().is_some_and(|&(s, _)| s == step) {
            self.maxs.pop_front();
        }
    }

    /// `mean`, `min`, `max` (NaN when the window holds nothing).
    fn values(&self) -> [f32; 3] {
        if self.count == 0 {
            return [f32::NAN; 3];
        }
        let front = |q: &VecDeque<(u32, f32)>| q.front().map_or(f32::NAN, |&(_, v)| v);
        [(self.sum / self.count as f64) as f32, front(&self.mins), front(&self.maxs)]
    }
}

impl StayWriter<'_> {
    /// Writes `seq`'s (T, F) rows at the label `times` (hours, increasing) into `out`
    /// (length T * F).
    pub fn write(&mut self, seq: &Sequence, times: &[f32], out: &mut [f32]) -> Result<()> {
        let f = self.features.width();
        if out.len() != times.len() * f {
            bail!("online features: {} values of room for {} label times of {f} features", out.len(), times.len());
        }
        if let Some(bad) = times.iter().find(|t| !t.is_finite()) {
            bail!("record {}: label time {bad} is not a finite number of hours", seq.record_id);
        }
        if let Some(w) = times.windows(2).find(|w| w[0] >= w[1]) {
            bail!("record {}: label times must increase, got {} then {}", seq.record_id, w[0], w[1]);
        }
        for s in &mut self.state {
            s.count = 0;
            s.sum = 0.0;
            (s.min, s.max, s.last, s.last_time) = (f32::NAN, f32::NAN, f32::NAN, f32::NAN);
            s.windows.iter_mut().for_each(WindowState::clear);
        }
        let res = self.features.resolution_minutes;
        // Steps read so far, and per window the first step still inside it.
        let mut seen = 0usize;
        let mut first_in = [0usize; WINDOW_HOURS.len()];
        for (&t, row) in times.iter().zip(out.chunks_mut(f)) {
            let now_seen = steps_seen(seq, t, res);
            for step in seen..now_seen {
                self.add_step(seq, step);
            }
            seen = now_seen.max(seen);
            for (w, &hours) in WINDOW_HOURS.iter().enumerate() {
                let start = t as f64 - hours;
                while first_in[w] < seen && (seq.times[first_in[w]] as f64) + TIME_EPS < start {
                    self.drop_step(seq, first_in[w], w);
                    first_in[w] += 1;
                }
            }
            self.write_row(t, row);
        }
        Ok(())
    }

    fn add_step(&mut self, seq: &Sequence, step: usize) {
        let time = seq.times[step];
        let (slot, view) = (&self.slot, self.view);
        for (c, v) in seq.step(step) {
            let Some(j) = slot[c] else { continue };
            let z = (v - view.mean[j]) / view.std[j];
            let s = &mut self.state[j];
            if s.count == 0 {
                (s.min, s.max) = (z, z);
            }
            s.count += 1;
            s.sum += z as f64;
            s.min = s.min.min(z);
            s.max = s.max.max(z);
            s.last = z;
            s.last_time = time;
            for win in &mut s.windows {
                win.push(step as u32, z);
            }
        }
    }

    /// Takes step `step` out of window `window`; its z-scores are recomputed by the same
    /// arithmetic as [`Self::add_step`]'s, so the same values leave as entered.
    fn drop_step(&mut self, seq: &Sequence, step: usize, window: usize) {
        let (slot, view) = (&self.slot, self.view);
        for (c, v) in seq.step(step) {
            let Some(j) = slot[c] else { continue };
            let z = (v - view.mean[j]) / view.std[j];
            self.state[j].windows[window].pop(step as u32, z);
        }
    }

    fn write_row(&self, t: f32, row: &mut [f32]) {
        for ((s, &col), &is_static) in self.state.iter().zip(&self.column).zip(&self.features.is_static) {
            if is_static {
                row[col] = s.last;
                continue;
            }
            let cols = &mut row[col..col + ONLINE_SERIES_STATS.len()];
            let (mean, since) = if s.count == 0 { (f32::NAN, f32::NAN) } else { ((s.sum / s.count as f64) as f32, t - s.last_time) };
            cols[..6].copy_from_slice(&[s.count as f32, mean, s.min, s.max, s.last, since]);
            cols[6..9].copy_from_slice(&s.windows[0].values());
            cols[9..12].copy_from_slice(&s.windows[1].values());
        }
        row[row.len() - 1] = t;
    }
}
