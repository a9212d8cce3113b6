//! Per-time labels from MEDS (a card with `online: true`): a subject's label rows become
//! sequences, "episodes", each predicted at every one of its label times from one pass.
//!
//! An episode's sequence starts `window_hours` before its first label's prediction time
//! and ends at its last label's. So the first label sees the same look-back as a window
//! card's sample, and each later label everything since the episode's start. A label more
//! than `window_hours` after the one before starts a new episode: the sequence would
//! otherwise carry a long stretch without labels, and the two parts would be one sample
//! for the folds. So does a label that would make the episode longer than a sequence can
//! hold ([`MAX_WINDOW_HOURS`]).

use super::labels::{Label, Labels};
use crate::data::dataset_card::MAX_WINDOW_HOURS;
use crate::data::online::LabelRow;
use std::collections::HashMap;

const MICROS_PER_MINUTE: i64 = 60_000_000;
const MICROS_PER_HOUR: f64 = 3_600_000_000.0;

/// One sequence of a subject's label rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Episode {
    pub subject_id: i64,
    /// Microseconds since the epoch: the sequence's time 0.
    pub start: i64,
    /// Indices into the label rows, in time order (rows with a `boolean_value` only).
    pub labels: Vec<usize>,
}

impl Episode {
    /// The prediction time of its last label row: where its sequence ends.
    pub fn end(&self, labels: &Labels) -> i64 {
        labels.rows[*self.labels.last().expect("an episode has a label")].prediction_time
    }

    /// Its label rows, times in hours since [`Self::start`].
    pub fn label_rows(&self, labels: &Labels) -> Vec<LabelRow> {
        self.labels
            .iter()
            .map(|&i| {
                let l = &labels.rows[i];
                let value = if l.value == Some(true) { 1.0 } else { 0.0 };
                LabelRow { time: ((l.prediction_time - self.start) as f64 / MICROS_PER_HOUR) as f32, labels: vec![value] }
            })
            .collect()
    }
}

/// The episodes of `labels` (sorted by subject and time, as [`super::read_labels`] gives
/// them) for a look-back of `window_minutes`; rows with `usable[i]` false (no
/// `boolean_value`) are left out. The order is the labels', so an episode's index is
/// the same for the same files.
pub fn episodes(labels: &Labels, usable: &[bool], window_minutes: u32) -> Vec<Episode> {
    let window = window_minutes as i64 * MICROS_PER_MINUTE;
    let longest = (MAX_WINDOW_HOURS * 60.0) as i64 * MICROS_PER_MINUTE;
    let mut out: Vec<Episode> = Vec::new();
    let mut last: Option<(i64, i64)> = None; // (subject, previous label's time)
    for (i, l) in labels.rows.iter().enumerate().filter(|&(i, _)| usable[i]) {
        let continues = out.last().zip(last).is_some_and(|(e, (subject, previous))| {
            subject == l.subject_id && l.prediction_time - previous <= window && l.prediction_time - e.start <= longest
        });
        if continues {
            out.last_mut().expect("an open episode").labels.push(i);
        } else {
            out.push(Episode { subject_id: l.subject_id, start: l.prediction_time - window, labels: vec![i] });
        }
        last = Some((l.subject_id, l.prediction_time));
    }
    out
}

/// The episodes as the samples the event reader fills: one row per episode at its end
/// (its value: whether any of its labels is true), and each one's look-back in minutes.
pub fn as_samples(episodes: &[Episode], labels: &Labels) -> (Labels, Vec<u32>) {
    let rows: Vec<Label> = episodes
        .iter()
        .map(|e| Label {
            subject_id: e.subject_id,
            prediction_time: e.end(labels),
            value: Some(e.labels.iter().any(|&i| labels.rows[i].value == Some(true))),
        })
        .collect();
    let lookback = episodes.iter().map(|e| ((e.end(labels) - e.start) / MICROS_PER_MINUTE) as u32).collect();
    let mut by_subject = HashMap::new();
    let mut start = 0;
    for chunk in rows.chunk_by(|a, b| a.subject_id == b.subject_id) {
        by_subject.insert(chunk[0].subject_id, start..start + chunk.len());
        start += chunk.len();
    }
    (Labels { rows, by_subject }, lookback)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOUR: i64 = 60 * MICROS_PER_MINUTE;

    fn labels(rows: &[(i64, i64, Option<bool>)]) -> Labels {
        let rows: Vec<Label> = rows.iter().map(|&(s, h, v)| Label { subject_id: s, prediction_time: h * HOUR, value: v }).collect();
        let mut by_subject = HashMap::new();
        let mut start = 0;
        for chunk in rows.chunk_by(|a, b| a.subject_id == b.subject_id) {
            by_subject.insert(chunk[0].subject_id, start..start + chunk.len());
            start += chunk.len();
        }
        Labels { rows, by_subject }
    }

    #[test]
    fn a_gap_longer_than_the_window_or_another_subject_starts_an_episode() {
        let l = labels(&[(1, 10, Some(false)), (1, 11, Some(true)), (1, 30, Some(false)), (1, 55, Some(false)), (2, 12, Some(false))]);
        let e = episodes(&l, &[true; 5], 24 * 60);
        let parts: Vec<Vec<usize>> = e.iter().map(|e| e.labels.clone()).collect();
        assert_eq!(parts, vec![vec![0, 1, 2], vec![3], vec![4]], "30 -> 55 is 25 h, more than the 24 h window");
        assert_eq!(e[0].start, (10 - 24) * HOUR);
        let times: Vec<f32> = e[0].label_rows(&l).iter().map(|r| r.time).collect();
        assert_eq!(times, vec![24.0, 25.0, 44.0], "hours since the start, the first at the window's length");
        let (samples, lookback) = as_samples(&e, &l);
        assert_eq!(samples.rows[0].prediction_time, 30 * HOUR);
        assert_eq!(samples.rows[0].value, Some(true), "any true label");
        assert_eq!(lookback[0], 44 * 60);
        assert_eq!(samples.by_subject[&2], 2..3);
    }

    #[test]
    fn rows_without_a_value_are_left_out() {
        let l = labels(&[(1, 10, None), (1, 11, Some(true))]);
        let e = episodes(&l, &[false, true], 60);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].labels, vec![1]);
        assert_eq!(e[0].start, 10 * HOUR);
    }

    #[test]
    fn an_episode_never_outgrows_a_sequence() {
        let step = 20; // hours, within a 24 h window
        let rows: Vec<(i64, i64, Option<bool>)> = (0..100).map(|k| (1, k * step, Some(false))).collect();
        let l = labels(&rows);
        for e in episodes(&l, &[true; 100], 24 * 60) {
            let span_hours = (e.end(&l) - e.start) as f64 / HOUR as f64;
            assert!(span_hours <= MAX_WINDOW_HOURS, "{span_hours} h");
        }
    }
}
