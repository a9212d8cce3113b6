//! Who draws a run's `curves.svg`. The trainers hand each epoch's history up, with what
//! the picture marks ([`CurveMarks`]), to the drawer the program installed when it started;
//! the drawing itself lives in the plots layer above (`plots::run_curves`, installed by the
//! command line's `cli::run` and the Python module), so that training never imports the
//! layer that draws (docs/architecture.md, the import order).
//!
//! Installed once per process, as `log::set_logger` is: a process that installs none trains
//! exactly the same runs and leaves no `curves.svg` (`metrics.jsonl` holds the same numbers,
//! and `odegrud report` draws them).

use std::sync::OnceLock;

use anyhow::Result;

use super::checkpoint::RunDir;
use super::config::ExperimentConfig;
use super::epoch_record::EpochRecord;

/// What the curves picture marks besides the per-epoch values.
#[derive(Debug, Clone, Default)]
pub struct CurveMarks {
    /// `best_epoch` of the run (0-based, as in `summary.json`).
    pub best_epoch: Option<usize>,
    /// Test AUROC of the best checkpoint (known once the run finished).
    pub test_auroc: Option<f64>,
}

/// Draws the picture of `history` for the run `cfg` in `run` (its `curves.svg`); an error
/// fails the run as a failed checkpoint write does.
pub type CurvesDrawer = fn(cfg: &ExperimentConfig, run: &RunDir, history: &[EpochRecord], marks: &CurveMarks) -> Result<()>;

static DRAWER: OnceLock<CurvesDrawer> = OnceLock::new();

/// Installs the process's drawer; the first one installed stays (later calls change nothing,
/// so every caller may install the same one without coordinating).
pub fn install_curves_drawer(drawer: CurvesDrawer) {
    let _ = DRAWER.set(drawer);
}

/// Hands the epoch history up to the installed drawer; nothing to do when none is installed.
pub fn draw_curves(cfg: &ExperimentConfig, run: &RunDir, history: &[EpochRecord], marks: &CurveMarks) -> Result<()> {
    match DRAWER.get() {
        Some(draw) => draw(cfg, run, history, marks),
        None => Ok(()),
    }
}
