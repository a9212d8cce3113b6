//! The numbers behind the classification pictures: ROC and precision-recall points and
//! calibration bins, computed with the same threshold conventions as
//! [`crate::train::metrics`] (records tied in score are admitted together), so the area
//! under a drawn curve is the AUROC / AUPRC printed beside it.

use crate::train::metrics::{auprc, auroc, MetricError};

/// Records sorted by score, descending, cut into groups of tied scores:
/// (true positives, false positives) after each group.
fn cumulative_counts(scores: &[f64], labels: &[f64]) -> Vec<(usize, usize)> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let (mut tp, mut fp, mut out) = (0, 0, Vec::new());
    for (i, &r) in order.iter().enumerate() {
        if labels[r] == 1.0 {
            tp += 1;
        } else {
            fp += 1;
        }
        let last_of_group = i + 1 == order.len() || scores[order[i + 1]] != scores[r];
        if last_of_group {
            out.push((tp, fp));
        }
    }
    out
}

/// ROC curve: (false positive rate, true positive rate) from (0, 0) to (1, 1), one point
/// per distinct score. Bad input (one class, NaN, lengths) is the metric's error.
pub fn roc_curve(scores: &[f64], labels: &[f64]) -> Result<Vec<(f64, f64)>, MetricError> {
    auroc(scores, labels)?;
    let counts = cumulative_counts(scores, labels);
    let (p, n) = counts.last().map(|&(tp, fp)| (tp as f64, fp as f64)).unwrap_or((1.0, 1.0));
    let mut points = vec![(0.0, 0.0)];
    points.extend(counts.iter().map(|&(tp, fp)| (fp as f64 / n, tp as f64 / p)));
    Ok(points)
}

/// Precision-recall curve as the step function whose area is the average precision:
/// precision P_i held over recall (R_{i-1}, R_i], as (recall, precision) corners.
pub fn pr_curve(scores: &[f64], labels: &[f64]) -> Result<Vec<(f64, f64)>, MetricError> {
    auprc(scores, labels)?;
    let counts = cumulative_counts(scores, labels);
    let positives = counts.last().map_or(1, |c| c.0) as f64;
    let mut points = Vec::with_capacity(2 * counts.len());
    let mut previous_recall = 0.0;
    for &(tp, fp) in &counts {
        let (recall, precision) = (tp as f64 / positives, tp as f64 / (tp + fp) as f64);
        if recall > previous_recall || points.is_empty() {
            points.push((previous_recall, precision));
            points.push((recall, precision));
        }
        previous_recall = recall;
    }
    Ok(points)
}

/// Area under a piecewise-linear curve by the trapezoid rule (x ascending).
pub fn trapezoid_area(points: &[(f64, f64)]) -> f64 {
    points.windows(2).map(|w| (w[1].0 - w[0].0) * (w[1].1 + w[0].1) / 2.0).sum()
}

/// One bin of a reliability diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationBin {
    /// Predicted-risk range [lo, hi) (the last bin includes 1).
    pub lo: f64,
    pub hi: f64,
    pub count: usize,
    /// Mean predicted risk of the bin's records (NaN when empty).
    pub mean_predicted: f64,
    /// Fraction of the bin's records that are positive (NaN when empty).
    pub observed: f64,
}

/// `bins` equal-width bins over [0, 1] of predicted risks, as scikit-learn's
/// `calibration_curve(strategy="uniform")` (which also drops empty bins when drawn).
pub fn calibration_bins(probs: &[f64], labels: &[f64], bins: usize) -> Vec<CalibrationBin> {
    let bins = bins.max(1);
    let mut sums = vec![(0usize, 0.0, 0.0); bins];
    for (&p, &y) in probs.iter().zip(labels) {
        let b = ((p * bins as f64) as usize).min(bins - 1);
        sums[b].0 += 1;
        sums[b].1 += p;
        sums[b].2 += y;
    }
    sums.iter()
        .enumerate()
        .map(|(b, &(count, p, y))| CalibrationBin {
            lo: b as f64 / bins as f64,
            hi: (b + 1) as f64 / bins as f64,
            count,
            mean_predicted: p / count as f64,
            observed: y / count as f64,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Rng;

    fn synthetic(n: usize, seed: u64, round: bool) -> (Vec<f64>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        let labels: Vec<f64> = (0..n).map(|_| (rng.uniform() < 0.3) as u8 as f64).collect();
        let probs = labels
            .iter()
            .map(|&y| {
                let p = 1.0 / (1.0 + (-(rng.normal() + y)).exp());
                if round { (p * 10.0).round() / 10.0 } else { p }
            })
            .collect();
        (probs, labels)
    }

    #[test]
    fn areas_under_the_drawn_curves_are_the_printed_metrics() {
        for (seed, round) in [(1, false), (2, true), (3, true)] {
            let (p, y) = synthetic(300, seed, round);
            let roc = roc_curve(&p, &y).unwrap();
            assert_eq!(roc.first(), Some(&(0.0, 0.0)));
            assert_eq!(roc.last(), Some(&(1.0, 1.0)));
            assert!((trapezoid_area(&roc) - auroc(&p, &y).unwrap()).abs() < 1e-12, "seed {seed}");
            let pr = pr_curve(&p, &y).unwrap();
            assert!((trapezoid_area(&pr) - auprc(&p, &y).unwrap()).abs() < 1e-12, "seed {seed}");
            assert_eq!(pr.last().unwrap().0, 1.0);
        }
    }

    #[test]
    fn roc_by_hand() {
        // scikit-learn's example: scores [0.1, 0.4, 0.35, 0.8], labels [0, 0, 1, 1].
        let roc = roc_curve(&[0.1, 0.4, 0.35, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert_eq!(roc, vec![(0.0, 0.0), (0.0, 0.5), (0.5, 0.5), (0.5, 1.0), (1.0, 1.0)]);
        let pr = pr_curve(&[0.1, 0.4, 0.35, 0.8], &[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert_eq!(pr, vec![(0.0, 1.0), (0.5, 1.0), (0.5, 2.0 / 3.0), (1.0, 2.0 / 3.0)]);
        assert!(roc_curve(&[0.1, 0.2], &[0.0, 0.0]).is_err());
    }

    #[test]
    fn calibration_bins_count_every_record_once() {
        let probs = [0.05, 0.15, 0.12, 0.95, 1.0, 0.0];
        let labels = [0.0, 1.0, 0.0, 1.0, 1.0, 0.0];
        let bins = calibration_bins(&probs, &labels, 10);
        assert_eq!(bins.len(), 10);
        assert_eq!(bins.iter().map(|b| b.count).sum::<usize>(), 6);
        assert_eq!(bins[0].count, 2); // 0.05 and 0.0
        assert_eq!(bins[1].count, 2);
        assert!((bins[1].mean_predicted - 0.135).abs() < 1e-12 && bins[1].observed == 0.5);
        assert_eq!(bins[9].count, 2, "1.0 falls in the last bin");
        assert!(bins[5].mean_predicted.is_nan());
    }
}
