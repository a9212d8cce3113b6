//! Pictures of online runs (a prediction at every label time): AUROC by hour since
//! admission, one line per model, and the risk trajectories of a few test stays with each
//! onset marked.

use anyhow::Result;
use plotters::prelude::*;

use super::{colour, plot_error, svg_string, FONT, GREY};

const WIDTH: u32 = 760;
const HEIGHT: u32 = 360;

/// One model's AUROC at each label time: `(hours, AUROC)`, hours ascending.
#[derive(Debug, Clone, PartialEq)]
pub struct HourLine {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// One stay's predicted risk over its label times, and the hour of its onset if it has
/// one inside the labelled hours.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The legend's text, e.g. "record 132539 (died)".
    pub name: String,
    /// `(hours, probability)`, hours ascending.
    pub points: Vec<(f64, f64)>,
    pub onset: Option<f64>,
    /// Per point, how many newly observed values its prediction reads (empty: not known);
    /// drawn as a dot on the line, larger for more values.
    pub new_values: Vec<usize>,
}

/// The hour range of every point, widened when it is one hour or none.
fn hour_range<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64) {
    let (lo, hi) = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    if !lo.is_finite() || hi <= lo {
        let at = if lo.is_finite() { lo } else { 0.0 };
        return (at - 1.0, at + 1.0);
    }
    (lo, hi)
}

/// A chart with hours on x: the frame both pictures share.
type HoursChart<'a> = ChartContext<'a, SVGBackend<'a>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

fn hours_chart<'a>(root: &DrawingArea<SVGBackend<'a>, plotters::coord::Shift>, title: &str, x: (f64, f64), y: (f64, f64), y_desc: &str) -> Result<HoursChart<'a>> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 15))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(plot_error)?;
    chart.configure_mesh().x_desc("hours since admission").y_desc(y_desc).label_style((FONT, 12)).draw().map_err(plot_error)?;
    Ok(chart)
}

/// One line in colour `i` with its legend entry.
fn draw_line(chart: &mut HoursChart<'_>, i: usize, name: &str, points: &[(f64, f64)]) -> Result<()> {
    let c = colour(i);
    chart
        .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
        .map_err(plot_error)?
        .label(name.to_string())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2)));
    Ok(())
}

fn draw_legend(chart: &mut HoursChart<'_>) -> Result<()> {
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(GREY).label_font((FONT, 12)).draw().map_err(plot_error)
}

/// AUROC by hour since admission, one line per model (`lines`), the 0.5 line in grey.
pub fn auroc_by_hour_svg(title: &str, lines: &[HourLine]) -> Result<String> {
    let (x0, x1) = hour_range(lines.iter().flat_map(|l| l.points.iter()));
    let lo = lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)).fold(0.5f64, f64::min).max(0.0);
    svg_string(WIDTH, HEIGHT, |root| {
        let mut chart = hours_chart(root, title, (x0, x1), (lo - 0.02, 1.0), "AUROC of the rows at that hour")?;
        chart.draw_series(LineSeries::new([(x0, 0.5), (x1, 0.5)], GREY.stroke_width(1))).map_err(plot_error)?;
        for (i, line) in lines.iter().enumerate() {
            draw_line(&mut chart, i, &line.name, &line.points)?;
        }
        draw_legend(&mut chart)
    })
}

/// The predicted risk of each stay over its label times, one colour a stay; a stay's
/// onset is a dashed vertical line in its colour, and a dot marks each label time whose
/// prediction reads new observations (its area grows with their number).
pub fn trajectories_svg(title: &str, stays: &[Trajectory]) -> Result<String> {
    let (x0, x1) = hour_range(stays.iter().flat_map(|s| s.points.iter()));
    let x1 = stays.iter().filter_map(|s| s.onset).fold(x1, f64::max);
    svg_string(WIDTH, HEIGHT, |root| {
        let mut chart = hours_chart(root, title, (x0, x1), (0.0, 1.0), "predicted probability")?;
        for (i, stay) in stays.iter().enumerate() {
            draw_line(&mut chart, i, &stay.name, &stay.points)?;
            let dots = stay.points.iter().zip(&stay.new_values).filter(|(_, &n)| n > 0);
            let dot = |(&(x, y), &n): (&(f64, f64), &usize)| Circle::new((x, y), 2 + (n as f64).sqrt().round() as i32, colour(i).filled());
            chart.draw_series(dots.map(dot)).map_err(plot_error)?;
            if let Some(h) = stay.onset {
                let dashes = (0..20).map(|k| k as f64 / 20.0).map(|y| PathElement::new([(h, y), (h, y + 0.025)], colour(i).stroke_width(2)));
                chart.draw_series(dashes).map_err(plot_error)?;
            }
        }
        draw_legend(&mut chart)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pictures_name_their_lines_and_mark_onsets() {
        let lines = vec![HourLine { name: "grud".into(), points: vec![(1.0, 0.7), (2.0, 0.8)] }];
        let svg = auroc_by_hour_svg("aki_online: AUROC by hour", &lines).unwrap();
        assert!(svg.contains("grud") && svg.contains("aki_online: AUROC by hour") && svg.contains("hours since admission"), "{svg}");
        let stays = vec![
            Trajectory { name: "record 7 (onset at 3 h)".into(), points: vec![(1.0, 0.1), (2.0, 0.6)], onset: Some(3.0), new_values: vec![4, 0] },
            Trajectory { name: "record 8 (no onset)".into(), points: vec![(1.0, 0.05)], onset: None, new_values: vec![] },
        ];
        let svg = trajectories_svg("t", &stays).unwrap();
        assert!(svg.contains("record 7 (onset at 3 h)") && svg.contains("record 8 (no onset)"), "{svg}");
        assert_eq!(svg.matches("<circle").count(), 1, "one dot: the one point that reads new values: {svg}");
        assert!(auroc_by_hour_svg("empty", &[]).unwrap().contains("</svg>"));
        assert!(trajectories_svg("empty", &[]).unwrap().contains("</svg>"));
    }
}
