//! Per-record predictions as CSV, so a user can compute their own metrics:
//! `record_id,fold,label_<task>...,prob_<task>...`, one row per record. `fold` is the
//! test fold the record belongs to, or empty when another set was scored.
//! The trainer writes the test fold's predictions to `<run>/predictions.csv`;
//! `odegrud evaluate --predictions FILE.csv` writes them for any scored set.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::util::atomic::write_atomic;

/// File name of a run's test-fold predictions.
pub const PREDICTIONS_FILE: &str = "predictions.csv";

/// Whether the file at `path` is a predictions file (its first line is `record_id,fold...`),
/// which `evaluate --predictions` may replace.
pub fn is_predictions_file(path: &Path) -> bool {
    use std::io::{BufRead, Read};
    let Ok(f) = std::fs::File::open(path) else { return false };
    let mut first = String::new();
    std::io::BufReader::new(f).take(4096).read_line(&mut first).is_ok() && first.starts_with("record_id,fold")
}

/// The predictions file of a run folder.
pub fn run_predictions_path(run_root: &Path) -> PathBuf {
    run_root.join(PREDICTIONS_FILE)
}

/// Predictions of K tasks for N records.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictions {
    pub tasks: Vec<String>,
    pub record_ids: Vec<u32>,
    /// The test fold of each record, `None` for records of another set.
    pub folds: Vec<Option<usize>>,
    /// (N, K) row-major 0/1 labels.
    pub labels: Vec<f64>,
    /// (N, K) row-major predicted probabilities.
    pub probs: Vec<f64>,
    /// An online run's label time of each row (hours since admission; a record then has
    /// one row per label time), written as the `time` column; `None` for one row per record.
    pub times: Option<Vec<f32>>,
}

impl Predictions {
    /// Column `task` of the labels and of the probabilities.
    pub fn task(&self, task: usize) -> (Vec<f64>, Vec<f64>) {
        let k = self.tasks.len();
        let col = |v: &[f64]| v.iter().skip(task).step_by(k).copied().collect();
        (col(&self.labels), col(&self.probs))
    }

    /// The CSV text (probabilities with 9 significant digits: f32 round-trips).
    pub fn to_csv(&self) -> String {
        let k = self.tasks.len();
        let mut out = String::from("record_id,fold");
        if self.times.is_some() {
            out.push_str(",time");
        }
        for t in &self.tasks {
            let _ = write!(out, ",label_{t}");
        }
        for t in &self.tasks {
            let _ = write!(out, ",prob_{t}");
        }
        out.push('\n');
        for (i, id) in self.record_ids.iter().enumerate() {
            let fold = self.folds[i].map(|f| f.to_string()).unwrap_or_default();
            let _ = write!(out, "{id},{fold}");
            if let Some(times) = &self.times {
                let _ = write!(out, ",{}", times[i]);
            }
            for v in &self.labels[i * k..(i + 1) * k] {
                let _ = write!(out, ",{v:.0}");
            }
            for v in &self.probs[i * k..(i + 1) * k] {
                let _ = write!(out, ",{v:.9}");
            }
            out.push('\n');
        }
        out
    }

    /// Writes the CSV to `path` atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_csv().as_bytes())
    }

    /// Reads a file written by [`Self::write`]; errors name the file, line and column.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("{} is not an odegrud predictions file", path.display()))
    }

    /// Parses the text of a file written by [`Self::write`]; errors name the line and column.
    pub fn parse(text: &str) -> Result<Self> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().context("line 1: empty file, expected the header record_id,fold,label_...,prob_...")?;
        let cols: Vec<&str> = header.split(',').collect();
        let labels: Vec<&str> = cols.iter().filter_map(|c| c.strip_prefix("label_")).collect();
        let probs: Vec<&str> = cols.iter().filter_map(|c| c.strip_prefix("prob_")).collect();
        // An online run's file has a `time` column after `fold`.
        let first = if cols.get(2) == Some(&"time") { 3 } else { 2 };
        if cols.len() < first + 2 || cols[..2] != ["record_id", "fold"] || labels != probs || cols.len() != first + 2 * labels.len() {
            bail!("line 1: header `{header}` is not record_id,fold[,time],label_<task>...,prob_<task>...");
        }
        let k = labels.len();
        let times = (first == 3).then(Vec::new);
        let mut p = Predictions { tasks: labels.iter().map(|s| s.to_string()).collect(), record_ids: vec![], folds: vec![], labels: vec![], probs: vec![], times };
        for (i, line) in lines {
            let cells: Vec<&str> = line.split(',').collect();
            let at = |c: usize| format!("line {}, column {} (`{}`)", i + 1, c + 1, cols.get(c).unwrap_or(&"?"));
            if cells.len() != cols.len() {
                bail!("line {}: {} values, the header has {}", i + 1, cells.len(), cols.len());
            }
            p.record_ids.push(cells[0].trim().parse().with_context(|| at(0))?);
            let fold = cells[1].trim();
            p.folds.push(if fold.is_empty() { None } else { Some(fold.parse().with_context(|| at(1))?) });
            if let Some(times) = &mut p.times {
                let t: f32 = cells[2].trim().parse().with_context(|| at(2))?;
                if !t.is_finite() {
                    bail!("{}: a label time must be a finite number of hours, got {t}", at(2));
                }
                times.push(t);
            }
            for (c, cell) in cells.iter().enumerate().skip(first) {
                let v: f64 = cell.trim().parse().with_context(|| at(c))?;
                if c < first + k {
                    if v != 0.0 && v != 1.0 {
                        bail!("{}: a label must be 0 or 1, got {v}", at(c));
                    }
                    p.labels.push(v);
                } else {
                    if !(0.0..=1.0).contains(&v) {
                        bail!("{}: a probability must be in [0, 1], got {v}", at(c));
                    }
                    p.probs.push(v);
                }
            }
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Predictions {
        Predictions {
            tasks: vec!["in_hospital_death".into(), "length_of_stay_lt_3".into()],
            record_ids: vec![132539, 132540],
            folds: vec![Some(0), None],
            labels: vec![1.0, 0.0, 0.0, 1.0],
            probs: vec![0.75, 0.125, 0.062_5, 0.5],
            times: None,
        }
    }

    #[test]
    fn online_predictions_carry_a_time_column() {
        let p = Predictions {
            tasks: vec!["aki_onset_6h".into()],
            record_ids: vec![7, 7, 8],
            folds: vec![Some(1); 3],
            labels: vec![0.0, 1.0, 0.0],
            probs: vec![0.25, 0.5, 0.125],
            times: Some(vec![1.0, 2.0, 1.5]),
        };
        let csv = p.to_csv();
        assert!(csv.starts_with("record_id,fold,time,label_aki_onset_6h,prob_aki_onset_6h\n7,1,1,0,0.250000000\n7,1,2,1,"), "{csv}");
        assert_eq!(Predictions::parse(&csv).unwrap(), p);
    }

    #[test]
    fn predictions_round_trip_through_csv() {
        let p = sample();
        let csv = p.to_csv();
        assert!(csv.starts_with("record_id,fold,label_in_hospital_death,label_length_of_stay_lt_3,prob_in_hospital_death,prob_length_of_stay_lt_3\n"), "{csv}");
        assert!(csv.contains("\n132539,0,1,0,0.750000000,0.125000000\n") && csv.contains("\n132540,,0,1,"), "{csv}");
        let back = Predictions::parse(&csv).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.task(1), (vec![0.0, 1.0], vec![0.125, 0.5]));
    }

    #[test]
    fn bad_files_name_the_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.csv");
        let csv = sample().to_csv().replace("0.750000000", "1.5");
        std::fs::write(&path, csv).unwrap();
        let err = format!("{:#}", Predictions::read(&path).unwrap_err());
        assert!(err.contains("p.csv") && err.contains("line 2, column 5") && err.contains("prob_in_hospital_death"), "{err}");
        std::fs::write(&path, "id,prob\n1,0.5\n").unwrap();
        let err = format!("{:#}", Predictions::read(&path).unwrap_err());
        assert!(err.contains("line 1"), "{err}");
    }
}
