//! odegrud: GRU-D and neural-ODE classifiers for irregularly sampled, partially
//! observed clinical time series (PhysioNet 2012).
//!
//! Layout (one concept per file):
//! - [`data`]: PhysioNet 2012 reader, tensorisation, folds, HDF5 cache, batches.
//! - [`ode`]: Butcher tableaux and the explicit Runge-Kutta solvers on the candle tape.
//! - [`models`]: the shared layers, the GRU-D family and the neural-ODE family, one typed config per model.
//! - [`train`]: configs, trainer, metrics, checkpoints.
//! - [`plots`]: SVG pictures (ROC, PR, calibration, decays, forest plot, training curves).
//! - [`ensemble`]: several trained runs as one exported model that averages them.
//! - [`report`]: the self-contained HTML report of a folder of runs.
//! - [`stats`]: DeLong and the paired bootstrap, for comparing models on the same records.
//! - [`study`]: committed run records, the study tables rebuilt from them, the staleness check.
//! - [`tune`]: hyperparameter search over config keys (random search, successive halving).
//! - [`cli`]: the thin command-line front end.

pub mod cli;
pub mod data;
pub mod ensemble;
pub mod models;
pub mod ode;
pub mod plots;
pub mod report;
pub mod stats;
pub mod study;
pub mod train;
pub mod tune;
pub mod util;
