//! Classification metrics: AUROC, AUPRC, accuracy, Brier score, bootstrap intervals.
//!
//! Pure f64 code with no candle: the trainer copies predicted probabilities out
//! of the model once per evaluation and scores them here. AUROC and AUPRC follow
//! the conventions of scikit-learn (`roc_auc_score`, `average_precision_score`)
//! so that our numbers are comparable with the published PhysioNet 2012 results,
//! which were almost all computed with it.

use serde::{Deserialize, Serialize};

use crate::util::rng::Rng;

/// Why a metric could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricError {
    /// AUROC and AUPRC are undefined unless both classes are present.
    #[error("metric needs both classes, got {positives} positives among {n} records")]
    SingleClass { positives: usize, n: usize },
    #[error("{scores} scores but {labels} labels")]
    LengthMismatch { scores: usize, labels: usize },
    #[error("no records to score")]
    Empty,
    #[error("score at index {index} is not finite")]
    NonFinite { index: usize },
    /// Labels must be exactly 0.0 or 1.0; anything else is a bug upstream.
    #[error("label at index {index} is {value}, expected 0 or 1")]
    InvalidLabel { index: usize, value: f64 },
    /// The bootstrap kept drawing single-class resamples (a tiny or extremely
    /// unbalanced set); its interval would be meaningless.
    #[error("bootstrap gave up after {attempts} single-class resamples")]
    BootstrapExhausted { attempts: usize },
}

/// Checks lengths, finiteness and 0/1 labels; returns the number of positives.
fn validate(scores: &[f64], labels: &[f64]) -> Result<usize, MetricError> {
    if scores.len() != labels.len() {
        return Err(MetricError::LengthMismatch {
            scores: scores.len(),
            labels: labels.len(),
        });
    }
    if scores.is_empty() {
        return Err(MetricError::Empty);
    }
    if let Some(index) = scores.iter().position(|s| !s.is_finite()) {
        return Err(MetricError::NonFinite { index });
    }
    let mut positives = 0;
    for (index, &value) in labels.iter().enumerate() {
        match value {
            v if v == 1.0 => positives += 1,
            v if v == 0.0 => {}
            _ => return Err(MetricError::InvalidLabel { index, value }),
        }
    }
    Ok(positives)
}

/// Like [`validate`], and also requires both classes to be present.
fn validate_two_class(scores: &[f64], labels: &[f64]) -> Result<usize, MetricError> {
    let positives = validate(scores, labels)?;
    if positives == 0 || positives == labels.len() {
        return Err(MetricError::SingleClass {
            positives,
            n: labels.len(),
        });
    }
    Ok(positives)
}

/// Record indices sorted by score, descending (scores already validated finite).
fn order_descending(scores: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    order
}

/// Splits `order` (sorted by score) into runs of equal score, as (start, end) ranges.
fn tie_groups(order: &[usize], scores: &[f64]) -> Vec<(usize, usize)> {
    let mut groups = Vec::new();
    let mut start = 0;
    for i in 1..=order.len() {
        if i == order.len() || scores[order[i]] != scores[order[start]] {
            groups.push((start, i));
            start = i;
        }
    }
    groups
}

/// Area under the ROC curve via the Mann-Whitney U statistic.
///
/// Records get average ranks within groups of tied scores, so a tie between a
/// positive and a negative counts 1/2, exactly as the trapezoidal ROC area does.
pub fn auroc(scores: &[f64], labels: &[f64]) -> Result<f64, MetricError> {
    let positives = validate_two_class(scores, labels)?;
    let negatives = labels.len() - positives;
    let order = order_descending(scores);
    let n = order.len();
    // Ranks ascend with score; position i in the descending order has rank n - i.
    let mut positive_rank_sum = 0.0;
    for (start, end) in tie_groups(&order, scores) {
        // Average of ranks n-start, ..., n-end+1.
        let mean_rank = (n - start) as f64 - (end - start - 1) as f64 / 2.0;
        let group_positives = order[start..end]
            .iter()
            .filter(|&&i| labels[i] == 1.0)
            .count();
        positive_rank_sum += mean_rank * group_positives as f64;
    }
    let p = positives as f64;
    let u = positive_rank_sum - p * (p + 1.0) / 2.0;
    Ok(u / (p * negatives as f64))
}

/// Average precision, as scikit-learn's `average_precision_score`.
///
/// Sums `(R_n - R_{n-1}) * P_n` over the distinct score thresholds taken in
/// descending order, with all records tied at a threshold admitted together.
/// This is the step-wise area, not the (optimistic) trapezoidal one.
pub fn auprc(scores: &[f64], labels: &[f64]) -> Result<f64, MetricError> {
    let positives = validate_two_class(scores, labels)? as f64;
    let order = order_descending(scores);
    let (mut true_pos, mut previous_recall, mut ap) = (0usize, 0.0, 0.0);
    for (start, end) in tie_groups(&order, scores) {
        true_pos += order[start..end]
            .iter()
            .filter(|&&i| labels[i] == 1.0)
            .count();
        let precision = true_pos as f64 / end as f64; // `end` records predicted positive
        let recall = true_pos as f64 / positives;
        ap += (recall - previous_recall) * precision;
        previous_recall = recall;
    }
    Ok(ap)
}

/// Fraction of records whose prediction `prob >= threshold` matches the label.
pub fn accuracy(scores_prob: &[f64], labels: &[f64], threshold: f64) -> Result<f64, MetricError> {
    validate(scores_prob, labels)?;
    let correct = scores_prob
        .iter()
        .zip(labels)
        .filter(|(&p, &y)| (p >= threshold) == (y == 1.0))
        .count();
    Ok(correct as f64 / labels.len() as f64)
}

/// Brier score: mean squared difference between probability and label (lower is better).
pub fn brier(probs: &[f64], labels: &[f64]) -> Result<f64, MetricError> {
    validate(probs, labels)?;
    let sum: f64 = probs
        .iter()
        .zip(labels)
        .map(|(p, y)| (p - y) * (p - y))
        .sum();
    Ok(sum / labels.len() as f64)
}

/// All binary metrics of one task (accuracy at threshold 0.5).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BinaryMetrics {
    pub auroc: f64,
    pub auprc: f64,
    pub accuracy: f64,
    pub brier: f64,
    pub n: usize,
    pub positives: usize,
}

/// Computes [`BinaryMetrics`] for predicted probabilities of the positive class.
pub fn binary_metrics(probs: &[f64], labels: &[f64]) -> Result<BinaryMetrics, MetricError> {
    let positives = validate_two_class(probs, labels)?;
    Ok(BinaryMetrics {
        auroc: auroc(probs, labels)?,
        auprc: auprc(probs, labels)?,
        accuracy: accuracy(probs, labels, 0.5)?,
        brier: brier(probs, labels)?,
        n: labels.len(),
        positives,
    })
}

/// Metrics of several binary tasks, in the order the tasks were given.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskMetrics {
    /// (task name, metrics) in task order; stored as a JSON object keyed by task name
    /// (as `evaluate --json` prints it), and read from the list of pairs older runs wrote.
    #[serde(with = "task_map")]
    pub tasks: Vec<(String, BinaryMetrics)>,
    pub mean_auroc: f64,
    pub mean_auprc: f64,
}

impl TaskMetrics {
    /// The metrics of the task called `name`, if present.
    pub fn get(&self, name: &str) -> Option<&BinaryMetrics> {
        self.tasks.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

/// Serde of the task list as an ordered JSON object `{"task": metrics, ...}`.
mod task_map {
    use super::BinaryMetrics;
    use serde::de::{MapAccess, SeqAccess, Visitor};
    use serde::ser::SerializeMap;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(tasks: &[(String, BinaryMetrics)], s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(tasks.len()))?;
        for (name, m) in tasks {
            map.serialize_entry(name, m)?;
        }
        map.end()
    }

    struct Tasks;

    impl<'de> Visitor<'de> for Tasks {
        type Value = Vec<(String, BinaryMetrics)>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object of task name to metrics (or a list of [name, metrics] pairs)")
        }

        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut out = Vec::new();
            while let Some(entry) = map.next_entry()? {
                out.push(entry);
            }
            Ok(out)
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out = Vec::new();
            while let Some(pair) = seq.next_element()? {
                out.push(pair);
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(String, BinaryMetrics)>, D::Error> {
        d.deserialize_any(Tasks)
    }
}

/// Column `k` of a row-major (N, K) matrix.
fn column(matrix: &[f64], k: usize, n_cols: usize) -> Vec<f64> {
    matrix.iter().skip(k).step_by(n_cols).copied().collect()
}

/// Metrics per task for multi-task outputs.
///
/// `probs` and `labels` are (N, K) row-major with K = `task_names.len()`.
/// Fails if any task fails (e.g. a task with a single class in this split).
pub fn task_metrics(
    probs: &[f64],
    labels: &[f64],
    task_names: &[&str],
) -> Result<TaskMetrics, MetricError> {
    let k = task_names.len();
    if probs.len() != labels.len() || (k > 0 && probs.len() % k != 0) {
        return Err(MetricError::LengthMismatch {
            scores: probs.len(),
            labels: labels.len(),
        });
    }
    if k == 0 || probs.is_empty() {
        return Err(MetricError::Empty);
    }
    let mut tasks = Vec::with_capacity(k);
    for (j, name) in task_names.iter().enumerate() {
        let metrics = binary_metrics(&column(probs, j, k), &column(labels, j, k))?;
        tasks.push((name.to_string(), metrics));
    }
    let mean =
        |f: fn(&BinaryMetrics) -> f64| tasks.iter().map(|(_, m)| f(m)).sum::<f64>() / k as f64;
    let (mean_auroc, mean_auprc) = (mean(|m| m.auroc), mean(|m| m.auprc));
    Ok(TaskMetrics {
        tasks,
        mean_auroc,
        mean_auprc,
    })
}

/// A confidence interval.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

/// How many single-class resamples in a row the bootstrap tolerates before giving up.
const MAX_CONSECUTIVE_REDRAWS: usize = 1000;

/// Linear-interpolated quantile of sorted values (numpy's default method).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// The fewest bootstrap resamples a command accepts for a 95% interval: with fewer, its
/// 2.5% and 97.5% points are the one or two most extreme resamples (one resample gives a
/// zero-width interval), which reads as a precision the data do not have.
pub const MIN_BOOTSTRAP: usize = 20;

/// Refuses a bootstrap count below [`MIN_BOOTSTRAP`], naming `flag`.
pub fn check_bootstrap_count(n: usize, flag: &str) -> anyhow::Result<()> {
    if n < MIN_BOOTSTRAP {
        anyhow::bail!(
            "{flag} {n} is too few resamples for a 95% interval: give at least {MIN_BOOTSTRAP} (the committed results use 1000)"
        );
    }
    Ok(())
}

/// Percentile bootstrap 95% interval of `metric`.
///
/// Resamples records with replacement using [`Rng`] seeded by `seed`, so the
/// interval is reproducible. A resample with a single class is redrawn (it does
/// not count towards `n_resamples`); after [`MAX_CONSECUTIVE_REDRAWS`] failures
/// in a row the bootstrap gives up with [`MetricError::BootstrapExhausted`].
pub fn bootstrap_interval(
    probs: &[f64],
    labels: &[f64],
    metric: fn(&[f64], &[f64]) -> Result<f64, MetricError>,
    n_resamples: usize,
    seed: u64,
) -> Result<Interval, MetricError> {
    // Computing the point estimate first reports bad input (lengths, NaN, one class) as such.
    metric(probs, labels)?;
    let n = labels.len();
    percentile_interval(metric, n_resamples, seed, |rng, p, y| {
        for _ in 0..n {
            let j = rng.below(n);
            p.push(probs[j]);
            y.push(labels[j]);
        }
    })
}

/// As [`bootstrap_interval`], but resampling whole groups of rows: `groups` are the row
/// ranges of the groups (an online run's label rows of each stay,
/// [`super::online_metrics::stay_spans`]). The rows of one stay are not independent, so
/// resampling rows one by one would give intervals that are too narrow.
pub fn grouped_bootstrap_interval(
    probs: &[f64],
    labels: &[f64],
    groups: &[std::ops::Range<usize>],
    metric: fn(&[f64], &[f64]) -> Result<f64, MetricError>,
    n_resamples: usize,
    seed: u64,
) -> Result<Interval, MetricError> {
    metric(probs, labels)?;
    if groups.iter().map(|r| r.len()).sum::<usize>() != labels.len() {
        return Err(MetricError::Empty);
    }
    percentile_interval(metric, n_resamples, seed, |rng, p, y| {
        for _ in 0..groups.len() {
            let r = groups[rng.below(groups.len())].clone();
            p.extend_from_slice(&probs[r.clone()]);
            y.extend_from_slice(&labels[r]);
        }
    })
}

/// The 2.5% and 97.5% points of `metric` over `n_resamples` resamples, each drawn by
/// `resample` into emptied `(probs, labels)` from [`Rng`] seeded by `seed`; a single-class
/// resample is redrawn, at most [`MAX_CONSECUTIVE_REDRAWS`] times in a row.
fn percentile_interval(
    metric: fn(&[f64], &[f64]) -> Result<f64, MetricError>,
    n_resamples: usize,
    seed: u64,
    mut resample: impl FnMut(&mut Rng, &mut Vec<f64>, &mut Vec<f64>),
) -> Result<Interval, MetricError> {
    if n_resamples == 0 {
        return Err(MetricError::Empty);
    }
    let mut rng = Rng::new(seed);
    let (mut p, mut y) = (Vec::new(), Vec::new());
    let mut values = Vec::with_capacity(n_resamples);
    let mut redraws = 0;
    while values.len() < n_resamples {
        p.clear();
        y.clear();
        resample(&mut rng, &mut p, &mut y);
        match metric(&p, &y) {
            Ok(v) => {
                values.push(v);
                redraws = 0;
            }
            Err(MetricError::SingleClass { .. }) if redraws < MAX_CONSECUTIVE_REDRAWS => redraws += 1,
            Err(MetricError::SingleClass { .. }) => return Err(MetricError::BootstrapExhausted { attempts: redraws + 1 }),
            Err(e) => return Err(e),
        }
    }
    values.sort_by(f64::total_cmp);
    Ok(Interval { lo: quantile_sorted(&values, 0.025), hi: quantile_sorted(&values, 0.975) })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    #[test]
    fn grouped_bootstrap_resamples_whole_stays() {
        // 40 stays of 10 identical rows each: rows are copies, so the stay is the unit and the
        // grouped interval must be wider than the rows-one-by-one interval.
        let mut rng = Rng::new(3);
        let (mut p, mut y, mut g) = (Vec::new(), Vec::new(), Vec::new());
        for stay in 0..40usize {
            let label = (stay % 2) as f64;
            let prob = 0.5 + 0.3 * (label - 0.5) + 0.4 * (rng.uniform() - 0.5);
            g.push(p.len()..p.len() + 10);
            for _ in 0..10 {
                p.push(prob);
                y.push(label);
            }
        }
        let rows = bootstrap_interval(&p, &y, auroc, 400, 0).unwrap();
        let stays = grouped_bootstrap_interval(&p, &y, &g, auroc, 400, 0).unwrap();
        assert!(stays.hi - stays.lo > 2.0 * (rows.hi - rows.lo), "stays {stays:?} rows {rows:?}");
        // One row per group is the plain bootstrap's resampling.
        // One row per group is the plain bootstrap's resampling, draw for draw.
        let single: Vec<std::ops::Range<usize>> = (0..p.len()).map(|i| i..i + 1).collect();
        let (a, b) = (grouped_bootstrap_interval(&p, &y, &single, auroc, 50, 1).unwrap(), bootstrap_interval(&p, &y, auroc, 50, 1).unwrap());
        assert_eq!((a.lo, a.hi), (b.lo, b.hi));
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < EPS
    }

    #[test]
    fn auroc_by_hand_with_ties() {
        // scores [0.1, 0.4, 0.4, 0.8], labels [0, 0, 1, 1].
        // Pairs (positive, negative): (0.4, 0.1) win, (0.4, 0.4) tie = 1/2,
        // (0.8, 0.1) win, (0.8, 0.4) win: (3 + 1/2) / 4 = 0.875.
        // By ranks: 1, 2.5, 2.5, 4; positives sum 6.5; U = 6.5 - 3 = 3.5; 3.5 / 4.
        let auc = auroc(&[0.1, 0.4, 0.4, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(auc, 0.875), "{auc}");
    }

    #[test]
    fn auroc_by_hand_no_ties() {
        // scores [0.1, 0.4, 0.35, 0.8], labels [0, 0, 1, 1] (scikit-learn's doc example).
        // Positive 0.35 beats 0.1 only; positive 0.8 beats both: 3 / 4 = 0.75.
        let auc = auroc(&[0.1, 0.4, 0.35, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(auc, 0.75), "{auc}");
    }

    #[test]
    fn auroc_all_tied_is_one_half() {
        // Every positive-negative pair ties: 1/2 each.
        let auc = auroc(&[0.3; 5], &[0.0, 1.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(auc, 0.5), "{auc}");
    }

    #[test]
    fn auroc_perfect_and_inverted() {
        let labels = [0.0, 0.0, 1.0, 1.0, 1.0];
        assert!(close(
            auroc(&[0.1, 0.2, 0.3, 0.4, 0.5], &labels).unwrap(),
            1.0
        ));
        assert!(close(
            auroc(&[0.5, 0.4, 0.3, 0.2, 0.1], &labels).unwrap(),
            0.0
        ));
    }

    #[test]
    fn auprc_by_hand_sklearn_doc_example() {
        // Descending: 0.8 (+): P=1,   R=1/2 -> 1/2 * 1
        //             0.4 (-): P=1/2, R=1/2 -> 0
        //             0.35(+): P=2/3, R=1   -> 1/2 * 2/3
        //             0.1 (-): P=1/2, R=1   -> 0
        // AP = 1/2 + 1/3 = 0.8333...
        let ap = auprc(&[0.1, 0.4, 0.35, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(ap, 5.0 / 6.0), "{ap}");
    }

    #[test]
    fn auprc_by_hand_with_ties() {
        // scores [0.9, 0.7, 0.7, 0.7, 0.2], labels [0, 1, 0, 1, 1]; 3 positives.
        // Threshold 0.9: TP 0, FP 1: P=0,   R=0   -> 0
        // Threshold 0.7 (three tied, admitted together): TP 2, FP 2: P=1/2, R=2/3
        //                                                  -> 2/3 * 1/2 = 1/3
        // Threshold 0.2: TP 3, FP 2: P=3/5, R=1 -> 1/3 * 3/5 = 1/5
        // AP = 1/3 + 1/5 = 8/15. (Ranking the tied positives first would give
        // 1/3 * 1/2 + 1/3 * 2/3 + 1/3 * 3/5 = 0.5889, so the grouping matters.)
        let ap = auprc(&[0.9, 0.7, 0.7, 0.7, 0.2], &[0.0, 1.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(ap, 8.0 / 15.0), "{ap}");
        // All tied: one threshold, P = prevalence, R = 1.
        let ap = auprc(&[0.5; 4], &[0.0, 1.0, 0.0, 1.0]).unwrap();
        assert!(close(ap, 0.5), "{ap}");
    }

    #[test]
    fn auprc_perfect_is_one() {
        let ap = auprc(&[0.1, 0.2, 0.8, 0.9], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(ap, 1.0), "{ap}");
    }

    #[test]
    fn single_class_is_an_error() {
        let s = [0.1, 0.2, 0.3];
        let expected = Err(MetricError::SingleClass { positives: 0, n: 3 });
        assert_eq!(auroc(&s, &[0.0; 3]), expected);
        assert_eq!(auprc(&s, &[0.0; 3]), expected);
        let expected = Err(MetricError::SingleClass { positives: 3, n: 3 });
        assert_eq!(auroc(&s, &[1.0; 3]), expected);
        assert_eq!(auprc(&s, &[1.0; 3]), expected);
    }

    #[test]
    fn bad_input_is_an_error() {
        let mismatch = Err(MetricError::LengthMismatch {
            scores: 2,
            labels: 3,
        });
        assert_eq!(auroc(&[0.1, 0.2], &[0.0, 1.0, 0.0]), mismatch);
        assert_eq!(brier(&[0.1, 0.2], &[0.0, 1.0, 0.0]), mismatch);
        assert_eq!(auroc(&[], &[]), Err(MetricError::Empty));
        assert_eq!(accuracy(&[], &[], 0.5), Err(MetricError::Empty));
        let nan = Err(MetricError::NonFinite { index: 1 });
        assert_eq!(auroc(&[0.1, f64::NAN, 0.3], &[0.0, 1.0, 0.0]), nan);
        assert_eq!(auprc(&[0.1, f64::INFINITY, 0.3], &[0.0, 1.0, 0.0]), nan);
        assert_eq!(
            auroc(&[0.1, 0.2], &[0.0, 0.5]),
            Err(MetricError::InvalidLabel {
                index: 1,
                value: 0.5
            })
        );
    }

    #[test]
    fn brier_and_accuracy_small_cases() {
        let probs = [0.9, 0.2, 0.6, 0.4];
        let labels = [1.0, 0.0, 0.0, 1.0];
        // (0.01 + 0.04 + 0.36 + 0.36) / 4 = 0.1925
        assert!(close(brier(&probs, &labels).unwrap(), 0.1925));
        // Predictions at 0.5: 1, 0, 1, 0 -> right, right, wrong, wrong.
        assert!(close(accuracy(&probs, &labels, 0.5).unwrap(), 0.5));
        // At 0.3: 1, 0, 1, 1 -> right, right, wrong, right. A prob equal to the
        // threshold counts as positive.
        assert!(close(accuracy(&probs, &labels, 0.3).unwrap(), 0.75));
        assert!(close(accuracy(&[0.5], &[1.0], 0.5).unwrap(), 1.0));
        // Single class is fine for these two.
        assert!(close(brier(&[1.0, 0.0], &[1.0, 0.0]).unwrap(), 0.0));
    }

    #[test]
    fn binary_and_task_metrics() {
        let m = binary_metrics(&[0.1, 0.4, 0.35, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(close(m.auroc, 0.75) && close(m.auprc, 5.0 / 6.0));
        assert_eq!((m.n, m.positives), (4, 2));
        // Two tasks, row-major (N=4, K=2): column 0 is the case above, column 1 perfect.
        let probs = [0.1, 0.1, 0.4, 0.2, 0.35, 0.8, 0.8, 0.9];
        let labels = [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0];
        let t = task_metrics(&probs, &labels, &["mortality", "los3"]).unwrap();
        assert_eq!(t.tasks[0].0, "mortality");
        assert_eq!(t.tasks[0].1, m);
        assert!(close(t.get("los3").unwrap().auroc, 1.0));
        assert!(close(t.mean_auroc, 0.875));
        assert!(close(t.mean_auprc, (5.0 / 6.0 + 1.0) / 2.0));
        assert!(matches!(
            task_metrics(&probs, &labels, &["a", "b", "c"]),
            Err(MetricError::LengthMismatch { .. })
        ));
        assert_eq!(task_metrics(&[], &[], &[]).unwrap_err(), MetricError::Empty);
        let json = serde_json::to_string(&t).unwrap();
        // Tasks are an object keyed by name, in task order, like `evaluate --json`.
        assert!(json.starts_with("{\"tasks\":{\"mortality\":{\"auroc\""), "{json}");
        assert!(json.find("\"mortality\"") < json.find("\"los3\""), "{json}");
        // Names, order and counts come back; floats to the last bit or so (serde_json's
        // default float parsing is not exact).
        let same = |back: &TaskMetrics| {
            back.tasks.len() == 2
                && back.tasks.iter().zip(&t.tasks).all(|(a, b)| a.0 == b.0 && a.1.n == b.1.n && (a.1.brier - b.1.brier).abs() < 1e-15)
        };
        let back: TaskMetrics = serde_json::from_str(&json).unwrap();
        assert!(same(&back), "{back:?}");
        // The list of pairs that older summary.json files hold still reads.
        let old = json.replace("{\"mortality\":", "[[\"mortality\",").replace(",\"los3\":", "],[\"los3\",").replace("}},\"mean_auroc", "}]],\"mean_auroc");
        let back: TaskMetrics = serde_json::from_str(&old).unwrap_or_else(|e| panic!("{e}: {old}"));
        assert!(same(&back), "{back:?}");
    }

    /// Synthetic scores that separate the classes partially (AUROC near 0.76).
    fn synthetic(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        let labels: Vec<f64> = (0..n).map(|_| (rng.uniform() < 0.3) as u8 as f64).collect();
        let probs = labels
            .iter()
            .map(|&y| 1.0 / (1.0 + (-(rng.normal() + y)).exp()))
            .collect();
        (probs, labels)
    }

    #[test]
    fn bootstrap_contains_estimate_is_reproducible_and_narrows() {
        let (p, y) = synthetic(200, 11);
        let point = auroc(&p, &y).unwrap();
        let a = bootstrap_interval(&p, &y, auroc, 300, 5).unwrap();
        assert!(a.lo <= point && point <= a.hi, "{a:?} vs {point}");
        let b = bootstrap_interval(&p, &y, auroc, 300, 5).unwrap();
        assert_eq!((a.lo, a.hi), (b.lo, b.hi));
        let c = bootstrap_interval(&p, &y, auroc, 300, 6).unwrap();
        assert_ne!((a.lo, a.hi), (c.lo, c.hi));

        let (p, y) = synthetic(3000, 11);
        let wide = bootstrap_interval(&p[..200], &y[..200], auroc, 300, 5).unwrap();
        let narrow = bootstrap_interval(&p, &y, auroc, 300, 5).unwrap();
        // Width shrinks like 1/sqrt(n): about 3.9x here; ask for 2x.
        assert!(
            narrow.hi - narrow.lo < (wide.hi - wide.lo) / 2.0,
            "{wide:?} {narrow:?}"
        );
    }

    #[test]
    fn bootstrap_errors() {
        // One positive in three: a third of the resamples have a single class
        // and are redrawn, and the bootstrap still succeeds.
        let (p, y) = ([0.1, 0.2, 0.9], [0.0, 0.0, 1.0]);
        assert!(bootstrap_interval(&p, &y, auroc, 50, 1).is_ok());
        // Bad input is reported as such, before any resampling.
        assert_eq!(
            bootstrap_interval(&p, &[0.0; 3], auroc, 50, 1).unwrap_err(),
            MetricError::SingleClass { positives: 0, n: 3 }
        );
        assert_eq!(
            bootstrap_interval(&p, &y, auroc, 0, 1).unwrap_err(),
            MetricError::Empty
        );
        // A metric that accepts the point estimate (first call) and then reports
        // a single class for every resample exhausts the redraw budget.
        thread_local!(static CALLS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) });
        fn first_call_only(s: &[f64], l: &[f64]) -> Result<f64, MetricError> {
            match CALLS.with(|c| c.replace(c.get() + 1)) {
                0 => auroc(s, l),
                _ => Err(MetricError::SingleClass {
                    positives: 0,
                    n: s.len(),
                }),
            }
        }
        assert_eq!(
            bootstrap_interval(&p, &y, first_call_only, 10, 1).unwrap_err(),
            MetricError::BootstrapExhausted {
                attempts: MAX_CONSECUTIVE_REDRAWS + 1
            }
        );
    }

    /// O(n^2) AUROC: wins plus half the ties over all positive-negative pairs.
    fn pairwise_auroc(scores: &[f64], labels: &[f64]) -> f64 {
        let (mut credit, mut pairs) = (0.0, 0.0);
        for (i, &yi) in labels.iter().enumerate() {
            for (j, &yj) in labels.iter().enumerate() {
                if yi == 1.0 && yj == 0.0 {
                    pairs += 1.0;
                    credit += match scores[i].total_cmp(&scores[j]) {
                        std::cmp::Ordering::Greater => 1.0,
                        std::cmp::Ordering::Equal => 0.5,
                        std::cmp::Ordering::Less => 0.0,
                    };
                }
            }
        }
        credit / pairs
    }

    #[test]
    fn auroc_matches_pairwise_count_with_many_ties() {
        let mut rng = Rng::new(2012);
        for _ in 0..20 {
            // Rounded to one decimal: 11 distinct values among 200 records.
            let scores: Vec<f64> = (0..200)
                .map(|_| (rng.uniform() * 10.0).round() / 10.0)
                .collect();
            let labels: Vec<f64> = (0..200)
                .map(|_| (rng.uniform() < 0.4) as u8 as f64)
                .collect();
            let fast = auroc(&scores, &labels).unwrap();
            let slow = pairwise_auroc(&scores, &labels);
            assert!((fast - slow).abs() < 1e-12, "{fast} vs {slow}");
        }
    }
}
