//! What an online run's predictions say beyond AUROC and AUPRC over all label rows (YAIB's
//! convention, [`super::metrics`]): AUROC by hour since admission, and for an onset task
//! the event-level figure an alarm system is judged by.

use serde::{Deserialize, Serialize};

use super::metrics::auroc;
use super::predictions::Predictions;

/// How far before an onset an alarm counts (the onset task's horizon).
pub const ALARM_WINDOW_HOURS: f32 = 6.0;

/// Share of label rows on which the event-level alarm fires.
pub const ALARM_FRACTION: f64 = 0.05;

/// AUROC of the rows at one label time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HourAuroc {
    /// Hours since admission.
    pub time: f32,
    pub n: usize,
    pub positives: usize,
    /// `None` where the rows hold one class only.
    pub auroc: Option<f64>,
}

/// The event-level figure of an onset task: an alarm fires where the probability is at
/// least `threshold`, the value above which `alarm_fraction` of all rows lie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnsetAlarms {
    pub alarm_fraction: f64,
    pub threshold: f64,
    /// Onsets inside the labelled hours: stays whose rows stop before the last label hour
    /// on a positive row (the onset is the next hour).
    pub onsets: usize,
    /// Of those, onsets with an alarm in the [`ALARM_WINDOW_HOURS`] before them.
    pub alarmed: usize,
    /// Median over the alarmed onsets of the hours from the first such alarm to the onset.
    pub median_lead_hours: Option<f64>,
}

/// An online run's extra figures (in `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineSummary {
    pub rows: usize,
    pub stays: usize,
    pub auroc_by_hour: Vec<HourAuroc>,
    /// For onset tasks (`aki_online`) only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub onset_alarms: Option<OnsetAlarms>,
}

/// The figures of the first task of online `predictions` (rows in record order, then time
/// order); `onset_task` adds [`OnsetAlarms`] (`last_hour`: the last label hour).
pub fn online_summary(predictions: &Predictions, onset_task: bool, last_hour: f32) -> Option<OnlineSummary> {
    let times = predictions.times.as_ref()?;
    let (labels, probs) = predictions.task(0);
    let stays = stay_spans(&predictions.record_ids);
    Some(OnlineSummary {
        rows: labels.len(),
        stays: stays.len(),
        auroc_by_hour: auroc_by_hour(times, &labels, &probs),
        onset_alarms: onset_task.then(|| onset_alarms(times, &labels, &probs, &stays, last_hour, ALARM_FRACTION)),
    })
}

/// Row ranges of consecutive rows with the same record id (one stay's label rows).
pub fn stay_spans(ids: &[u32]) -> Vec<std::ops::Range<usize>> {
    let mut spans = Vec::new();
    let mut start = 0;
    for i in 1..=ids.len() {
        if i == ids.len() || ids[i] != ids[start] {
            spans.push(start..i);
            start = i;
        }
    }
    spans
}

/// AUROC of the rows at each distinct label time, in time order.
pub fn auroc_by_hour(times: &[f32], labels: &[f64], probs: &[f64]) -> Vec<HourAuroc> {
    // Rows sorted by time once (stable: rows of one time keep their order), then grouped:
    // a dataset card's label times may be many distinct values.
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by(|&a, &b| times[a].total_cmp(&times[b]));
    order
        .chunk_by(|&a, &b| times[a] == times[b])
        .map(|rows| {
            let time = times[rows[0]];
            let y: Vec<f64> = rows.iter().map(|&i| labels[i]).collect();
            let p: Vec<f64> = rows.iter().map(|&i| probs[i]).collect();
            let positives = y.iter().filter(|&&v| v == 1.0).count();
            HourAuroc { time, n: rows.len(), positives, auroc: auroc(&p, &y).ok() }
        })
        .collect()
}

/// The probability above which `fraction` of `probs` lie.
fn alarm_threshold(probs: &[f64], fraction: f64) -> f64 {
    let mut sorted = probs.to_vec();
    sorted.sort_by(f64::total_cmp);
    let k = ((1.0 - fraction) * sorted.len() as f64).floor() as usize;
    sorted.get(k.min(sorted.len().saturating_sub(1))).copied().unwrap_or(1.0)
}

/// The onset hour of one stay's label rows `span` of an onset task, or None when no onset
/// falls inside the labelled hours: an onset stay's label rows end positive at the hour
/// before its onset (the rows after it are excluded), while a stay that is still positive
/// at `last_hour` is positive only because its onset lies past the hours labelled.
pub fn onset_hour(times: &[f32], labels: &[f64], span: &std::ops::Range<usize>, last_hour: f32) -> Option<f32> {
    let last = span.end - 1;
    (labels[last] == 1.0 && times[last] < last_hour).then(|| times[last] + 1.0)
}

fn onset_alarms(times: &[f32], labels: &[f64], probs: &[f64], stays: &[std::ops::Range<usize>], last_hour: f32, fraction: f64) -> OnsetAlarms {
    let threshold = alarm_threshold(probs, fraction);
    let (mut onsets, mut leads) = (0, Vec::new());
    for span in stays {
        let Some(onset) = onset_hour(times, labels, span, last_hour) else { continue };
        onsets += 1;
        let first_alarm = span.clone().find(|&i| times[i] >= onset - ALARM_WINDOW_HOURS && probs[i] >= threshold);
        if let Some(i) = first_alarm {
            leads.push((onset - times[i]) as f64);
        }
    }
    leads.sort_by(f64::total_cmp);
    let median = (!leads.is_empty()).then(|| {
        let n = leads.len();
        if n % 2 == 1 { leads[n / 2] } else { 0.5 * (leads[n / 2 - 1] + leads[n / 2]) }
    });
    OnsetAlarms { alarm_fraction: fraction, threshold, onsets, alarmed: leads.len(), median_lead_hours: median }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn predictions(ids: Vec<u32>, times: Vec<f32>, labels: Vec<f64>, probs: Vec<f64>) -> Predictions {
        let n = ids.len();
        Predictions { tasks: vec!["aki_onset_6h".into()], record_ids: ids, folds: vec![Some(0); n], labels, probs, times: Some(times) }
    }

    #[test]
    fn auroc_by_hour_scores_each_hour_apart() {
        let times = vec![1.0, 2.0, 1.0, 2.0, 1.0, 2.0];
        let labels = vec![1.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let probs = vec![0.9, 0.2, 0.1, 0.8, 0.2, 0.9];
        let by = auroc_by_hour(&times, &labels, &probs);
        assert_eq!(by.len(), 2);
        assert_eq!((by[0].time, by[0].n, by[0].positives, by[0].auroc), (1.0, 3, 1, Some(1.0)));
        assert_eq!(by[1].auroc, Some(0.5), "hour 2: one of the two positives above the one negative: {by:?}");
    }

    #[test]
    fn an_onset_is_alarmed_when_an_alarm_precedes_it_within_six_hours() {
        // Stay 1: onset at 5 h (rows 1..4 positive), alarm at 2 h. Stay 2: onset at 4 h, no
        // alarm. Stay 3: no onset (rows to the last hour, all negative).
        let ids = vec![1, 1, 1, 1, 2, 2, 2, 3, 3, 3, 3, 3, 3];
        let times = vec![1.0, 2.0, 3.0, 4.0, 1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let labels = vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let probs = vec![0.1, 0.95, 0.2, 0.3, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
        let s = online_summary(&predictions(ids, times, labels, probs), true, 6.0).unwrap();
        let a = s.onset_alarms.unwrap();
        assert_eq!((s.stays, s.rows, a.onsets, a.alarmed), (3, 13, 2, 1));
        assert_eq!(a.threshold, 0.95, "the top 5% of 13 rows is the one highest");
        assert_eq!(a.median_lead_hours, Some(3.0), "alarm at 2 h, onset at 5 h");
    }
}
