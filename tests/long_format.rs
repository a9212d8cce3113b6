//! Long-format datasets described by a dataset card: the shipped synthetic dataset
//! (prepare, cache, every model, every command) and named errors / counted skips for bad input.

use odegrud::data::dataset_card::LoadedCard;
use odegrud::data::long_format::{load_or_prepare_card, prepare_card};
use odegrud::data::{PrepSettings, PreparedData};
use odegrud::train::checkpoint::RunDir;
use odegrud::train::config::ExperimentConfig;
use odegrud::train::run::train;
use odegrud::train::run_start::TrainOptions;
use odegrud::util::stack::with_big_stack;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn synthetic_card() -> PathBuf {
    root().join("datasets/synthetic/synthetic.card.yaml")
}

fn synthetic() -> PreparedData {
    prepare_card(&LoadedCard::load(&synthetic_card()).unwrap(), &PrepSettings::default()).unwrap()
}

/// The synthetic observation rows, parsed here independently of the reader.
fn synthetic_rows() -> Vec<(u32, u32, String, f32)> {
    let mut text = String::new();
    let f = std::fs::File::open(root().join("datasets/synthetic/observations.csv.gz")).unwrap();
    flate2::read::GzDecoder::new(f).read_to_string(&mut text).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].to_string(), f[3].parse().unwrap())
        })
        .collect()
}

#[test]
fn synthetic_dataset_prepares_as_its_files_say() {
    let d = synthetic();
    assert_eq!(d.channels, ["HR", "MAP", "RespRate", "Temp", "Lactate", "Creatinine", "age", "sex"]);
    assert_eq!(d.label_names, ["death", "long_stay"]);
    assert_eq!(d.static_names, ["age", "sex"]);
    // Stays with an empty long_stay cell are left out and counted.
    let outcomes = std::fs::read_to_string(root().join("datasets/synthetic/outcomes.csv")).unwrap();
    let missing = outcomes.lines().skip(1).filter(|l| l.ends_with(',')).count();
    assert!(missing > 0);
    assert_eq!(d.report.records_without_outcome, missing);
    assert_eq!(d.len(), 400 - missing);
    // Temp sensor errors are dropped by the card's range [25, 45] and counted.
    let rows = synthetic_rows();
    let bad_temp = rows.iter().filter(|r| r.2 == "Temp" && !(25.0..=45.0).contains(&r.3)).count();
    assert!(bad_temp > 0);
    assert_eq!(d.report.channels[3].implausible_dropped, bad_temp as u64);
    // First stay: its first-hour HR is the mean of its HR rows in minutes 0..59; age from statics.csv.
    let s = &d.sequences[0];
    let hr: Vec<f32> = rows.iter().filter(|r| r.0 == s.record_id && r.2 == "HR" && r.1 < 60).map(|r| r.3).collect();
    assert!(!hr.is_empty());
    let mean = (hr.iter().map(|&v| v as f64).sum::<f64>() / hr.len() as f64) as f32;
    assert_eq!(s.times[0], 0.0);
    assert_eq!(s.value(0, 0), Some(mean));
    let statics = std::fs::read_to_string(root().join("datasets/synthetic/statics.csv")).unwrap();
    let age: f32 = statics.lines().nth(1).unwrap().split(',').nth(1).unwrap().parse().unwrap();
    assert_eq!(s.record_id, 10001);
    assert_eq!(d.statics[0][0], age);
    assert_eq!(s.value(0, 6), Some(age), "age enters at time 0");
    // Informative missingness: those who die have Lactate measured more often.
    let lactate_rate = |dead: bool| {
        let idx: Vec<usize> = (0..d.len()).filter(|&i| (d.labels[i][0] > 0.5) == dead).collect();
        idx.iter().map(|&i| (0..d.sequences[i].len()).filter(|&t| d.sequences[i].value(t, 4).is_some()).count()).sum::<usize>() as f64 / idx.len() as f64
    };
    assert!(lactate_rate(true) > 1.5 * lactate_rate(false), "{} vs {}", lactate_rate(true), lactate_rate(false));
    // Folds stratified by the first label, z-scores from each training split only.
    assert_eq!(d.folds.len(), 5);
    for f in &d.folds {
        assert_eq!(f.train.len() + f.val.len() + f.test.len(), d.len());
    }
    assert_ne!(d.normalizers[0].mean, d.normalizers[1].mean);
}

#[test]
fn the_cache_is_reused_and_rebuilt_when_a_file_changes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("syn");
    std::fs::create_dir(&dir).unwrap();
    for f in ["observations.csv.gz", "outcomes.csv", "statics.csv", "synthetic.card.yaml"] {
        std::fs::copy(root().join("datasets/synthetic").join(f), dir.join(f)).unwrap();
    }
    let card = LoadedCard::load(&dir.join("synthetic.card.yaml")).unwrap();
    let cache = tmp.path().join("c.h5");
    let s = PrepSettings::default();
    let a = load_or_prepare_card(&card, &cache, &s).unwrap();
    let b = PreparedData::load_h5(&cache).unwrap();
    assert_eq!(a.label_names, b.label_names);
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.channels, b.channels);
    assert_eq!(a.folds, b.folds);
    assert_eq!(a.sequences.len(), b.sequences.len());
    assert!(a.statics.iter().flatten().zip(b.statics.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits()));
    // Same inputs and settings: the cache is read, not rewritten.
    let written = std::fs::metadata(&cache).unwrap().modified().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    load_or_prepare_card(&card, &cache, &s).unwrap();
    assert_eq!(std::fs::metadata(&cache).unwrap().modified().unwrap(), written, "a matching cache is reused");
    // Change one label: the outcomes checksum differs, so the cache is rebuilt.
    let o = std::fs::read_to_string(dir.join("outcomes.csv")).unwrap();
    // Flip stay 10001's death label.
    let changed: String = o
        .lines()
        .map(|l| match l.strip_prefix("10001,") {
            Some(rest) => format!("10001,{}{}\n", if rest.starts_with('0') { '1' } else { '0' }, &rest[1..]),
            None => format!("{l}\n"),
        })
        .collect();
    assert_ne!(o, changed);
    std::fs::write(dir.join("outcomes.csv"), changed).unwrap();
    let c = load_or_prepare_card(&card, &cache, &s).unwrap();
    assert_ne!(a.labels, c.labels);
    assert_eq!(PreparedData::load_h5(&cache).unwrap().labels, c.labels);
}

/// A tiny dataset in a temp folder: returns the card path.
fn tiny(dir: &Path, obs: &str, outcomes: &str, card_extra: &str) -> PathBuf {
    std::fs::write(dir.join("obs.csv"), obs).unwrap();
    std::fs::write(dir.join("out.csv"), outcomes).unwrap();
    let card = format!(
        "files: {{observations: obs.csv, outcomes: out.csv}}\ntime_unit: hours\nwindow_hours: 48\n\
         labels: [y]\n{card_extra}"
    );
    let p = dir.join("tiny.card.yaml");
    std::fs::write(&p, card).unwrap();
    p
}

const VARS: &str = "variables:\n  - {name: HR, range: [0, 300]}\n  - {name: age, static: true}\n";
const OUTCOMES: &str = "id,y\n1,0\n2,1\n3,0\n4,1\n5,0\n6,1\n";

fn good_obs() -> String {
    let mut s = String::from("id,time,variable,value\n");
    for id in 1..=6 {
        s += &format!("{id},0,age,{}\n{id},0.5,HR,80\n{id},2.25,HR,9{id}\n", 50 + id);
    }
    s
}

fn prep(card: &Path, lenient: bool) -> anyhow::Result<PreparedData> {
    let settings = PrepSettings { lenient, n_folds: 2, ..PrepSettings::default() };
    prepare_card(&LoadedCard::load(card)?, &settings)
}

#[test]
fn a_tiny_dataset_tensorises_by_the_rules() {
    let tmp = tempfile::tempdir().unwrap();
    let d = prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, VARS), false).unwrap();
    assert_eq!(d.len(), 6);
    let s = &d.sequences[1];
    assert_eq!(s.record_id, 2);
    assert_eq!(s.times, [0.0, 2.0]);
    assert_eq!(s.dense(), (vec![80.0, 52.0, 92.0, 0.0], vec![1, 1, 1, 0]));
    assert_eq!(s.carried().delta, [0.0, 0.0, 2.0, 2.0]);
    assert_eq!(d.labels[1], [1.0]);
}

/// (what is wrong, observations, outcomes, what the strict error must say)
fn bad_inputs() -> Vec<(&'static str, String, String, Vec<&'static str>)> {
    let obs = good_obs();
    let with = |extra: &str| format!("{obs}{extra}");
    vec![
        ("unknown id in outcomes", obs.clone(), format!("{OUTCOMES}7,1\n"), vec!["out.csv line 8", "column \"id\"", "unknown id 7"]),
        ("duplicate observation", with("3,2.25,HR,93\n"), OUTCOMES.into(), vec!["obs.csv line 20", "duplicate observation", "line 10"]),
        ("variable not in card", with("2,1,SpO2,97\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"variable\"", "\"SpO2\""]),
        ("time outside window", with("2,49,HR,97\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"time\"", "outside the observation window"]),
        ("negative time", with("2,-1,HR,97\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"time\"", "outside"]),
        ("non-numeric value", with("2,1,HR,high\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"value\"", "non-numeric value \"high\""]),
        ("non-numeric time", with("2,1h,HR,90\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"time\""]),
        ("non-integer id", with("P2,1,HR,90\n"), OUTCOMES.into(), vec!["obs.csv line 20", "column \"id\""]),
        ("static after time 0", with("2,1,age,60\n"), OUTCOMES.into(), vec!["obs.csv line 20", "static variable"]),
        ("bad label", obs.clone(), OUTCOMES.replace("2,1", "2,yes"), vec!["out.csv line 3", "column \"y\"", "must be 0, 1"]),
        ("wrong field count", with("2,1,HR\n"), OUTCOMES.into(), vec!["obs.csv line 20", "expected 4 comma-separated fields"]),
    ]
}

#[test]
fn bad_input_is_a_named_error_or_a_counted_skip() {
    for (what, obs, outcomes, must) in bad_inputs() {
        let tmp = tempfile::tempdir().unwrap();
        let card = tiny(tmp.path(), &obs, &outcomes, VARS);
        let err = format!("{:#}", prep(&card, false).expect_err(what));
        for m in &must {
            assert!(err.contains(m), "{what}: error lacks {m:?}: {err}");
        }
        let d = prep(&card, true).unwrap_or_else(|e| panic!("{what} with --lenient: {e:#}"));
        let skipped = d.report.lines_skipped + d.report.outcome_lines_skipped;
        assert_eq!(skipped, 1, "{what}: one row skipped and counted");
        // A skipped outcome row leaves its stay unlabelled (and out).
        assert_eq!(d.len(), if what == "bad label" { 5 } else { 6 }, "{what}");
    }
}

#[test]
fn an_unterminated_quote_is_one_bad_line_not_the_rest_of_the_file() {
    let good = good_obs();
    // Line 6 is `2,0.5,HR,80`: its quote never closes.
    let obs = good.replace("2,0.5,HR,80\n", "2,0.5,\"HR,80\n");
    assert_ne!(obs, good);
    let tmp = tempfile::tempdir().unwrap();
    let card = tiny(tmp.path(), &obs, OUTCOMES, VARS);
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.contains("obs.csv line 6") && err.contains("unterminated quote"), "{err}");
    assert!(!err.contains("2,2.25") && !err.contains("6,0,age"), "the rest of the file is not quoted: {err}");
    let d = prep(&card, true).unwrap();
    assert_eq!((d.len(), d.report.lines_skipped), (6, 1), "one line skipped, every stay kept");
    let whole = prep(&tiny(tmp.path(), &good, OUTCOMES, VARS), false).unwrap();
    for i in [0, 2, 3, 4, 5] {
        assert_eq!(d.sequences[i].dense(), whole.sequences[i].dense(), "stay {} keeps every row", i + 1);
    }
    // The same in the outcomes table: one row (stay 4) skipped.
    let card = tiny(tmp.path(), &good, &OUTCOMES.replace("4,1\n", "4,\"1\n"), VARS);
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.contains("out.csv line 5") && err.contains("unterminated quote") && !err.contains("5,0"), "{err}");
    let d = prep(&card, true).unwrap();
    assert_eq!((d.len(), d.report.outcome_lines_skipped), (5, 1));
    // A quote that closes on its line, or one inside an unquoted field, is no problem.
    let quoted = good.replace("2,0.5,HR,80\n", "2,0.5,\"HR\",80\n");
    assert_eq!(prep(&tiny(tmp.path(), &quoted, OUTCOMES, VARS), false).unwrap().sequences[1].dense(), whole.sequences[1].dense());
}

#[test]
fn a_huge_bad_field_is_quoted_in_a_few_hundred_bytes() {
    let huge = "9".repeat(1_000_000) + "x";
    let obs = format!("{}2,1,HR,{huge}\n", good_obs());
    let tmp = tempfile::tempdir().unwrap();
    let card = tiny(tmp.path(), &obs, OUTCOMES, VARS);
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.len() < 1000 && err.contains("obs.csv line 20") && err.contains("non-numeric value"), "{} bytes: {}", err.len(), &err[..300]);
    assert!(err.contains(&format!("of {} bytes", huge.len())), "{err}");
    let d = prep(&card, true).unwrap();
    let listed: usize = d.report.skipped_lines_first.iter().map(String::len).sum();
    assert!(d.report.lines_skipped == 1 && listed < 1000, "{listed} bytes in the report");
    assert!(d.report.skipped_lines_first[0].contains("bytes in all"), "{:?}", d.report.skipped_lines_first);
    // A PhysioNet-format record: the same.
    let text = format!("Time,Parameter,Value\n00:00,RecordID,7\n00:05,HR,{huge}\n");
    let err = format!("{:#}", odegrud::data::parse_record_text("set-t/7.txt", &text, false).unwrap_err());
    assert!(err.len() < 1000 && err.contains("line 3") && err.contains(&format!("of {} bytes", huge.len() + 9)), "{} bytes", err.len());
    let (_, issues) = odegrud::data::parse_record_text("set-t/7.txt", &text, true).unwrap();
    assert!(issues.lines[0].content.len() < 300 && issues.lines[0].reason.len() < 300, "{:?}", issues.lines[0].reason);
}

#[test]
fn missing_columns_and_bad_cards_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let obs = good_obs().replacen("id,time,variable,value", "id,t,variable,value", 1);
    let err = format!("{:#}", prep(&tiny(tmp.path(), &obs, OUTCOMES, VARS), false).unwrap_err());
    assert!(err.contains("obs.csv line 1") && err.contains("no column \"time\"") && err.contains("columns.time"), "{err}");
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), "id,z\n1,0\n", VARS), false).unwrap_err());
    assert!(err.contains("out.csv line 1") && err.contains("no column \"y\"") && err.contains("labels"), "{err}");
    // Unknown card keys are errors naming the key.
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, "windw: 3\n"), false).unwrap_err());
    assert!(err.contains("tiny.card.yaml") && err.contains("windw"), "{err}");
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, "variables:\n  - {name: HR, rnage: [0, 1]}\n"), false).unwrap_err());
    assert!(err.contains("rnage"), "{err}");
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, "time_unit: days\n"), false).unwrap_err());
    assert!(err.contains("days") || err.contains("time_unit"), "{err}");
}

#[test]
fn without_a_variable_list_the_channels_are_those_of_every_training_split() {
    let tmp = tempfile::tempdir().unwrap();
    // SpO2 occurs in stay 1 only: with 2 folds, stay 1 is a test stay in one fold, so SpO2
    // is not in every training split and is left out.
    let obs = format!("{}1,3,SpO2,97\n", good_obs());
    let d = prep(&tiny(tmp.path(), &obs, OUTCOMES, ""), false).unwrap();
    assert_eq!(d.channels, ["HR", "age"]);
    // Seen in every stay, it stays.
    let mut obs = good_obs();
    for id in 1..=6 {
        obs += &format!("{id},3,SpO2,9{id}\n");
    }
    let d = prep(&tiny(tmp.path(), &obs, OUTCOMES, ""), false).unwrap();
    assert_eq!(d.channels, ["HR", "SpO2", "age"]);
}

#[test]
fn a_statics_table_and_other_time_units_read() {
    let tmp = tempfile::tempdir().unwrap();
    let mut obs = String::from("id,time,variable,value\n");
    for id in 1..=6 {
        obs += &format!("{id},00:30,HR,80\n{id},\"02:15\",HR,9{id}\n");
    }
    let card = tiny(tmp.path(), &obs, OUTCOMES, "variables:\n  - {name: HR}\n  - {name: age, static: true}\n");
    let text = std::fs::read_to_string(&card).unwrap().replace("time_unit: hours", "time_unit: \"hh:mm\"").replace(
        "outcomes: out.csv}",
        "outcomes: out.csv, statics: st.csv}",
    );
    std::fs::write(&card, text).unwrap();
    std::fs::write(tmp.path().join("st.csv"), "id,age\n1,51\n2,52\n3,\n4,54\n5,55\n6,56\n").unwrap();
    let d = prep(&card, false).unwrap();
    assert_eq!(d.sequences[1].dense().0, [80.0, 52.0, 92.0, 0.0]);
    assert!(d.statics[2][0].is_nan(), "an empty statics cell is missing");
    assert_eq!(d.sequences[2].value(0, 1), None);
    // Seconds give the same sequences.
    let mut obs_s = String::from("id,time,variable,value\n");
    for id in 1..=6 {
        obs_s += &format!("{id},1800,HR,80\n{id},8100,HR,9{id}\n");
    }
    std::fs::write(tmp.path().join("obs.csv"), obs_s).unwrap();
    let text = std::fs::read_to_string(&card).unwrap().replace("time_unit: \"hh:mm\"", "time_unit: seconds");
    std::fs::write(&card, text).unwrap();
    // Debug text: NaN (never observed) compares equal there.
    assert_eq!(format!("{:?}", prep(&card, false).unwrap().sequences), format!("{:?}", d.sequences));
}

fn synthetic_config(name: &str, out: &Path) -> ExperimentConfig {
    let path = root().join("configs/synthetic").join(name);
    let ov = [
        format!("data.card={}", synthetic_card().display()),
        format!("output.dir={}", out.display()),
        "training.epochs=1".to_string(),
        "training.max_batches_per_epoch=2".to_string(),
    ];
    ExperimentConfig::load(&path, &ov).unwrap()
}

#[test]
fn every_model_trains_on_the_synthetic_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synthetic();
    let (_, names) = crate::common::synthetic_configs();
    assert_eq!(names.len(), 13, "{names:?}: the 10 neural models, the trees and the two stacks");
    let mut losses = BTreeMap::new();
    for name in names {
        let cfg = synthetic_config(&name, tmp.path());
        let run = RunDir::new(tmp.path().join(cfg.run_name()));
        let (c, d) = (cfg.clone(), data.clone());
        let t = std::time::Instant::now();
        let summary = with_big_stack(move || train(&c, &d, &run, TrainOptions::default())).unwrap().unwrap();
        assert_eq!(summary.test.tasks.len(), 2, "{name}: two tasks");
        let line = std::fs::read_to_string(tmp.path().join(cfg.run_name()).join("metrics.jsonl")).unwrap();
        let rec: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
        let loss = rec["train_loss"].as_f64().unwrap();
        assert!(loss.is_finite() && loss > 0.0, "{name}: {loss}");
        losses.insert(name, (loss, t.elapsed().as_secs_f64()));
    }
    eprintln!("{losses:?}");
}

fn odegrud(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_odegrud")).args(args).current_dir(root()).output().unwrap()
}

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn every_command_works_on_a_card_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let t = |p: &str| tmp.path().join(p).display().to_string();
    let card = synthetic_card().display().to_string();
    let report = ok(&odegrud(&["prepare", "--card", &card, "--out", &t("p.h5"), "--json"]));
    let j: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(j["channels"].as_array().unwrap().len(), 8);
    assert_eq!(j["tasks"][1]["task"], "long_stay");
    let cfg = root().join("configs/synthetic/grud.yaml").display().to_string();
    let sets = [
        format!("data.card={card}"),
        format!("data.cache={}", t("train.h5")),
        "training.epochs=2".into(),
        "model.hidden=8".into(),
    ];
    let mut args = vec!["train", "--config", &cfg, "--out", tmp.path().to_str().unwrap()];
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    ok(&odegrud(&args));
    let run = t("card-grud-fold0-seed0");
    assert!(Path::new(&run).join("summary.json").is_file(), "{run}");
    let e = ok(&odegrud(&["evaluate", "--run", &run, "--json", "--bootstrap", "20"]));
    let e: serde_json::Value = serde_json::from_str(&e).unwrap();
    assert!(e["tasks"]["death"]["auroc"].as_f64().unwrap() > 0.0);
    // A card run names its dataset, not the PhysioNet set it has none of ("set a").
    assert_eq!(e["scored"], "test fold 0 of dataset synthetic");
    // evaluate --records on files in the card's format (here the same stays: refused, as
    // they hold the run's training records; with --exclude-trained the others are scored).
    let obs = root().join("datasets/synthetic/observations.csv.gz").display().to_string();
    let outc = root().join("datasets/synthetic/outcomes.csv").display().to_string();
    assert!(!odegrud(&["evaluate", "--run", &run, "--records", &obs, "--outcomes", &outc, "--json", "--bootstrap", "20"]).status.success());
    let e = ok(&odegrud(&["evaluate", "--run", &run, "--records", &obs, "--outcomes", &outc, "--json", "--bootstrap", "20", "--exclude-trained"]));
    let e: serde_json::Value = serde_json::from_str(&e).unwrap();
    let n = e["n"].as_u64().unwrap();
    assert!(n > 0 && n < 390, "{e}");
    ok(&odegrud(&["export", "--run", &run, "--out", &t("m.safetensors")]));
    let p = ok(&odegrud(&["predict", "--model", &t("m.safetensors"), "--record", &obs]));
    let lines: Vec<&str> = p.lines().collect();
    assert_eq!(lines[0], "record_id\tdeath\tlong_stay");
    assert_eq!(lines.len(), 401, "one line per stay");
}

#[test]
fn a_card_config_needs_problem_card_and_the_cards_resolution() {
    let cfg = |data: &str| {
        let text = format!("data:\n{data}\nmodel:\n  kind: grud\n  hidden: 8\n  dropout: 0.0\noptimizer: {{}}\ntraining: {{}}\n");
        ExperimentConfig::from_yaml(&text, "t.yaml", &[]).map_err(|e| format!("{e:#}"))
    };
    let card = synthetic_card().display().to_string();
    assert!(cfg(&format!("  card: {card}\n  problem: card")).is_ok());
    let e = cfg(&format!("  card: {card}\n  problem: mortality")).unwrap_err();
    assert!(e.contains("data.problem must be `card`"), "{e}");
    let e = cfg("  problem: card").unwrap_err();
    assert!(e.contains("needs data.card"), "{e}");
    // The card says 60 minutes; a config asking for 30 is refused when the data is loaded.
    let c = cfg(&format!("  card: {card}\n  problem: card\n  resolution_minutes: 30")).unwrap();
    let e = format!("{:#}", odegrud::train::session::load_card(&c).unwrap_err());
    assert!(e.contains("resolution_minutes: 60") && e.contains("30"), "{e}");
}

#[test]
fn the_card_can_drop_rows_outside_the_window_and_other_variables() {
    let tmp = tempfile::tempdir().unwrap();
    let obs = format!("{}2,49,HR,97\n2,1,SpO2,97\n", good_obs());
    let strict = tiny(tmp.path(), &obs, OUTCOMES, VARS);
    assert!(prep(&strict, false).is_err());
    let card = tiny(tmp.path(), &obs, OUTCOMES, &format!("drop_outside_window: true\ndrop_other_variables: true\n{VARS}"));
    let d = prep(&card, false).unwrap();
    let plain = prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, VARS), false).unwrap();
    assert_eq!(d.sequences, plain.sequences);
    assert_eq!(d.report.lines_skipped, 0);
}

#[test]
fn a_record_whose_values_are_all_implausible_is_kept_with_nothing_observed() {
    let tmp = tempfile::tempdir().unwrap();
    let mut obs = good_obs().lines().filter(|l| !l.starts_with("3,")).collect::<Vec<_>>().join("\n");
    obs += "\n3,1,HR,999\n";
    let d = prep(&tiny(tmp.path(), &obs, OUTCOMES, VARS), false).unwrap();
    assert_eq!(d.len(), 6);
    assert_eq!(d.sequences[2].record_id, 3);
    assert_eq!(d.sequences[2].dense().1, [0, 0]);
    assert_eq!(d.report.records_with_nothing_observed, 1);
    assert_eq!(d.report.channels[0].implausible_dropped, 1);
}

#[test]
fn a_value_beyond_f32_is_out_of_range_not_non_numeric() {
    let tmp = tempfile::tempdir().unwrap();
    for (cell, says) in [("1e308", "out of range"), ("-1e400", "out of range"), ("inf", "non-numeric"), ("NaN", "non-numeric")] {
        let card = tiny(tmp.path(), &format!("{}2,1,HR,{cell}\n", good_obs()), OUTCOMES, VARS);
        let err = format!("{:#}", prep(&card, false).unwrap_err());
        assert!(err.contains("obs.csv line 20") && err.contains("column \"value\"") && err.contains(says), "{cell}: {err}");
        if says == "out of range" {
            assert!(!err.contains("non-numeric"), "{cell}: {err}");
        }
        assert_eq!(prep(&card, true).unwrap().report.lines_skipped, 1, "{cell}");
    }
    // The statics table reads values the same way.
    let card = tiny(tmp.path(), &good_obs().replace(",0,age,", ",0,HR,"), OUTCOMES, VARS);
    let text = std::fs::read_to_string(&card).unwrap().replace("outcomes: out.csv}", "outcomes: out.csv, statics: st.csv}");
    std::fs::write(&card, text).unwrap();
    std::fs::write(tmp.path().join("st.csv"), "id,age\n1,51\n2,1e308\n").unwrap();
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.contains("st.csv line 3") && err.contains("out of range") && !err.contains("non-numeric"), "{err}");
}

#[test]
fn a_repeated_header_column_is_refused_naming_both_positions() {
    let tmp = tempfile::tempdir().unwrap();
    // Observations: a second "value" column (the first copy used to be read silently).
    let obs: String = good_obs().lines().map(|l| format!("{l},{}\n", if l.starts_with("id") { "value" } else { "7" })).collect();
    let err = format!("{:#}", prep(&tiny(tmp.path(), &obs, OUTCOMES, VARS), false).unwrap_err());
    assert!(err.contains("obs.csv line 1") && err.contains("\"value\"") && err.contains("columns 4 and 5"), "{err}");
    // Lenient too: a header problem is no row to skip.
    assert!(prep(&tiny(tmp.path(), &obs, OUTCOMES, VARS), true).is_err());
    // Outcomes: the label column twice.
    let outcomes: String = OUTCOMES.lines().map(|l| format!("{l},{}\n", if l.starts_with("id") { "y" } else { "1" })).collect();
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), &outcomes, VARS), false).unwrap_err());
    assert!(err.contains("out.csv line 1") && err.contains("\"y\"") && err.contains("columns 2 and 3"), "{err}");
}

#[test]
fn an_empty_variable_name_is_refused_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let vars = "variables:\n  - {name: HR}\n  - {name: \"\"}\n";
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, vars), false).unwrap_err());
    assert!(err.contains("tiny.card.yaml") && err.contains("variables[1].name is empty"), "{err}");
    let vars = "variables:\n  - {name: \" HR\"}\n";
    let err = format!("{:#}", prep(&tiny(tmp.path(), &good_obs(), OUTCOMES, vars), false).unwrap_err());
    assert!(err.contains("variables[0].name") && err.contains("spaces"), "{err}");
    let card = tiny(tmp.path(), &good_obs(), OUTCOMES, VARS);
    std::fs::write(&card, std::fs::read_to_string(&card).unwrap().replace("labels: [y]", "labels: [y, \"\"]")).unwrap();
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.contains("labels[1] is empty"), "{err}");
    // Without a variable list, an empty variable cell is a bad row, not a channel named "".
    let card = tiny(tmp.path(), &format!("{}2,1,,90\n", good_obs()), OUTCOMES, "");
    let err = format!("{:#}", prep(&card, false).unwrap_err());
    assert!(err.contains("obs.csv line 20") && err.contains("column \"variable\"") && err.contains("empty variable name"), "{err}");
    let d = prep(&card, true).unwrap();
    assert_eq!((d.report.lines_skipped, d.channels.clone()), (1, vec!["HR".to_string(), "age".to_string()]));
}

#[test]
fn more_folds_than_records_are_refused_saying_the_most_that_work() {
    let tmp = tempfile::tempdir().unwrap();
    // 6 stays, 3 positive: 7 folds or more leave a test fold empty whatever the split; each
    // class is cut into the folds, so 3 give every test fold a record of each class.
    let card = LoadedCard::load(&tiny(tmp.path(), &good_obs(), OUTCOMES, VARS)).unwrap();
    let folds = |n_folds| prepare_card(&card, &PrepSettings { n_folds, ..PrepSettings::default() });
    for n in [7, 1000] {
        let err = format!("{:#}", folds(n).unwrap_err());
        assert!(err.contains("obs.csv") && err.contains(&format!("{n} folds")) && err.contains("would be empty"), "{n}: {err}");
        assert!(err.contains("at most 3 folds give every test fold a record") && err.contains("--folds 3"), "{n}: {err}");
    }
    assert!(folds(4).is_ok(), "4 folds: a warning, not an error");
    let d = folds(3).unwrap();
    for f in &d.folds {
        let labels: Vec<f32> = f.test.iter().map(|&i| d.labels[i][0]).collect();
        assert!(labels.contains(&0.0) && labels.contains(&1.0), "{labels:?}");
    }
    // 5 of 6 negative: 5 folds give every test fold a record.
    let card = LoadedCard::load(&tiny(tmp.path(), &good_obs(), &OUTCOMES.replace("4,1\n", "4,0\n").replace("6,1\n", "6,0\n"), VARS)).unwrap();
    let d = prepare_card(&card, &PrepSettings { n_folds: 5, ..PrepSettings::default() }).unwrap();
    assert!(d.folds.iter().all(|f| !f.test.is_empty()));
    let err = format!("{:#}", prepare_card(&card, &PrepSettings { n_folds: 7, ..PrepSettings::default() }).unwrap_err());
    assert!(err.contains("at most 5 folds give every test fold a record") && !err.contains("each class"), "{err}");
    // The PhysioNet reader says the same.
    let (records, outcomes) = common_set(tmp.path());
    let err = format!("{:#}", PreparedData::prepare(&records, &outcomes, &PrepSettings { n_folds: 1000, ..PrepSettings::default() }).unwrap_err());
    assert!(err.contains("set-t") && err.contains("1000 folds") && err.contains("at most 2 folds"), "{err}");
}

/// Four PhysioNet-format records (two deaths) in `dir/set-t/`, with their outcomes.
fn common_set(dir: &Path) -> (PathBuf, PathBuf) {
    let records = dir.join("set-t");
    std::fs::create_dir_all(&records).unwrap();
    let mut outcomes = String::from("RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death\n");
    for id in 1..=4 {
        std::fs::write(records.join(format!("{id}.txt")), format!("Time,Parameter,Value\n00:00,RecordID,{id}\n00:10,HR,80\n")).unwrap();
        outcomes.push_str(&format!("{id},10,3,5,-1,{}\n", id % 2));
    }
    std::fs::write(dir.join("Outcomes-t.txt"), outcomes).unwrap();
    (records, dir.join("Outcomes-t.txt"))
}

#[test]
fn a_fold_beyond_the_data_names_the_valid_folds() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = synthetic_config("grud.yaml", tmp.path());
    cfg.training.fold = 5;
    let err = format!("{:#}", odegrud::train::run_data::RunData::new(&cfg, &synthetic()).err().unwrap());
    assert!(err.contains("training.fold = 5") && err.contains("valid folds are 0 to 4") && !err.contains("0..5"), "{err}");
}
