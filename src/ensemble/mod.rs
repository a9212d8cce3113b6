//! Ensembles as artifacts (issue 24): several trained runs in one exported file, whose
//! `predict` averages the members' probabilities, and `evaluate --run A --run B ...`,
//! which scores the average of runs on the records they share.
//!
//! - [`model_file`]: the file (`odegrud export --run A --run B ... --out F`): each member's
//!   card and weights, one checksum over all; a single-model file loads as an ensemble of one.
//! - [`average`]: the mean of the members' probabilities and its scores.
//!
//! The members may be the seeds of one fold (an ensemble scored on that fold's test records)
//! or the folds of a cross-validation (an ensemble for new data: `predict`, or `evaluate
//! --records` on a set none of them was trained on); any kinds, so a GRU-D and the trees
//! may be averaged too. They must read the same data: the same tasks, channels, resolution
//! and dataset card. Each keeps its own normalisation (each fold fits its own).
//! Training never runs this code, so it is not among the study's code paths
//! ([`crate::study::staleness`]).

pub mod average;
pub mod model_file;

pub use average::{average_evaluations, mean_probabilities};
pub use model_file::{export_ensemble, first_repeated, ModelFile, ENSEMBLE_FORMAT, MEMBERS_KEY};
