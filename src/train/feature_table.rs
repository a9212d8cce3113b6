//! The tree model's input as a CSV table (`odegrud features`): for one fold, every
//! record's features beside its split and labels, so that another tool
//! (`scripts/gbdt_reference.py`: Python's LightGBM and XGBoost) trains on exactly the
//! numbers odegrud's trees see. Columns: `record_id,split,label_<task>...,<feature>...`
//! (the stay summaries, one row per stay); on an online problem one row per label row,
//! `record_id,time,split,label_<task>...,<feature>...` (the features at that time, see
//! [`crate::models::gbdt::online_features`]). `split` is `train`, `val` or `test`; a
//! missing value is an empty field; values are f32 written in their shortest round-trip
//! form (read them as float32 to get them back bit for bit).

use std::fmt::Write as _;

use anyhow::Result;

use super::config::ExperimentConfig;
use super::run_data::RunData;
use super::trees_trainer::run_features;
use crate::data::PreparedData;

/// The fold's (`cfg.training.fold`) feature table as CSV text.
pub fn feature_table_csv(cfg: &ExperimentConfig, data: &PreparedData) -> Result<String> {
    let rd = RunData::new(cfg, data)?;
    let features = run_features(&rd);
    let mut out = String::from(if rd.is_online() { "record_id,time,split" } else { "record_id,split" });
    for task in &rd.card.task_names {
        write!(out, ",label_{task}")?;
    }
    for name in features.names() {
        write!(out, ",{name}")?;
    }
    out.push('\n');
    for (split, idx) in [("train", &rd.train), ("val", &rd.val), ("test", &rd.test)] {
        let seqs = rd.seqs(idx);
        // Per row its record and (online) label time.
        let (x, keys): (Vec<f32>, Vec<(u32, Option<f32>)>) = match rd.label_times(idx) {
            Some(times) => {
                let keys = seqs.iter().zip(&times).flat_map(|(s, ts)| ts.iter().map(|&t| (s.record_id, Some(t)))).collect();
                (features.label_time_matrix(&seqs, &times, &rd.view)?, keys)
            }
            None => (features.stay_matrix(&seqs, &rd.view)?, seqs.iter().map(|s| (s.record_id, None)).collect()),
        };
        let labels = rd.labels(idx);
        for (((id, time), row), y) in keys.into_iter().zip(x.chunks(features.width())).zip(labels) {
            match time {
                Some(t) => write!(out, "{id},{t},{split}")?,
                None => write!(out, "{id},{split}")?,
            }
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
