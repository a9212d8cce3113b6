//! The bad-input suite (docs/bad_input.md lists every class tried and what it gets):
//! two runs into one folder, kills mid-checkpoint, damaged caches, configs that leave
//! nothing to train on, stale data locations, unreadable and stray record files,
//! truncated archives, `--resume` with nothing to resume, and evaluating a run on data
//! it was not trained on. Everything runs on small synthetic PhysioNet-format data, in
//! seconds; the tests that need processes spawn the built binary.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::Device;
use common::{dead_pid, write_synthetic_set};
use odegrud::data::cache::content_sha256;
use odegrud::data::channels::channel_names;
use odegrud::data::{parse_record_bytes, parse_record_text, read_records, DataPaths, PrepSettings, PreparedData, RecordFile};
use odegrud::train::checkpoint::{load_checkpoint, RunDir};
use odegrud::train::config::ExperimentConfig;
use odegrud::train::export::export_run;
use odegrud::train::lock::{RunLock, LOCK_FILE};
use odegrud::train::session::TrainedModel;
use odegrud::train::run::train;
use odegrud::train::run_outcome::RunSummary;
use odegrud::train::run_start::TrainOptions;
use odegrud::util::stack::with_big_stack;

const BIN: &str = env!("CARGO_BIN_EXE_odegrud");

fn config_text(run_parent: &Path, epochs: usize) -> String {
    common::tiny_grud_config_text(run_parent, epochs, 10)
}

fn config(run_parent: &Path, extra: &[&str]) -> ExperimentConfig {
    let ov: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    ExperimentConfig::from_yaml(&config_text(run_parent, 4), "test config", &ov).unwrap()
}

/// 120 synthetic records in `dir/set-x/` with `dir/Outcomes-x.txt`, prepared.
fn data(dir: &Path) -> PreparedData {
    let (records, outcomes) = write_synthetic_set(dir, 120, 5);
    PreparedData::prepare(&records, &outcomes, &PrepSettings::default()).unwrap()
}

fn run_train(cfg: &ExperimentConfig, data: &PreparedData, opts: TrainOptions<'static>) -> anyhow::Result<Option<RunSummary>> {
    let (cfg, data) = (cfg.clone(), data.clone());
    with_big_stack(move || train(&cfg, &data, &RunDir::new(cfg.output.dir.join(cfg.run_name())), opts))
}

fn resume() -> TrainOptions<'static> {
    TrainOptions { resume: true, ..TrainOptions::default() }
}

fn stop_after(n: usize) -> TrainOptions<'static> {
    TrainOptions { stop_after: Some(n), ..TrainOptions::default() }
}

fn odegrud(cwd: &Path, args: &[&str]) -> Output {
    Command::new(BIN).args(args).current_dir(cwd).env_remove("PHYSIONET_DIR").output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn metrics_epochs(run: &Path) -> Vec<u64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["epoch"].as_u64().unwrap())
        .collect()
}

// 1. Two runs, one folder.

#[test]
fn a_run_folder_held_by_a_live_run_refuses_train_resume_and_evaluate() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &["training.epochs=1"]);
    run_train(&cfg, &data, TrainOptions::default()).unwrap().unwrap();
    let root = cfg.output.dir.join(cfg.run_name());
    assert!(!root.join(LOCK_FILE).exists(), "the lock is released when the run ends");

    let held = RunLock::acquire(&root).unwrap();
    let pid = std::process::id().to_string();
    for opts in [TrainOptions::default(), resume()] {
        let err = format!("{:#}", run_train(&cfg, &data, opts).unwrap_err());
        assert!(err.contains("in use") && err.contains(&pid) && err.contains(LOCK_FILE), "{err}");
    }
    let err = format!("{:#}", TrainedModel::from_run(&root, &Device::Cpu).err().unwrap());
    assert!(err.contains("in use") && err.contains(&pid), "{err}");
    drop(held);
    assert!(TrainedModel::from_run(&root, &Device::Cpu).is_ok());

    // A lock file left by a killed run is stale: the next run takes it over.
    std::fs::write(root.join(LOCK_FILE), format!("{}\n", dead_pid())).unwrap();
    assert!(TrainedModel::from_run(&root, &Device::Cpu).is_ok());
    run_train(&cfg, &data, resume()).unwrap().unwrap();
    assert!(!root.join(LOCK_FILE).exists());
}

#[test]
fn two_trains_started_together_into_one_folder_leave_one_consistent_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 120, 5);
    let cfg = tmp.path().join("c.yaml");
    std::fs::write(&cfg, config_text(&tmp.path().join("runs"), 6)).unwrap();
    let spawn = |seed: &str| {
        Command::new(BIN)
            .args(["train", "--config", cfg.to_str().unwrap(), "--seed", seed])
            .args(["--records", records.to_str().unwrap(), "--outcomes", outcomes.to_str().unwrap()])
            .current_dir(tmp.path())
            .env_remove("PHYSIONET_DIR")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn("0"), spawn("1"));
    let outs = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
    let ok: Vec<usize> = (0..2).filter(|&i| outs[i].status.success()).collect();
    assert_eq!(ok.len(), 1, "exactly one run succeeds: {} | {}", stderr(&outs[0]), stderr(&outs[1]));
    let loser = stderr(&outs[1 - ok[0]]);
    assert!(loser.contains("in use") || loser.contains("already holds a checkpoint"), "{loser}");
    assert!(!loser.contains("os error"), "{loser}");
    // Everything in the folder comes from the winner.
    let root = tmp.path().join("runs/r");
    let seed = ok[0] as u64;
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seed"], seed);
    let card = RunDir::new(&root).read_card().unwrap();
    assert_eq!(card.config.training.seed, seed);
    let saved = ExperimentConfig::load(&root.join("config.yaml"), &[]).unwrap();
    assert_eq!(saved.training.seed, seed);
    assert_eq!(load_checkpoint(&root.join("best"), &Device::Cpu).unwrap().state.best_epoch, summary["best_epoch"].as_u64().map(|e| e as usize));
}

// 2. A damaged cache.

#[test]
fn a_damaged_cache_is_refused_by_name_and_rebuilt() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 120, 5);
    let cache = tmp.path().join("c.h5");
    let s = PrepSettings::default();
    let fresh = PreparedData::load_or_prepare(&records, &outcomes, &cache, &s).unwrap();
    let want = content_sha256(&fresh, "");
    let mut bytes = std::fs::read(&cache).unwrap();
    assert!(bytes.len() > 300_000, "the cache is big enough to damage its data: {}", bytes.len());
    // Finite garbage: 0x3F bytes read as 0.75-ish floats, so no NaN gives the damage away.
    let mid = bytes.len() / 2;
    bytes[mid - 32_768..mid + 32_768].fill(0x3F);
    std::fs::write(&cache, &bytes).unwrap();
    let err = format!("{:#}", PreparedData::load_h5(&cache).unwrap_err());
    assert!(err.contains("corrupt") && err.contains("c.h5"), "{err}");
    // `prepare`/`train` rebuild it from the inputs.
    let again = PreparedData::load_or_prepare(&records, &outcomes, &cache, &s).unwrap();
    assert_eq!(content_sha256(&again, ""), want);
    assert_eq!(content_sha256(&PreparedData::load_h5(&cache).unwrap(), ""), want);
}

// 3. Kills mid-checkpoint and leftover temporary files.

#[test]
fn a_kill_between_checkpoint_and_metrics_loses_no_line_and_leftovers_are_removed() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &[]);
    assert!(run_train(&cfg, &data, stop_after(2)).unwrap().is_none());
    let root = cfg.output.dir.join(cfg.run_name());
    assert_eq!(metrics_epochs(&root), vec![0, 1]);
    // What a kill after the swap of last/ and before the rename of metrics.jsonl leaves:
    // the epoch-1 line only in the temporary file. Plus other leftovers of killed writes.
    let text = std::fs::read_to_string(root.join("metrics.jsonl")).unwrap();
    let first = text.lines().next().unwrap();
    let pid = dead_pid();
    std::fs::write(root.join(format!(".metrics.jsonl.tmp-{pid}")), &text).unwrap();
    std::fs::write(root.join("metrics.jsonl"), format!("{first}\n")).unwrap();
    std::fs::write(root.join("curves.svg.tmp"), "<svg").unwrap();
    std::fs::create_dir_all(root.join("last.tmp")).unwrap();
    std::fs::write(root.join(LOCK_FILE), format!("{pid}\n")).unwrap();

    run_train(&cfg, &data, resume()).unwrap().unwrap();
    assert_eq!(metrics_epochs(&root), vec![0, 1, 2, 3], "the lost line is back, once");
    let names: Vec<String> = std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    for n in &names {
        assert!(!n.contains(".tmp"), "leftover {n} in {names:?}");
    }
    assert!(!names.iter().any(|n| n == LOCK_FILE), "{names:?}");
}

#[test]
fn a_killed_prepare_leaves_no_temporary_cache_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 40, 5);
    let cache = tmp.path().join("c.h5");
    let dead = tmp.path().join(format!(".c.h5.tmp-{}", dead_pid()));
    let mut writer = Command::new("sleep").arg("30").spawn().unwrap();
    let live = tmp.path().join(format!(".c.h5.tmp-{}", writer.id()));
    std::fs::write(&dead, vec![0u8; 4096]).unwrap();
    std::fs::write(&live, b"a live writer's file").unwrap();
    let s = PrepSettings { n_folds: 2, ..Default::default() };
    PreparedData::load_or_prepare(&records, &outcomes, &cache, &s).unwrap();
    assert!(!dead.exists(), "a killed writer's temporary file is removed");
    assert!(live.exists(), "a live writer's temporary file is kept");
    std::fs::write(&dead, vec![0u8; 4096]).unwrap();
    // Also when the cache is reused rather than rebuilt.
    PreparedData::load_or_prepare(&records, &outcomes, &cache, &s).unwrap();
    assert!(!dead.exists());
    assert!(live.exists());
    writer.kill().unwrap();
    writer.wait().unwrap();
}

// 4. No input channel.

#[test]
fn excluding_every_channel_is_refused_with_a_message() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let all = format!("data.exclude_channels=[{}]", channel_names().join(", "));
    let cfg = config(&tmp.path().join("runs"), &[&all]);
    let err = format!("{:#}", run_train(&cfg, &data, TrainOptions::default()).unwrap_err());
    assert!(err.contains("no input channel") && err.contains("data.exclude_channels"), "{err}");
}

// 5. Data locations: flags win.

#[test]
fn records_and_outcomes_flags_win_over_a_stale_data_dir_and_physionet_dir() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 40, 5);
    let missing = tmp.path().join("nonexistent");
    let p = DataPaths::resolve(None, Some(&records), Some(&outcomes), Some(&missing), "x").unwrap();
    assert_eq!(p, DataPaths { records: records.clone(), outcomes: outcomes.clone() });
    let p = DataPaths::resolve(Some(&missing), Some(&records), Some(&outcomes), None, "x").unwrap();
    assert_eq!(p.records, records);
    // One flag only: the folder is still needed, and still checked.
    let e = DataPaths::resolve(None, Some(&records), None, Some(&missing), "x").unwrap_err().to_string();
    assert!(e.contains("nonexistent"), "{e}");
    // The binary, with a stale PHYSIONET_DIR and a config whose data.dir does not exist.
    let cfg = tmp.path().join("c.yaml");
    std::fs::write(&cfg, format!("data:\n  dir: {}\n  problem: mortality\nmodel:\n  kind: grud\noptimizer: {{}}\ntraining: {{}}\n", missing.display())).unwrap();
    let out = Command::new(BIN)
        .args(["prepare", "--config", cfg.to_str().unwrap(), "--folds", "2", "--out", "c.h5"])
        .args(["--records", records.to_str().unwrap(), "--outcomes", outcomes.to_str().unwrap()])
        .current_dir(tmp.path())
        .env("PHYSIONET_DIR", &missing)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
}

// 6. Unreadable and stray record files; archives in predict.

/// A record text with a header, the id and one heart rate.
fn record(id: u32) -> String {
    format!("Time,Parameter,Value\n00:00,RecordID,{id}\n00:00,Age,50\n00:10,HR,{}\n", 70 + id % 30)
}

fn write_folder(dir: &Path, files: &[(&str, Vec<u8>)]) -> PathBuf {
    let d = dir.join("set-t");
    std::fs::create_dir_all(&d).unwrap();
    for (name, bytes) in files {
        std::fs::write(d.join(name), bytes).unwrap();
    }
    d
}

fn tar_gz(path: &Path, files: &[(&str, Vec<u8>)], finish: bool) -> PathBuf {
    let mut b = tar::Builder::new(Vec::new());
    for (name, bytes) in files {
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        b.append_data(&mut h, format!("set-t/{name}"), bytes.as_slice()).unwrap();
    }
    // Unfinished: the stream stops at a member boundary, without the end-of-archive blocks.
    let tar = if finish { b.into_inner().unwrap() } else { b.get_ref().clone() };
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &tar).unwrap();
    std::fs::write(path, gz.finish().unwrap()).unwrap();
    path.to_path_buf()
}

/// Good records 1..=4, one with a bad byte, a stray notes.txt and an empty record.
fn messy_files() -> Vec<(&'static str, Vec<u8>)> {
    let mut bad = record(5).into_bytes();
    bad[40] = 0xFF;
    vec![
        ("1.txt", record(1).into_bytes()),
        ("2.txt", record(2).into_bytes()),
        ("3.txt", record(3).into_bytes()),
        ("4.txt", record(4).into_bytes()),
        ("5.txt", bad),
        ("6.txt", Vec::new()),
        ("notes.txt", b"remember to fetch set-b\n".to_vec()),
    ]
}

#[test]
fn lenient_skips_and_lists_unreadable_files_strict_names_file_and_byte_offset() {
    let tmp = tempfile::tempdir().unwrap();
    let files = messy_files();
    let folder = write_folder(tmp.path(), &files);
    let archive = tar_gz(&tmp.path().join("set-t.tar.gz"), &files, true);
    for source in [&folder, &archive] {
        let err = format!("{:#}", read_records(source, false).unwrap_err());
        // Files are read in name order: 5.txt is the first bad one.
        assert!(err.contains("5.txt") && err.contains("byte offset 40") && err.contains("--lenient"), "{err}");
        let set = read_records(source, true).unwrap();
        assert_eq!(set.records.iter().map(|r| r.record_id).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
        let skipped: Vec<&str> = set.skipped_files.iter().map(|f| f.file.rsplit('/').next().unwrap()).collect();
        assert_eq!(skipped, vec!["5.txt", "6.txt", "notes.txt"], "{:?}", set.skipped_files);
    }
    // The report lists them.
    let mut outcomes = String::from("RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death\n");
    for id in 1..=4 {
        outcomes.push_str(&format!("{id},10,3,5,-1,{}\n", id % 2));
    }
    let op = tmp.path().join("Outcomes-t.txt");
    std::fs::write(&op, outcomes).unwrap();
    let d = PreparedData::prepare(&folder, &op, &PrepSettings { n_folds: 2, lenient: true, ..Default::default() }).unwrap();
    assert_eq!(d.report.files_skipped, 3);
    assert!(d.report.files_skipped_first[0].contains("5.txt") && d.report.files_skipped_first[0].contains("not UTF-8"), "{:?}", d.report.files_skipped_first);
    assert!(d.report.to_text().contains("record files skipped (--lenient): 3"));
}

/// Outcomes-t.txt for records `ids` (deaths at odd ids).
fn outcomes_for(dir: &Path, ids: impl Iterator<Item = u32>) -> PathBuf {
    let mut outcomes = String::from("RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death\n");
    for id in ids {
        outcomes.push_str(&format!("{id},10,3,5,-1,{}\n", id % 2));
    }
    let op = dir.join("Outcomes-t.txt");
    std::fs::write(&op, outcomes).unwrap();
    op
}

#[test]
fn symlinked_records_are_read_and_dangling_or_folder_links_are_named() {
    use std::os::unix::fs::symlink;
    let tmp = tempfile::tempdir().unwrap();
    // The records live outside the folder (as when linking a selection of set-a).
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let links = tmp.path().join("links");
    std::fs::create_dir_all(&links).unwrap();
    let names = ["1.txt", "2.txt", "3.txt", "4.txt", "5.txt", "6.txt"];
    let copies = write_folder(tmp.path(), &names.iter().zip(1..).map(|(n, id)| (*n, record(id).into_bytes())).collect::<Vec<_>>());
    std::fs::write(links.join("1.txt"), record(1)).unwrap();
    for id in 2..=6 {
        std::fs::write(elsewhere.join(format!("{id}.txt")), record(id)).unwrap();
        symlink(elsewhere.join(format!("{id}.txt")), links.join(format!("{id}.txt"))).unwrap();
    }
    // Links only to files: every record read, the same checksum as the copies'.
    let set = read_records(&links, false).unwrap();
    assert_eq!(set.records.iter().map(|r| r.record_id).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6]);
    assert_eq!(set.sha256, read_records(&copies, false).unwrap().sha256);
    assert_eq!(odegrud::data::source::records_checksum(&links).unwrap(), set.sha256);
    let d = PreparedData::prepare(&links, &outcomes_for(tmp.path(), 1..=6), &PrepSettings { n_folds: 2, ..Default::default() }).unwrap();
    assert_eq!((d.report.record_files, d.report.outcomes_without_record), (6, 0));

    // A dangling link and a link to a folder: strict names the first, lenient lists both.
    symlink(tmp.path().join("gone.txt"), links.join("7.txt")).unwrap();
    symlink(&elsewhere, links.join("8.txt")).unwrap();
    let err = format!("{:#}", read_records(&links, false).unwrap_err());
    assert!(err.contains("links/7.txt") && err.contains("dangling") && err.contains("2 such entries") && err.contains("--lenient"), "{err}");
    let set = read_records(&links, true).unwrap();
    assert_eq!(set.records.len(), 6);
    let skipped: Vec<(&str, &str)> = set.skipped_files.iter().map(|f| (f.file.rsplit('/').next().unwrap(), f.reason.as_str())).collect();
    assert_eq!(skipped.iter().map(|s| s.0).collect::<Vec<_>>(), vec!["7.txt", "8.txt"], "{skipped:?}");
    assert!(skipped[0].1.contains("dangling") && skipped[1].1.contains("a folder"), "{skipped:?}");
    let d = PreparedData::prepare(&links, &outcomes_for(tmp.path(), 1..=6), &PrepSettings { n_folds: 2, lenient: true, ..Default::default() }).unwrap();
    assert_eq!((d.report.record_files, d.report.files_skipped), (6, 2));
    assert!(d.report.to_text().contains("record files skipped (--lenient): 2"));

    // Only unreadable entries: the error says they were skipped, not "no record files".
    let broken = tmp.path().join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    symlink(tmp.path().join("gone.txt"), broken.join("9.txt")).unwrap();
    let err = format!("{:#}", read_records(&broken, true).unwrap_err());
    assert!(err.contains("skipped") && err.contains("9.txt"), "{err}");

    // A link member of an archive is named too (it was dropped without a word).
    let mut b = tar::Builder::new(Vec::new());
    let mut h = tar::Header::new_gnu();
    h.set_size(record(1).len() as u64);
    h.set_mode(0o644);
    b.append_data(&mut h, "set-t/1.txt", record(1).as_bytes()).unwrap();
    let mut h = tar::Header::new_gnu();
    h.set_entry_type(tar::EntryType::Symlink);
    h.set_size(0);
    b.append_link(&mut h, "set-t/2.txt", "/data/2.txt").unwrap();
    let archive = tmp.path().join("links.tar");
    std::fs::write(&archive, b.into_inner().unwrap()).unwrap();
    let err = format!("{:#}", read_records(&archive, false).unwrap_err());
    assert!(err.contains("set-t/2.txt") && err.contains("symbolic link") && err.contains("--dereference"), "{err}");
    let set = read_records(&archive, true).unwrap();
    assert_eq!((set.records.len(), set.skipped_files.len()), (1, 1));
}

#[test]
fn empty_files_stray_files_and_huge_values_are_named_in_strict_mode() {
    let err = format!("{:#}", parse_record_bytes("set-t/6.txt", b"", false).unwrap_err());
    assert!(err.contains("6.txt") && err.contains("empty file"), "{err}");
    assert!(matches!(parse_record_bytes("set-t/6.txt", b"  \n", true).unwrap(), RecordFile::Skipped(_)));
    let err = format!("{:#}", parse_record_bytes("set-t/notes.txt", b"remember\n", false).unwrap_err());
    assert!(err.contains("notes.txt") && err.contains("line 1"), "{err}");
    let text = "Time,Parameter,Value\n00:00,RecordID,7\n00:05,HR,1e308\n";
    let err = parse_record_text("set-t/7.txt", text, false).unwrap_err().to_string();
    assert!(err.contains("out of range") && !err.contains("non-numeric"), "{err}");
    let (_, issues) = parse_record_text("set-t/7.txt", text, true).unwrap();
    assert_eq!(issues.count(), 1);
}

#[test]
fn a_record_id_beyond_u32_is_refused_not_clamped_onto_another_id() {
    let text = |id: &str| format!("Time,Parameter,Value\n00:00,RecordID,{id}\n00:05,HR,70\n");
    for bad in ["99999999999", "4294967296", "4294967296.4", "4294967295.5", "-1", "1.5"] {
        let err = format!("{:#}", parse_record_text("set-t/stay.txt", &text(bad), false).unwrap_err());
        assert!(
            err.contains(&format!("RecordID \"{bad}\" is not a whole number from 0 to 4294967295")) && err.contains("line 2"),
            "{bad}: {err}"
        );
        // Lenient: the line is skipped and counted; the id comes from the file name.
        let (rec, issues) = parse_record_text("set-t/7.txt", &text(bad), true).unwrap();
        assert_eq!((rec.record_id, issues.count()), (7, 1), "{bad}");
    }
    for (good, id) in [("4294967295", u32::MAX), ("132539", 132539), ("132539.0", 132539)] {
        assert_eq!(parse_record_text("set-t/stay.txt", &text(good), false).unwrap().0.record_id, id, "{good}");
    }
}

#[test]
fn an_archive_cut_at_a_member_boundary_is_an_error_not_half_the_records() {
    let tmp = tempfile::tempdir().unwrap();
    let files: Vec<(&str, Vec<u8>)> = vec![("1.txt", record(1).into_bytes()), ("2.txt", record(2).into_bytes())];
    let whole = tar_gz(&tmp.path().join("whole.tar.gz"), &files, true);
    assert_eq!(read_records(&whole, false).unwrap().records.len(), 2);
    let cut = tar_gz(&tmp.path().join("cut.tar.gz"), &files, false);
    let err = format!("{:#}", read_records(&cut, false).unwrap_err());
    assert!(err.contains("cut.tar.gz") && err.contains("end-of-archive") && err.contains("truncated"), "{err}");
    assert_eq!(read_records(&cut, true).unwrap().records.len(), 2, "lenient: a warning, the members read so far");
}

#[test]
fn predict_reads_archives_and_skips_unreadable_files_when_lenient() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &["training.epochs=1"]);
    run_train(&cfg, &data, TrainOptions::default()).unwrap().unwrap();
    let model = tmp.path().join("m.safetensors");
    export_run(&cfg.output.dir.join(cfg.run_name()), &model).unwrap();
    let files = messy_files();
    let folder = write_folder(tmp.path(), &files);
    let archive = tar_gz(&tmp.path().join("set-t.tar.gz"), &files, true);
    let predict = odegrud::cli::predict::predict_files;
    let err = format!("{:#}", predict(&model, &folder, false).unwrap_err());
    assert!(err.contains("5.txt") && err.contains("byte offset 40"), "{err}");
    let (_, from_folder) = predict(&model, &folder, true).unwrap();
    assert_eq!(from_folder.iter().map(|r| r.0).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    let (_, from_archive) = predict(&model, &archive, true).unwrap();
    assert_eq!(from_archive, from_folder, "an archive gives what its extracted folder gives");
    let err = format!("{:#}", predict(&model, &folder.join("6.txt"), false).unwrap_err());
    assert!(err.contains("6.txt") && err.contains("empty"), "{err}");
    let err = format!("{:#}", predict(&model, &model, false).unwrap_err());
    assert!(err.contains("neither a record file"), "{err}");
}

// 7. --resume with nothing to resume; a changed config on resume.

#[test]
fn resume_with_nothing_to_resume_says_what_is_missing_and_touches_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &[]);
    let root = cfg.output.dir.join(cfg.run_name());
    let err = format!("{:#}", run_train(&cfg, &data, resume()).unwrap_err());
    assert!(err.contains("nothing to resume") && err.contains("does not exist"), "{err}");
    assert!(!root.exists());
    run_train(&cfg, &data, stop_after(1)).unwrap();
    let metrics = std::fs::read(root.join("metrics.jsonl")).unwrap();
    std::fs::remove_file(root.join("last/state.json")).unwrap();
    let err = format!("{:#}", run_train(&cfg, &data, resume()).unwrap_err());
    assert!(err.contains("nothing to resume") && err.contains("last/state.json"), "{err}");
    std::fs::remove_dir_all(root.join("last")).unwrap();
    let err = format!("{:#}", run_train(&cfg, &data, resume()).unwrap_err());
    assert!(err.contains("nothing to resume") && err.contains("last"), "{err}");
    assert_eq!(std::fs::read(root.join("metrics.jsonl")).unwrap(), metrics, "metrics.jsonl untouched");
    assert!(root.join("best/state.json").exists(), "best/ untouched");
    // A deleted best/state.json is reported under its own name.
    std::fs::remove_file(root.join("best/state.json")).unwrap();
    let err = format!("{:#}", load_checkpoint(&root.join("best"), &Device::Cpu).err().unwrap());
    assert!(err.contains("best/state.json"), "{err}");
}

#[test]
fn a_changed_config_on_resume_names_the_keys_that_differ() {
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &[]);
    run_train(&cfg, &data, stop_after(1)).unwrap();
    let other = config(&tmp.path().join("runs"), &["optimizer.lr=0.5", "training.patience=3"]);
    let err = format!("{:#}", run_train(&other, &data, resume()).unwrap_err());
    assert!(err.contains("optimizer.lr: 0.01 -> 0.5") && err.contains("training.patience: 10 -> 3"), "{err}");
    assert!(!err.contains("model.hidden"), "only the keys that differ: {err}");
    // The same config on other data.
    let other_data = {
        let (r, o) = write_synthetic_set(&tmp.path().join("other"), 80, 6);
        PreparedData::prepare(&r, &o, &PrepSettings::default()).unwrap()
    };
    let err = format!("{:#}", run_train(&cfg, &other_data, resume()).unwrap_err());
    assert!(err.contains("trained on other data") && err.contains("120 records"), "{err}");
}

// 8. Evaluate a run only on its own data.

#[test]
fn evaluate_scores_a_runs_test_fold_only_on_its_training_data() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let data_a = data(&a);
    // Another cohort: other records under other ids (the run's ids would be refused).
    let (rb, ob) = common::write_synthetic_set_from(&b, 150, 9, 300_000);
    let cfg = config(&tmp.path().join("runs"), &["training.epochs=1"]);
    run_train(&cfg, &data_a, TrainOptions::default()).unwrap().unwrap();
    let run = cfg.output.dir.join(cfg.run_name());
    let card = RunDir::new(&run).read_card().unwrap();
    let stored = card.data.expect("model.json records its training data");
    assert_eq!(stored.checksums, data_a.input_checksums);
    assert_eq!(stored.settings, data_a.settings);

    let json = |o: &Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", stderr(o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let r = run.to_str().unwrap();
    // Other data in the run's data location: refused, saying what differs.
    let o = odegrud(tmp.path(), &["evaluate", "--run", r, "--data-dir", b.to_str().unwrap(), "--json", "--bootstrap", "20"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("not trained on this data") && e.contains("records"), "{e}");
    // Its own data: its test fold.
    let test_n = data_a.folds[0].test.len();
    let o = odegrud(tmp.path(), &["evaluate", "--run", r, "--data-dir", a.to_str().unwrap(), "--json", "--bootstrap", "20"]);
    assert_eq!(json(&o)["n"], test_n);
    let (ra, oa) = (a.join("set-x"), a.join("Outcomes-x.txt"));
    let o = odegrud(tmp.path(), &["evaluate", "--run", r, "--records", ra.to_str().unwrap(), "--outcomes", oa.to_str().unwrap(), "--json", "--bootstrap", "20"]);
    let v = json(&o);
    assert_eq!(v["n"], test_n, "its own files: the test fold, not its training records");
    assert!(v["scored"].as_str().unwrap().starts_with("test fold 0"), "{v}");
    // Another set by explicit files: every record of it.
    let o = odegrud(tmp.path(), &["evaluate", "--run", r, "--records", rb.to_str().unwrap(), "--outcomes", ob.to_str().unwrap(), "--json", "--bootstrap", "20"]);
    assert_eq!(json(&o)["n"], 150);
}

// Config values that trained nothing or nonsense.

#[test]
fn bad_config_values_are_refused_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let text = config_text(tmp.path(), 2);
    for (ov, key) in [
        ("optimizer.weight_decay=-1", "optimizer.weight_decay"),
        ("training.max_batches_per_epoch=0", "training.max_batches_per_epoch"),
        ("optimizer.lr=0", "optimizer.lr"),
        ("training.epochs=0", "training.epochs"),
        ("training.obs_dropout=1", "training.obs_dropout"),
        ("training.obs_dropout=-0.1", "training.obs_dropout"),
        ("optimizer.schedule=linear", "optimizer.schedule"),
    ] {
        let err = format!("{:#}", ExperimentConfig::from_yaml(&text, "c.yaml", &[ov.to_string()]).unwrap_err());
        assert!(err.contains(key) && err.contains("c.yaml"), "{ov}: {err}");
    }
}

// Sizes and counts beyond what the machine or the statistics can hold (issue 25, items 13 and 20).

fn config_error(ov: &str) -> String {
    let text = config_text(Path::new("runs"), 2);
    format!("{:#}", ExperimentConfig::from_yaml(&text, "c.yaml", &[ov.to_string()]).unwrap_err())
}

#[test]
fn a_hidden_size_beyond_memory_is_refused_before_allocating() {
    // 6.4 TB of weights: refused before the model is built, naming the key (was: abort, exit 134).
    let e = config_error("model.hidden=99999999999");
    assert!(e.contains("model.hidden = 99999999999") && e.contains("GiB") && e.contains("smaller model.hidden"), "{e}");
}

#[test]
fn threads_beyond_the_cores_are_capped() {
    let cores = std::thread::available_parallelism().unwrap().get();
    let text = config_text(Path::new("runs"), 2);
    let cfg = ExperimentConfig::from_yaml(&text, "c.yaml", &["training.threads=10000".into()]).unwrap();
    assert_eq!(cfg.training.threads, cores);
}

#[test]
fn adam_betas_outside_0_1_and_a_non_positive_eps_are_refused_naming_the_key() {
    for (ov, key) in [
        ("optimizer.beta1=1", "optimizer.beta1"),
        ("optimizer.beta1=-0.1", "optimizer.beta1"),
        ("optimizer.beta2=1.5", "optimizer.beta2"),
        ("optimizer.eps=-1", "optimizer.eps"),
        ("optimizer.eps=0", "optimizer.eps"),
    ] {
        let e = config_error(ov);
        assert!(e.contains(key) && e.contains("c.yaml"), "{ov}: {e}");
    }
}

#[test]
fn a_fixed_step_max_step_of_too_many_steps_is_refused_naming_the_key() {
    // rk4 with steps of 1e-9 model time units: refused at load with a sane value (was: a
    // candle backtrace at the first batch, suggesting rk4 to an rk4 config).
    let ode = config_text(Path::new("runs"), 2).replace("kind: grud", "kind: ode_grud\n  solver: {method: rk4, max_step: 1.0e-9}");
    let e = format!("{:#}", ExperimentConfig::from_yaml(&ode, "c.yaml", &[]).unwrap_err());
    assert!(e.contains("max_step") && e.contains("max_step: 1.0 is the default") && !e.contains("use a fixed-step method"), "{e}");
}

#[test]
fn a_bootstrap_of_too_few_resamples_is_refused_with_the_minimum() {
    // Refused before anything is read (was: a zero-width interval for --bootstrap 1).
    let tmp = tempfile::tempdir().unwrap();
    let o = odegrud(tmp.path(), &["evaluate", "--run", "nowhere", "--bootstrap", "1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--bootstrap 1 is too few") && stderr(&o).contains("at least 20"), "{}", stderr(&o));
}

#[test]
fn bench_train_of_zero_epochs_is_refused() {
    // Zero epochs time nothing (was: exit 0 with 0 samples/s).
    let tmp = tempfile::tempdir().unwrap();
    let data = data(tmp.path());
    let cfg = config(&tmp.path().join("runs"), &[]);
    let e = format!("{:#}", with_big_stack(move || odegrud::train::bench::measure_throughput(&cfg, &data, 0, false)).unwrap_err());
    assert!(e.contains("--epochs 0") && e.contains("at least 1"), "{e}");
}

// YAML in the user's terms (issue 38, defect 9): not the parser's option names.

#[test]
fn a_key_given_twice_names_the_key_the_file_and_both_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let text = config_text(tmp.path(), 2);
    let lines: Vec<&str> = text.lines().collect();
    let lr = lines.iter().position(|l| l.trim_start().starts_with("lr:")).expect("the config sets optimizer.lr");
    let mut twice = lines.clone();
    twice.insert(lr + 1, lines[lr]);
    let e = format!("{:#}", ExperimentConfig::from_yaml(&twice.join("\n"), "c.yaml", &[]).unwrap_err());
    assert!(e.contains(&format!("key `lr` appears twice in config c.yaml (lines {} and {})", lr + 1, lr + 2)), "{e}");
    assert!(!e.contains("Policy") && !e.contains("policy"), "{e}");
    // A dataset card and a search space say the same.
    let card = tmp.path().join("twice.card.yaml");
    std::fs::write(&card, "name: x\nfiles:\n  observations: a.csv\n  outcomes: b.csv\ntime_unit: hours\nwindow_hours: 48\n\nwindow_hours: 24\nlabels: [y]\n").unwrap();
    let e = format!("{:#}", odegrud::data::dataset_card::LoadedCard::load(&card).unwrap_err());
    assert!(e.contains("key `window_hours` appears twice in dataset card") && e.contains("(lines 6 and 8)"), "{e}");
    let e = format!("{:#}", odegrud::tune::space::SearchSpace::from_yaml("optimizer.lr: {log_uniform: [1.0e-4, 1.0e-2]}\n# again\noptimizer.lr: {uniform: [0.1, 0.2]}\n", "s.yaml").unwrap_err());
    assert!(e.contains("key `optimizer.lr` appears twice in search space s.yaml (lines 1 and 3)"), "{e}");
    // A non-finite number where the type is open (was: "rejected by the configured policy").
    let e = format!("{:#}", odegrud::tune::space::SearchSpace::from_yaml("optimizer.lr:\n  uniform: [.nan, 1.0]\n", "s.yaml").unwrap_err());
    assert!(e.contains("search space s.yaml line 2, key `uniform`: `.nan` is not a finite number"), "{e}");
}
