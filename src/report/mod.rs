//! `odegrud report`: one self-contained HTML page (no network, pictures inline as SVG)
//! of a folder of runs or of one run: configs, results and comparison tables, ROC,
//! precision-recall and calibration pictures per run and pooled per model, forest plot,
//! learned decays, training curves, and the data report of `prepare`.
//!
//! - [`collect`]: reading run folders;
//! - [`data_report`]: `prepare`'s report from its JSON or from the HDF5 cache;
//! - [`html`]: escaping and page building blocks;
//! - [`observations`]: where online test stays' observations arrive, for their trajectories;
//! - [`page`]: the page itself.

pub mod collect;
pub mod data_report;
pub mod html;
pub mod observations;
pub mod page;

pub use page::{build_report, ReportOptions};
