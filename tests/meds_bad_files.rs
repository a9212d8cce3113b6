//! MEDS folders and files a hostile or careless user hands over (issue 38): links in the
//! shard tree (a cycle is a named error at once, a second path to a shard reads it once),
//! empty shard and label files, a subject listed twice in the split file.

use crate::meds::{cohort, err, events_batch, prepare, write_batch, write_dataset, write_splits, Event};
use arrow_array::RecordBatch;
use arrow_schema::Schema;
use std::sync::Arc;
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// `prepare(card)`'s result, or a panic if it takes longer than `limit` (a hang).
fn prepare_within(card: &Path, limit: Duration) -> anyhow::Result<odegrud::data::PreparedData> {
    let (tx, rx) = mpsc::channel();
    let card = card.to_path_buf();
    std::thread::spawn(move || {
        let _ = tx.send(prepare(&card));
    });
    rx.recv_timeout(limit).unwrap_or_else(|_| panic!("prepare did not finish within {limit:?}: the walk hangs"))
}

/// A cohort of 12 subjects in MEDS's usual layout: shards in `data/train/` and `data/tuning/`.
fn two_split_folders(dir: &Path) -> (std::path::PathBuf, Vec<Event>) {
    let (events, labels) = cohort(12);
    let card = write_dataset(dir, &events, &labels, 3, "");
    std::fs::create_dir_all(dir.join("data/tuning")).unwrap();
    std::fs::rename(dir.join("data/train/2.parquet"), dir.join("data/tuning/2.parquet")).unwrap();
    (card, events)
}

#[test]
fn a_link_back_up_the_shard_tree_is_a_named_error_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = two_split_folders(tmp.path());
    assert_eq!(prepare(&card).unwrap().len(), 24);
    // One link up the tree: before the fix the shards were read twice ("also in").
    std::os::unix::fs::symlink("..", tmp.path().join("data/train/loop")).unwrap();
    let start = Instant::now();
    let e = format!("{:#}", prepare_within(&card, Duration::from_secs(20)).unwrap_err());
    assert!(e.contains("train/loop") && e.contains("a folder above it") && e.contains("remove the link"), "{e}");
    assert!(!e.contains("also in"), "{e}");
    // One in each split folder: before the fix the walk branched at every level, forever.
    std::os::unix::fs::symlink("..", tmp.path().join("data/tuning/loop")).unwrap();
    let e = format!("{:#}", prepare_within(&card, Duration::from_secs(20)).unwrap_err());
    assert!(e.contains("/loop links to") && e.contains("a folder above it"), "{e}");
    assert!(start.elapsed() < Duration::from_secs(5), "took {:?}", start.elapsed());
    // A link to a folder outside the dataset is followed.
    std::fs::remove_file(tmp.path().join("data/train/loop")).unwrap();
    std::fs::remove_file(tmp.path().join("data/tuning/loop")).unwrap();
    let outside = tempfile::tempdir().unwrap();
    std::fs::rename(tmp.path().join("data/tuning"), outside.path().join("tuning")).unwrap();
    std::os::unix::fs::symlink(outside.path().join("tuning"), tmp.path().join("data/tuning")).unwrap();
    assert_eq!(prepare(&card).unwrap().len(), 24);
}

#[test]
fn a_second_path_to_the_same_shards_reads_them_once() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = two_split_folders(tmp.path());
    let alone = prepare(&card).unwrap();
    // A link to a sibling shard folder, and a link to one shard file.
    std::os::unix::fs::symlink("train", tmp.path().join("data/also_train")).unwrap();
    std::os::unix::fs::symlink("2.parquet", tmp.path().join("data/tuning/2_again.parquet")).unwrap();
    let shards = odegrud::data::meds::shards(tmp.path()).unwrap();
    assert_eq!(shards.len(), 3, "each shard once: {shards:?}");
    let linked = prepare(&card).unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(linked.sequences, alone.sequences);
    assert_eq!(linked.report.record_files, alone.report.record_files);
}

/// A parquet file with no columns and no rows, as an ETL that wrote nothing leaves.
fn write_schemaless(path: &Path) {
    write_batch(path, &RecordBatch::new_empty(Arc::new(Schema::empty())));
}

#[test]
fn an_empty_shard_or_label_file_is_named_empty() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, events) = two_split_folders(tmp.path());
    let shard = tmp.path().join("data/tuning/2.parquet");
    std::fs::write(&shard, b"").unwrap();
    let e = err(&card);
    assert!(e.contains("tuning/2.parquet is empty (0 bytes)"), "{e}");
    write_schemaless(&shard);
    let e = err(&card);
    assert!(e.contains("tuning/2.parquet is empty (a parquet file without columns or rows)"), "{e}");
    // A shard with MEDS's columns and no rows is a valid shard without events.
    write_batch(&shard, &events_batch(&[]));
    assert!(prepare(&card).unwrap().len() < 24, "the subjects of the emptied shard have no events");
    write_batch(&shard, &events_batch(&events.iter().filter(|e| e.0 >= 1000 + 8 * 3).cloned().collect::<Vec<_>>()));
    assert_eq!(prepare(&card).unwrap().len(), 24);
    let labels = tmp.path().join("task/labels.parquet");
    std::fs::write(&labels, b"").unwrap();
    let e = err(&card);
    assert!(e.contains("labels.parquet is empty (0 bytes)"), "{e}");
    write_schemaless(&labels);
    let e = err(&card);
    assert!(e.contains("labels.parquet is empty"), "{e}");
}

#[test]
fn a_subject_listed_twice_in_the_split_file_names_both_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let (card, _) = two_split_folders(tmp.path());
    let subjects: Vec<i64> = (0..12).map(|s| 1000 + s * 3).collect();
    let split = |s: i64| ["train", "train", "tuning", "held_out"][(s as usize / 3) % 4];
    let mut rows: Vec<(i64, &str)> = subjects.iter().map(|&s| (s, split(s))).collect();
    write_splits(tmp.path(), &rows);
    prepare(&card).unwrap_or_else(|e| panic!("{e:#}"));
    rows.push((subjects[2], split(subjects[2])));
    write_splits(tmp.path(), &rows);
    let e = err(&card);
    assert!(e.contains("subject 1006 is listed twice, at row group 0 row 2 and row group 0 row 12"), "{e}");
    rows.pop();
    rows.push((subjects[2], if split(subjects[2]) == "train" { "tuning" } else { "train" }));
    write_splits(tmp.path(), &rows);
    let e = err(&card);
    assert!(e.contains("subject 1006 is listed in two splits"), "{e}");
}

#[test]
fn listed_channels_that_never_occur_are_named_and_the_report_says_so() {
    let (events, labels) = cohort(12);
    let tmp = tempfile::tempdir().unwrap();
    let vars = "variables:\n  - {name: HR}\n  - {name: LAB}\n  - {name: HEART_RATE}\n  - {name: NOPE (count)}\n";
    let card = write_dataset(tmp.path(), &events, &labels, 2, vars);
    let d = prepare(&card).unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(d.report.channels_never_observed, ["HEART_RATE", "NOPE (count)"]);
    let listed = d.report.channels_listed_in.clone().expect("the card listed the channels");
    assert!(listed.contains("meds.card.yaml") && listed.contains("`variables`"), "{listed}");
    let text = d.report.to_text();
    assert!(text.contains("channels never observed in a labelled record (listed in dataset card") && text.contains(": HEART_RATE, NOPE (count)"), "{text}");
    // None of the listed channels occurs: an error, not a model of nothing.
    std::fs::write(&card, std::fs::read_to_string(&card).unwrap().replace("{name: HR}", "{name: HR2}").replace("{name: LAB}", "{name: LAB2}")).unwrap();
    let e = err(&card);
    assert!(e.contains("none of the 4 channels listed in dataset card") && e.contains("HR2, LAB2, HEART_RATE, NOPE (count)"), "{e}");
}
