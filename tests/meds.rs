//! MEDS datasets through a `meds:` dataset card: windows end at each prediction time (no
//! leak), folds never split a subject, counts / statics / age channels, named errors for
//! data that breaks MEDS's layout, every command end to end with MEDS predictions, and
//! set-a written as MEDS preparing to the native reader's tensors bit for bit.

use crate::common;

use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray, TimestampMicrosecondArray};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use odegrud::data::dataset_card::LoadedCard;
use odegrud::data::long_format::prepare_card;
use odegrud::data::{DataPaths, PrepSettings, PreparedData};
use parquet::arrow::ArrowWriter;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

pub(crate) const HOUR: i64 = 3_600_000_000;
/// 2020-01-01 00:00 UTC in microseconds.
pub(crate) const T0: i64 = 1_577_836_800_000_000;

/// One event: subject, time (None = static), code, numeric value.
pub(crate) type Event = (i64, Option<i64>, String, Option<f32>);

pub(crate) fn write_batch(path: &Path, batch: &RecordBatch) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(path).unwrap(), batch.schema(), None).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
}

pub(crate) fn events_batch(events: &[Event]) -> RecordBatch {
    let schema = Schema::new(vec![
        Field::new("subject_id", DataType::Int64, false),
        Field::new("time", DataType::Timestamp(TimeUnit::Microsecond, None), true),
        Field::new("code", DataType::Utf8, false),
        Field::new("numeric_value", DataType::Float32, true),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(events.iter().map(|e| e.0))),
        Arc::new(events.iter().map(|e| e.1).collect::<TimestampMicrosecondArray>()),
        Arc::new(StringArray::from_iter_values(events.iter().map(|e| e.2.as_str()))),
        Arc::new(events.iter().map(|e| e.3).collect::<Float32Array>()),
    ];
    RecordBatch::try_new(Arc::new(schema), cols).unwrap()
}

pub(crate) fn labels_batch(labels: &[(i64, i64, Option<bool>)]) -> RecordBatch {
    let schema = Schema::new(vec![
        Field::new("subject_id", DataType::Int64, false),
        Field::new("prediction_time", DataType::Timestamp(TimeUnit::Microsecond, None), false),
        Field::new("boolean_value", DataType::Boolean, true),
    ]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(labels.iter().map(|l| l.0))),
        Arc::new(TimestampMicrosecondArray::from_iter_values(labels.iter().map(|l| l.1))),
        Arc::new(labels.iter().map(|l| l.2).collect::<BooleanArray>()),
    ];
    RecordBatch::try_new(Arc::new(schema), cols).unwrap()
}

/// A MEDS root at `dir` with the events cut into `shards` shards by subject (each sorted),
/// a label folder `dir/task`, and a card `dir/meds.card.yaml` (extra YAML appended).
pub(crate) fn write_dataset(dir: &Path, events: &[Event], labels: &[(i64, i64, Option<bool>)], shards: usize, card_extra: &str) -> PathBuf {
    let mut subjects: Vec<i64> = events.iter().map(|e| e.0).collect();
    subjects.dedup();
    let per = subjects.len().div_ceil(shards);
    for (k, chunk) in subjects.chunks(per.max(1)).enumerate() {
        let part: Vec<Event> = events.iter().filter(|e| chunk.contains(&e.0)).cloned().collect();
        write_batch(&dir.join(format!("data/train/{k}.parquet")), &events_batch(&part));
    }
    write_batch(&dir.join("task/labels.parquet"), &labels_batch(labels));
    let card = dir.join("meds.card.yaml");
    std::fs::write(
        &card,
        format!("name: meds_test\nmeds:\n  dataset: .\n  labels: task\nwindow_hours: 24\nresolution_minutes: 60\nlabels: [outcome]\n{card_extra}"),
    )
    .unwrap();
    card
}

/// A small cohort: `n` subjects, two prediction times each (at 24 h and 48 h after
/// admission); HR hourly, LAB measured more often for positives, PROC without values,
/// a static sex code, a static height value and a birth date. Events run to 72 h (past
/// every prediction time), so a reader that leaks would see them.
pub(crate) fn cohort(n: i64) -> (Vec<Event>, Vec<(i64, i64, Option<bool>)>) {
    let mut rng = odegrud::util::rng::Rng::derive(7, "meds-cohort");
    let (mut events, mut labels) = (Vec::new(), Vec::new());
    for s in 0..n {
        let subject = 1000 + s * 3;
        let positive = rng.uniform() < 0.3;
        events.push((subject, None, if rng.uniform() < 0.5 { "SEX//F" } else { "SEX//M" }.to_string(), None));
        events.push((subject, None, "HEIGHT".to_string(), Some(150.0 + 40.0 * rng.uniform() as f32)));
        let admit = T0 + s * 7 * HOUR;
        events.push((subject, Some(admit - (20 + s % 60) * 8766 * HOUR), "MEDS_BIRTH".to_string(), None));
        for h in 0..72 {
            let t = admit + h * HOUR + (rng.uniform() * 30.0 * 60e6) as i64;
            let hr = 80.0 + 10.0 * rng.normal() as f32 + if positive { 15.0 } else { 0.0 };
            events.push((subject, Some(t), "HR".to_string(), Some(hr)));
            if rng.uniform() < if positive { 0.5 } else { 0.15 } {
                events.push((subject, Some(t + 60_000_000), "LAB".to_string(), Some(1.0 + rng.uniform() as f32)));
            }
            if h % 5 == 0 {
                events.push((subject, Some(t + 120_000_000), "PROC".to_string(), None));
            }
        }
        labels.push((subject, admit + 24 * HOUR, Some(positive)));
        labels.push((subject, admit + 48 * HOUR, Some(positive)));
    }
    (events, labels)
}

pub(crate) fn prepare(card: &Path) -> anyhow::Result<PreparedData> {
    prepare_card(&LoadedCard::load(card)?, &PrepSettings::default())
}

pub(crate) fn err(card: &Path) -> String {
    format!("{:#}", prepare(card).unwrap_err())
}

#[test]
fn samples_are_label_rows_and_channels_say_their_source() {
    let tmp = tempfile::tempdir().unwrap();
    let (events, labels) = cohort(40);
    let d = prepare(&write_dataset(tmp.path(), &events, &labels, 3, "")).unwrap();
    assert_eq!(d.len(), 80, "one sample per label row");
    assert_eq!(
        d.channels,
        ["HEIGHT (static)", "HR", "LAB", "PROC (count)", "SEX//F (static count)", "SEX//M (static count)", "age (MEDS_BIRTH)"]
    );
    assert_eq!(d.static_names, ["HEIGHT (static)", "SEX//F (static count)", "SEX//M (static count)", "age (MEDS_BIRTH)"]);
    // Sample 1 is subject 1000's 48 h label: its window is [24 h, 48 h]; step 0 holds
    // the statics, the age at 48 h, and the HR of hour 24.
    let s = &d.sequences[1];
    assert_eq!(s.record_id, 1);
    let hr_at = |h: i64| events.iter().find(|e| e.0 == 1000 && e.2 == "HR" && e.1.unwrap() / HOUR == (T0 / HOUR + h)).unwrap().3.unwrap();
    assert_eq!(s.value(0, 1), Some(hr_at(24)));
    let age = d.statics[1][3];
    assert!((age - (20.0 + 48.0 / 8766.0) as f32).abs() < 1e-4, "age {age}");
    // PROC every 5 hours (one event in its step), from hour 25 on: 25, 30, ..., 45.
    let proc_steps: Vec<f32> = (0..s.len()).filter(|&t| s.value(t, 3).is_some()).map(|t| s.times[t]).collect();
    assert_eq!(proc_steps, [1.0, 6.0, 11.0, 16.0, 21.0]);
    assert!((0..s.len()).filter_map(|t| s.value(t, 3)).all(|v| v == 1.0));
    // top_k_codes keeps the most frequent.
    let tmp2 = tempfile::tempdir().unwrap();
    let d2 = prepare(&write_dataset(tmp2.path(), &events, &labels, 1, "")).unwrap();
    assert_eq!(d2.sequences, d.sequences, "sharding does not change the samples");
    std::fs::write(tmp2.path().join("k.card.yaml"), std::fs::read_to_string(tmp2.path().join("meds.card.yaml")).unwrap().replace("labels: task", "labels: task\n  top_k_codes: 2")).unwrap();
    assert_eq!(prepare(&tmp2.path().join("k.card.yaml")).unwrap().channels, ["HR", "LAB"]);
}

#[test]
fn nothing_after_the_prediction_time_enters_a_sample() {
    let (events, labels) = cohort(30);
    let tmp = tempfile::tempdir().unwrap();
    let base = prepare(&write_dataset(tmp.path(), &events, &labels, 2, "")).unwrap();
    // Every HR value after each subject's first prediction time changed: the 24 h samples
    // (even ids) are unchanged, the 48 h ones (odd ids) change.
    let mut later = events.clone();
    for e in later.iter_mut().filter(|e| e.2 == "HR") {
        let first_pt = labels.iter().find(|l| l.0 == e.0).unwrap().1;
        if e.1.unwrap() > first_pt {
            e.3 = Some(1e4);
        }
    }
    let tmp2 = tempfile::tempdir().unwrap();
    let changed = prepare(&write_dataset(tmp2.path(), &later, &labels, 2, "")).unwrap();
    for (i, (a, b)) in base.sequences.iter().zip(&changed.sequences).enumerate() {
        if i % 2 == 0 {
            assert_eq!(a, b, "sample {i} (24 h) saw an event after its prediction time");
        } else {
            assert_ne!(a, b, "sample {i} (48 h) should see hours 24 to 48");
        }
    }
    // An event exactly at the prediction time is in; one microsecond later is not.
    let pt = labels[0].1;
    let mut edge = events.clone();
    edge.retain(|e| !(e.0 == 1000 && e.2 == "LAB"));
    let at = edge.iter().position(|e| e.0 == 1000 && e.1.is_some_and(|t| t > pt)).unwrap();
    edge.insert(at, (1000, Some(pt), "LAB".into(), Some(5.0)));
    edge.insert(at + 1, (1000, Some(pt + 1), "LAB".into(), Some(7.0)));
    let tmp3 = tempfile::tempdir().unwrap();
    let d = prepare(&write_dataset(tmp3.path(), &edge, &labels, 2, "")).unwrap();
    let s = &d.sequences[0];
    let lab: Vec<(f32, f32)> = (0..s.len()).filter_map(|t| s.value(t, 2).map(|v| (s.times[t], v))).collect();
    assert_eq!(lab, [(24.0, 5.0)], "only the event at the prediction time, at the window's end");
}

#[test]
fn folds_never_split_a_subject() {
    let (events, labels) = cohort(60);
    let tmp = tempfile::tempdir().unwrap();
    let d = prepare(&write_dataset(tmp.path(), &events, &labels, 2, "")).unwrap();
    let subject = |i: usize| labels[d.sequences[i].record_id as usize].0;
    for (k, f) in d.folds.iter().enumerate() {
        let side = |ids: &[usize]| ids.iter().map(|&i| subject(i)).collect::<std::collections::HashSet<_>>();
        let (tr, va, te) = (side(&f.train), side(&f.val), side(&f.test));
        assert!(tr.is_disjoint(&te) && tr.is_disjoint(&va) && va.is_disjoint(&te), "fold {k} splits a subject");
        assert_eq!(f.train.len() + f.val.len() + f.test.len(), d.len());
    }
}

#[test]
fn broken_meds_files_are_named_errors_and_skips_are_counted() {
    let (events, labels) = cohort(12);
    let tmp = tempfile::tempdir().unwrap();
    let card = write_dataset(tmp.path(), &events, &labels, 2, "");
    let shard = tmp.path().join("data/train/0.parquet");
    let first: Vec<Event> = events.iter().filter(|e| e.0 < 1000 + 6 * 3).cloned().collect();
    let rewrite = |batch: RecordBatch| write_batch(&shard, &batch);
    let full = events_batch(&first);
    // A missing column.
    rewrite(full.project(&[0, 1, 3]).unwrap());
    let e = err(&card);
    assert!(e.contains("0.parquet") && e.contains("no column `code`"), "{e}");
    // A time stored as string.
    let as_string: Vec<String> = first.iter().map(|e| format!("{:?}", e.1)).collect();
    let cols: Vec<ArrayRef> = vec![full.column(0).clone(), Arc::new(StringArray::from_iter_values(as_string)), full.column(2).clone(), full.column(3).clone()];
    let schema = Schema::new(vec![
        Field::new("subject_id", DataType::Int64, false),
        Field::new("time", DataType::Utf8, false),
        Field::new("code", DataType::Utf8, false),
        Field::new("numeric_value", DataType::Float32, true),
    ]);
    rewrite(RecordBatch::try_new(Arc::new(schema), cols).unwrap());
    let e = err(&card);
    assert!(e.contains("row group 0") && e.contains("column `time` is Utf8") && e.contains("timestamp[us]"), "{e}");
    // A float subject_id.
    let float_ids: ArrayRef = Arc::new(Float64Array::from_iter_values(first.iter().map(|e| e.0 as f64)));
    let schema = Schema::new(vec![
        Field::new("subject_id", DataType::Float64, false),
        Field::new("time", DataType::Timestamp(TimeUnit::Microsecond, None), true),
        Field::new("code", DataType::Utf8, false),
        Field::new("numeric_value", DataType::Float32, true),
    ]);
    rewrite(RecordBatch::try_new(Arc::new(schema), vec![float_ids, full.column(1).clone(), full.column(2).clone(), full.column(3).clone()]).unwrap());
    let e = err(&card);
    assert!(e.contains("column `subject_id` is Float64") && e.contains("int64"), "{e}");
    // Unsorted times.
    let mut unsorted = first.clone();
    let (a, b) = (10, 20);
    unsorted.swap(a, b);
    rewrite(events_batch(&unsorted));
    let e = err(&card);
    assert!(e.contains("not sorted by time") && e.contains("subject 1000"), "{e}");
    // A subject in two shards.
    let mut twice = first.clone();
    twice.extend(events.iter().filter(|e| e.0 == 1000 + 11 * 3).cloned());
    rewrite(events_batch(&twice));
    let e = err(&card);
    assert!(e.contains("subject 1033 is also in") && e.contains("1.parquet"), "{e}");
    rewrite(full.clone());
    assert_eq!(prepare(&card).unwrap().len(), 24);
    // Labels: a subject without events and a prediction time before every event are kept
    // apart (counted) and in (an empty window: statics only) respectively; two tasks refused.
    let mut more = labels.clone();
    more.push((5, T0, Some(true)));
    more.push((1000, T0 - 1000 * HOUR, Some(false)));
    write_batch(&tmp.path().join("task/labels.parquet"), &labels_batch(&more));
    let d = prepare(&card).unwrap();
    assert_eq!(d.len(), 25);
    assert_eq!(d.report.outcomes_without_record, 1);
    let early = d.sequences.iter().find(|s| s.record_id == 1).unwrap();
    assert_eq!(early.len(), 1, "a window before every timed event holds the statics only");
    let b = labels_batch(&labels);
    let schema = Schema::new([b.schema().fields().to_vec(), vec![Arc::new(Field::new("integer_value", DataType::Int64, true))]].concat());
    let ints: ArrayRef = Arc::new(Int64Array::from_iter_values(labels.iter().map(|_| 3)));
    let mut cols = b.columns().to_vec();
    cols.push(ints);
    write_batch(&tmp.path().join("task/labels.parquet"), &RecordBatch::try_new(Arc::new(schema), cols).unwrap());
    let e = err(&card);
    assert!(e.contains("labels.parquet row group 0") && e.contains("`integer_value`") && e.contains("one binary task"), "{e}");
    // A card naming both sources, or a MEDS card with two labels.
    std::fs::write(&card, "meds: {dataset: ., labels: task}\nfiles: {observations: a.csv, outcomes: b.csv}\ntime_unit: hours\nwindow_hours: 24\nlabels: [x]\n").unwrap();
    assert!(err(&card).contains("both files: and meds:"), "{}", err(&card));
    std::fs::write(&card, "meds: {dataset: ., labels: task}\nwindow_hours: 24\nlabels: [x, y]\n").unwrap();
    assert!(err(&card).contains("one task"), "{}", err(&card));
}

fn odegrud(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).args(args).output().unwrap()
}

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Binary AUROC by counting pairs (ties one half), independently of odegrud's metrics.
fn auroc(labels: &[bool], probs: &[f64]) -> f64 {
    let (mut wins, mut pairs) = (0.0, 0.0);
    for (i, &yi) in labels.iter().enumerate() {
        for (j, &yj) in labels.iter().enumerate() {
            if yi && !yj {
                pairs += 1.0;
                wins += if probs[i] > probs[j] { 1.0 } else if probs[i] == probs[j] { 0.5 } else { 0.0 };
            }
        }
    }
    wins / pairs
}

#[test]
fn train_evaluate_and_meds_predictions_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let (events, labels) = cohort(80);
    let card = write_dataset(&tmp.path().join("meds"), &events, &labels, 4, "").display().to_string();
    let t = |p: &str| tmp.path().join(p).display().to_string();
    let report: serde_json::Value = serde_json::from_str(&ok(&odegrud(&["prepare", "--card", &card, "--out", &t("p.h5"), "--json"]))).unwrap();
    assert_eq!(report["records"], 160);
    let cfg = tmp.path().join("grud.yaml");
    std::fs::write(&cfg, common::tiny_grud_config_text(tmp.path(), 3, 3).replace("  set: x\n  problem: mortality\n", &format!("  card: {card}\n  problem: card\n  cache: {}\n", t("c.h5")))).unwrap();
    ok(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    let run = t("r");
    let e: serde_json::Value =
        serde_json::from_str(&ok(&odegrud(&["evaluate", "--run", &run, "--json", "--bootstrap", "20", "--predictions", &t("p.parquet")]))).unwrap();
    let file = std::fs::File::open(t("p.parquet")).unwrap();
    let batches: Vec<RecordBatch> =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap().map(|b| b.unwrap()).collect();
    let b = &batches[0];
    let schema = b.schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    assert_eq!(names, ["subject_id", "prediction_time", "boolean_value", "predicted_boolean_value", "predicted_boolean_probability"]);
    let col = |i: usize| b.column(i).clone();
    let subjects = col(0).as_any().downcast_ref::<Int64Array>().unwrap().clone();
    let times = col(1).as_any().downcast_ref::<TimestampMicrosecondArray>().unwrap().clone();
    let truth = col(2).as_any().downcast_ref::<BooleanArray>().unwrap().clone();
    let probs = col(4).as_any().downcast_ref::<Float64Array>().unwrap().clone();
    assert_eq!(b.num_rows() as u64, e["n"].as_u64().unwrap());
    for i in 0..b.num_rows() {
        let l = labels.iter().find(|l| l.0 == subjects.value(i) && l.1 == times.value(i)).expect("a label row");
        assert_eq!(Some(truth.value(i)), l.2, "row {i}: boolean_value is the label's");
    }
    let y: Vec<bool> = (0..b.num_rows()).map(|i| truth.value(i)).collect();
    let p: Vec<f64> = (0..b.num_rows()).map(|i| probs.value(i)).collect();
    let expected = e["tasks"]["outcome"]["auroc"].as_f64().unwrap();
    assert!((auroc(&y, &p) - expected).abs() < 1e-12, "{} vs {expected}", auroc(&y, &p));
    assert!(expected > 0.6, "HR and LAB carry the label: AUROC {expected}");
    // A CSV path still gets odegrud's CSV.
    ok(&odegrud(&["evaluate", "--run", &run, "--bootstrap", "20", "--predictions", &t("p.csv")]));
    assert!(std::fs::read_to_string(t("p.csv")).unwrap().starts_with("record_id,fold"));
    // predict on the exported model scores every label row, as evaluate scored the test ones.
    ok(&odegrud(&["export", "--run", &run, "--out", &t("m.safetensors")]));
    let o = odegrud(&["predict", "--model", &t("m.safetensors"), "--record", &t("meds")]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--labels"), "{}", String::from_utf8_lossy(&o.stderr));
    let labels_dir = t("meds/task");
    let printed = ok(&odegrud(&["predict", "--model", &t("m.safetensors"), "--record", &t("meds"), "--labels", &labels_dir, "--out", &t("all.parquet")]));
    assert_eq!(printed.lines().next(), Some("subject_id\tprediction_time\toutcome"));
    let all = read_predictions(&t("all.parquet"));
    assert_eq!(all.len(), labels.len(), "every label row of a subject with events is scored");
    assert_eq!(printed.lines().count(), labels.len() + 1);
    for r in &all {
        let l = labels.iter().find(|l| (l.0, l.1) == (r.0, r.1)).expect("a label row");
        assert_eq!(r.2, l.2, "predict writes the label row's boolean_value");
    }
    // One label row without a value: the column is left null (all or nothing).
    let mut partial = labels.clone();
    partial[0].2 = None;
    write_batch(&tmp.path().join("meds/task_partial/0.parquet"), &labels_batch(&partial));
    let o = odegrud(&["predict", "--model", &t("m.safetensors"), "--record", &t("meds"), "--labels", &t("meds/task_partial"), "--out", &t("partial.parquet")]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("boolean_value column is left null"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(read_predictions(&t("partial.parquet")).iter().all(|r| r.2.is_none()));
    for i in 0..b.num_rows() {
        let row = all.iter().find(|r| (r.0, r.1) == (subjects.value(i), times.value(i))).unwrap();
        // Within f32 rounding, not bit for bit: predict batches all 160 samples, evaluate
        // the test fold's, and other batch shapes round the f32 products differently
        // (as tests/train_e2e.rs's native predict-vs-evaluate check allows).
        assert!((row.3 - probs.value(i)).abs() < 1e-6, "sample {i}: predict {} vs evaluate {}", row.3, probs.value(i));
    }
    // --out replaces only its own kind of file.
    std::fs::write(t("notes.parquet"), "mine").unwrap();
    let o = odegrud(&["predict", "--model", &t("m.safetensors"), "--record", &t("meds"), "--labels", &labels_dir, "--out", &t("notes.parquet")]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not a MEDS predictions file written by odegrud"));
    assert_eq!(std::fs::read_to_string(t("notes.parquet")).unwrap(), "mine");
}

/// (subject, prediction time, boolean_value, probability) of each row of a predictions file.
fn read_predictions(path: &str) -> Vec<(i64, i64, Option<bool>, f64)> {
    let file = std::fs::File::open(path).unwrap();
    let mut out = Vec::new();
    for b in parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap() {
        let b = b.unwrap();
        let s = b.column(0).as_any().downcast_ref::<Int64Array>().unwrap();
        let t = b.column(1).as_any().downcast_ref::<TimestampMicrosecondArray>().unwrap();
        let y = b.column(2).as_any().downcast_ref::<BooleanArray>().unwrap();
        let p = b.column(4).as_any().downcast_ref::<Float64Array>().unwrap();
        for i in 0..b.num_rows() {
            out.push((s.value(i), t.value(i), (!y.is_null(i)).then(|| y.value(i)), p.value(i)));
        }
    }
    out
}

#[test]
fn set_a_written_as_meds_prepares_to_the_native_tensors() {
    let paths = DataPaths::resolve(Some(&common::seta::data_dir()), None, None, None, "a").unwrap();
    let native = PreparedData::prepare(&paths.records, &paths.outcomes, &PrepSettings::default()).unwrap();
    let set = odegrud::data::read_records(&paths.records, false).unwrap();
    let (outcomes, _) = odegrud::data::read_outcomes(&paths.outcomes, false).unwrap();
    let names = odegrud::data::channels::channel_names();
    let n_series = odegrud::data::channels::NUM_SERIES;
    let mut events: Vec<Event> = Vec::new();
    let mut labels = Vec::new();
    for (k, r) in set.records.iter().enumerate() {
        let subject = r.record_id as i64;
        let admit = T0 + k as i64 * 24 * HOUR;
        let mut obs = r.obs.clone();
        // Static (null-time) events first, then the timed ones in time order (a stable sort).
        obs.sort_by_key(|o| ((o.channel as usize) < n_series, o.minute));
        for o in &obs {
            let time = (o.channel as usize) < n_series;
            events.push((subject, time.then_some(admit + o.minute as i64 * 60_000_000), names[o.channel as usize].clone(), Some(o.value)));
        }
        if let Some(o) = outcomes.get(&r.record_id) {
            labels.push((subject, admit + 48 * HOUR, Some(o.in_hospital_death)));
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    let mut vars = String::from("variables:\n");
    for (c, name) in names.iter().enumerate() {
        vars += &format!("  - {{name: {name}{}}}\n", if c >= n_series { ", static: true" } else { "" });
    }
    let card = write_dataset(tmp.path(), &events, &labels, 8, &vars);
    std::fs::write(&card, std::fs::read_to_string(&card).unwrap().replace("window_hours: 24", "window_hours: 48")).unwrap();
    let meds = prepare(&card).unwrap();
    assert_eq!(meds.channels, native.channels);
    assert_eq!(meds.len(), native.len());
    for (i, (a, b)) in native.sequences.iter().zip(&meds.sequences).enumerate() {
        let mut b = b.clone();
        b.record_id = a.record_id;
        assert!(*a == b, "sample {i} (record {}) differs", a.record_id);
    }
    let deaths: Vec<Vec<f32>> = native.labels.iter().map(|l| vec![l[0]]).collect();
    assert_eq!(meds.labels, deaths);
    let bits = |v: &[Vec<f32>]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&meds.statics), bits(&native.statics));
    assert_eq!(meds.folds, native.folds, "one sample per subject: the plain stratified folds");
    assert_eq!(meds.normalizers, native.normalizers);
}

pub(crate) fn write_splits(dir: &Path, rows: &[(i64, &str)]) {
    let schema = Schema::new(vec![Field::new("subject_id", DataType::Int64, false), Field::new("split", DataType::Utf8, false)]);
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.0))),
        Arc::new(StringArray::from_iter_values(rows.iter().map(|r| r.1))),
    ];
    write_batch(&dir.join("metadata/subject_splits.parquet"), &RecordBatch::try_new(Arc::new(schema), cols).unwrap());
}

#[test]
fn subject_splits_give_the_one_fold_and_the_cache_keeps_it() {
    let (events, labels) = cohort(30);
    let tmp = tempfile::tempdir().unwrap();
    let card = write_dataset(tmp.path(), &events, &labels, 2, "");
    // 20 train, 4 tuning, 5 held out; the last subject is in no split (its samples left out).
    let subjects: Vec<i64> = (0..30).map(|s| 1000 + s * 3).collect();
    let split = |k: usize| if k < 20 { "train" } else if k < 24 { "tuning" } else { "held_out" };
    let rows: Vec<(i64, &str)> = subjects[..29].iter().enumerate().map(|(k, &s)| (s, split(k))).collect();
    write_splits(tmp.path(), &rows);
    let d = prepare(&card).unwrap();
    assert_eq!(d.len(), 58);
    assert_eq!(d.folds.len(), 1);
    assert_eq!(d.settings.n_folds, 1);
    let f = &d.folds[0];
    assert_eq!((f.train.len(), f.val.len(), f.test.len()), (40, 8, 10));
    let subject = |i: usize| labels[d.sequences[i].record_id as usize].0;
    assert!(f.test.iter().all(|&i| subject(i) >= subjects[24]), "held_out subjects are the test fold");
    assert!(f.val.iter().all(|&i| (subjects[20]..subjects[24]).contains(&subject(i))), "tuning is validation");
    // The cache built from it is used again (one fold stored, the settings it was built with).
    let cache = tmp.path().join("c.h5");
    let loaded = LoadedCard::load(&card).unwrap();
    let a = odegrud::data::long_format::load_or_prepare_card(&loaded, &cache, &PrepSettings::default()).unwrap();
    let modified = std::fs::metadata(&cache).unwrap().modified().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let b = odegrud::data::long_format::load_or_prepare_card(&loaded, &cache, &PrepSettings::default()).unwrap();
    assert_eq!(std::fs::metadata(&cache).unwrap().modified().unwrap(), modified, "the cache was rebuilt");
    // (The report is left out: its fractions come back from the cache's JSON within an ulp.)
    assert!(a.sequences == b.sequences && a.folds == b.folds && a.normalizers == b.normalizers && a.settings == b.settings);
    // meds.splits: folds ignores the file; a split name MEDS does not have is refused.
    std::fs::write(&card, std::fs::read_to_string(&card).unwrap().replace("labels: task", "labels: task\n  splits: folds")).unwrap();
    assert_eq!(prepare(&card).unwrap().folds.len(), 5);
    std::fs::write(&card, std::fs::read_to_string(&card).unwrap().replace("splits: folds", "splits: subject_splits")).unwrap();
    write_splits(tmp.path(), &[(1000, "train"), (1003, "test")]);
    let e = err(&card);
    assert!(e.contains("subject_splits.parquet row group 0 row 1") && e.contains("\"test\""), "{e}");
}

/// Every shipped model (the 12 configs of configs/synthetic, pointed at a MEDS card) trains
/// on MEDS samples, and `report` renders a MEDS run: after reading, MEDS is every other
/// dataset's pipeline.
#[test]
fn every_model_trains_on_a_meds_card_and_the_report_renders() {
    use odegrud::train::checkpoint::RunDir;
    use odegrud::train::config::ExperimentConfig;
    use odegrud::train::run::train;
    use odegrud::train::run_start::TrainOptions;
    use odegrud::util::stack::with_big_stack;
    let tmp = tempfile::tempdir().unwrap();
    let (events, labels) = cohort(60);
    let card = write_dataset(&tmp.path().join("meds"), &events, &labels, 3, "");
    let data = prepare(&card).unwrap();
    let (configs, names) = common::synthetic_configs();
    assert_eq!(names.len(), 13, "{names:?}");
    for name in &names {
        let ov = [
            format!("data.card={}", card.display()),
            format!("output.dir={}", tmp.path().join("runs").display()),
            "training.epochs=1".to_string(),
            "training.max_batches_per_epoch=2".to_string(),
        ];
        let cfg = ExperimentConfig::load(&configs.join(name), &ov).unwrap();
        let run = RunDir::new(tmp.path().join("runs").join(cfg.run_name()));
        let (c, d) = (cfg.clone(), data.clone());
        let summary = with_big_stack(move || train(&c, &d, &run, TrainOptions::default())).unwrap().unwrap();
        assert_eq!(summary.test.tasks.len(), 1, "{name}: the MEDS card's one task");
        let (task, metrics) = &summary.test.tasks[0];
        assert!(task == "outcome" && metrics.auroc.is_finite(), "{name}: test AUROC of {task}: {}", metrics.auroc);
    }
    let finished = std::fs::read_dir(tmp.path().join("runs")).unwrap().filter(|e| e.as_ref().unwrap().path().join("summary.json").is_file()).count();
    assert_eq!(finished, 13, "one finished run folder per model");
    let page = tmp.path().join("report.html");
    let runs = tmp.path().join("runs").display().to_string();
    ok(&odegrud(&["report", "--runs", &runs, "--out", &page.display().to_string(), "--bootstrap", "20"]));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("<svg") && html.contains("outcome"), "the report's pictures and the task");
}
