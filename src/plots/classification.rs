//! ROC, precision-recall and calibration (reliability) diagrams of predicted risks:
//! for one run, or pooled over a model's folds with each fold drawn thin behind.

use anyhow::Result;
use plotters::prelude::*;

use super::curves::{calibration_bins, pr_curve, roc_curve};
use super::{colour, plot_error, svg_string, FONT, GREY};
use crate::train::metrics::{auprc, auroc, bootstrap_interval, brier, Interval};
use crate::train::report::mean_std;

/// Predicted risks of one task and their 0/1 labels (one run, one fold or pooled).
#[derive(Debug, Clone)]
pub struct Scored {
    /// Legend name, e.g. "fold 2" or "pooled over 5 folds".
    pub name: String,
    pub probs: Vec<f64>,
    pub labels: Vec<f64>,
}

/// What a classification picture shows: the main set (thick, with its bootstrap
/// interval) and optionally per-fold sets (thin, summarised as mean ± sd).
#[derive(Debug, Clone)]
pub struct ScoredFigure<'a> {
    pub title: &'a str,
    pub main: &'a Scored,
    pub folds: &'a [Scored],
    /// Bootstrap resamples of the main set's interval.
    pub bootstrap: usize,
}

/// A metric of (scores, labels), as in [`crate::train::metrics`].
type Metric = fn(&[f64], &[f64]) -> Result<f64, crate::train::metrics::MetricError>;

/// The points of a curve of (scores, labels), as in [`super::curves`].
type CurveOf = fn(&[f64], &[f64]) -> Result<Vec<(f64, f64)>, crate::train::metrics::MetricError>;

/// A chart with f64 axes on both sides.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

const WIDTH: u32 = 520;
const HEIGHT: u32 = 420;

fn interval(s: &Scored, metric: Metric, n: usize) -> Option<Interval> {
    bootstrap_interval(&s.probs, &s.labels, metric, n, 0).ok()
}

/// "AUROC 0.8412 (95% CI 0.8101-0.8702)", and ", folds 0.8390 ± 0.0120" when folds are given.
fn metric_label(fig: &ScoredFigure, name: &str, metric: Metric) -> Result<String> {
    let value = metric(&fig.main.probs, &fig.main.labels).map_err(|e| anyhow::anyhow!("{}: {e}", fig.title))?;
    let mut label = format!("{name} {value:.4}");
    if let Some(ci) = interval(fig.main, metric, fig.bootstrap) {
        label.push_str(&format!(" (95% CI {:.3}–{:.3})", ci.lo, ci.hi));
    }
    let per_fold: Vec<f64> = fig.folds.iter().filter_map(|f| metric(&f.probs, &f.labels).ok()).collect();
    if per_fold.len() > 1 {
        let (m, s) = mean_std(&per_fold);
        label.push_str(&format!("; {} folds {m:.4} ± {s:.4}", per_fold.len()));
    }
    Ok(label)
}

/// The smallest move, as a share of an axis (both run 0 to 1), between two points drawn:
/// below a pixel of the 520-pixel picture.
const MIN_STEP: f64 = 1e-3;

/// `points` less those within [`MIN_STEP`] of the last point kept on both axes; the first
/// and the last are kept. A curve of every threshold of 100,000 label rows (an online run)
/// would otherwise write every one of them into the SVG: megabytes a picture.
fn thinned(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let Some(&last) = points.last() else { return points };
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len().min(4096));
    for p in points {
        match out.last() {
            Some(q) if (p.0 - q.0).abs() < MIN_STEP && (p.1 - q.1).abs() < MIN_STEP => {}
            _ => out.push(p),
        }
    }
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// Draws thin per-fold curves and the thick main curve with its legend entry.
fn draw_curves<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    fig: &ScoredFigure,
    curve: CurveOf,
    label: String,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for f in fig.folds {
        if let Ok(points) = curve(&f.probs, &f.labels) {
            chart.draw_series(LineSeries::new(thinned(points), colour(5).mix(0.6).stroke_width(1))).map_err(plot_error)?;
        }
    }
    let points = thinned(curve(&fig.main.probs, &fig.main.labels).map_err(|e| anyhow::anyhow!("{}: {e}", fig.title))?);
    let main = colour(0);
    chart
        .draw_series(LineSeries::new(points, main.stroke_width(3)))
        .map_err(plot_error)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], main.stroke_width(3)));
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 11))
        .draw()
        .map_err(plot_error)
}

/// ROC curve with AUROC and its interval; the diagonal is chance.
pub fn roc_svg(fig: &ScoredFigure) -> Result<String> {
    let label = metric_label(fig, "AUROC", auroc)?;
    svg_string(WIDTH, HEIGHT, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(format!("ROC · {}", fig.title), (FONT, 13))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)
            .map_err(plot_error)?;
        chart.configure_mesh().x_desc("false positive rate (1 − specificity)").y_desc("true positive rate (sensitivity)").draw().map_err(plot_error)?;
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, 0.0), (1.0, 1.0)], 6, 4, GREY.stroke_width(1)))
            .map_err(plot_error)?
            .label("chance")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        draw_curves(&mut chart, fig, roc_curve, label)?;
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    })
}

/// Precision-recall curve with AUPRC (average precision), its interval and the
/// prevalence line (the precision of a model that ranks at random).
pub fn pr_svg(fig: &ScoredFigure) -> Result<String> {
    let label = metric_label(fig, "AUPRC", auprc)?;
    let prevalence = fig.main.labels.iter().sum::<f64>() / fig.main.labels.len().max(1) as f64;
    svg_string(WIDTH, HEIGHT, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(format!("Precision-recall · {}", fig.title), (FONT, 13))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..1f64, 0f64..1.02f64)
            .map_err(plot_error)?;
        chart.configure_mesh().x_desc("recall (sensitivity)").y_desc("precision (PPV)").draw().map_err(plot_error)?;
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, prevalence), (1.0, prevalence)], 6, 4, GREY.stroke_width(1)))
            .map_err(plot_error)?
            .label(format!("prevalence {prevalence:.3}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        draw_curves(&mut chart, fig, pr_curve, label)?;
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// Reliability diagram (observed fraction against mean predicted risk in 10 bins,
/// Brier score in the legend) above a histogram of the predicted risks.
pub fn calibration_svg(fig: &ScoredFigure) -> Result<String> {
    let (probs, labels) = (&fig.main.probs, &fig.main.labels);
    let score = brier(probs, labels).map_err(|e| anyhow::anyhow!("{}: {e}", fig.title))?;
    let bins = calibration_bins(probs, labels, 10);
    let hist = calibration_bins(probs, labels, 20);
    let max_count = hist.iter().map(|b| b.count).max().unwrap_or(1).max(1) as f64;
    svg_string(WIDTH, HEIGHT + 120, |root| {
        let (upper, lower) = root.split_vertically(HEIGHT);
        let mut chart = ChartBuilder::on(&upper)
            .caption(format!("Calibration · {}", fig.title), (FONT, 13))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)
            .map_err(plot_error)?;
        chart.configure_mesh().y_desc("observed fraction positive").draw().map_err(plot_error)?;
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, 0.0), (1.0, 1.0)], 6, 4, GREY.stroke_width(1)))
            .map_err(plot_error)?
            .label("perfectly calibrated")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        let points: Vec<(f64, f64)> = bins.iter().filter(|b| b.count > 0).map(|b| (b.mean_predicted, b.observed)).collect();
        let main = colour(0);
        chart
            .draw_series(LineSeries::new(points.clone(), main.stroke_width(2)))
            .map_err(plot_error)?
            .label(format!("{} (Brier {score:.4})", fig.main.name))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], main.stroke_width(2)));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, main.filled()))).map_err(plot_error)?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        let mut h = ChartBuilder::on(&lower)
            .margin_left(10)
            .margin_right(10)
            .margin_bottom(5)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..1f64, 0f64..max_count * 1.05)
            .map_err(plot_error)?;
        h.configure_mesh().x_desc("predicted risk").y_desc("records").y_labels(3).draw().map_err(plot_error)?;
        h.draw_series(hist.iter().map(|b| Rectangle::new([(b.lo, 0.0), (b.hi, b.count as f64)], colour(5).mix(0.8).filled())))
            .map_err(plot_error)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Rng;

    fn scored(name: &str, n: usize, seed: u64) -> Scored {
        let mut rng = Rng::new(seed);
        let labels: Vec<f64> = (0..n).map(|_| (rng.uniform() < 0.2) as u8 as f64).collect();
        let probs = labels.iter().map(|&y| 1.0 / (1.0 + (-(rng.normal() + 2.0 * y - 1.5)).exp())).collect();
        Scored { name: name.into(), probs, labels }
    }

    #[test]
    fn pictures_name_their_metric_interval_and_reference_lines() {
        let folds: Vec<Scored> = (0..3).map(|k| scored(&format!("fold {k}"), 150, k)).collect();
        let pooled = Scored {
            name: "pooled".into(),
            probs: folds.iter().flat_map(|f| f.probs.clone()).collect(),
            labels: folds.iter().flat_map(|f| f.labels.clone()).collect(),
        };
        let fig = ScoredFigure { title: "grud · mortality · seed 0", main: &pooled, folds: &folds, bootstrap: 50 };
        let roc = roc_svg(&fig).unwrap();
        let expected = format!("AUROC {:.4}", auroc(&pooled.probs, &pooled.labels).unwrap());
        assert!(roc.contains(&expected) && roc.contains("95% CI") && roc.contains("3 folds"), "{roc}");
        assert!(roc.contains("<text") && roc.contains("ROC · grud · mortality"));
        // Three thin fold curves, the main curve, the chance line (+ legend samples).
        assert!(roc.matches("<polyline").count() >= 5, "{}", roc.matches("<polyline").count());
        let pr = pr_svg(&fig).unwrap();
        let prevalence = pooled.labels.iter().sum::<f64>() / pooled.labels.len() as f64;
        assert!(pr.contains(&format!("prevalence {prevalence:.3}")) && pr.contains("AUPRC"), "{pr}");
        let cal = calibration_svg(&fig).unwrap();
        let b = brier(&pooled.probs, &pooled.labels).unwrap();
        assert!(cal.contains(&format!("Brier {b:.4}")) && cal.contains("predicted risk"), "{cal}");
        assert!(cal.matches("<rect").count() > 10, "histogram bars");
    }

    #[test]
    fn curves_of_many_rows_are_thinned_below_a_pixel_and_keep_their_ends() {
        let big = scored("online", 100_000, 7);
        let points = roc_curve(&big.probs, &big.labels).unwrap();
        let kept = thinned(points.clone());
        assert_eq!((kept.first(), kept.last()), (points.first(), points.last()));
        assert!(kept.len() < 3000 && points.len() > 50_000, "{} of {}", kept.len(), points.len());
        // The kept points are a subsequence; every dropped point lies within a step, on both
        // axes, of the last point kept before it.
        let mut j = 0;
        for p in &points[1..] {
            if j + 1 < kept.len() && *p == kept[j + 1] {
                j += 1;
            } else {
                assert!((p.0 - kept[j].0).abs() < MIN_STEP && (p.1 - kept[j].1).abs() < MIN_STEP, "{p:?} dropped, {:?} kept", kept[j]);
            }
        }
        assert_eq!(j, kept.len() - 1, "every kept point is met in order");
        let svg = roc_svg(&ScoredFigure { title: "t", main: &big, folds: &[], bootstrap: 2 }).unwrap();
        assert!(svg.len() < 200_000, "{} bytes", svg.len());
    }

    #[test]
    fn a_single_class_set_is_an_error_naming_the_picture() {
        let s = Scored { name: "x".into(), probs: vec![0.1, 0.2], labels: vec![0.0, 0.0] };
        let err = roc_svg(&ScoredFigure { title: "grud · fold 3", main: &s, folds: &[], bootstrap: 10 }).unwrap_err();
        assert!(format!("{err}").contains("grud · fold 3"), "{err}");
    }
}
