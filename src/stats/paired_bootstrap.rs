//! A paired bootstrap of the mean AUROC difference between two models over
//! cross-validation test sets. Each unit is one (fold, seed) test set scored by both
//! models; the records of a fold are resampled (with replacement, positives and
//! negatives separately so both classes stay) and the same resample is used for both
//! models and for every seed of that fold, because those units share their records.
//! The statistic is the mean over units of AUROC(a) - AUROC(b), the study table's
//! "mean difference".

use anyhow::{bail, Result};

use crate::train::metrics::auroc;
use crate::util::rng::Rng;

/// One (fold, seed) test set scored by two models.
#[derive(Debug, Clone)]
pub struct PairedUnit {
    /// Records sharing a fold share their resample.
    pub fold: usize,
    /// (N, K) row-major 0/1 labels (K tasks; the AUROC is the mean over tasks).
    pub labels: Vec<f64>,
    /// (N, K) probabilities of model a and of model b, same record order.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub tasks: usize,
}

/// The result: the observed mean difference, its percentile 95% interval and the
/// two-sided bootstrap p-value of "no difference".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedBootstrap {
    pub difference: f64,
    pub lo: f64,
    pub hi: f64,
    /// 2 min(#{d* <= 0} + 1, #{d* >= 0} + 1) / (B + 1), at most 1.
    pub p_value: f64,
    pub resamples: usize,
}

/// One task's scores sorted once, so that the AUROC of any resample is one linear pass
/// over record weights (how often the resample drew each record) instead of a sort of
/// the resampled scores: the Mann-Whitney statistic with ties counted one half, the same
/// value [`auroc`] gives on the resampled records.
struct RankedTask {
    /// Record indices by ascending score.
    order: Vec<usize>,
    /// `starts[j]`: `order[j]` starts a new group of equal scores.
    starts: Vec<bool>,
    /// The task's 0/1 label of each record.
    positive: Vec<bool>,
}

impl RankedTask {
    /// Task `t` of `probs` (N, K) against `labels` (N, K); the labels and scores are
    /// checked as [`auroc`] checks them.
    fn new(labels: &[f64], probs: &[f64], k: usize, t: usize) -> Result<Self> {
        let y: Vec<f64> = labels.iter().skip(t).step_by(k).copied().collect();
        let p: Vec<f64> = probs.iter().skip(t).step_by(k).copied().collect();
        auroc(&p, &y).map_err(|e| anyhow::anyhow!("task {t}: {e}"))?;
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
        let starts = (0..order.len()).map(|j| j == 0 || p[order[j]] != p[order[j - 1]]).collect();
        Ok(Self { order, starts, positive: y.iter().map(|&v| v == 1.0).collect() })
    }

    /// The AUROC of the resample whose record counts are `w`.
    fn auroc(&self, w: &[f64], t: usize) -> Result<f64> {
        let (mut neg_below, mut pos_total, mut sum) = (0.0, 0.0, 0.0);
        let (mut group_pos, mut group_neg) = (0.0, 0.0);
        for (j, &i) in self.order.iter().enumerate() {
            if self.starts[j] {
                sum += group_pos * (neg_below + 0.5 * group_neg);
                neg_below += group_neg;
                pos_total += group_pos;
                (group_pos, group_neg) = (0.0, 0.0);
            }
            if self.positive[i] { group_pos += w[i] } else { group_neg += w[i] }
        }
        sum += group_pos * (neg_below + 0.5 * group_neg);
        let (pos_total, neg_total) = (pos_total + group_pos, neg_below + group_neg);
        if pos_total == 0.0 || neg_total == 0.0 {
            bail!("task {t}: a resample drew no {} (the AUROC is undefined)", if pos_total == 0.0 { "positive" } else { "negative" });
        }
        Ok(sum / (pos_total * neg_total))
    }
}

/// Every task of one model's scores, ranked.
fn rank_tasks(labels: &[f64], probs: &[f64], k: usize) -> Result<Vec<RankedTask>> {
    (0..k).map(|t| RankedTask::new(labels, probs, k, t)).collect()
}

/// Mean over tasks of the AUROC of a resample with record counts `w`.
fn mean_auroc(ranked: &[RankedTask], w: &[f64]) -> Result<f64> {
    let mut total = 0.0;
    for (t, r) in ranked.iter().enumerate() {
        total += r.auroc(w, t)?;
    }
    Ok(total / ranked.len() as f64)
}

/// A stratified resample of the `n` records, as the number of times each record was
/// drawn (n): records are drawn with replacement within each pattern of labels over the
/// tasks, so every task keeps its positives and negatives (a rare task, such as a stay
/// under 3 days with 5 positives in a fold, would otherwise lose all of them in some
/// resamples and have no AUROC). With one task the strata are the positives, then the
/// negatives.
fn resample(labels: &[f64], k: usize, rng: &mut Rng) -> Vec<f64> {
    let n = labels.len() / k;
    // Task 0 is the most significant bit, so patterns with a first-task positive come first.
    let pattern = |i: usize| (0..k).fold(0u64, |acc, t| (acc << 1) | u64::from(labels[i * k + t] == 1.0));
    let mut strata: std::collections::BTreeMap<std::cmp::Reverse<u64>, Vec<usize>> = std::collections::BTreeMap::new();
    for i in 0..n {
        strata.entry(std::cmp::Reverse(pattern(i))).or_default().push(i);
    }
    let mut counts = vec![0.0; n];
    for class in strata.values() {
        for _ in 0..class.len() {
            counts[class[rng.below(class.len())]] += 1.0;
        }
    }
    counts
}

/// The paired bootstrap of mean AUROC(a) - AUROC(b) over `units`, `resamples` draws
/// seeded by `seed`. Units of one fold must hold the same records in the same order.
pub fn paired_bootstrap(units: &[PairedUnit], resamples: usize, seed: u64) -> Result<PairedBootstrap> {
    if units.is_empty() || resamples == 0 {
        bail!("a paired bootstrap needs at least one test set and one resample");
    }
    for u in units {
        if u.tasks == 0 || u.a.len() != u.labels.len() || u.b.len() != u.labels.len() || u.labels.len() % u.tasks != 0 {
            bail!("fold {}: labels, a and b must all hold N x {} values", u.fold, u.tasks);
        }
        if let Some(v) = units.iter().find(|v| v.fold == u.fold && v.labels != u.labels) {
            bail!("two test sets of fold {} have different labels (fold {}): they are not the same records", u.fold, v.fold);
        }
    }
    let ranked: Vec<(Vec<RankedTask>, Vec<RankedTask>)> =
        units.iter().map(|u| Ok((rank_tasks(&u.labels, &u.a, u.tasks)?, rank_tasks(&u.labels, &u.b, u.tasks)?))).collect::<Result<_>>()?;
    let difference = |(a, b): &(Vec<RankedTask>, Vec<RankedTask>), w: &[f64]| Ok(mean_auroc(a, w)? - mean_auroc(b, w)?);
    let all: Vec<Vec<f64>> = units.iter().map(|u| vec![1.0; u.labels.len() / u.tasks]).collect();
    let observed = mean_of(ranked.iter().zip(&all).map(|(r, w)| difference(r, w)))?;
    let mut folds: Vec<usize> = units.iter().map(|u| u.fold).collect();
    folds.sort();
    folds.dedup();
    let mut rng = Rng::new(seed);
    let mut draws = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let per_fold: Vec<(usize, Vec<f64>)> = folds
            .iter()
            .map(|&f| {
                let u = units.iter().find(|u| u.fold == f).expect("a fold of the units");
                (f, resample(&u.labels, u.tasks, &mut rng))
            })
            .collect();
        let idx_of = |f: usize| &per_fold.iter().find(|(g, _)| *g == f).expect("resampled fold").1;
        draws.push(mean_of(units.iter().zip(&ranked).map(|(u, r)| difference(r, idx_of(u.fold))))?);
    }
    let below = draws.iter().filter(|&&d| d <= 0.0).count();
    let above = draws.iter().filter(|&&d| d >= 0.0).count();
    let p_value = (2.0 * (below.min(above) + 1) as f64 / (resamples + 1) as f64).min(1.0);
    draws.sort_by(f64::total_cmp);
    let q = |p: f64| crate::train::metrics::quantile_sorted(&draws, p);
    Ok(PairedBootstrap { difference: observed, lo: q(0.025), hi: q(0.975), p_value, resamples })
}

/// The mean-over-tasks AUROC of `probs` (N, K) against `labels` (N, K) with its
/// percentile 95% interval from `resamples` stratified record resamples: (auroc, lo, hi).
pub fn auroc_interval(labels: &[f64], probs: &[f64], tasks: usize, resamples: usize, seed: u64) -> Result<(f64, f64, f64)> {
    if tasks == 0 || labels.len() != probs.len() || labels.len() % tasks != 0 || resamples == 0 {
        bail!("auroc_interval: {} labels, {} probabilities, {tasks} tasks, {resamples} resamples", labels.len(), probs.len());
    }
    let ranked = rank_tasks(labels, probs, tasks)?;
    let point = mean_auroc(&ranked, &vec![1.0; labels.len() / tasks])?;
    let mut rng = Rng::new(seed);
    let mut draws = (0..resamples).map(|_| mean_auroc(&ranked, &resample(labels, tasks, &mut rng))).collect::<Result<Vec<_>>>()?;
    draws.sort_by(f64::total_cmp);
    let q = |p: f64| crate::train::metrics::quantile_sorted(&draws, p);
    Ok((point, q(0.025), q(0.975)))
}

fn mean_of(values: impl Iterator<Item = Result<f64>>) -> Result<f64> {
    let v: Vec<f64> = values.collect::<Result<_>>()?;
    Ok(v.iter().sum::<f64>() / v.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(fold: usize, seed: u64, strength_a: f64, strength_b: f64) -> PairedUnit {
        let mut rng = Rng::new(seed * 31 + fold as u64);
        let labels: Vec<f64> = (0..300).map(|i| (i % 5 == 0) as u8 as f64).collect();
        let score = |y: f64, s: f64, rng: &mut Rng| 1.0 / (1.0 + (-(y * s + rng.normal())).exp());
        let a = labels.iter().map(|&y| score(y, strength_a, &mut rng)).collect();
        let b = labels.iter().map(|&y| score(y, strength_b, &mut rng)).collect();
        PairedUnit { fold, labels, a, b, tasks: 1 }
    }

    #[test]
    fn identical_predictions_differ_by_zero_with_p_one() {
        let units: Vec<PairedUnit> = (0..3).map(|f| {
            let mut u = unit(f, 0, 1.0, 1.0);
            u.b = u.a.clone();
            u
        }).collect();
        let r = paired_bootstrap(&units, 200, 1).unwrap();
        assert_eq!((r.difference, r.lo, r.hi, r.p_value), (0.0, 0.0, 0.0, 1.0));
    }

    #[test]
    fn a_clearly_better_model_gets_a_small_p_and_an_interval_above_zero() {
        let units: Vec<PairedUnit> = (0..3).flat_map(|f| (0..2).map(move |s| unit(f, s, 2.5, 0.3))).collect();
        let r = paired_bootstrap(&units, 300, 2).unwrap();
        assert!(r.difference > 0.2 && r.lo > 0.0 && r.p_value < 0.01, "{r:?}");
        // Swapping the models flips the sign and keeps the p-value.
        let swapped: Vec<PairedUnit> = units.iter().cloned().map(|mut u| { std::mem::swap(&mut u.a, &mut u.b); u }).collect();
        let s = paired_bootstrap(&swapped, 300, 2).unwrap();
        assert!((s.difference + r.difference).abs() < 1e-12 && s.hi < 0.0 && s.p_value == r.p_value, "{s:?}");
    }

    #[test]
    fn equally_good_models_are_not_called_different() {
        let units: Vec<PairedUnit> = (0..5).map(|f| unit(f, 3, 1.0, 1.0)).collect();
        let r = paired_bootstrap(&units, 300, 4).unwrap();
        assert!(r.lo < 0.0 && r.hi > 0.0 && r.p_value > 0.05, "{r:?}");
    }

    #[test]
    fn the_pooled_interval_holds_its_point_and_narrows_with_more_records() {
        let wide = unit(0, 5, 1.0, 1.0);
        let (auc, lo, hi) = auroc_interval(&wide.labels, &wide.a, 1, 300, 1).unwrap();
        assert_eq!(auc, auroc(&wide.a, &wide.labels).unwrap());
        assert!(lo < auc && auc < hi, "{lo} {auc} {hi}");
        let many: Vec<PairedUnit> = (0..8).map(|s| unit(0, 10 + s, 1.0, 1.0)).collect();
        let labels: Vec<f64> = many.iter().flat_map(|u| u.labels.clone()).collect();
        let probs: Vec<f64> = many.iter().flat_map(|u| u.a.clone()).collect();
        let (_, lo8, hi8) = auroc_interval(&labels, &probs, 1, 300, 1).unwrap();
        assert!(hi8 - lo8 < 0.6 * (hi - lo), "{} against {}", hi8 - lo8, hi - lo);
    }

    /// The one-pass weighted AUROC equals the plain AUROC of the resampled records,
    /// ties included (scores rounded to two decimals make many).
    #[test]
    fn the_weighted_auroc_of_a_resample_equals_the_auroc_of_the_drawn_records() {
        let mut u = unit(0, 7, 1.0, 1.0);
        u.a.iter_mut().for_each(|p| *p = (*p * 100.0).round() / 100.0);
        let ranked = RankedTask::new(&u.labels, &u.a, 1, 0).unwrap();
        let mut rng = Rng::new(3);
        for _ in 0..20 {
            let w = resample(&u.labels, 1, &mut rng);
            let drawn: Vec<usize> = w.iter().enumerate().flat_map(|(i, &c)| std::iter::repeat_n(i, c as usize)).collect();
            let y: Vec<f64> = drawn.iter().map(|&i| u.labels[i]).collect();
            let p: Vec<f64> = drawn.iter().map(|&i| u.a[i]).collect();
            let (fast, plain) = (ranked.auroc(&w, 0).unwrap(), auroc(&p, &y).unwrap());
            assert!((fast - plain).abs() < 1e-12, "{fast} vs {plain}");
        }
    }

    /// A task with a handful of positives keeps them in every resample (stratified on
    /// every task's labels), so its AUROC is always defined.
    #[test]
    fn a_rare_task_keeps_its_positives_in_every_resample() {
        let n = 400;
        let labels: Vec<f64> = (0..n).flat_map(|i| [(i % 7 == 0) as u8 as f64, (i == 3 || i == 150 || i == 301) as u8 as f64]).collect();
        let mut rng = Rng::new(9);
        let probs: Vec<f64> = (0..2 * n).map(|_| rng.uniform()).collect();
        let (_, lo, hi) = auroc_interval(&labels, &probs, 2, 500, 1).unwrap();
        assert!(lo <= hi);
        for _ in 0..200 {
            let w = resample(&labels, 2, &mut rng);
            let drawn = |t: usize, class: f64| (0..n).filter(|&i| labels[i * 2 + t] == class).map(|i| w[i]).sum::<f64>();
            assert_eq!((drawn(1, 1.0), drawn(0, 1.0)), (3.0, 58.0), "every task keeps its class counts");
        }
    }

    #[test]
    fn test_sets_of_one_fold_must_share_their_records() {
        let mut other = unit(0, 1, 1.0, 1.0);
        other.labels.rotate_left(1);
        let err = paired_bootstrap(&[unit(0, 0, 1.0, 1.0), other], 10, 0).unwrap_err().to_string();
        assert!(err.contains("fold 0"), "{err}");
    }
}
