//! Gradient-boosted trees on summary features of the sequences (issue 24; online, on
//! features at every label time, issue 36): the tabular baseline a clinical-ML reviewer
//! asks for, as a first-class model. Not a
//! candle module: [`Gbdt`] holds LightGBM boosters, which the trainer and the
//! [`crate::train::predictor::Predictor`] drive beside the neural models.

pub mod feature_kind;
pub mod features;
pub mod gbdt;
mod lightgbm_train;
pub mod model_text;
pub mod online_features;

pub use feature_kind::TreeFeatures;
pub use features::SummaryFeatures;
pub use online_features::OnlineFeatures;
pub use gbdt::{Gbdt, GbdtConfig, Table};
