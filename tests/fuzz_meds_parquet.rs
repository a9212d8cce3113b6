//! Seeded fuzzing of the MEDS reader (issue 38), as `fuzz_long_format.rs` does the long
//! format: the data shards (`data/train/*.parquet`) and the labels file of a small MEDS
//! dataset, written plain, snappy in small row groups and pages, or zstd without
//! dictionaries, have their bytes mutated (bit flips, cuts, zeroed or overwritten ranges,
//! appended, inserted or repeated bytes, a broken footer length) and their schemas changed
//! (columns missing, renamed, of other types, repeated, extra, nulls where MEDS allows none,
//! no rows). Whatever the input: no panic; no hang (each prepare within a time limit); an
//! error names the file it is about; a dataset that prepares holds no NaN or infinite value;
//! a schema change MEDS does not allow is an error (never a silently different dataset),
//! one it allows gives the same samples; and nothing but the expected cache is written
//! beside the inputs. Deterministic (`util::rng::Rng`, fixed seeds).
//!
//! Seen failing: before the fix in src/data/meds (a column given twice was read silently,
//! a subject's two labels were named by the label folder only), and with the file's name
//! dropped from `ParquetTable::open`'s "is not a readable parquet file".

use crate::meds::{cohort, events_batch, labels_batch, write_dataset};
use arrow_array::{Array, ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use odegrud::data::dataset_card::LoadedCard;
use odegrud::data::long_format::{load_or_prepare_card, prepare_card};
use odegrud::data::{PrepSettings, PreparedData};
use odegrud::util::rng::Rng;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use std::collections::BTreeSet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc};
use std::time::Duration;

const CARD: &str = "meds.card.yaml";
const SHARDS: [&str; 2] = ["data/train/0.parquet", "data/train/1.parquet"];
const LABELS: &str = "task/labels.parquet";
/// Subjects in the base dataset (two label rows each, six subjects a shard).
const SUBJECTS: i64 = 12;
/// Mutated files tried (a few seconds of CPU in all in a debug build).
const BYTE_CASES: usize = 1200;
/// A prepare that takes longer than this hangs (a clean one takes milliseconds).
const LIMIT: Duration = Duration::from_secs(30);

/// The writer settings the base files are written with: the crate's defaults (plain,
/// dictionaries), snappy in row groups of 97 rows and pages of 31, zstd without dictionaries.
fn props(variant: usize) -> WriterProperties {
    match variant % 3 {
        0 => WriterProperties::builder().build(),
        1 => WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(97))
            .set_data_page_row_count_limit(31)
            .set_write_batch_size(31)
            .build(),
        _ => WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .set_dictionary_enabled(false)
            .build(),
    }
}

fn parquet_bytes(batch: &RecordBatch, variant: usize) -> Vec<u8> {
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props(variant))).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
    buf
}

/// The clean dataset: the card's folder, and the batches of shard 0, shard 1 and labels.
struct Base {
    tmp: tempfile::TempDir,
    batches: [RecordBatch; 3],
}

impl Base {
    fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let (events, labels) = cohort(SUBJECTS);
        write_dataset(tmp.path(), &events, &labels, 2, "");
        let half = 1000 + 3 * SUBJECTS / 2;
        let part = |first: bool| {
            events
                .iter()
                .filter(|e| (e.0 < half) == first)
                .cloned()
                .collect::<Vec<_>>()
        };
        let batches = [
            events_batch(&part(true)),
            events_batch(&part(false)),
            labels_batch(&labels),
        ];
        Self { tmp, batches }
    }
    fn dir(&self) -> &Path {
        self.tmp.path()
    }
    /// Writes every input file with the writer settings `variant`.
    fn write_all(&self, variant: usize) {
        for (k, name) in [SHARDS[0], SHARDS[1], LABELS].iter().enumerate() {
            std::fs::write(
                self.dir().join(name),
                parquet_bytes(&self.batches[k], variant),
            )
            .unwrap();
        }
    }
}

fn settings() -> PrepSettings {
    PrepSettings {
        n_folds: 2,
        ..PrepSettings::default()
    }
}

/// Prepares the card (`cache`: through that cache) in a thread under `catch_unwind`: a
/// panic or a prepare that outlasts [`LIMIT`] fails the test with the case.
fn prepare(dir: &Path, cache: Option<PathBuf>, case: &str) -> anyhow::Result<PreparedData> {
    let (tx, rx) = mpsc::channel();
    let card = dir.join(CARD);
    std::thread::spawn(move || {
        let r = catch_unwind(AssertUnwindSafe(|| {
            let card = LoadedCard::load(&card)?;
            match &cache {
                Some(c) => load_or_prepare_card(&card, c, &settings()),
                None => prepare_card(&card, &settings()),
            }
        }));
        let _ = tx.send(r);
    });
    match rx.recv_timeout(LIMIT) {
        Ok(Ok(r)) => r,
        Ok(Err(_)) => panic!("{case}: prepare panicked"),
        Err(_) => panic!("{case}: prepare did not finish within {LIMIT:?} (a hang)"),
    }
}

/// The prepared data without what depends on the files' bytes (checksums, the report).
fn samples(d: &PreparedData) -> String {
    format!(
        "{:?}",
        (
            &d.channels,
            &d.sequences,
            &d.labels,
            &d.statics,
            &d.folds,
            &d.normalizers
        )
    )
}

/// Every observed value, time, label and normaliser finite (statics are NaN when absent).
fn assert_finite(d: &PreparedData, case: &str) {
    for s in &d.sequences {
        let (x, m) = s.dense();
        assert!(
            s.times.iter().all(|t| t.is_finite()),
            "{case}: sample {} has a non-finite time",
            s.record_id
        );
        assert!(
            x.iter().zip(&m).all(|(v, &o)| o == 0 || v.is_finite()),
            "{case}: sample {} has a non-finite value",
            s.record_id
        );
    }
    assert!(
        d.labels.iter().flatten().all(|y| *y == 0.0 || *y == 1.0),
        "{case}: a label other than 0 or 1"
    );
    for n in &d.normalizers {
        assert!(
            n.mean.iter().chain(&n.std).all(|v| v.is_finite()),
            "{case}: a non-finite normaliser: {n:?}"
        );
    }
}

/// An error must name the file it is about: its path in the dataset (`data/train/0.parquet`).
fn assert_names(err: &anyhow::Error, file: &str, case: &str) {
    let msg = format!("{err:#}");
    assert!(
        msg.contains(file),
        "{case}: the error does not name {file}: {msg}"
    );
    assert!(!msg.contains("panicked"), "{case}: {msg}");
}

/// Every file under `dir`, relative to it.
fn files_under(dir: &Path) -> BTreeSet<String> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeSet<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(dir, dir, &mut out);
    out
}

/// What the inputs' folder must hold: the inputs and `extra` (the cache), nothing else.
fn assert_only(dir: &Path, extra: &[&str], case: &str) {
    let mut want: BTreeSet<String> = [CARD, SHARDS[0], SHARDS[1], LABELS]
        .iter()
        .map(|s| s.to_string())
        .collect();
    want.extend(extra.iter().map(|s| s.to_string()));
    assert_eq!(files_under(dir), want, "{case}: files beside the inputs");
}

/// A random position, half the time in the file's last 300 bytes (its footer: the schema,
/// the row groups' offsets and statistics, the length, the magic).
fn position(rng: &mut Rng, len: usize) -> usize {
    if rng.below(2) == 0 {
        len - 1 - rng.below(len.min(300))
    } else {
        rng.below(len)
    }
}

/// One mutation of a parquet file's bytes, and its name (for the message).
fn mutate_bytes(rng: &mut Rng, bytes: &[u8]) -> (Vec<u8>, String) {
    let mut b = bytes.to_vec();
    let n = b.len();
    let what = match rng.below(9) {
        0 => {
            let k = 1 + rng.below(8);
            for _ in 0..k {
                let i = position(rng, n);
                b[i] ^= 1 << rng.below(8);
            }
            format!("{k} bit flips")
        }
        1 => {
            let at = rng.below(n);
            b.truncate(at);
            format!("cut at byte {at}")
        }
        2 => {
            let (i, len) = (position(rng, n), 1 + rng.below(64));
            let end = (i + len).min(n);
            b[i..end].fill(0);
            format!("bytes {i}..{end} zeroed")
        }
        3 => {
            let len = 1 + rng.below(200);
            b.extend((0..len).map(|_| rng.next_u64() as u8));
            format!("{len} bytes of garbage appended")
        }
        4 => {
            let (i, len) = (position(rng, n), 1 + rng.below(32));
            let end = (i + len).min(n);
            for x in &mut b[i..end] {
                *x = rng.next_u64() as u8;
            }
            format!("bytes {i}..{end} overwritten")
        }
        5 => {
            let (i, len) = (position(rng, n), 1 + rng.below(64));
            let garbage: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            b.splice(i..i, garbage);
            format!("{len} bytes inserted at {i}")
        }
        6 => {
            let (i, len) = (rng.below(n), 1 + rng.below(256));
            let end = (i + len).min(n);
            let copy = b[i..end].to_vec();
            b.splice(end..end, copy);
            format!("bytes {i}..{end} repeated")
        }
        7 => {
            // The footer's length (the 4 bytes before the closing magic).
            let v: u32 = [
                0,
                1,
                7,
                n as u32,
                n as u32 - 8,
                u32::MAX,
                rng.next_u64() as u32,
            ][rng.below(7)];
            b[n - 8..n - 4].copy_from_slice(&v.to_le_bytes());
            format!("footer length set to {v}")
        }
        _ => {
            // A whole file of garbage, or the magic alone.
            if rng.below(2) == 0 {
                b = (0..rng.below(2000)).map(|_| rng.next_u64() as u8).collect();
                format!("{} bytes of garbage", b.len())
            } else {
                b = b"PAR1PAR1".to_vec();
                "the magic alone".to_string()
            }
        }
    };
    (b, what)
}

#[test]
fn mutated_meds_bytes_never_panic_or_hang_and_errors_name_the_file() {
    let base = Base::new();
    let dir = base.dir();
    let mut rng = Rng::new(2038);
    // The three writers' files prepare to the same samples.
    let mut clean = Vec::new();
    for variant in 0..3 {
        base.write_all(variant);
        let d = prepare(dir, None, &format!("clean files of writer {variant}"))
            .unwrap_or_else(|e| panic!("{e:#}"));
        assert_eq!(d.len(), 2 * SUBJECTS as usize);
        clean.push(samples(&d));
    }
    assert!(
        clean.iter().all(|c| *c == clean[0]),
        "the writer settings changed the samples"
    );
    let bytes: Vec<Vec<Vec<u8>>> = (0..3)
        .map(|v| base.batches.iter().map(|b| parquet_bytes(b, v)).collect())
        .collect();
    let (mut refused, mut changed) = (0, 0);
    for i in 0..BYTE_CASES {
        // The writer settings in three blocks; within one, shard 0, shard 1, labels in turn.
        let variant = i * 3 / BYTE_CASES;
        if i > 0 && variant != (i - 1) * 3 / BYTE_CASES {
            base.write_all(variant);
        }
        let k = i % 3;
        let file = [SHARDS[0], SHARDS[1], LABELS][k];
        let (mutated, what) = mutate_bytes(&mut rng, &bytes[variant][k]);
        std::fs::write(dir.join(file), &mutated).unwrap();
        let case = format!("case {i} ({file}, writer {variant}: {what})");
        match prepare(dir, None, &case) {
            Ok(d) => {
                assert_finite(&d, &case);
                changed += (samples(&d) != clean[0]) as usize;
            }
            Err(e) => {
                assert_names(&e, file, &case);
                if std::env::var_os("FUZZ_MEDS_SHOW").is_some() {
                    eprintln!("{case}: {e:#}");
                }
                refused += 1;
            }
        }
        assert_only(dir, &[], &case);
        std::fs::write(dir.join(file), &bytes[variant][k]).unwrap();
    }
    eprintln!("{refused} of {BYTE_CASES} mutated files refused, {changed} read as other samples");
    // Most mutations break the file: the fuzzer must reach the reader's checks.
    assert!(
        refused > BYTE_CASES / 2,
        "{refused} of {BYTE_CASES} refused"
    );
}

#[test]
fn mutated_meds_files_through_the_cache_write_the_cache_only() {
    let base = Base::new();
    let dir = base.dir();
    let mut rng = Rng::new(38);
    let cache = dir.join("c.h5");
    let bytes: Vec<Vec<u8>> = base.batches.iter().map(|b| parquet_bytes(b, 0)).collect();
    base.write_all(0);
    for i in 0..24 {
        let k = i % 3;
        let file = [SHARDS[0], SHARDS[1], LABELS][k];
        let (mutated, what) = mutate_bytes(&mut rng, &bytes[k]);
        std::fs::write(dir.join(file), &mutated).unwrap();
        let case = format!("cache case {i} ({file}: {what})");
        match prepare(dir, Some(cache.clone()), &case) {
            Ok(d) => {
                assert_finite(&d, &case);
                assert_only(dir, &["c.h5"], &case);
            }
            Err(e) => {
                assert_names(&e, file, &case);
                let left: Vec<String> = files_under(dir)
                    .into_iter()
                    .filter(|f| f.contains("tmp"))
                    .collect();
                assert!(left.is_empty(), "{case}: {left:?} left behind");
            }
        }
        std::fs::write(dir.join(file), &bytes[k]).unwrap();
    }
}

/// A batch's columns, to be changed and put back together.
type Columns = Vec<(Field, ArrayRef)>;

fn columns(b: &RecordBatch) -> Columns {
    b.schema()
        .fields()
        .iter()
        .zip(b.columns())
        .map(|(f, c)| (f.as_ref().clone(), c.clone()))
        .collect()
}

fn batch(cols: Columns) -> RecordBatch {
    let rows = cols.first().map_or(0, |c| c.1.len());
    let (fields, arrays): (Vec<Field>, Vec<ArrayRef>) = cols.into_iter().unzip();
    let opts = arrow_array::RecordBatchOptions::new().with_row_count(Some(rows));
    RecordBatch::try_new_with_options(Arc::new(Schema::new(fields)), arrays, &opts).unwrap()
}

fn index(cols: &Columns, name: &str) -> usize {
    cols.iter()
        .position(|c| c.0.name() == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// How a file's columns are changed.
enum Change {
    Drop(&'static str),
    Rename(&'static str, &'static str),
    /// The column cast to another type (arrow's cast: ids as "1000", times as
    /// "2020-01-01T00:00:00", integers as floats).
    Cast(&'static str, DataType),
    /// An extra column (name, values).
    Extra(&'static str, fn(usize) -> ArrayRef),
    /// A second column of this name: the same values, or (true) other ones.
    Repeat(&'static str, bool),
    /// Nulls in every seventh row from a random one.
    Null(&'static str),
    /// A row given twice (its copy the last row).
    RowTwice,
    NoRows,
    /// The columns in another order.
    Reverse,
}

impl Change {
    fn apply(&self, rng: &mut Rng, mut cols: Columns) -> Columns {
        match self {
            Change::Drop(n) => {
                cols.remove(index(&cols, n));
            }
            Change::Rename(n, to) => {
                let i = index(&cols, n);
                cols[i].0 = cols[i].0.clone().with_name(*to);
            }
            Change::Cast(n, t) => {
                let i = index(&cols, n);
                let cast = arrow_cast::cast(&cols[i].1, t).unwrap();
                cols[i] = (Field::new(*n, t.clone(), true), cast);
            }
            Change::Extra(n, values) => {
                let a = values(cols[0].1.len());
                cols.push((Field::new(*n, a.data_type().clone(), true), a));
            }
            Change::Repeat(n, other) => {
                let i = index(&cols, n);
                let a = if *other {
                    arrow_select::take::take(&cols[i].1, &reversed(cols[i].1.len()), None).unwrap()
                } else {
                    cols[i].1.clone()
                };
                cols.push((cols[i].0.clone(), a));
            }
            Change::Null(n) => {
                let i = index(&cols, n);
                let len = cols[i].1.len();
                let first = rng.below(7);
                let at =
                    arrow_array::BooleanArray::from_iter((0..len).map(|r| Some(r % 7 == first)));
                let a = arrow_select::nullif::nullif(&cols[i].1, &at).unwrap();
                cols[i] = (cols[i].0.clone().with_nullable(true), a);
            }
            Change::NoRows => {
                for c in &mut cols {
                    c.1 = c.1.slice(0, 0);
                }
            }
            Change::Reverse => cols.reverse(),
            Change::RowTwice => {
                let len = cols[0].1.len() as u32;
                let rows: arrow_array::UInt32Array =
                    (0..len).chain([rng.below(len as usize) as u32]).collect();
                for c in &mut cols {
                    c.1 = arrow_select::take::take(&c.1, &rows, None).unwrap();
                }
            }
        }
        cols
    }
}

fn reversed(len: usize) -> arrow_array::UInt32Array {
    (0..len as u32).rev().collect()
}

fn nulls_utf8(len: usize) -> ArrayRef {
    Arc::new(StringArray::from(vec![None::<&str>; len]))
}
fn units(len: usize) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(
        (0..len).map(|i| ["bpm", "mg/dL", "cm"][i % 3]),
    ))
}
fn ints(len: usize) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values((0..len as i64).map(|i| i % 2)))
}
fn null_ints(len: usize) -> ArrayRef {
    Arc::new(Int64Array::from(vec![None::<i64>; len]))
}
fn floats(len: usize) -> ArrayRef {
    Arc::new(arrow_array::Float64Array::from_iter_values(
        (0..len).map(|i| i as f64 / 2.0),
    ))
}
fn categories(len: usize) -> ArrayRef {
    Arc::new(StringArray::from_iter_values((0..len).map(|i| {
        if i % 2 == 0 {
            "a"
        } else {
            "b"
        }
    })))
}

/// What odegrud must do with a changed file.
enum Want {
    /// An error naming the file and saying each of these.
    Refused(&'static [&'static str]),
    /// An error about the file's folder as a whole (naming the folder) saying these.
    RefusedFolder(&'static [&'static str]),
    /// The same samples as the clean files.
    Same,
    /// Allowed by MEDS (a null time is a static event, a null value an event without one,
    /// a shard without rows a shard without events, numeric_value may be absent): prepares,
    /// to other samples, whose channels hold `channel` (if given).
    Other(Option<&'static str>),
}

fn ts(unit: TimeUnit, tz: Option<&str>) -> DataType {
    DataType::Timestamp(unit, tz.map(Into::into))
}

/// The shard changes and what each must give.
fn shard_changes() -> Vec<(Change, Want)> {
    use Change::*;
    use Want::*;
    let dict = DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8));
    vec![
        (Drop("subject_id"), Refused(&["no column `subject_id`"])),
        (Drop("time"), Refused(&["no column `time`"])),
        (Drop("code"), Refused(&["no column `code`"])),
        (Drop("numeric_value"), Other(Some("HR (count)"))),
        (
            Rename("subject_id", "patient_id"),
            Refused(&["no column `subject_id`", "patient_id"]),
        ),
        (Rename("time", "timestamp"), Refused(&["no column `time`"])),
        (Rename("code", "Code"), Refused(&["no column `code`"])),
        (Rename("numeric_value", "value"), Other(Some("HR (count)"))),
        (
            Cast("subject_id", DataType::Utf8),
            Refused(&["column `subject_id` is Utf8", "int64"]),
        ),
        (
            Cast("subject_id", DataType::Float64),
            Refused(&["column `subject_id` is Float64", "int64"]),
        ),
        (
            Cast("subject_id", DataType::Int32),
            Refused(&["column `subject_id` is Int32", "int64"]),
        ),
        (
            Cast("subject_id", DataType::UInt64),
            Refused(&["column `subject_id` is UInt64", "int64"]),
        ),
        (
            Cast("time", DataType::Int64),
            Refused(&["column `time` is Int64", "timestamp"]),
        ),
        (
            Cast("time", DataType::Utf8),
            Refused(&["column `time` is Utf8", "timestamp"]),
        ),
        (
            Cast("time", DataType::Date32),
            Refused(&["column `time` is Date32", "timestamp"]),
        ),
        (Cast("time", ts(TimeUnit::Nanosecond, None)), Same),
        (
            Cast("time", ts(TimeUnit::Microsecond, Some("+00:00"))),
            Same,
        ),
        (Cast("code", DataType::LargeUtf8), Same),
        (Cast("code", dict), Same),
        (
            Cast("code", DataType::Binary),
            Refused(&["column `code` is Binary", "string"]),
        ),
        (
            Cast("numeric_value", DataType::Utf8),
            Refused(&["column `numeric_value` is Utf8", "float32"]),
        ),
        (
            Cast("numeric_value", DataType::Int64),
            Refused(&["column `numeric_value` is Int64", "float32"]),
        ),
        (
            Cast("numeric_value", DataType::Boolean),
            Refused(&["column `numeric_value` is Boolean", "float32"]),
        ),
        (Cast("numeric_value", DataType::Float64), Same),
        (Extra("text_value", nulls_utf8), Same),
        (Extra("unit", units), Same),
        (Extra("extra", ints), Same),
        (Reverse, Same),
        (
            Repeat("subject_id", false),
            Refused(&["column `subject_id` appears twice, as columns 1 and 5"]),
        ),
        (
            Repeat("time", true),
            Refused(&["column `time` appears twice, as columns 2 and 5"]),
        ),
        (
            Repeat("code", true),
            Refused(&["column `code` appears twice"]),
        ),
        (
            Repeat("numeric_value", true),
            Refused(&["column `numeric_value` appears twice"]),
        ),
        (
            Null("subject_id"),
            Refused(&["column `subject_id` is empty at row"]),
        ),
        (Null("code"), Refused(&["column `code` is empty"])),
        (Null("time"), Other(None)),
        (Null("numeric_value"), Other(None)),
        (NoRows, Other(None)),
    ]
}

/// The label file changes and what each must give.
fn label_changes() -> Vec<(Change, Want)> {
    use Change::*;
    use Want::*;
    vec![
        (Drop("subject_id"), Refused(&["no column `subject_id`"])),
        (
            Drop("prediction_time"),
            Refused(&["no column `prediction_time`"]),
        ),
        (
            Drop("boolean_value"),
            Refused(&["no column `boolean_value`"]),
        ),
        (
            Rename("subject_id", "subject"),
            Refused(&["no column `subject_id`"]),
        ),
        (
            Rename("prediction_time", "time"),
            Refused(&["no column `prediction_time`"]),
        ),
        (
            Rename("boolean_value", "label"),
            Refused(&["no column `boolean_value`"]),
        ),
        (
            Cast("subject_id", DataType::Utf8),
            Refused(&["column `subject_id` is Utf8", "int64"]),
        ),
        (
            Cast("subject_id", DataType::Float64),
            Refused(&["column `subject_id` is Float64", "int64"]),
        ),
        (
            Cast("prediction_time", DataType::Int64),
            Refused(&["column `prediction_time` is Int64", "timestamp"]),
        ),
        (
            Cast("prediction_time", DataType::Utf8),
            Refused(&["column `prediction_time` is Utf8", "timestamp"]),
        ),
        (
            Cast("prediction_time", DataType::Float64),
            Refused(&["column `prediction_time` is Float64", "timestamp"]),
        ),
        (
            Cast("prediction_time", ts(TimeUnit::Nanosecond, None)),
            Same,
        ),
        (
            Cast("prediction_time", ts(TimeUnit::Second, Some("+00:00"))),
            Same,
        ),
        (
            Cast("boolean_value", DataType::Int64),
            Refused(&["column `boolean_value` is Int64", "bool"]),
        ),
        (
            Cast("boolean_value", DataType::Utf8),
            Refused(&["column `boolean_value` is Utf8", "bool"]),
        ),
        (
            Cast("boolean_value", DataType::Float64),
            Refused(&["column `boolean_value` is Float64", "bool"]),
        ),
        (Extra("integer_value", null_ints), Same),
        (Extra("note", units), Same),
        (
            Extra("integer_value", ints),
            Refused(&["`integer_value` holds values", "one binary task"]),
        ),
        (
            Extra("float_value", floats),
            Refused(&["`float_value` holds values"]),
        ),
        (
            Extra("categorical_value", categories),
            Refused(&["`categorical_value` holds values"]),
        ),
        (Reverse, Same),
        (
            Repeat("subject_id", false),
            Refused(&["column `subject_id` appears twice, as columns 1 and 4"]),
        ),
        (
            Repeat("prediction_time", true),
            Refused(&["column `prediction_time` appears twice"]),
        ),
        (
            Repeat("boolean_value", true),
            Refused(&["column `boolean_value` appears twice"]),
        ),
        (
            Null("subject_id"),
            Refused(&["column `subject_id` is empty at row"]),
        ),
        (
            Null("prediction_time"),
            Refused(&["column `prediction_time` is empty at row"]),
        ),
        (Null("boolean_value"), Other(None)),
        (
            RowTwice,
            Refused(&[
                "has two labels at prediction time",
                "(this row and ",
                "row group 0 row",
            ]),
        ),
        (
            NoRows,
            RefusedFolder(&["no label in", "has a boolean_value"]),
        ),
    ]
}

#[test]
fn schema_changes_meds_does_not_allow_are_named_errors_and_allowed_ones_read_the_same() {
    let base = Base::new();
    let dir = base.dir();
    base.write_all(0);
    let clean = samples(&prepare(dir, None, "clean").unwrap());
    let mut rng = Rng::new(380);
    let mut failures = Vec::new();
    let targets = [
        (SHARDS[0], 0, shard_changes()),
        (SHARDS[1], 1, shard_changes()),
        (LABELS, 2, label_changes()),
    ];
    for (file, k, changes) in targets {
        for (n, (change, want)) in changes.iter().enumerate() {
            let cols = change.apply(&mut rng, columns(&base.batches[k]));
            let schema: Vec<String> = cols
                .iter()
                .map(|(f, _)| format!("{} {}", f.name(), f.data_type()))
                .collect();
            let case = format!(
                "{file} change {n} (columns {schema:?}, {} rows)",
                cols.first().map_or(0, |c| c.1.len())
            );
            std::fs::write(dir.join(file), parquet_bytes(&batch(cols), 0)).unwrap();
            let got = prepare(dir, None, &case);
            if let Err(why) = judge(want, got, file, &clean) {
                failures.push(format!("{case}: {why}"));
            }
            assert_only(dir, &[], &case);
        }
        base.write_all(0);
    }
    assert!(
        failures.is_empty(),
        "{} schema change(s) not handled as MEDS asks:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Whether a changed file's prepare is what `want` asks; why not if it is not.
fn judge(
    want: &Want,
    got: anyhow::Result<PreparedData>,
    file: &str,
    clean: &str,
) -> Result<(), String> {
    match (want, got) {
        (Want::Refused(says), Err(e)) => {
            let msg = format!("{e:#}");
            match says.iter().find(|s| !msg.contains(**s)) {
                _ if !msg.contains(file) => Err(format!("the error does not name {file}: {msg}")),
                Some(s) => Err(format!("the error does not say {s:?}: {msg}")),
                None => Ok(()),
            }
        }
        (Want::RefusedFolder(says), Err(e)) => {
            let folder = Path::new(file).parent().unwrap().display().to_string();
            let msg = format!("{e:#}");
            match says.iter().find(|s| !msg.contains(**s)) {
                _ if !msg.contains(&folder) => {
                    Err(format!("the error does not name {folder}: {msg}"))
                }
                Some(s) => Err(format!("the error does not say {s:?}: {msg}")),
                None => Ok(()),
            }
        }
        (Want::Refused(_) | Want::RefusedFolder(_), Ok(d)) => Err(format!(
            "read without an error ({})",
            if samples(&d) == clean {
                "the same samples"
            } else {
                "other samples"
            }
        )),
        (Want::Same, Ok(d)) if samples(&d) == clean => Ok(()),
        (Want::Same, Ok(_)) => Err("other samples than the clean files give".into()),
        (Want::Other(channel), Ok(d)) => {
            assert_finite(&d, file);
            if samples(&d) == clean {
                return Err("the change was not read".into());
            }
            match channel {
                Some(c) if !d.channels.iter().any(|x| x == c) => {
                    Err(format!("no channel {c}: {:?}", d.channels))
                }
                _ => Ok(()),
            }
        }
        (_, Err(e)) => Err(format!("refused: {e:#}")),
    }
}
