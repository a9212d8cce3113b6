//! A run folder's `curves.svg`, drawn from the epoch records the trainers hand up
//! (`train::curves_drawer`): [`install`] makes this the process's drawer. The command line
//! and the Python module install it when they start.

use anyhow::{Context, Result};

use super::training::{curves_svg, CurveMarks};
use super::{run_title, write_svg_file};
use crate::train::checkpoint::RunDir;
use crate::train::config::ExperimentConfig;
use crate::train::curves_drawer::install_curves_drawer;
use crate::train::epoch_record::EpochRecord;

/// Writes `curves.svg` of the run `cfg` in `run`: every epoch so far, the best epoch and
/// (once known) the test AUROC.
pub fn draw_run_curves(cfg: &ExperimentConfig, run: &RunDir, history: &[EpochRecord], marks: &CurveMarks) -> Result<()> {
    let title = run_title(&cfg.model.label(), cfg.data.problem.name(), cfg.training.fold, cfg.training.seed);
    let svg = curves_svg(&title, history, marks)?;
    write_svg_file(&run.curves(), &svg).with_context(|| format!("cannot write {}", run.curves().display()))
}

/// Makes [`draw_run_curves`] the drawer of every run this process trains.
pub fn install() {
    install_curves_drawer(draw_run_curves);
}
