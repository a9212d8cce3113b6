//! Training curves as an SVG picture.
//!
//! A dependency-free renderer: the trainer writes `curves.svg` next to its
//! checkpoints after every epoch, so a person can open it in a browser while a
//! run goes on. Panels sit side by side (e.g. "loss" with train and val, "AUROC"
//! with val), each with axes, round-number ticks, grid lines and a legend.
//! A series keeps its colour across panels, so "val" is the same colour everywhere.

use std::fmt::Write as _;
use std::path::Path;

/// One curve: (epoch, value) points. Non-finite points are skipped when drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// One chart with its own axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Tableau 10: distinct for the usual forms of colour blindness and on white.
const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// Space around each panel's plot area, in pixels: room for the title and
/// legend above, tick labels and the axis label at the left and bottom.
const MARGIN_LEFT: f64 = 64.0;
const MARGIN_RIGHT: f64 = 16.0;
const MARGIN_TOP: f64 = 52.0;
const MARGIN_BOTTOM: f64 = 44.0;
/// Gap between the axis box and the data area, so that points at the ends of
/// the axes (a curve that tops out at a tick) are not drawn on the box itself.
const INSET: f64 = 8.0;
/// Points are marked with dots when a series is this short (a lone point
/// would otherwise be invisible, and a few points read better marked).
const MAX_MARKED_POINTS: usize = 40;

/// Default size of one panel when writing to a file.
const PANEL_WIDTH: u32 = 440;
const PANEL_HEIGHT: u32 = 320;

/// The finite points of a series.
fn finite_points(series: &Series) -> Vec<(f64, f64)> {
    series
        .points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect()
}

/// A range that is safe to divide by: a degenerate one (a single point or a
/// constant series) is widened around its value.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    if hi - lo > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        return (lo, hi);
    }
    let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
    (lo - pad, hi + pad)
}

/// The nearest "nice" number (1, 2 or 5 times a power of ten) to `x > 0`
/// (Heckbert, "Nice numbers for graph labels", Graphics Gems 1990).
fn nice_number(x: f64) -> f64 {
    let exp = x.log10().floor();
    let nice = match x / 10f64.powf(exp) {
        f if f < 1.5 => 1.0,
        f if f < 3.0 => 2.0,
        f if f < 7.0 => 5.0,
        _ => 10.0,
    };
    nice * 10f64.powf(exp)
}

/// An axis: its (widened, tick-aligned) range, tick step and tick values.
#[derive(Debug, Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    step: f64,
}

impl Axis {
    /// Round-number ticks covering [lo, hi], about `target` of them, at least
    /// `min_step` apart (1 for epochs: a tick at epoch 1.5 means nothing).
    fn new(lo: f64, hi: f64, target: usize, min_step: f64) -> Self {
        let (lo, hi) = widen(lo, hi);
        // Rounding the step alone (not the span first, as Heckbert does) keeps
        // the axis close to the data: 0.24..0.86 gets 0.2..0.9, not 0..1.
        let step = nice_number((hi - lo) / (target.max(2) - 1) as f64).max(min_step);
        // The tolerance stops 0.3 / 0.1 = 2.9999999999999996 adding a tick below 0.3.
        Axis {
            lo: (lo / step + 1e-9).floor() * step,
            hi: (hi / step - 1e-9).ceil() * step,
            step,
        }
    }

    fn ticks(&self) -> Vec<f64> {
        let n = ((self.hi - self.lo) / self.step).round() as usize;
        // Snap float residue near zero (5.55e-17, -0.0) to 0 so the label reads "0".
        (0..=n)
            .map(|i| self.lo + i as f64 * self.step)
            .map(|t| if t.abs() < self.step * 1e-9 { 0.0 } else { t })
            .collect()
    }

    /// Maps a value to [0, 1] along the axis.
    fn fraction(&self, v: f64) -> f64 {
        (v - self.lo) / (self.hi - self.lo)
    }

    /// Tick label with as many decimals as the step needs.
    fn label(&self, v: f64) -> String {
        let decimals = (-self.step.log10().floor()).max(0.0) as usize;
        format!("{v:.decimals$}")
    }
}

/// Escapes text for SVG content and attribute values.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Colour of each series name: by order of first appearance across all panels.
fn colour_of<'a>(names: &mut Vec<&'a str>, name: &'a str) -> &'static str {
    let i = names.iter().position(|&n| n == name).unwrap_or_else(|| {
        names.push(name);
        names.len() - 1
    });
    PALETTE[i % PALETTE.len()]
}

/// Data range of the finite points of all series of a panel, if any.
fn data_range(series: &[Vec<(f64, f64)>]) -> Option<((f64, f64), (f64, f64))> {
    let all = series.iter().flatten();
    let (mut x, mut y) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    let mut any = false;
    for &(px, py) in all {
        any = true;
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
    }
    any.then_some((x, y))
}

/// The pixel rectangle a panel's plot area (the axis box) occupies.
#[derive(Debug, Clone, Copy)]
struct Frame {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
}

impl Frame {
    /// Pixel x of a value; the axis range maps to the box less [`INSET`] on each side.
    fn px(&self, axis: &Axis, x: f64) -> f64 {
        self.left + INSET + axis.fraction(x) * (self.width - 2.0 * INSET).max(0.0)
    }
    fn py(&self, axis: &Axis, y: f64) -> f64 {
        self.top + INSET + (1.0 - axis.fraction(y)) * (self.height - 2.0 * INSET).max(0.0)
    }
}

/// Draws the grid, axes, ticks and labels of one panel.
fn draw_axes(
    out: &mut String,
    frame: &Frame,
    x_axis: &Axis,
    y_axis: &Axis,
    panel: &Panel,
    centre_x: f64,
) {
    let (left, top, right, bottom) = (
        frame.left,
        frame.top,
        frame.left + frame.width,
        frame.top + frame.height,
    );
    let _ = writeln!(
        out,
        r#"<text x="{centre_x:.1}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
        escape(&panel.title)
    );
    for t in y_axis.ticks() {
        let y = frame.py(y_axis, t);
        let _ = writeln!(
            out,
            r##"<line x1="{left:.1}" y1="{y:.1}" x2="{right:.1}" y2="{y:.1}" stroke="#e0e0e0"/>"##
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
            left - 6.0,
            y + 4.0,
            y_axis.label(t)
        );
    }
    for t in x_axis.ticks() {
        let x = frame.px(x_axis, t);
        let _ = writeln!(
            out,
            r##"<line x1="{x:.1}" y1="{bottom:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/>"##,
            bottom + 5.0
        );
        let _ = writeln!(
            out,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            bottom + 18.0,
            x_axis.label(t)
        );
    }
    let _ = writeln!(
        out,
        r##"<rect x="{left:.1}" y="{top:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
        frame.width, frame.height
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">epoch</text>"#,
        left + frame.width / 2.0,
        bottom + 36.0
    );
    let (lx, ly) = (left - 48.0, top + frame.height / 2.0);
    let _ = writeln!(
        out,
        r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
        escape(&panel.y_label)
    );
}

/// Draws one series: a polyline, plus dots when it is short.
fn draw_series(
    out: &mut String,
    frame: &Frame,
    x_axis: &Axis,
    y_axis: &Axis,
    points: &[(f64, f64)],
    colour: &str,
) {
    let coords: Vec<(f64, f64)> = points
        .iter()
        .map(|&(x, y)| (frame.px(x_axis, x), frame.py(y_axis, y)))
        .collect();
    let list: Vec<String> = coords
        .iter()
        .map(|(x, y)| format!("{x:.1},{y:.1}"))
        .collect();
    let _ = writeln!(
        out,
        r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2" stroke-linejoin="round"/>"#,
        list.join(" ")
    );
    if coords.len() <= MAX_MARKED_POINTS {
        for (x, y) in coords {
            let _ = writeln!(
                out,
                r#"<circle cx="{x:.1}" cy="{y:.1}" r="3" fill="{colour}"/>"#
            );
        }
    }
}

/// Draws the legend in a row under the title, where it cannot hide a curve.
fn draw_legend(out: &mut String, left: f64, entries: &[(&str, &str)]) {
    let mut x = left;
    for (name, colour) in entries {
        let _ = writeln!(
            out,
            r#"<line x1="{x:.1}" y1="36" x2="{:.1}" y2="36" stroke="{colour}" stroke-width="3"/>"#,
            x + 18.0
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="40">{}</text>"#,
            x + 23.0,
            escape(name)
        );
        // Rough width of sans-serif text at 12 px: 7 px a character.
        x += 23.0 + 7.0 * name.chars().count() as f64 + 16.0;
    }
}

/// Renders `panels` side by side into one SVG document of `width` x `height` pixels.
pub fn render_svg(panels: &[Panel], width: u32, height: u32) -> String {
    let (width, height) = (width.max(1) as f64, height.max(1) as f64);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let panel_width = width / panels.len().max(1) as f64;
    let mut names = Vec::new();
    for (i, panel) in panels.iter().enumerate() {
        let offset = i as f64 * panel_width;
        let frame = Frame {
            left: offset + MARGIN_LEFT,
            top: MARGIN_TOP,
            width: (panel_width - MARGIN_LEFT - MARGIN_RIGHT).max(1.0),
            height: (height - MARGIN_TOP - MARGIN_BOTTOM).max(1.0),
        };
        let series: Vec<Vec<(f64, f64)>> = panel.series.iter().map(finite_points).collect();
        // A panel with no finite point still gets axes, over [0, 1].
        let ((x0, x1), (y0, y1)) = data_range(&series).unwrap_or(((0.0, 1.0), (0.0, 1.0)));
        let (x_axis, y_axis) = (Axis::new(x0, x1, 6, 1.0), Axis::new(y0, y1, 6, 0.0));
        draw_axes(
            &mut out,
            &frame,
            &x_axis,
            &y_axis,
            panel,
            offset + panel_width / 2.0,
        );
        let mut legend = Vec::new();
        for (s, points) in panel.series.iter().zip(&series) {
            let colour = colour_of(&mut names, &s.name);
            legend.push((s.name.as_str(), colour));
            if !points.is_empty() {
                draw_series(&mut out, &frame, &x_axis, &y_axis, points, colour);
            }
        }
        draw_legend(&mut out, frame.left, &legend);
    }
    out.push_str("</svg>\n");
    out
}

/// Writes the panels to `path` as SVG, atomically: a reader (a browser
/// refreshing mid-run) sees the old picture or the new one, never half of one.
pub fn write_svg(path: &Path, panels: &[Panel]) -> std::io::Result<()> {
    let width = PANEL_WIDTH * panels.len().max(1) as u32;
    let svg = render_svg(panels, width, PANEL_HEIGHT);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, svg)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(name: &str, points: &[(f64, f64)]) -> Series {
        Series {
            name: name.to_string(),
            points: points.to_vec(),
        }
    }

    fn sample() -> Vec<Panel> {
        let train: Vec<(f64, f64)> = (1..=30)
            .map(|e| (e as f64, 0.6 * (-0.08 * e as f64).exp() + 0.25))
            .collect();
        let val: Vec<(f64, f64)> = (1..=30)
            .map(|e| {
                (
                    e as f64,
                    0.5 * (-0.1 * e as f64).exp() + 0.3 + 0.0004 * (e * e) as f64,
                )
            })
            .collect();
        let auroc: Vec<(f64, f64)> = (1..=30)
            .map(|e| (e as f64, 0.86 - 0.1 * (-0.2 * e as f64).exp()))
            .collect();
        vec![
            Panel {
                title: "loss".into(),
                y_label: "cross-entropy".into(),
                series: vec![series("train", &train), series("val", &val)],
            },
            Panel {
                title: "AUROC".into(),
                y_label: "AUROC".into(),
                series: vec![series("val", &auroc)],
            },
        ]
    }

    #[test]
    fn well_formed_with_polylines_and_legend() {
        let svg = render_svg(&sample(), 880, 320);
        assert!(svg.starts_with("<svg"));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(svg.contains(">train</text>") && svg.contains(">val</text>"));
        assert!(svg.contains(">loss</text>") && svg.contains(">AUROC</text>"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn series_keep_their_colour_across_panels() {
        let svg = render_svg(&sample(), 880, 320);
        let strokes: Vec<&str> = svg
            .lines()
            .filter(|l| l.starts_with("<polyline"))
            .map(|l| l.split("stroke=\"").nth(1).unwrap())
            .collect();
        assert_ne!(strokes[0], strokes[1], "train and val differ");
        assert_eq!(
            strokes[1], strokes[2],
            "val is the same colour in both panels"
        );
    }

    #[test]
    fn non_finite_points_are_skipped() {
        let panel = Panel {
            title: "loss".into(),
            y_label: "loss".into(),
            series: vec![
                series(
                    "train",
                    &[
                        (1.0, 0.5),
                        (2.0, f64::NAN),
                        (3.0, f64::INFINITY),
                        (4.0, 0.3),
                    ],
                ),
                series("broken", &[(1.0, f64::NAN)]),
            ],
        };
        let svg = render_svg(&[panel], 400, 300);
        let line = svg.lines().find(|l| l.starts_with("<polyline")).unwrap();
        let points = line.split('"').nth(1).unwrap();
        assert_eq!(points.split(' ').count(), 2, "{points}");
        // The all-NaN series gets a legend entry but no polyline.
        assert_eq!(svg.matches("<polyline").count(), 1);
        assert!(svg.contains(">broken</text>"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn degenerate_series_give_finite_coordinates() {
        let cases = [
            vec![series("one", &[(1.0, 0.7)])],
            vec![series("constant", &[(1.0, 2.0), (2.0, 2.0), (3.0, 2.0)])],
            vec![series("zero", &[(5.0, 0.0), (5.0, 0.0)])],
            vec![series("empty", &[])],
            vec![],
        ];
        for series in cases {
            let svg = render_svg(
                &[Panel {
                    title: "t".into(),
                    y_label: "y".into(),
                    series,
                }],
                400,
                300,
            );
            assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
            assert!(svg.trim_end().ends_with("</svg>"));
        }
        assert!(render_svg(&[], 10, 10).starts_with("<svg"));
    }

    #[test]
    fn ticks_are_round_numbers_covering_the_data() {
        let axis = Axis::new(0.237, 0.861, 6, 0.0);
        assert_eq!(axis.step, 0.1);
        let ticks = axis.ticks();
        assert!(ticks[0] <= 0.237 && *ticks.last().unwrap() >= 0.861);
        let labels: Vec<String> = ticks.iter().map(|&t| axis.label(t)).collect();
        assert_eq!(
            labels,
            ["0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9"]
        );
        let axis = Axis::new(0.3, 0.7, 6, 0.0);
        assert_eq!(axis.ticks().len(), 5, "{:?}", axis.ticks()); // 0.3 ..= 0.7, nothing outside
        let axis = Axis::new(-0.1, 0.2, 6, 0.0);
        assert_eq!(axis.label(axis.ticks()[2]), "0.00"); // step 0.05; never "-0.00"
        let axis = Axis::new(1.0, 30.0, 6, 1.0);
        assert_eq!(axis.step, 5.0);
        assert_eq!(axis.label(axis.ticks()[1]), "5");
        // Two epochs: ticks at whole epochs, not 1.2, 1.4, ...
        let axis = Axis::new(1.0, 2.0, 6, 1.0);
        assert_eq!(axis.ticks(), [1.0, 2.0]);
        assert_eq!(axis.label(1.0), "1");
    }

    #[test]
    fn names_are_escaped() {
        let svg = render_svg(
            &[Panel {
                title: "a<b".into(),
                y_label: "x&y".into(),
                series: vec![series("\"q\"", &[(1.0, 1.0)])],
            }],
            400,
            300,
        );
        assert!(svg.contains("a&lt;b") && svg.contains("x&amp;y") && svg.contains("&quot;q&quot;"));
    }

    #[test]
    fn write_svg_is_atomic_and_leaves_no_tmp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.svg");
        write_svg(&path, &sample()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<svg"));
        assert!(!dir.path().join("curves.svg.tmp").exists());
        // Sample picture for eyeballing: ODEGRUD_PLOT_SAMPLE=/tmp/curves.svg cargo test ...
        if let Some(sample_path) = std::env::var_os("ODEGRUD_PLOT_SAMPLE") {
            write_svg(Path::new(&sample_path), &sample()).unwrap();
        }
    }
}
