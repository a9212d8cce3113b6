//! Predictions in the schema `meds-evaluation` reads: the label columns (`subject_id`,
//! `prediction_time`, `boolean_value`) and `predicted_boolean_value`,
//! `predicted_boolean_probability`, one row per scored sample.

use anyhow::{bail, Context, Result};
use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, TimestampMicrosecondArray};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use parquet::arrow::ArrowWriter;
use std::path::Path;
use std::sync::Arc;

/// The threshold of `predicted_boolean_value`.
pub const THRESHOLD: f64 = 0.5;

/// The Arrow schema of a MEDS predictions file.
pub fn schema() -> Schema {
    Schema::new(vec![
        Field::new("subject_id", DataType::Int64, false),
        Field::new("prediction_time", DataType::Timestamp(TimeUnit::Microsecond, None), false),
        Field::new("boolean_value", DataType::Boolean, true),
        Field::new("predicted_boolean_value", DataType::Boolean, true),
        Field::new("predicted_boolean_probability", DataType::Float64, true),
    ])
}

/// Writes one task's predictions to `path` atomically: `sample_ids` index `keys` (the
/// (subject, prediction time) of each label row, [`super::sample_keys`]); `labels` are the
/// 0/1 labels (None: predicting, `boolean_value` is null) and `probs` the probabilities.
pub fn write(path: &Path, keys: &[(i64, i64)], sample_ids: &[u32], labels: Option<&[f64]>, probs: &[f64]) -> Result<()> {
    if probs.len() != sample_ids.len() || labels.is_some_and(|l| l.len() != sample_ids.len()) {
        bail!("MEDS predictions hold one task: one label and one probability per sample");
    }
    let key = |id: u32| keys.get(id as usize).copied().with_context(|| format!("sample {id} is not a row of the labels"));
    let pairs: Vec<(i64, i64)> = sample_ids.iter().map(|&id| key(id)).collect::<Result<_>>()?;
    let label = |i: usize| labels.map(|l| l[i] > 0.5);
    let columns: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(pairs.iter().map(|p| p.0))),
        Arc::new(TimestampMicrosecondArray::from_iter_values(pairs.iter().map(|p| p.1))),
        Arc::new((0..pairs.len()).map(label).collect::<BooleanArray>()),
        Arc::new(probs.iter().map(|&p| Some(p >= THRESHOLD)).collect::<BooleanArray>()),
        Arc::new(Float64Array::from(probs.to_vec())),
    ];
    let batch = RecordBatch::try_new(Arc::new(schema()), columns)?;
    crate::util::atomic::write_atomic(path, &parquet_bytes(&batch)?)
}

/// One record batch as the bytes of a parquet file (built in memory: a predictions file is
/// small, and the atomic writer then handles the disk's errors as for every other file).
fn parquet_bytes(batch: &RecordBatch) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let mut writer = ArrowWriter::try_new(&mut bytes, batch.schema(), None)?;
    writer.write(batch)?;
    writer.close()?;
    Ok(bytes)
}

/// True when `path` is a parquet file with the columns of a MEDS predictions file (so
/// `--predictions` may replace it).
pub fn is_predictions_file(path: &Path) -> bool {
    super::parquet_table::ParquetTable::open(path)
        .is_ok_and(|t| schema().fields().iter().all(|f| t.has_column(f.name())))
}
