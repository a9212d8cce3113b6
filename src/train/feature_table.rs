//! The tree model's input as a CSV table (`odegrud features`): for one fold, every
//! record's summary features beside its split and labels, so that another tool
//! (`scripts/gbdt_reference.py`: Python's LightGBM and XGBoost) trains on exactly the
//! numbers odegrud's trees see. Columns: `record_id,split,label_<task>...,<feature>...`;
//! `split` is `train`, `val` or `test`; a missing value is an empty field; values are
//! f32 written in their shortest round-trip form (read them as float32 to get them back
//! bit for bit).

use std::fmt::Write as _;

use anyhow::Result;

use super::config::ExperimentConfig;
use super::run_data::RunData;
use super::trees_trainer::run_features;
use crate::data::PreparedData;

/// The fold's (`cfg.training.fold`) feature table as CSV text.
pub fn feature_table_csv(cfg: &ExperimentConfig, data: &PreparedData) -> Result<String> {
    if cfg.data.problem.is_online() {
        anyhow::bail!("`features` writes one row per stay; data.problem = {} has a label at every hour (online tree features are not built yet)", cfg.data.problem.name());
    }
    let rd = RunData::new(cfg, data)?;
    let features = run_features(&rd);
    let mut out = String::from("record_id,split");
    for task in &rd.card.task_names {
        write!(out, ",label_{task}")?;
    }
    for name in features.names() {
        write!(out, ",{name}")?;
    }
    out.push('\n');
    for (split, idx) in [("train", &rd.train), ("val", &rd.val), ("test", &rd.test)] {
        let x = features.matrix(&rd.seqs(idx), &rd.view);
        let labels = rd.labels(idx);
        for ((&i, row), y) in idx.iter().zip(x.chunks(features.width())).zip(labels) {
            write!(out, "{},{split}", data.sequences[i].record_id)?;
            for v in y {
                write!(out, ",{v}")?;
            }
            for v in row {
                if v.is_nan() {
                    out.push(',');
                } else {
                    write!(out, ",{v}")?;
                }
            }
            out.push('\n');
        }
    }
    Ok(out)
}
