//! SVG pictures of runs, drawn with `plotters` (SVG backend only: text stays SVG
//! `<text>`, so no font files are needed and the pictures stay crisp and searchable).
//!
//! - [`curves`]: the numbers behind the pictures (ROC and PR points, calibration bins);
//! - [`classification`]: ROC, precision-recall and calibration diagrams;
//! - [`training`]: loss and validation curves with the best epoch and the test score;
//! - [`run_curves`]: a run folder's `curves.svg`, the drawer the trainers hand their epochs to;
//! - [`forest`]: AUROC per model over folds beside the published numbers;
//! - [`online`]: online runs' AUROC by hour and risk trajectories of a few test stays;
//! - [`paired`]: each model's paired AUROC difference from GRU-D with its interval;
//! - [`decay`] and [`decay_source`]: GRU-D's learned decays against hours since the last
//!   observation, per variable.
//!
//! Every picture uses the Okabe-Ito palette (distinct under the common colour-vision
//! deficiencies) and a title naming model, problem, fold and seed where they apply.

pub mod classification;
pub mod curves;
pub mod decay;
pub mod decay_source;
pub mod forest;
pub mod online;
pub mod paired;
pub mod run_curves;
pub mod training;

use plotters::prelude::*;

/// Okabe & Ito (2008), in the order series are given colours; yellow (#F0E442) is left
/// out because it is nearly invisible on white.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0x00, 0x72, 0xB2), // blue
    RGBColor(0xE6, 0x9F, 0x00), // orange
    RGBColor(0x00, 0x9E, 0x73), // bluish green
    RGBColor(0xD5, 0x5E, 0x00), // vermillion
    RGBColor(0xCC, 0x79, 0xA7), // reddish purple
    RGBColor(0x56, 0xB4, 0xE9), // sky blue
    RGBColor(0x00, 0x00, 0x00), // black
];

/// Grey for reference lines (chance, perfect calibration, prevalence) and per-fold curves.
pub const GREY: RGBColor = RGBColor(0x99, 0x99, 0x99);

/// The colour of the `i`-th series.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The font every picture uses (the browser picks its sans-serif face).
pub const FONT: &str = "sans-serif";

/// Renders a picture of `width` x `height` pixels into an SVG string.
pub fn svg_string(
    width: u32,
    height: u32,
    draw: impl FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        draw(&root)?;
        root.present().map_err(plot_error)?;
    }
    Ok(out)
}

/// A chart whose rows are models: x a value, y the row index.
pub type RowChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordi32>>;

/// Draws the mesh of a [`RowChart`] with one label per row, `names[i]` at y = n - 1 - i
/// (the first row on top), `extra_rows` unlabelled rows below them.
pub fn draw_row_mesh(chart: &mut RowChart, x_desc: &str, names: &[String], extra_rows: i32, font_size: u32) -> anyhow::Result<()> {
    let n = names.len() as i32;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_labels((n + extra_rows + 1) as usize)
        .y_label_style((FONT, font_size))
        .y_label_formatter(&|y| {
            let i = n - 1 - *y;
            if (0..n).contains(&i) { names[i as usize].clone() } else { String::new() }
        })
        .disable_y_mesh()
        .draw()
        .map_err(plot_error)
}

/// plotters' errors as anyhow errors (they are not `Send + Sync` for every backend).
pub fn plot_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e}")
}

/// "model · problem · fold k · seed s": what a picture of one run shows.
pub fn run_title(model: &str, problem: &str, fold: usize, seed: u64) -> String {
    format!("{model} · {problem} · fold {fold} · seed {seed}")
}

/// Writes `svg` to `path` atomically, so a browser refreshing mid-run never sees half a picture.
pub fn write_svg_file(path: &std::path::Path, svg: &str) -> anyhow::Result<()> {
    crate::util::atomic::write_atomic(path, svg.as_bytes())
}
