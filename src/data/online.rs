//! Per-time labels: a stay with an ordered list of label times, each with its labels, so
//! that a recurrent model predicts at every label time from one pass over the stay.
//!
//! - [`OnlineLabels`]: the label rows of every prepared sequence (none: the stay is excluded).
//! - [`steps_seen`]: the causal rule, which steps a label at time t may read.
//! - [`mortality_online`] and [`aki_online`]: set-a's two built-in online tasks
//!   (docs/online.md gives their definitions and counts).
//! - [`OnlineLabels::from_rows`]: a dataset card's own label rows (`online: true`; the
//!   long format's `id,time,label` outcomes, MEDS's label rows grouped per subject).

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

use super::{PreparedData, Sequence};

/// Hours at which set-a's online tasks predict: 1, 2, ..., 48.
pub const SETA_HOURS: std::ops::RangeInclusive<u32> = 1..=48;

/// How far ahead `aki_online` looks: a label at t is positive when AKI starts in (t, t + 6 h].
pub const AKI_HORIZON_HOURS: f32 = 6.0;

/// One label time of a stay and its K labels (0/1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelRow {
    /// Hours since admission. The prediction reads the events strictly before this time.
    pub time: f32,
    pub labels: Vec<f32>,
}

/// Why a stay has no label rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exclusion {
    /// `aki_online`: neither a creatinine value nor urine output with a weight.
    AkiNotAssessable,
    /// `aki_online`: the onset falls in the first hour, before the first prediction time.
    AkiInFirstHour,
}

/// The label rows of every prepared sequence, in the prepared data's order.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineLabels {
    /// K task names.
    pub task_names: Vec<String>,
    /// Per sequence its rows, times strictly increasing; empty for an excluded stay.
    pub rows: Vec<Vec<LabelRow>>,
    /// Per sequence why it has no rows (`None`: it has rows).
    pub excluded: Vec<Option<Exclusion>>,
}

/// What an [`OnlineLabels`] holds, for reports and docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineCounts {
    pub stays: usize,
    pub stays_with_rows: usize,
    pub excluded_not_assessable: usize,
    pub excluded_first_hour: usize,
    pub rows: usize,
    /// Rows whose first label is 1.
    pub positive_rows: usize,
    /// Stays with at least one positive row.
    pub positive_stays: usize,
}

impl OnlineLabels {
    /// The label rows a dataset card gives (none excluded: a stay without rows is not
    /// among the prepared sequences at all). Each stay's rows are sorted by time.
    pub fn from_rows(task_names: Vec<String>, mut rows: Vec<Vec<LabelRow>>) -> Self {
        for r in &mut rows {
            r.sort_by(|a, b| a.time.total_cmp(&b.time));
        }
        let excluded = vec![None; rows.len()];
        Self { task_names, rows, excluded }
    }

    /// Per stay, per task, whether any of its rows is positive: the stay's label for the
    /// folds' strata and the `prepare` report.
    pub fn stay_labels(&self) -> Vec<Vec<f32>> {
        let k = self.task_names.len();
        self.rows
            .iter()
            .map(|rs| (0..k).map(|t| if rs.iter().any(|r| r.labels[t] == 1.0) { 1.0 } else { 0.0 }).collect())
            .collect()
    }

    /// Number of stays with at least one label row.
    pub fn stays_with_rows(&self) -> usize {
        self.rows.iter().filter(|r| !r.is_empty()).count()
    }

    /// Counts of stays, exclusions, rows and positives.
    pub fn counts(&self) -> OnlineCounts {
        let excluded = |why| self.excluded.iter().filter(|e| **e == Some(why)).count();
        OnlineCounts {
            stays: self.rows.len(),
            stays_with_rows: self.stays_with_rows(),
            excluded_not_assessable: excluded(Exclusion::AkiNotAssessable),
            excluded_first_hour: excluded(Exclusion::AkiInFirstHour),
            rows: self.rows.iter().map(Vec::len).sum(),
            positive_rows: self.rows.iter().flatten().filter(|r| r.labels[0] == 1.0).count(),
            positive_stays: self.rows.iter().filter(|rs| rs.iter().any(|r| r.labels[0] == 1.0)).count(),
        }
    }
}

/// How many of `seq`'s first steps a label at `time` hours reads: the steps whose whole
/// bin (`resolution_minutes` long, starting at the step's time) ends by `time`. So the
/// prediction at t reads only events strictly before t (an event at minute 61 of a
/// 60-minute grid sits in the bin [60, 120) and is read from t = 2 h on), and nothing a
/// later event changes can reach it.
pub fn steps_seen(seq: &Sequence, time: f32, resolution_minutes: u32) -> usize {
    let bin_hours = resolution_minutes as f64 / 60.0;
    // A small tolerance: bin ends and label times are both multiples of a minute.
    let limit = time as f64 + 1e-6;
    seq.times.partition_point(|&s| s as f64 + bin_hours <= limit)
}

/// `mortality_online`: in-hospital death at every hour 1..48 of every stay (the
/// prediction at hour 48 is the stay-level task's). PhysioNet data only.
pub fn mortality_online(data: &PreparedData) -> Result<OnlineLabels> {
    if data.outcomes.len() != data.sequences.len() {
        bail!("data.problem = mortality_online needs PhysioNet data (records and an Outcomes file), not a dataset card");
    }
    let rows = data
        .outcomes
        .iter()
        .map(|o| {
            let death = if o.in_hospital_death { 1.0 } else { 0.0 };
            SETA_HOURS.map(|h| LabelRow { time: h as f32, labels: vec![death] }).collect()
        })
        .collect();
    Ok(OnlineLabels { task_names: vec!["in_hospital_death".into()], rows, excluded: vec![None; data.sequences.len()] })
}

/// The set-a channels `aki_online` reads.
struct AkiChannels {
    creatinine: usize,
    urine: usize,
    weight: usize,
}

impl AkiChannels {
    fn of(channels: &[String]) -> Result<Self> {
        let find = |name: &str| {
            channels.iter().position(|c| c == name).ok_or_else(|| {
                anyhow::anyhow!("data.problem = aki_online needs the channel `{name}` (PhysioNet set-a's Creatinine, Urine, Weight)")
            })
        };
        Ok(Self { creatinine: find("Creatinine")?, urine: find("Urine")?, weight: find("Weight")? })
    }
}

/// `aki_online`: KDIGO stage-1 AKI onset within the next 6 hours, at every hour 1..48,
/// from creatinine, urine output and weight (docs/online.md: the definition, where it
/// departs from YAIB's, and the counts). Rows at and after the onset are dropped.
pub fn aki_online(data: &PreparedData) -> Result<OnlineLabels> {
    if data.outcomes.len() != data.sequences.len() {
        bail!("data.problem = aki_online needs PhysioNet data (records and an Outcomes file), not a dataset card");
    }
    let ch = AkiChannels::of(&data.channels)?;
    let (mut rows, mut excluded) = (Vec::with_capacity(data.len()), Vec::with_capacity(data.len()));
    for seq in &data.sequences {
        let (r, why) = match aki_onset(seq, &ch) {
            None => (Vec::new(), Some(Exclusion::AkiNotAssessable)),
            Some(onset) => {
                let r = onset_rows(onset);
                let why = r.is_empty().then_some(Exclusion::AkiInFirstHour);
                (r, why)
            }
        };
        rows.push(r);
        excluded.push(why);
    }
    Ok(OnlineLabels { task_names: vec!["aki_onset_6h".into()], rows, excluded })
}

/// The hourly rows of a stay whose AKI starts at `onset` hours (infinity: never): label 1
/// where the onset is at most [`AKI_HORIZON_HOURS`] ahead, rows from the onset on dropped.
pub fn onset_rows(onset: f32) -> Vec<LabelRow> {
    SETA_HOURS
        .map(|h| h as f32)
        .take_while(|&t| t < onset)
        .map(|t| LabelRow { time: t, labels: vec![if onset <= t + AKI_HORIZON_HOURS { 1.0 } else { 0.0 }] })
        .collect()
}

/// The hour at which KDIGO stage-1 AKI becomes known in `seq` (the end of the hour that
/// holds the triggering value; infinity when it never does), or `None` when neither
/// criterion can be assessed (no creatinine, and no urine output with a weight).
///
/// - Creatinine: a value at least 0.3 mg/dL above the lowest value of the 48 hours before
///   it, or at least 1.5 times the lowest earlier value of the stay (KDIGO's 7 days; a
///   set-a stay is 48 hours).
/// - Urine: six consecutive hours, each with urine charted, whose total is below
///   0.5 mL/kg/h times the first recorded weight.
fn aki_onset(seq: &Sequence, ch: &AkiChannels) -> Option<f32> {
    let creatinine: Vec<(f32, f32)> = channel_values(seq, ch.creatinine);
    let weight = channel_values(seq, ch.weight).into_iter().map(|(_, v)| v).find(|&w| w > 0.0);
    let urine = channel_values(seq, ch.urine);
    let urine_assessable = weight.is_some() && !urine.is_empty();
    if creatinine.is_empty() && !urine_assessable {
        return None;
    }
    let by_creatinine = creatinine_onset(&creatinine);
    let by_urine = weight.map_or(f32::INFINITY, |w| urine_onset(&urine, w));
    Some(by_creatinine.min(by_urine))
}

/// `(time, value)` of every observation of channel `c`, in time order.
fn channel_values(seq: &Sequence, c: usize) -> Vec<(f32, f32)> {
    (0..seq.len()).filter_map(|t| seq.value(t, c).map(|v| (seq.times[t], v))).collect()
}

/// End of the hour holding `time` hours: when a value observed then is known hourly.
fn hour_end(time: f32) -> f32 {
    time.floor() + 1.0
}

/// The creatinine criterion's onset over `(time, mg/dL)` values in time order.
fn creatinine_onset(values: &[(f32, f32)]) -> f32 {
    for (i, &(t, v)) in values.iter().enumerate() {
        let earlier = &values[..i];
        let lowest_48h = earlier.iter().filter(|(s, _)| t - s <= 48.0).map(|&(_, x)| x).fold(f32::INFINITY, f32::min);
        let lowest = earlier.iter().map(|&(_, x)| x).fold(f32::INFINITY, f32::min);
        if v - lowest_48h >= 0.3 - 1e-6 || v >= 1.5 * lowest {
            return hour_end(t);
        }
    }
    f32::INFINITY
}

/// The urine criterion's onset over `(time, mL)` values for a weight in kg: the end of the
/// sixth of six consecutive charted hours below 0.5 mL/kg/h in total.
fn urine_onset(values: &[(f32, f32)], weight_kg: f32) -> f32 {
    let mut per_hour = std::collections::BTreeMap::<i64, f32>::new();
    for &(t, v) in values {
        *per_hour.entry(t.floor() as i64).or_default() += v;
    }
    let threshold = 0.5 * weight_kg * 6.0;
    for (&h, _) in &per_hour {
        let window: Option<Vec<f32>> = (h - 5..=h).map(|k| per_hour.get(&k).copied()).collect();
        if let Some(w) = window {
            if w.iter().sum::<f32>() < threshold {
                return (h + 1) as f32;
            }
        }
    }
    f32::INFINITY
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq_with(times: &[f32]) -> Sequence {
        let mut s = Sequence::empty(1, 2);
        for &t in times {
            s.push_step(t, [(0, 1.0)]);
        }
        s
    }

    #[test]
    fn a_label_reads_only_the_bins_that_end_by_its_time() {
        let s = seq_with(&[0.0, 1.0, 2.0, 5.0]);
        assert_eq!(steps_seen(&s, 0.5, 60), 0);
        assert_eq!(steps_seen(&s, 1.0, 60), 1);
        assert_eq!(steps_seen(&s, 1.99, 60), 1);
        assert_eq!(steps_seen(&s, 2.0, 60), 2);
        assert_eq!(steps_seen(&s, 5.5, 60), 3);
        assert_eq!(steps_seen(&s, 6.0, 60), 4);
        // At a 1-minute grid a step at 1 h is read from 1 h 1 min on.
        assert_eq!(steps_seen(&s, 1.0 + 1.0 / 60.0, 1), 2);
        assert_eq!(steps_seen(&s, 1.0 + 0.5 / 60.0, 1), 1);
    }

    #[test]
    fn onset_rows_are_positive_six_hours_ahead_and_stop_at_the_onset() {
        let rows = onset_rows(10.0);
        assert_eq!(rows.len(), 9, "hours 1..9 precede an onset at 10 h");
        let positive: Vec<f32> = rows.iter().filter(|r| r.labels[0] == 1.0).map(|r| r.time).collect();
        assert_eq!(positive, vec![4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert!(onset_rows(1.0).is_empty());
        let never = onset_rows(f32::INFINITY);
        assert_eq!(never.len(), 48);
        assert!(never.iter().all(|r| r.labels[0] == 0.0));
    }

    #[test]
    fn creatinine_rises_trigger_at_the_end_of_their_hour() {
        assert_eq!(creatinine_onset(&[(0.5, 1.0), (3.2, 1.2), (7.5, 1.31)]), 8.0, "+0.31 over the 48 h minimum");
        assert_eq!(creatinine_onset(&[(0.5, 0.4), (9.0, 0.61)]), 10.0, "1.5x the lowest");
        assert_eq!(creatinine_onset(&[(0.5, 1.0), (9.0, 1.2), (20.0, 1.1)]), f32::INFINITY);
        assert_eq!(creatinine_onset(&[(0.5, 3.0)]), f32::INFINITY, "a first value has no baseline");
    }

    #[test]
    fn low_urine_needs_six_charted_hours() {
        // 70 kg: the threshold is 0.5 * 70 * 6 = 210 mL over six hours.
        let low: Vec<(f32, f32)> = (2..8).map(|h| (h as f32 + 0.25, 30.0)).collect();
        assert_eq!(urine_onset(&low, 70.0), 8.0, "hours 2..7 at 30 mL: 180 mL");
        let mut gap = low.clone();
        gap.remove(3);
        assert_eq!(urine_onset(&gap, 70.0), f32::INFINITY, "an uncharted hour breaks the window");
        let enough: Vec<(f32, f32)> = (2..8).map(|h| (h as f32, 40.0)).collect();
        assert_eq!(urine_onset(&enough, 70.0), f32::INFINITY, "240 mL is not below 210");
    }
}
