//! Per-time labels from a user's own data (issue 36): a dataset card with `online: true`.
//! The long format's outcomes become `id,time,label` rows, several per id; a MEDS task's
//! label rows become one sequence per subject (an "episode"). Both are trained as
//! `data.problem: card_online`, scored at every label time, and written back row by row
//! (CSV, and for MEDS the meds-evaluation parquet). Bad label rows are named errors.

use crate::common::{failed, ok};
use crate::meds::{cohort, labels_batch, write_batch, write_dataset, HOUR};
use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, TimestampMicrosecondArray};
use odegrud::data::dataset_card::LoadedCard;
use odegrud::data::long_format::{load_or_prepare_card, prepare_card};
use odegrud::data::{PrepSettings, PreparedData};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn odegrud(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).args(args).output().unwrap()
}


/// `n` stays of 24 hours: HR every hour (at minute 15), climbing before the stay's onset
/// (a third of the stays have one, at hour 8..16); label rows at hours
/// 2..=23 before the onset (not before the first event), 1 where the onset is at most 6
/// hours ahead.
/// Returns the card and the label rows written (id, hour, label).
fn write_long(dir: &Path, n: u32, card_extra: &str) -> (PathBuf, Vec<(u32, u32, u8)>) {
    let mut rng = odegrud::util::rng::Rng::derive(11, "per-time-labels");
    let (mut obs, mut out) = (String::from("id,time,variable,value\n"), String::from("id,time,event\n"));
    let mut rows = Vec::new();
    for id in 1..=n {
        let onset = (id % 3 == 0).then(|| 8 + id % 9);
        for h in 0..24 {
            // HR climbs over the 8 hours before the onset: what a model can see coming.
            let ramp = onset.map_or(0.0, |o| ((h as f64 - (o as f64 - 8.0)) / 8.0).clamp(0.0, 1.0));
            let hr = 80.0 + 6.0 * rng.normal() + 30.0 * ramp;
            writeln!(obs, "{id},{}.25,HR,{hr:.1}", h).unwrap();
        }
        // Rows stop at the onset (as aki_online's do): after it the task is moot.
        for h in (2..=23).take_while(|&h| onset.is_none_or(|o| h < o)) {
            let y = onset.is_some_and(|o| o > h && o <= h + 6) as u8;
            writeln!(out, "{id},{h},{y}").unwrap();
            rows.push((id, h, y));
        }
    }
    std::fs::write(dir.join("obs.csv"), obs).unwrap();
    std::fs::write(dir.join("labels.csv"), out).unwrap();
    let card = dir.join("online.card.yaml");
    std::fs::write(
        &card,
        format!("files:\n  observations: obs.csv\n  outcomes: labels.csv\ntime_unit: hours\nwindow_hours: 24\nlabels: [event]\nonline: true\n{card_extra}"),
    )
    .unwrap();
    (card, rows)
}

fn prepare(card: &Path) -> anyhow::Result<PreparedData> {
    prepare_card(&LoadedCard::load(card)?, &PrepSettings::default())
}

fn config(dir: &Path, card: &Path, problem: &str, kind: &str) -> PathBuf {
    let cfg = dir.join(format!("{problem}-{kind}.yaml"));
    let yaml = format!(
        "data:\n  card: {}\n  problem: {problem}\n  cache: {}\nmodel:\n  kind: {kind}\n  hidden: 8\noptimizer:\n  lr: 0.01\n\
         training:\n  epochs: 3\n  batch_size: 16\n  patience: 3\n  seed: 1\noutput:\n  dir: {}\n  run_name: r-{kind}\n",
        card.display(),
        dir.join("cache.h5").display(),
        dir.display()
    );
    std::fs::write(&cfg, yaml).unwrap();
    cfg
}

#[test]
fn long_format_label_rows_prepare_round_trip_and_train_at_every_time() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, rows) = write_long(tmp.path(), 90, "");
    let d = prepare(&card).unwrap();
    let online = d.online.as_ref().expect("a card with online: true has label rows");
    assert_eq!(d.len(), 90);
    assert_eq!(online.rows.iter().map(Vec::len).sum::<usize>(), rows.len());
    for (seq, stay_rows) in d.sequences.iter().zip(&online.rows) {
        let want: Vec<(f32, f32)> = rows.iter().filter(|r| r.0 == seq.record_id).map(|r| (r.1 as f32, r.2 as f32)).collect();
        let got: Vec<(f32, f32)> = stay_rows.iter().map(|r| (r.time, r.labels[0])).collect();
        assert_eq!(got, want, "record {}", seq.record_id);
    }
    // A stay's label (the folds' stratum) is whether any of its rows is positive.
    for (i, seq) in d.sequences.iter().enumerate() {
        let any = rows.iter().any(|r| r.0 == seq.record_id && r.2 == 1);
        assert_eq!(d.labels[i][0], any as u8 as f32);
    }
    let report = d.report.label_rows.as_ref().expect("the report counts label rows");
    assert_eq!((report.rows, report.positive_rows[0]), (rows.len(), rows.iter().filter(|r| r.2 == 1).count()));
    // The HDF5 cache keeps the label rows.
    let cache = tmp.path().join("prep.h5");
    let loaded = LoadedCard::load(&card).unwrap();
    let first = load_or_prepare_card(&loaded, &cache, &PrepSettings::default()).unwrap();
    let again = load_or_prepare_card(&loaded, &cache, &PrepSettings::default()).unwrap();
    assert_eq!(first, d);
    assert_eq!(again, d, "read back from the cache");

    // `card_online` trains GRU-D and scores every label row of the test stays.
    let cfg = config(tmp.path(), &card, "card_online", "grud");
    ok(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    let run = tmp.path().join("r-grud");
    let csv = std::fs::read_to_string(run.join("predictions.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("record_id,fold,time,label_event,prob_event"));
    let predicted: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    let stays: std::collections::BTreeSet<u32> = predicted.iter().map(|r| r[0].parse().unwrap()).collect();
    assert!(!stays.is_empty());
    assert_eq!(predicted.len(), rows.iter().filter(|r| stays.contains(&r.0)).count(), "one row per label row of each test stay");
    for r in &predicted {
        let (id, time, label): (u32, f32, f32) = (r[0].parse().unwrap(), r[2].parse().unwrap(), r[3].parse().unwrap());
        assert!(rows.contains(&(id, time as u32, label as u8)), "{r:?} is a label row of the outcomes file");
    }
    // `evaluate` of the run scores the same rows, the same probabilities.
    let e: serde_json::Value = serde_json::from_str(&ok(&odegrud(&[
        "evaluate", "--run", run.to_str().unwrap(), "--json", "--bootstrap", "20",
        "--predictions", tmp.path().join("again.csv").to_str().unwrap(),
    ])))
    .unwrap();
    assert_eq!(e["n"].as_u64(), Some(predicted.len() as u64));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let (a, b) = (e["tasks"]["event"]["auroc"].as_f64().unwrap(), summary["test"]["tasks"]["event"]["auroc"].as_f64().unwrap());
    assert!((a - b).abs() < 1e-9, "evaluate {a} vs the run's {b}");
    assert!(a > 0.6, "HR climbs before the onset: AUROC {a}");
    assert!(summary["online"]["auroc_by_hour"].as_array().is_some_and(|h| h.len() == 22), "{}", summary["online"]);
    let again = std::fs::read_to_string(tmp.path().join("again.csv")).unwrap();
    assert_eq!(again.lines().count(), csv.lines().count());

    // The exported model predicts at the label times of a table `id,time`: for the test
    // stays, the run's own predictions.
    let model = tmp.path().join("m.safetensors");
    ok(&odegrud(&["export", "--run", run.to_str().unwrap(), "--out", model.to_str().unwrap()]));
    let (obs, labels) = (tmp.path().join("obs.csv"), tmp.path().join("labels.csv"));
    // Without label times: one row per record, the risk after all it has seen.
    let now = ok(&odegrud(&["predict", "--model", model.to_str().unwrap(), "--record", obs.to_str().unwrap()]));
    assert_eq!(now.lines().count(), 1 + 90, "a header and one row per record");
    let printed = ok(&odegrud(&[
        "predict", "--model", model.to_str().unwrap(), "--record", obs.to_str().unwrap(), "--label-times", labels.to_str().unwrap(), "--json",
    ]));
    let all: Vec<serde_json::Value> = printed.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(all.len(), rows.len(), "one prediction per row of the label-times table");
    for r in &predicted {
        let (id, time, prob): (u64, f64, f64) = (r[0].parse().unwrap(), r[2].parse().unwrap(), r[4].parse().unwrap());
        let p = all.iter().find(|p| p["record_id"] == id && p["time"].as_f64() == Some(time)).expect("the row is predicted");
        let got = p["probabilities"]["event"].as_f64().unwrap();
        assert!((got - prob).abs() < 1e-6, "record {id} at {time} h: predict {got} vs the run's {prob}");
    }

    // The report draws the run's AUROC by label time and a few stays' risk.
    let html = tmp.path().join("report.html");
    ok(&odegrud(&["report", "--bootstrap", "20", "--runs", run.to_str().unwrap(), "--out", html.to_str().unwrap()]));
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("data-picture=\"card_online-auroc-by-hour\""), "no AUROC-by-hour picture for card_online");

    // `evaluate --records --outcomes` scores a new cohort in the card's format at every label time.
    let other = tmp.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    let (_, other_rows) = write_long(&other, 30, "");
    let shifted = |name: &str| {
        // New ids (2001, ...): records the run never saw.
        let text = std::fs::read_to_string(other.join(name)).unwrap();
        let mut lines = text.lines();
        let mut out = format!("{}\n", lines.next().unwrap());
        for l in lines {
            let (id, rest) = l.split_once(',').unwrap();
            out.push_str(&format!("{},{rest}\n", 2000 + id.parse::<u32>().unwrap()));
        }
        std::fs::write(other.join(name), out).unwrap();
    };
    shifted("obs.csv");
    shifted("labels.csv");
    let e: serde_json::Value = serde_json::from_str(&ok(&odegrud(&[
        "evaluate", "--run", run.to_str().unwrap(), "--json", "--bootstrap", "20",
        "--records", other.join("obs.csv").to_str().unwrap(), "--outcomes", other.join("labels.csv").to_str().unwrap(),
    ])))
    .unwrap();
    assert_eq!(e["n"].as_u64(), Some(other_rows.len() as u64), "every label row of the new cohort");
}

#[test]
fn the_problem_and_the_card_must_agree() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = write_long(tmp.path(), 30, "");
    let cfg = config(tmp.path(), &card, "card", "grud");
    let e = failed(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    assert!(e.contains("sets `online: true`") && e.contains("card_online"), "{e}");
    // A card without `online: true` has no label rows for card_online.
    let plain = tmp.path().join("plain.card.yaml");
    std::fs::write(&plain, std::fs::read_to_string(&card).unwrap().replace("online: true\n", "").replace("labels.csv", "stay.csv")).unwrap();
    let stay: String = std::iter::once("id,event\n".to_string()).chain((1..=30).map(|i| format!("{i},{}\n", (i % 3 == 0) as u8))).collect();
    std::fs::write(tmp.path().join("stay.csv"), stay).unwrap();
    let cfg = config(tmp.path(), &plain, "card_online", "grud");
    let e = failed(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    assert!(e.contains("card_online needs per-time labels") && e.contains("online: true"), "{e}");
    // A model that cannot predict online is refused before any data is read.
    let cfg = config(tmp.path(), &card, "card_online", "latent_ode");
    let e = failed(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    assert!(e.contains("data.problem = card_online") && e.contains("cannot predict online"), "{e}");
}

/// Replaces the first line of the label file that starts with `prefix` by `line` (or adds
/// `line` when `prefix` is empty), and returns the error of preparing.
fn label_file_error(prefix: &str, line: &str, card_extra: &str) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = write_long(tmp.path(), 12, card_extra);
    let path = tmp.path().join("labels.csv");
    let mut text = std::fs::read_to_string(&path).unwrap();
    if prefix.is_empty() {
        text.push_str(line);
        text.push('\n');
    } else {
        let at = text.find(&format!("\n{prefix}")).expect("a line to replace") + 1;
        let end = at + text[at..].find('\n').unwrap();
        text.replace_range(at..end, line);
    }
    std::fs::write(&path, &text).unwrap();
    format!("{:#}", prepare(&card).unwrap_err())
}

/// The 12-stay label file's text.
fn label_text() -> String {
    let tmp = tempfile::tempdir().unwrap();
    write_long(tmp.path(), 12, "");
    std::fs::read_to_string(tmp.path().join("labels.csv")).unwrap()
}

/// The line number (from 1) of the first line of the 12-stay label file that starts with `prefix`.
fn line_of(prefix: &str) -> usize {
    label_text().lines().position(|l| l.starts_with(prefix)).expect("a line") + 1
}

/// How many lines the 12-stay label file has.
fn label_lines() -> usize {
    label_text().lines().count()
}

#[test]
fn bad_label_rows_are_named_errors() {
    // Record 5's first event is at 0.25 h: a label at 0.1 h would read nothing.
    let appended = line_of("") + label_lines();
    let e = label_file_error("", "5,0.1,0", "");
    assert!(e.contains(&format!("labels.csv line {appended}")) && e.contains("before the record's first event (at 0.25 h)"), "{e}");
    // Two rows of one id at one time.
    let e = label_file_error("", "3,7,1", "");
    let first = line_of("3,7,");
    assert!(e.contains(&format!("labels.csv line {appended}")) && e.contains(&format!("id 3 already has a label row at time \"7\" (line {first})")), "{e}");
    // A label that is not boolean, named by line and column.
    let e = label_file_error("4,10,", "4,10,2", "");
    assert!(e.contains("column \"event\"") && e.contains("label \"2\" must be 0, 1 or empty"), "{e}");
    // A time outside the window, and one that is not a number.
    let e = label_file_error("", "6,30,0", "");
    assert!(e.contains("column \"time\"") && e.contains("outside the observation window [0, 24 h]"), "{e}");
    let e = label_file_error("7,3,", "7,soon,0", "");
    assert!(e.contains("column \"time\"") && e.contains("non-numeric time"), "{e}");
    // Without a time column, the fix is named.
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = write_long(tmp.path(), 6, "");
    let path = tmp.path().join("labels.csv");
    let text = std::fs::read_to_string(&path).unwrap().replace("id,time,event", "id,when,event");
    std::fs::write(&path, text).unwrap();
    let e = format!("{:#}", prepare(&card).unwrap_err());
    assert!(e.contains("online: true") && e.contains("\"time\""), "{e}");
}

#[test]
fn lenient_skips_a_bad_label_row_and_keeps_the_rest() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, rows) = write_long(tmp.path(), 12, "");
    let path = tmp.path().join("labels.csv");
    let mut text = std::fs::read_to_string(&path).unwrap();
    text.push_str("5,0.1,0\n4,11,7\n");
    std::fs::write(&path, text).unwrap();
    let settings = PrepSettings { lenient: true, ..PrepSettings::default() };
    let d = prepare_card(&LoadedCard::load(&card).unwrap(), &settings).unwrap();
    let online = d.online.unwrap();
    assert_eq!(online.rows.iter().map(Vec::len).sum::<usize>(), rows.len(), "the two bad rows skipped, every good one kept");
    assert_eq!(d.report.outcome_lines_skipped, 1, "the non-boolean label is a skipped line");
}

#[test]
fn meds_label_rows_become_one_sequence_per_subject_and_predictions_go_back_per_row() {
    let tmp = tempfile::tempdir().unwrap();
    let (events, stay_labels) = cohort(90);
    // Label rows every 4 hours from 24 h to 48 h after admission (admission = 24 h before
    // the cohort's first label), 1 for the positive subjects from 36 h on.
    let mut labels = Vec::new();
    for pair in stay_labels.chunks(2) {
        let (subject, first, positive) = (pair[0].0, pair[0].1, pair[0].2.unwrap());
        for k in 0..=6 {
            labels.push((subject, first + 4 * k * HOUR, Some(positive && k >= 3)));
        }
    }
    // A second episode for the first subject: a label row 30 h (more than the 24 h window)
    // after its last.
    let (s0, last0) = (labels[6].0, labels[6].1);
    labels.insert(7, (s0, last0 + 30 * HOUR, Some(false)));
    let dir = tmp.path().join("meds");
    let card = write_dataset(&dir, &events, &labels, 3, "online: true\n");
    let d = prepare(&card).unwrap();
    let online = d.online.as_ref().unwrap();
    assert_eq!(d.len(), 91, "one sequence per subject, and a second for the subject with a long gap");
    assert_eq!(online.rows.iter().map(Vec::len).sum::<usize>(), labels.len());
    let times: Vec<f32> = online.rows[0].iter().map(|r| r.time).collect();
    assert_eq!(times, vec![24.0, 28.0, 32.0, 36.0, 40.0, 44.0, 48.0], "hours since 24 h before the first label");
    assert_eq!(online.rows[1].iter().map(|r| r.time).collect::<Vec<_>>(), vec![24.0], "the second episode starts afresh");
    // The sequence ends at its last label time: the cohort's events run to 72 h.
    let last_step = d.sequences[0].times.last().copied().unwrap();
    assert!(last_step <= 48.0, "events after the last label time are not read: last step at {last_step} h");
    // Folds keep a subject's episodes together.
    for f in &d.folds {
        let ids = |idx: &[usize]| idx.iter().map(|&i| d.sequences[i].record_id).collect::<Vec<_>>();
        let test = ids(&f.test);
        assert_eq!(test.contains(&0), test.contains(&1), "episodes 0 and 1 are one subject's");
    }

    // Train, evaluate, and write the meds-evaluation parquet: one row per test label row.
    let cfg = config(tmp.path(), &card, "card_online", "grud");
    ok(&odegrud(&["train", "--config", cfg.to_str().unwrap()]));
    let run = tmp.path().join("r-grud");
    let parquet = tmp.path().join("p.parquet");
    let e: serde_json::Value = serde_json::from_str(&ok(&odegrud(&[
        "evaluate", "--run", run.to_str().unwrap(), "--json", "--bootstrap", "20", "--predictions", parquet.to_str().unwrap(),
    ])))
    .unwrap();
    let file = std::fs::File::open(&parquet).unwrap();
    let batches: Vec<_> =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap().map(|b| b.unwrap()).collect();
    let b = &batches[0];
    let subjects = b.column(0).as_any().downcast_ref::<Int64Array>().unwrap();
    let times = b.column(1).as_any().downcast_ref::<TimestampMicrosecondArray>().unwrap();
    let truth = b.column(2).as_any().downcast_ref::<BooleanArray>().unwrap();
    let probs = b.column(4).as_any().downcast_ref::<Float64Array>().unwrap();
    assert_eq!(b.num_rows() as u64, e["n"].as_u64().unwrap());
    let mut seen = std::collections::HashSet::new();
    for i in 0..b.num_rows() {
        let key = (subjects.value(i), times.value(i));
        let l = labels.iter().find(|l| (l.0, l.1) == key).expect("each row is a label row of the task");
        assert_eq!(Some(truth.value(i)), l.2, "row {i}: boolean_value is the label row's");
        assert!(seen.insert(key), "row {i} written twice");
        assert!((0.0..=1.0).contains(&probs.value(i)));
    }
    // The rows are whole subjects: the test subjects' label rows, all of them.
    let test_subjects: std::collections::HashSet<i64> = (0..b.num_rows()).map(|i| subjects.value(i)).collect();
    assert_eq!(b.num_rows(), labels.iter().filter(|l| test_subjects.contains(&l.0)).count());
    // `predict` of the exported model on the same dataset and labels: every label row once,
    // each episode from one pass, and on the test rows the run's own probabilities.
    let model = tmp.path().join("m.safetensors");
    ok(&odegrud(&["export", "--run", run.to_str().unwrap(), "--out", model.to_str().unwrap()]));
    write_batch(&dir.join("task2/0.parquet"), &labels_batch(&labels));
    let out = tmp.path().join("all.parquet");
    let printed = ok(&odegrud(&[
        "predict", "--model", model.to_str().unwrap(), "--record", dir.to_str().unwrap(), "--labels", dir.join("task2").to_str().unwrap(),
        "--out", out.to_str().unwrap(), "--json",
    ]));
    assert_eq!(printed.lines().count(), labels.len(), "one prediction per label row");
    let file = std::fs::File::open(&out).unwrap();
    let all: Vec<_> = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap().map(|b| b.unwrap()).collect();
    let a = &all[0];
    let (a_subjects, a_times) = (a.column(0).as_any().downcast_ref::<Int64Array>().unwrap(), a.column(1).as_any().downcast_ref::<TimestampMicrosecondArray>().unwrap());
    let a_probs = a.column(4).as_any().downcast_ref::<Float64Array>().unwrap();
    assert_eq!(a.num_rows(), labels.len());
    let predicted: std::collections::HashMap<(i64, i64), f64> = (0..a.num_rows()).map(|i| ((a_subjects.value(i), a_times.value(i)), a_probs.value(i))).collect();
    assert_eq!(predicted.len(), labels.len(), "no label row predicted twice");
    for i in 0..b.num_rows() {
        let key = (subjects.value(i), times.value(i));
        let got = predicted[&key];
        assert!((got - probs.value(i)).abs() < 1e-6, "{key:?}: predict {got} vs evaluate {}", probs.value(i));
    }
}
