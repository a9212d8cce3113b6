//! Summary features of a sequence, the tree model's input: per channel of the model's
//! view, what a tabular baseline on ICU data computes (YAIB's and the literature's
//! "summary statistics of the window"), from the same sequences, channels and
//! training-split z-scores every other model reads.
//!
//! Per time-series channel (in the view's order), 8 features: `count` (observed steps),
//! `first`, `last`, `min`, `max`, `mean`, `std` (population, of the observed steps'
//! z-scored values) and `last_hours` (hours since admission of the last observation).
//! Per static channel (a descriptor observed once, e.g. Age): its value alone. Then 3 for
//! the whole stay: `steps` (steps with any observation), `observations` and
//! `span_hours` (time of the last step). A value of a channel never observed is NaN
//! (the boosters' missing value), except `count` (0).

use crate::data::batch::ChannelView;
use crate::data::Sequence;
use crate::models::layers::window_summary::{ChannelStats, SERIES_STATS, STAY_STATS};

/// Which columns a model's view gives, and which of its channels are static.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryFeatures {
    /// (D,) the view's channel names, in model input order.
    channels: Vec<String>,
    /// (D,) true for a static channel (one feature: its value).
    is_static: Vec<bool>,
}

impl SummaryFeatures {
    /// Features over `channels` (model input order); `is_static[j]` marks channel j static.
    pub fn new(channels: Vec<String>, is_static: Vec<bool>) -> Self {
        assert_eq!(channels.len(), is_static.len(), "one static flag per channel");
        Self { channels, is_static }
    }

    /// (D,) which channels are static.
    pub fn static_mask(&self) -> &[bool] {
        &self.is_static
    }

    /// Number of columns F.
    pub fn width(&self) -> usize {
        let statics = self.is_static.iter().filter(|&&s| s).count();
        statics + (self.channels.len() - statics) * SERIES_STATS.len() + STAY_STATS.len()
    }

    /// (F,) column names: `HR.mean`, ..., `Age`, ..., `steps`, `observations`, `span_hours`.
    pub fn names(&self) -> Vec<String> {
        let mut names = channel_columns(&self.channels, &self.is_static, &SERIES_STATS);
        names.extend(STAY_STATS.iter().map(|s| s.to_string()));
        names
    }

    /// (N, F) row-major features of `seqs`, z-scored through `view` (whose width is D).
    pub fn matrix(&self, seqs: &[&Sequence], view: &ChannelView) -> Vec<f32> {
        assert_eq!(view.width(), self.channels.len(), "the view has the features' channels");
        let f = self.width();
        let mut out = vec![0f32; seqs.len() * f];
        for (seq, row) in seqs.iter().zip(out.chunks_mut(f)) {
            self.write_row(seq, view, row);
        }
        out
    }

    /// One sequence's (F,) features into `row`.
    fn write_row(&self, seq: &Sequence, view: &ChannelView, row: &mut [f32]) {
        let mut acc = vec![ChannelStats::default(); self.channels.len()];
        let slot = view.slots(seq.num_channels());
        let mut observations = 0usize;
        let mut steps = 0usize;
        for t in 0..seq.len() {
            let mut any = false;
            for (c, v) in seq.step(t) {
                let Some(j) = slot.get(c).copied().flatten() else { continue };
                acc[j].push((v - view.mean[j]) / view.std[j], seq.times[t]);
                observations += 1;
                any = true;
            }
            steps += any as usize;
        }
        let mut col = 0;
        for (stats, &is_static) in acc.iter().zip(&self.is_static) {
            if is_static {
                row[col] = stats.last;
                col += 1;
            } else {
                row[col..col + SERIES_STATS.len()].copy_from_slice(&stats.series());
                col += SERIES_STATS.len();
            }
        }
        let span = seq.times.last().copied().unwrap_or(f32::NAN);
        row[col..].copy_from_slice(&[steps as f32, observations as f32, span]);
    }
}

/// The per-channel column names of a feature table: a static channel's name alone, a
/// series channel's `NAME.STAT` for each of `stats`, in channel order.
pub(super) fn channel_columns(channels: &[String], is_static: &[bool], stats: &[&str]) -> Vec<String> {
    let mut names = Vec::new();
    for (name, &is_static) in channels.iter().zip(is_static) {
        if is_static {
            names.push(name.clone());
        } else {
            names.extend(stats.iter().map(|s| format!("{name}.{s}")));
        }
    }
    names
}

