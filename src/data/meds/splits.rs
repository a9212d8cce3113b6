//! `metadata/subject_splits.parquet`: the split a MEDS dataset comes with, as one fold
//! (`train` = training, `tuning` = validation, `held_out` = test).

use super::parquet_table::ParquetTable;
use crate::data::FoldSplit;
use anyhow::{bail, Result};
use arrow_array::Array;
use std::collections::HashMap;
use std::path::Path;

/// The split names of MEDS 0.4, in fold order (training, validation, test).
pub const SPLITS: [&str; 3] = ["train", "tuning", "held_out"];

/// The file's path under a MEDS root.
pub fn path(dataset: &Path) -> std::path::PathBuf {
    dataset.join("metadata").join("subject_splits.parquet")
}

/// Subject -> index into [`SPLITS`]. Refuses another split name, or a subject listed twice
/// (in one split or two; the error names both rows).
pub fn read(file: &Path) -> Result<HashMap<i64, usize>> {
    let t = ParquetTable::open(file)?;
    t.require(&["subject_id", "split"])?;
    let mut out = HashMap::new();
    // Where each subject was first listed (row group, row), for the message on a repeat.
    let mut listed_at: HashMap<i64, (usize, usize)> = HashMap::new();
    for rg in 0..t.row_groups() {
        let cols = t.read(rg, &["subject_id", "split"])?;
        let (subjects, names) = (cols.int64("subject_id")?, cols.strings("split")?);
        for i in 0..cols.rows() {
            let name = if names.is_null(i) { "" } else { names.value(i) };
            let Some(k) = SPLITS.iter().position(|s| *s == name) else {
                bail!(
                    "{} row group {rg} row {i}: column `split` is {name:?}; MEDS's splits are train, tuning and held_out \
                     (or set meds.splits: folds in the card to ignore this file)",
                    file.display()
                );
            };
            let subject = subjects.value(i);
            if let Some(&(first_rg, first_row)) = listed_at.get(&subject) {
                let how = if out[&subject] == k { "twice" } else { "in two splits" };
                bail!(
                    "{}: subject {subject} is listed {how}, at row group {first_rg} row {first_row} and row group {rg} row {i}: \
                     list each subject once",
                    file.display()
                );
            }
            listed_at.insert(subject, (rg, i));
            out.insert(subject, k);
        }
    }
    Ok(out)
}

/// The one fold of `subjects` (one per sample) by their split; samples of subjects the file
/// does not list are returned apart (left out, counted).
pub fn fold_of(subjects: &[i64], split_of: &HashMap<i64, usize>) -> (FoldSplit, Vec<usize>) {
    let mut fold = FoldSplit { train: Vec::new(), val: Vec::new(), test: Vec::new() };
    let mut unlisted = Vec::new();
    for (i, s) in subjects.iter().enumerate() {
        match split_of.get(s) {
            Some(0) => fold.train.push(i),
            Some(1) => fold.val.push(i),
            Some(_) => fold.test.push(i),
            None => unlisted.push(i),
        }
    }
    (fold, unlisted)
}
