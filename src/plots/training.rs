//! Training curves: train and validation loss, validation AUROC and AUPRC per epoch,
//! with the best epoch (the checkpoint kept) marked and, once a run has finished, the
//! test AUROC of that checkpoint. Epochs are numbered as in `metrics.jsonl` and
//! `summary.json` (`epoch`, `best_epoch`: 0-based), so the three agree.

use anyhow::Result;
use plotters::prelude::*;

use super::{colour, plot_error, svg_string, FONT, GREY};
use crate::train::epoch_record::EpochRecord;

/// What the curves picture marks besides the per-epoch values (defined beside the trainers,
/// which hand it up with the epochs).
pub use crate::train::curves_drawer::CurveMarks;

const PANEL_WIDTH: u32 = 460;
const HEIGHT: u32 = 340;

/// A value range padded by 5% (and widened when flat) so curves do not sit on the frame.
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// The points of one per-epoch quantity (non-finite values are left out).
fn series(history: &[EpochRecord], f: fn(&EpochRecord) -> f64) -> Vec<(f64, f64)> {
    history.iter().map(|r| (r.epoch as f64, f(r))).filter(|p| p.1.is_finite()).collect()
}

type Lines = [(&'static str, fn(&EpochRecord) -> f64)];

/// What one panel draws.
struct PanelSpec<'a> {
    title: &'a str,
    y_desc: &'a str,
    lines: &'a Lines,
    /// Palette index of the first line.
    first_colour: usize,
    /// Whether the test AUROC is marked here (the score panel, not the loss panel).
    test_mark: bool,
}

/// One panel: the named per-epoch lines, the best-epoch line and optionally the test mark.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    spec: &PanelSpec,
    history: &[EpochRecord],
    marks: &CurveMarks,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let PanelSpec { title, y_desc, lines, first_colour, test_mark } = *spec;
    let last = history.iter().map(|r| r.epoch).max().unwrap_or(0) as f64;
    let mut values: Vec<f64> = lines.iter().flat_map(|(_, f)| history.iter().map(*f)).collect();
    if test_mark {
        values.extend(marks.test_auroc);
    }
    let (y0, y1) = padded_range(values.into_iter());
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 14))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.3f64..last + 0.3, y0..y1)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc("epoch (0-based, as in metrics.jsonl)")
        .y_desc(y_desc)
        .x_labels((last as usize + 1).min(10))
        .x_label_formatter(&|x| format!("{:.0}", x))
        .draw()
        .map_err(plot_error)?;
    for (i, (name, f)) in lines.iter().enumerate() {
        let c = colour(first_colour + i);
        let points = series(history, *f);
        chart
            .draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))
            .map_err(plot_error)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        if points.len() <= 40 {
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(plot_error)?;
        }
    }
    if let Some(best) = marks.best_epoch {
        chart
            .draw_series(DashedLineSeries::new(vec![(best as f64, y0), (best as f64, y1)], 5, 4, GREY.stroke_width(1)))
            .map_err(plot_error)?
            .label(format!("best epoch {best}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
        if let (true, Some(test)) = (test_mark, marks.test_auroc) {
            let c = colour(3);
            chart
                .draw_series(std::iter::once(Cross::new((best as f64, test), 7, c.stroke_width(3))))
                .map_err(plot_error)?
                .label(format!("test AUROC {test:.4}"))
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, c.stroke_width(2)));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 11))
        .draw()
        .map_err(plot_error)
}

/// The curves picture of a run: a loss panel and a validation-score panel side by side.
pub fn curves_svg(title: &str, history: &[EpochRecord], marks: &CurveMarks) -> Result<String> {
    svg_string(2 * PANEL_WIDTH, HEIGHT + 24, |root| {
        root.draw(&Text::new(title.to_string(), (10, 6), (FONT, 15).into_font().style(FontStyle::Bold))).map_err(plot_error)?;
        let body = root.margin(24, 0, 0, 0);
        let (left, right) = body.split_horizontally(PANEL_WIDTH);
        let loss: &Lines = &[("train loss", |r| r.train_loss), ("validation loss", |r| r.val_loss)];
        let spec = PanelSpec { title: "loss (BCE)", y_desc: "mean binary cross-entropy", lines: loss, first_colour: 0, test_mark: false };
        panel(&left, &spec, history, marks)?;
        let scores: &Lines = &[("validation AUROC", |r| r.val_auroc), ("validation AUPRC", |r| r.val_auprc)];
        let spec = PanelSpec { title: "validation scores", y_desc: "score", lines: scores, first_colour: 2, test_mark: true };
        panel(&right, &spec, history, marks)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn history(n: usize) -> Vec<EpochRecord> {
        (0..n)
            .map(|e| EpochRecord {
                epoch: e,
                train_loss: 0.5 * (-0.1 * e as f64).exp() + 0.3,
                val_loss: if e == 2 { f64::NAN } else { 0.45 - 0.01 * e as f64 },
                val_auroc: 0.7 + 0.01 * e as f64,
                val_auprc: 0.3 + 0.01 * e as f64,
                seconds: 1.0,
                train_samples_per_sec: 100.0,
                peak_rss_mib: 10.0,
                solver: Default::default(),
            })
            .collect()
    }

    #[test]
    fn the_picture_marks_the_best_epoch_and_the_test_score() {
        let marks = CurveMarks { best_epoch: Some(4), test_auroc: Some(0.8123) };
        let svg = curves_svg("grud · mortality · fold 0 · seed 0", &history(6), &marks).unwrap();
        assert!(svg.contains("best epoch 4") && svg.contains("test AUROC 0.8123"), "{svg}");
        assert!(svg.contains("grud · mortality · fold 0 · seed 0") && svg.contains("0-based"));
        assert!(!svg.contains("NaN"), "the NaN validation loss is left out");
        let running = curves_svg("t", &history(1), &CurveMarks::default()).unwrap();
        assert!(!running.contains("best epoch") && !running.contains("NaN"));
        assert!(curves_svg("empty", &[], &CurveMarks::default()).unwrap().contains("</svg>"));
    }
}
