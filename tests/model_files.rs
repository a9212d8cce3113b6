//! Trained models and their inputs (issue 25, items 3, 4, 7 and 8; docs/bad_input.md):
//! a card-trained model refuses a table that shares none of its channels and warns on a
//! partial one; `evaluate --records` refuses a set holding the run's training or validation
//! records (or, with `--exclude-trained`, leaves them out and counts them); an exported
//! file carries a checksum of its weights and card, verified on load; a card-trained model
//! carries its dataset card, so an edited or unreachable card file changes nothing. Small
//! synthetic data, the built binary, seconds.

use crate::common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::write_synthetic_set;
use odegrud::train::checkpoint::safetensors_bytes;

const BIN: &str = env!("CARGO_BIN_EXE_odegrud");

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn odegrud(cwd: &Path, args: &[&str]) -> Output {
    Command::new(BIN).args(args).current_dir(cwd).env_remove("PHYSIONET_DIR").env_remove("RUST_BACKTRACE").output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn failed(o: &Output) -> String {
    assert!(!o.status.success(), "expected a failure, got: {}", String::from_utf8_lossy(&o.stdout));
    stderr(o)
}

/// The shipped synthetic dataset copied into `dir/ds/` (so a test may edit its card).
fn copy_dataset(dir: &Path) -> PathBuf {
    let ds = dir.join("ds");
    std::fs::create_dir_all(&ds).unwrap();
    for f in ["synthetic.card.yaml", "observations.csv.gz", "outcomes.csv", "statics.csv"] {
        std::fs::copy(root().join("datasets/synthetic").join(f), ds.join(f)).unwrap();
    }
    ds
}

/// A 1-epoch GRU-D of hidden size 8 trained in `dir` (its working folder) on the card at
/// `card` (relative to `dir` or absolute), exported to `dir/m.safetensors`; returns the run.
fn train_card_model(dir: &Path, card: &str) -> PathBuf {
    let cfg = root().join("configs/synthetic/grud.yaml").display().to_string();
    let sets = [format!("data.card={card}"), "data.cache=c.h5".into(), "training.epochs=1".into(), "model.hidden=8".into()];
    let mut args = vec!["train", "--config", cfg.as_str(), "--out", "runs"];
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    ok(&odegrud(dir, &args));
    let run = dir.join("runs/card-grud-fold0-seed0");
    ok(&odegrud(dir, &["export", "--run", run.to_str().unwrap(), "--out", "m.safetensors"]));
    run
}

/// The shipped observations with each variable named by `rename` (gzip left out).
fn renamed_observations(path: &Path, rename: &[(&str, &str)]) {
    let mut text = String::new();
    let gz = std::fs::read(root().join("datasets/synthetic/observations.csv.gz")).unwrap();
    std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&gz[..]), &mut text).unwrap();
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            if let Some((_, to)) = rename.iter().find(|(from, _)| cells.get(2) == Some(from)) {
                cells[2] = to;
            }
            cells.join(",")
        })
        .collect();
    std::fs::write(path, out.join("\n") + "\n").unwrap();
}

const ALL_RENAMED: [(&str, &str); 6] =
    [("HR", "HeartRate"), ("MAP", "MeanAP"), ("RespRate", "RR"), ("Temp", "Temperature"), ("Lactate", "Lac"), ("Creatinine", "Creat")];

// Item 3: input that shares no (or too few) channels with the model.

#[test]
fn a_table_sharing_no_channel_with_a_card_model_is_refused_and_a_partial_one_warned() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = copy_dataset(tmp.path());
    let run = train_card_model(tmp.path(), ds.join("synthetic.card.yaml").to_str().unwrap());
    let t = tmp.path();
    renamed_observations(&t.join("none.csv"), &ALL_RENAMED);
    renamed_observations(&t.join("some.csv"), &ALL_RENAMED[..1]);
    // Nothing matches: an error naming the model's channels and the table's variables
    // (was: 400 identical probabilities, exit 0).
    let e = failed(&odegrud(t, &["predict", "--model", "m.safetensors", "--record", "none.csv"]));
    assert!(e.contains("none.csv: none of the model's 8 channels (HR, MAP,") && e.contains("\"HeartRate\""), "{e}");
    let outcomes = ds.join("outcomes.csv").display().to_string();
    let r = run.to_str().unwrap();
    let e = failed(&odegrud(t, &["evaluate", "--run", r, "--records", "none.csv", "--outcomes", &outcomes, "--exclude-trained", "--bootstrap", "20"]));
    assert!(e.contains("none of the model's 8 channels"), "{e}");
    // HR renamed only: probabilities, with a warning counting what is missing and unknown.
    let o = odegrud(t, &["predict", "--model", "m.safetensors", "--record", "some.csv"]);
    assert_eq!(ok(&o).lines().count(), 401);
    let w = stderr(&o);
    assert!(w.contains("never occur (HR, age, sex)") && w.contains("of 1 variable(s) the model does not know") && w.contains("\"HeartRate\""), "{w}");
}

// Item 4: `evaluate --records` given the run's own training records.

/// A grud config over the synthetic PhysioNet-format set in `dir` (runs into `dir/runs`).
fn physionet_run(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (records, outcomes) = write_synthetic_set(dir, 120, 5);
    let cfg = dir.join("c.yaml");
    std::fs::write(
        &cfg,
        "data:\n  set: x\n  problem: mortality\nmodel:\n  kind: grud\n  hidden: 8\noptimizer:\n  lr: 0.01\n\
         training:\n  epochs: 1\n  batch_size: 16\n  seed: 3\noutput:\n  run_name: r\n",
    )
    .unwrap();
    let (r, o) = (records.display().to_string(), outcomes.display().to_string());
    ok(&odegrud(dir, &["train", "--config", "c.yaml", "--records", &r, "--outcomes", &o, "--out", "runs"]));
    (dir.join("runs/r"), records, outcomes)
}

#[test]
fn evaluate_refuses_another_set_holding_the_runs_training_records_or_excludes_them_when_asked() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, records, outcomes) = physionet_run(tmp.path());
    // A copy of the training data with one new record: other files than the run's, so
    // "another set", yet 120 of its 121 records are the run's own (was: "all 121 records"
    // scored, its training and validation records among them, with nothing said).
    let copy = tmp.path().join("copy");
    std::fs::create_dir_all(&copy).unwrap();
    for e in std::fs::read_dir(&records).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    std::fs::write(copy.join("299999.txt"), "Time,Parameter,Value\n00:00,RecordID,299999\n00:00,Age,50\n00:10,HR,80\n").unwrap();
    let outcomes_copy = tmp.path().join("Outcomes-copy.txt");
    std::fs::write(&outcomes_copy, std::fs::read_to_string(&outcomes).unwrap() + "299999,10,3,5,-1,0\n").unwrap();
    let (r, c, oc) = (run.to_str().unwrap(), copy.to_str().unwrap(), outcomes_copy.to_str().unwrap());
    let e = failed(&odegrud(tmp.path(), &["evaluate", "--run", r, "--records", c, "--outcomes", oc, "--json", "--bootstrap", "20"]));
    assert!(e.contains("of the 121 records of") && e.contains("trained or validated on") && e.contains("--exclude-trained"), "{e}");
    // Excluded on request: the run's test fold and the new record remain, counted.
    let card: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("model.json")).unwrap()).unwrap();
    let fit = card["data"]["fit_record_ids"].as_array().unwrap().len();
    let o = odegrud(tmp.path(), &["evaluate", "--run", r, "--records", c, "--outcomes", oc, "--json", "--bootstrap", "20", "--exclude-trained"]);
    let v: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert_eq!(v["n"], 121 - fit);
    assert!(v["scored"].as_str().unwrap().contains(&format!("({fit} training/validation records of the run left out)")), "{v}");
    assert!(stderr(&o).contains(&format!("left out {fit} records")), "{}", stderr(&o));
}

// Item 7: integrity of exported files.

/// The exported file's tensors and metadata.
fn read_model(path: &Path) -> (HashMap<String, candle_core::Tensor>, HashMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let meta = meta.metadata().clone().unwrap();
    (candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu).unwrap(), meta)
}

/// Writes `path` with its metadata changed by `edit`.
fn rewrite(path: &Path, out: &Path, edit: impl Fn(&mut HashMap<String, String>)) {
    let (tensors, mut meta) = read_model(path);
    edit(&mut meta);
    std::fs::write(out, safetensors_bytes(&tensors, Some(meta)).unwrap()).unwrap();
}

/// The model card of the metadata, edited by `edit`.
fn edit_card(meta: &mut HashMap<String, String>, edit: impl Fn(&mut serde_json::Value)) {
    let mut card: serde_json::Value = serde_json::from_str(&meta["odegrud.card"]).unwrap();
    edit(&mut card);
    meta.insert("odegrud.card".into(), card.to_string());
}

#[test]
fn an_exported_model_carries_a_checksum_of_its_weights_and_card_verified_on_load() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let ds = copy_dataset(t);
    let run = train_card_model(t, ds.join("synthetic.card.yaml").to_str().unwrap());
    // The same run exported again is the same file, byte for byte (its SHA-256 can be cited).
    for _ in 0..3 {
        ok(&odegrud(t, &["export", "--run", run.to_str().unwrap(), "--out", "again.safetensors"]));
        assert!(std::fs::read(t.join("again.safetensors")).unwrap() == std::fs::read(t.join("m.safetensors")).unwrap(), "a second export differs");
    }
    let obs = ds.join("observations.csv.gz").display().to_string();
    let predict = |model: &str| odegrud(t, &["predict", "--model", model, "--record", &obs]);
    let good = ok(&predict("m.safetensors"));
    // 400 bytes of tensor data overwritten (the data follow the header, to the end).
    let mut bytes = std::fs::read(t.join("m.safetensors")).unwrap();
    let n = bytes.len();
    bytes[n - 600..n - 200].iter_mut().for_each(|b| *b = b.wrapping_add(1));
    std::fs::write(t.join("damaged.safetensors"), &bytes).unwrap();
    let e = failed(&predict("damaged.safetensors"));
    assert!(e.contains("damaged.safetensors is corrupt") && e.contains("export it again"), "{e}");
    // Two channel names swapped in the metadata.
    rewrite(&t.join("m.safetensors"), &t.join("swapped.safetensors"), |m| edit_card(m, |c| c["channels"].as_array_mut().unwrap().swap(0, 1)));
    let e = failed(&predict("swapped.safetensors"));
    assert!(e.contains("swapped.safetensors is corrupt"), "{e}");
    // task_names of the wrong length, with the checksum removed too: still refused.
    rewrite(&t.join("m.safetensors"), &t.join("tasks.safetensors"), |m| {
        edit_card(m, |c| c["task_names"].as_array_mut().unwrap().truncate(1));
        m.remove("odegrud.sha256");
    });
    let e = failed(&predict("tasks.safetensors"));
    assert!(e.contains("names 1 tasks for a model of 2"), "{e}");
    // A file exported before the checksum: loads, with a warning saying to re-export.
    rewrite(&t.join("m.safetensors"), &t.join("old.safetensors"), |m| {
        m.remove("odegrud.sha256");
    });
    let o = predict("old.safetensors");
    assert_eq!(ok(&o), good);
    assert!(stderr(&o).contains("carries no checksum") && stderr(&o).contains("export it again"), "{}", stderr(&o));
}

// Item 8: a card-trained model carries its dataset card.

#[test]
fn a_card_model_carries_its_card_so_an_edited_or_unreachable_card_file_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    copy_dataset(t);
    // Trained with a card path relative to `t`.
    let run = train_card_model(t, "ds/synthetic.card.yaml");
    let obs = t.join("ds/observations.csv.gz").display().to_string();
    let model = t.join("m.safetensors").display().to_string();
    let good = ok(&odegrud(t, &["predict", "--model", &model, "--record", &obs]));
    let r = run.display().to_string();
    let scored = ok(&odegrud(t, &["evaluate", "--run", &r, "--json", "--bootstrap", "20"]));
    // One range edited in the card file: the same predictions, and a warning naming the card
    // (was: 154 of 400 predictions changed silently).
    let card = t.join("ds/synthetic.card.yaml");
    let text = std::fs::read_to_string(&card).unwrap();
    std::fs::write(&card, text.replace("{name: HR, range: [0, 300]}", "{name: HR, range: [0, 90]}")).unwrap();
    let o = odegrud(t, &["predict", "--model", &model, "--record", &obs]);
    assert_eq!(ok(&o), good);
    assert!(stderr(&o).contains("ds/synthetic.card.yaml differs from the one") && stderr(&o).contains("own copy"), "{}", stderr(&o));
    // evaluate of the run's test fold after the card edit: scored with the run's own card,
    // the card named (was: refused, blaming the unchanged observations file).
    let o = odegrud(t, &["evaluate", "--run", &r, "--json", "--bootstrap", "20"]);
    assert_eq!(ok(&o), scored);
    assert!(stderr(&o).contains("synthetic.card.yaml differs"), "{}", stderr(&o));
    // From another folder, where the relative card path leads nowhere: the same predictions
    // (was: "cannot read dataset card ...").
    let elsewhere = t.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    assert_eq!(ok(&odegrud(&elsewhere, &["predict", "--model", &model, "--record", &obs])), good);
}
