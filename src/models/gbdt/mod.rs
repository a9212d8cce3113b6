//! Gradient-boosted trees on summary features of the sequences (issue 24): the
//! tabular baseline a clinical-ML reviewer asks for, as a first-class model. Not a
//! candle module: [`Gbdt`] holds LightGBM boosters, which the trainer and the
//! [`crate::train::predictor::Predictor`] drive beside the neural models.

pub mod features;
pub mod gbdt;
mod lightgbm_train;
pub mod model_text;

pub use features::SummaryFeatures;
pub use gbdt::{Gbdt, GbdtConfig, Table};
