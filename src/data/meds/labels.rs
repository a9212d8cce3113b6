//! A MEDS task's label files: one sample per row, sorted by subject and prediction time.
//! The sample's id is its index in that order, so the same files always give the same ids
//! (predictions are written back with the subject and time of each id).

use super::parquet_table::{parquet_files, ParquetTable};
use arrow_array::Array;
use anyhow::{bail, Result};
use std::collections::HashMap;
use std::ops::Range;
use std::path::Path;

/// One label row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Label {
    pub subject_id: i64,
    /// Microseconds since the epoch: the inclusive end of the data the sample may use.
    pub prediction_time: i64,
    /// `boolean_value`; None when the row has none (it is counted and left out).
    pub value: Option<bool>,
}

/// The label rows of a task, sorted, with each subject's range of rows.
#[derive(Debug, Clone)]
pub struct Labels {
    pub rows: Vec<Label>,
    pub by_subject: HashMap<i64, Range<usize>>,
}

/// Columns a label file may carry for other kinds of task; odegrud trains binary tasks.
const OTHER_VALUE_COLUMNS: [&str; 3] = ["integer_value", "float_value", "categorical_value"];

/// Reads every parquet file under `dir`. Refuses a file without the three columns, with
/// wrong types, with values in another task kind's column, or two rows with one subject
/// and prediction time.
pub fn read_labels(dir: &Path) -> Result<Labels> {
    // Each row with where it was read (file, row group, row), for the message on a repeat.
    let mut rows = Vec::new();
    let files = parquet_files(dir, "MEDS label folder")?;
    for (f, path) in files.iter().enumerate() {
        let t = ParquetTable::open(path)?;
        t.require(&["subject_id", "prediction_time", "boolean_value"])?;
        let mut names = vec!["subject_id", "prediction_time", "boolean_value"];
        names.extend(OTHER_VALUE_COLUMNS.iter().filter(|c| t.has_column(c)));
        for rg in 0..t.row_groups() {
            let cols = t.read(rg, &names)?;
            if let Some(c) = OTHER_VALUE_COLUMNS.iter().find(|c| cols.any_value(c)) {
                bail!(
                    "{} row group {rg}: column `{c}` holds values beside `boolean_value`: a label file is one binary task; \
                     write each task's labels to its own folder",
                    path.display()
                );
            }
            let (subjects, times, values) =
                (cols.int64("subject_id")?, cols.timestamp_us("prediction_time")?, cols.booleans("boolean_value")?);
            for i in 0..cols.rows() {
                if times.is_null(i) {
                    bail!("{} row group {rg}: column `prediction_time` is empty at row {i}; every label needs one", path.display());
                }
                let value = (!values.is_null(i)).then(|| values.value(i));
                rows.push((Label { subject_id: subjects.value(i), prediction_time: times.value(i), value }, (f, rg, i)));
            }
        }
    }
    rows.sort_by_key(|(l, _)| (l.subject_id, l.prediction_time));
    let key = |l: &Label| (l.subject_id, l.prediction_time);
    if let Some(w) = rows.windows(2).find(|w| key(&w[0].0) == key(&w[1].0)) {
        let at = |&(f, rg, i): &(usize, usize, usize)| format!("{} row group {rg} row {i}", files[f].display());
        bail!(
            "{}: subject {} has two labels at prediction time {} (this row and {}): keep one row per subject and time",
            at(&w[1].1),
            w[0].0.subject_id,
            super::format_time(w[0].0.prediction_time),
            at(&w[0].1)
        );
    }
    let rows: Vec<Label> = rows.into_iter().map(|(l, _)| l).collect();
    if rows.len() > u32::MAX as usize {
        bail!("{}: {} labels; at most {} are supported", dir.display(), rows.len(), u32::MAX);
    }
    let mut by_subject: HashMap<i64, Range<usize>> = HashMap::new();
    let mut start = 0;
    for chunk in rows.chunk_by(|a, b| a.subject_id == b.subject_id) {
        by_subject.insert(chunk[0].subject_id, start..start + chunk.len());
        start += chunk.len();
    }
    Ok(Labels { rows, by_subject })
}
