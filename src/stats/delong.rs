//! DeLong, DeLong & Clarke-Pearson (1988): the variance of an AUROC and the covariance
//! of two AUROCs measured on the same records, from the structural components
//! V10 (per positive: the share of negatives it outranks) and V01 (per negative: the
//! share of positives that outrank it), ties counting one half.

use anyhow::{bail, Result};

use super::normal::two_sided_p;

/// An AUROC with its DeLong variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AurocVariance {
    pub auroc: f64,
    pub variance: f64,
}

/// A paired comparison of two score vectors on the same records.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedDelong {
    /// AUROC(a) - AUROC(b).
    pub difference: f64,
    /// DeLong variance of the difference.
    pub variance: f64,
    /// Two-sided p-value of z = difference / sqrt(variance); 1 when both are 0.
    pub p_value: f64,
    /// 95% normal interval of the difference.
    pub lo: f64,
    pub hi: f64,
}

/// The structural components of `scores` (N) against 0/1 `labels` (N): (V10 per
/// positive, V01 per negative), O(N log N) by midranks.
fn components(scores: &[f64], labels: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if scores.len() != labels.len() {
        bail!("{} scores but {} labels", scores.len(), labels.len());
    }
    if let Some(i) = scores.iter().position(|s| !s.is_finite()) {
        bail!("score {i} is {}, not a finite number", scores[i]);
    }
    let pos: Vec<f64> = scores.iter().zip(labels).filter(|(_, &y)| y == 1.0).map(|(s, _)| *s).collect();
    let neg: Vec<f64> = scores.iter().zip(labels).filter(|(_, &y)| y != 1.0).map(|(s, _)| *s).collect();
    if pos.is_empty() || neg.is_empty() {
        bail!("DeLong needs both classes: {} positives, {} negatives", pos.len(), neg.len());
    }
    let mut sorted_neg = neg.clone();
    sorted_neg.sort_by(f64::total_cmp);
    let mut sorted_pos = pos.clone();
    sorted_pos.sort_by(f64::total_cmp);
    // Share of `sorted` below x, ties counting 1/2.
    let share_below = |sorted: &[f64], x: f64| {
        let below = sorted.partition_point(|&v| v < x);
        let not_above = sorted.partition_point(|&v| v <= x);
        (below as f64 + 0.5 * (not_above - below) as f64) / sorted.len() as f64
    };
    let v10 = pos.iter().map(|&x| share_below(&sorted_neg, x)).collect();
    let v01 = neg.iter().map(|&y| 1.0 - share_below(&sorted_pos, y)).collect();
    Ok((v10, v01))
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Sample covariance (n - 1); 0 for a single value.
fn covariance(a: &[f64], b: &[f64]) -> f64 {
    if a.len() < 2 {
        return 0.0;
    }
    let (ma, mb) = (mean(a), mean(b));
    a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum::<f64>() / (a.len() - 1) as f64
}

/// The AUROC of `scores` (N) against 0/1 `labels` (N) and its DeLong variance
/// S10 / n1 + S01 / n0.
pub fn auroc_variance(scores: &[f64], labels: &[f64]) -> Result<AurocVariance> {
    let (v10, v01) = components(scores, labels)?;
    let variance = covariance(&v10, &v10) / v10.len() as f64 + covariance(&v01, &v01) / v01.len() as f64;
    Ok(AurocVariance { auroc: mean(&v10), variance })
}

/// DeLong's paired test of AUROC(a) against AUROC(b), both scored on the same records
/// with the same `labels` (N each).
pub fn paired(a: &[f64], b: &[f64], labels: &[f64]) -> Result<PairedDelong> {
    if a.len() != b.len() {
        bail!("paired DeLong: {} scores against {}", a.len(), b.len());
    }
    let (a10, a01) = components(a, labels)?;
    let (b10, b01) = components(b, labels)?;
    // Var(A - B) = Var A + Var B - 2 Cov(A, B), each from the components' covariances.
    let part = |x: &[f64], y: &[f64]| (covariance(x, x) + covariance(y, y) - 2.0 * covariance(x, y)) / x.len() as f64;
    let variance = (part(&a10, &b10) + part(&a01, &b01)).max(0.0);
    let difference = mean(&a10) - mean(&b10);
    let p_value = if variance > 0.0 { two_sided_p(difference / variance.sqrt()) } else if difference == 0.0 { 1.0 } else { 0.0 };
    let half = 1.959_963_985 * variance.sqrt();
    Ok(PairedDelong { difference, variance, p_value, lo: difference - half, hi: difference + half })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Positives 0.9, 0.6; negatives 0.7, 0.2, 0.1. By hand: V10 = [1, 2/3],
    /// V01 = [1/2, 1, 1]; AUROC 5/6; S10 = 1/18, S01 = 1/12; Var = 1/36 + 1/36 = 1/18.
    #[test]
    fn variance_of_a_small_example_computed_by_hand() {
        let scores = [0.9, 0.6, 0.7, 0.2, 0.1];
        let labels = [1.0, 1.0, 0.0, 0.0, 0.0];
        let v = auroc_variance(&scores, &labels).unwrap();
        assert!((v.auroc - 5.0 / 6.0).abs() < 1e-12, "{v:?}");
        assert!((v.variance - 1.0 / 18.0).abs() < 1e-12, "{v:?}");
        let (v10, v01) = components(&scores, &labels).unwrap();
        assert_eq!(v10, vec![1.0, 2.0 / 3.0]);
        assert_eq!(v01, vec![0.5, 1.0, 1.0]);
    }

    #[test]
    fn ties_between_classes_count_one_half() {
        let v = auroc_variance(&[0.5, 0.5], &[1.0, 0.0]).unwrap();
        assert_eq!(v.auroc, 0.5);
    }

    #[test]
    fn identical_scores_differ_by_zero_with_p_one() {
        let labels = [1.0, 0.0, 1.0, 0.0, 0.0, 1.0];
        let s = [0.8, 0.3, 0.4, 0.5, 0.1, 0.9];
        let t = paired(&s, &s, &labels).unwrap();
        assert_eq!((t.difference, t.variance, t.p_value), (0.0, 0.0, 1.0));
    }

    /// Against a hand computation: a = the example above, b = a with the second positive
    /// lowered below every negative. b's V10 = [1, 0], V01 = [1/2, 1/2, 1/2]. Differences
    /// of components: V10 [0, 2/3] (S = 2/9), V01 [0, 1/2, 1/2] (S = 1/12).
    /// Var = (2/9)/2 + (1/12)/3 = 1/9 + 1/36 = 5/36; difference 5/6 - 1/2 = 1/3.
    #[test]
    fn paired_variance_of_a_small_example_computed_by_hand() {
        let labels = [1.0, 1.0, 0.0, 0.0, 0.0];
        let a = [0.9, 0.6, 0.7, 0.2, 0.1];
        let b = [0.9, 0.05, 0.7, 0.2, 0.1];
        let t = paired(&a, &b, &labels).unwrap();
        assert!((t.difference - 1.0 / 3.0).abs() < 1e-12, "{t:?}");
        assert!((t.variance - 5.0 / 36.0).abs() < 1e-12, "{t:?}");
        let z: f64 = (1.0 / 3.0) / (5.0f64 / 36.0).sqrt();
        assert!((t.p_value - two_sided_p(z)).abs() < 1e-12);
    }

    #[test]
    fn a_clearly_better_model_gets_a_small_p() {
        let mut rng = crate::util::rng::Rng::new(7);
        let labels: Vec<f64> = (0..400).map(|i| (i % 4 == 0) as u8 as f64).collect();
        let good: Vec<f64> = labels.iter().map(|y| y * 1.5 + rng.normal()).collect();
        let poor: Vec<f64> = labels.iter().map(|y| y * 0.2 + rng.normal()).collect();
        let t = paired(&good, &poor, &labels).unwrap();
        assert!(t.difference > 0.2 && t.p_value < 1e-6 && t.lo > 0.0, "{t:?}");
    }

    #[test]
    fn one_class_is_an_error_not_a_nan() {
        let err = auroc_variance(&[0.1, 0.2], &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("both classes"), "{err}");
    }
}
