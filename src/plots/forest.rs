//! Forest plot: each model's test AUROC over folds (mean and 95% interval of the mean)
//! with the published value marked, one row per model, for one problem.

use anyhow::Result;
use plotters::prelude::*;

use super::{colour, draw_row_mesh, plot_error, svg_string, FONT};
use crate::train::report::mean_std;

/// One row of the forest plot.
#[derive(Debug, Clone)]
pub struct ForestRow {
    pub name: String,
    /// Test AUROC of each run (fold, seed) of the model.
    pub values: Vec<f64>,
    /// Published AUROC (and its std when reported).
    pub published: Option<(f64, Option<f64>)>,
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom.
fn t_975(df: usize) -> f64 {
    const TABLE: [f64; 10] = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228];
    match df {
        0 => f64::NAN,
        1..=10 => TABLE[df - 1],
        11..=30 => 2.042 + (2.228 - 2.042) * (30 - df) as f64 / 20.0,
        _ => 1.96,
    }
}

/// Mean and its 95% t interval over the runs (the interval is the mean itself for one run).
pub fn mean_interval(values: &[f64]) -> (f64, f64, f64) {
    let (m, s) = mean_std(values);
    if values.len() < 2 {
        return (m, m, m);
    }
    let half = t_975(values.len() - 1) * s / (values.len() as f64).sqrt();
    (m, m - half, m + half)
}

/// Rows below the last model kept free for the legend.
const LEGEND_ROWS: i32 = 3;

/// The x range: every run and published value (not the intervals, which with two or
/// three runs can span most of [0, 1]; they are clipped to it and printed in full).
fn x_range(rows: &[ForestRow]) -> (f64, f64) {
    let values = rows.iter().flat_map(|r| r.values.iter().copied().chain(r.published.map(|p| p.0)));
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.5, 1.0);
    }
    let pad = ((hi - lo) * 0.15).max(0.01);
    ((lo - pad).max(0.0), (hi + pad).min(1.0))
}

/// "grud  0.8321 [0.8102, 0.8540], 5 runs": a row's label.
fn row_label(r: &ForestRow) -> String {
    let (m, a, b) = mean_interval(&r.values);
    match r.values.len() {
        1 => format!("{}  {m:.4}, 1 run", r.name),
        n => format!("{}  {m:.4} [{a:.4}, {b:.4}], {n} runs", r.name),
    }
}

/// The forest plot of `rows` (top to bottom in the given order).
pub fn forest_svg(title: &str, rows: &[ForestRow]) -> Result<String> {
    let n = rows.len() as i32;
    let (lo, hi) = x_range(rows);
    let names: Vec<String> = rows.iter().map(row_label).collect();
    svg_string(900, 90 + 30 * (rows.len() as u32 + LEGEND_ROWS as u32), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(330)
            .build_cartesian_2d(lo..hi, -LEGEND_ROWS..n)
            .map_err(plot_error)?;
        // Row i is drawn at y = n - 1 - i so the first row is on top.
        let row_y = |i: usize| n - 1 - i as i32;
        draw_row_mesh(&mut chart, "test AUROC (dots: runs; bar: mean and 95% interval over runs)", &names, LEGEND_ROWS, 13)?;
        let (c_run, c_mean, c_pub) = (colour(5), colour(0), colour(3));
        for (i, r) in rows.iter().enumerate() {
            let y = row_y(i);
            let (m, a, b) = mean_interval(&r.values);
            let (a, b) = (a.max(lo), b.min(hi));
            chart.draw_series(r.values.iter().map(|&v| Circle::new((v, y), 4, c_run.mix(0.8).filled()))).map_err(plot_error)?;
            chart.draw_series(std::iter::once(PathElement::new(vec![(a, y), (b, y)], c_mean.stroke_width(3)))).map_err(plot_error)?;
            chart.draw_series(std::iter::once(Cross::new((m, y), 6, c_mean.stroke_width(3)))).map_err(plot_error)?;
            if let Some((p, _)) = r.published {
                chart.draw_series(std::iter::once(TriangleMarker::new((p, y), 6, c_pub.filled()))).map_err(plot_error)?;
            }
        }
        // Legend entries drawn once, as empty series.
        chart.draw_series(std::iter::empty::<Circle<(f64, i32), i32>>()).map_err(plot_error)?.label("run").legend(move |(x, y)| Circle::new((x + 10, y), 3, c_run.filled()));
        chart.draw_series(std::iter::empty::<Circle<(f64, i32), i32>>()).map_err(plot_error)?.label("mean (×) and 95% t interval over runs").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c_mean.stroke_width(3)));
        chart.draw_series(std::iter::empty::<Circle<(f64, i32), i32>>()).map_err(plot_error)?.label("published").legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, c_pub.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font((FONT, 11))
            .draw()
            .map_err(plot_error)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_of_the_mean_uses_student_t() {
        let (m, a, b) = mean_interval(&[0.80, 0.82, 0.84, 0.86, 0.88]);
        // sd = 0.0316; t(4) = 2.776; half-width = 2.776 * 0.0316 / sqrt(5) = 0.0393.
        assert!((m - 0.84).abs() < 1e-12);
        assert!((b - m - 0.039257).abs() < 1e-5 && (m - a - 0.039257).abs() < 1e-5, "{a} {b}");
        assert_eq!(mean_interval(&[0.8]), (0.8, 0.8, 0.8));
    }

    #[test]
    fn every_model_gets_a_row_and_published_values_are_marked() {
        let rows = vec![
            ForestRow { name: "grud".into(), values: vec![0.83, 0.84, 0.85], published: Some((0.824, Some(0.012))) },
            ForestRow { name: "ext_ode_grud".into(), values: vec![0.84], published: None },
        ];
        let svg = forest_svg("mortality: test AUROC", &rows).unwrap();
        // plotters writes each label on its own line inside <text>.
        assert!(svg.contains("\ngrud  ") && svg.contains("\next_ode_grud  "), "{svg}");
        assert!(svg.contains("grud  0.8400 [0.8152, 0.8648], 3 runs") && svg.contains("ext_ode_grud  0.8400, 1 run"), "{svg}");
        assert!(svg.contains("published"));
        // One published marker: a triangle is a polygon.
        assert_eq!(svg.matches("<polygon").count(), 2, "one marker and its legend sample");
    }
}
