//! The data pipeline's rules on small records written by the tests.

use odegrud::data::channels::{self, AGE, GENDER, HEIGHT, ICUTYPE, WEIGHT};
use odegrud::data::split::stratified_folds;
use odegrud::data::{parse_record_text, read_records, sequence_from_record, Normalizer, PrepSettings, PreparedData};
use std::path::{Path, PathBuf};

const HR: usize = 14;
const TEMP: usize = 30;
const PH: usize = 36;

fn ch(name: &str) -> usize {
    channels::channel_names().iter().position(|c| c == name).unwrap()
}

/// A record file: header, RecordID, then the given lines.
fn rec(id: u32, lines: &[&str]) -> String {
    let mut s = format!("Time,Parameter,Value\n00:00,RecordID,{id}\n");
    for l in lines {
        s.push_str(l);
        s.push('\n');
    }
    s
}

fn descriptors(age: &str, gender: &str, height: &str, icu: &str, weight: &str) -> Vec<String> {
    vec![
        format!("00:00,Age,{age}"),
        format!("00:00,Gender,{gender}"),
        format!("00:00,Height,{height}"),
        format!("00:00,ICUType,{icu}"),
        format!("00:00,Weight,{weight}"),
    ]
}

fn parse(id: u32, lines: &[&str]) -> odegrud::data::ParsedRecord {
    parse_record_text(&format!("set-t/{id}.txt"), &rec(id, lines), false).unwrap().0
}

fn at(seq: &odegrud::data::Sequence, step: usize, c: usize) -> (f32, f32, f32, f32) {
    let k = step * channels::NUM_CHANNELS + c;
    let carried = seq.carried();
    let (x, m) = seq.dense();
    (x[k], f32::from(m[k]), carried.delta[k], carried.x_last[k])
}

/// Writes `set-t/` with the given (id, text) files and `Outcomes-t.txt` with the given rows.
fn write_set(dir: &Path, files: &[(u32, String)], outcomes: &[(u32, f32, u8)]) -> (PathBuf, PathBuf) {
    let recs = dir.join("set-t");
    std::fs::create_dir_all(&recs).unwrap();
    for (id, text) in files {
        std::fs::write(recs.join(format!("{id}.txt")), text).unwrap();
    }
    let mut o = String::from("RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death\n");
    for (id, los, death) in outcomes {
        o.push_str(&format!("{id},10,2,{los},-1,{death}\n"));
    }
    let out = dir.join("Outcomes-t.txt");
    std::fs::write(&out, o).unwrap();
    (recs, out)
}

#[test]
fn minus_one_means_missing_for_descriptors_and_weight() {
    let d = descriptors("54", "-1", "-1", "3", "-1");
    let mut lines: Vec<&str> = d.iter().map(String::as_str).collect();
    lines.push("01:00,Weight,-1");
    lines.push("02:00,Weight,80");
    let r = parse(1, &lines);
    assert_eq!(r.missing[GENDER], 1);
    assert_eq!(r.missing[HEIGHT], 1);
    assert_eq!(r.missing[WEIGHT], 2);
    assert_eq!(r.implausible.iter().sum::<u32>(), 0);
    let s = sequence_from_record(&r, 60);
    assert_eq!(s.times, vec![0.0, 2.0]);
    assert_eq!(at(&s, 0, AGE).1, 1.0);
    assert_eq!(at(&s, 0, GENDER).1, 0.0);
    assert_eq!(at(&s, 0, HEIGHT).1, 0.0);
    assert_eq!(at(&s, 0, WEIGHT).1, 0.0);
    assert_eq!((at(&s, 1, WEIGHT).0, at(&s, 1, WEIGHT).1), (80.0, 1.0));
    let st = odegrud::data::tensorize::statics_of(&r);
    assert_eq!(st[0], 54.0);
    assert!(st[1].is_nan() && st[2].is_nan());
    assert_eq!(st[3], 3.0);
}

#[test]
fn implausible_values_are_dropped_and_counted() {
    let r = parse(2, &["00:10,Temp,-17.8", "00:20,Temp,37", "00:30,pH,735", "00:40,pH,7.35", "00:50,Height,431.8", "01:00,HR,301"]);
    assert_eq!(r.implausible[TEMP], 1);
    assert_eq!(r.implausible[PH], 1);
    assert_eq!(r.implausible[HEIGHT], 1);
    assert_eq!(r.implausible[HR], 1);
    assert_eq!(r.obs.len(), 2);
    assert!(r.obs.iter().all(|o| o.value == 37.0 || o.value == 7.35));
    // The report sums them per variable over the records read.
    let dir = tempfile::tempdir().unwrap();
    let text = rec(2, &["00:10,Temp,-17.8", "00:20,Temp,37", "00:30,pH,735"]);
    let text3 = rec(3, &["00:10,Temp,-1", "00:20,Temp,50"]);
    let (rp, op) = write_set(dir.path(), &[(2, text), (3, text3)], &[(2, 5.0, 0), (3, 5.0, 1)]);
    let d = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, ..Default::default() }).unwrap();
    assert_eq!(d.report.channels[TEMP].implausible_dropped, 3);
    assert_eq!(d.report.channels[PH].implausible_dropped, 1);
    assert_eq!(d.report.implausible_dropped_total, 4);
}

#[test]
fn same_minute_and_same_bin_values_are_averaged() {
    let r = parse(3, &["00:07,HR,70", "00:07,HR,80", "00:37,HR,90"]);
    let s1 = sequence_from_record(&r, 1);
    assert_eq!(s1.len(), 2);
    assert_eq!(at(&s1, 0, HR).0, 75.0);
    assert_eq!(at(&s1, 1, HR).0, 90.0);
    let s60 = sequence_from_record(&r, 60);
    assert_eq!(s60.len(), 1);
    assert_eq!(at(&s60, 0, HR).0, 80.0);
}

#[test]
fn binning_at_60_and_1_minutes() {
    let r = parse(4, &["00:00,Age,60", "00:07,HR,70", "00:37,HR,80", "01:10,HR,90", "48:00,HR,100"]);
    let s60 = sequence_from_record(&r, 60);
    assert_eq!(s60.times, vec![0.0, 1.0, 48.0]);
    assert_eq!(at(&s60, 0, HR).0, 75.0);
    assert_eq!(at(&s60, 1, HR).0, 90.0);
    let s1 = sequence_from_record(&r, 1);
    assert_eq!(s1.times, vec![0.0, 7.0 / 60.0, 37.0 / 60.0, 70.0 / 60.0, 48.0]);
    assert_eq!(at(&s1, 0, HR).1, 0.0);
    assert_eq!(at(&s1, 0, AGE).1, 1.0);
    let s15 = sequence_from_record(&r, 15);
    assert_eq!(s15.times, vec![0.0, 0.5, 1.0, 48.0]);
    assert!(odegrud::data::tensorize::check_resolution(0).is_err());
    assert!(odegrud::data::tensorize::check_resolution(61).is_err());
    let dir = tempfile::tempdir().unwrap();
    let (rp, op) = write_set(dir.path(), &[(4, rec(4, &["00:07,HR,70"]))], &[(4, 5.0, 0)]);
    let err = PreparedData::prepare(&rp, &op, &PrepSettings { resolution_minutes: 61, ..Default::default() }).unwrap_err();
    assert!(format!("{err:#}").contains("1 to 60"), "{err:#}");
}

#[test]
fn delta_and_x_last_by_hand_on_three_steps() {
    // Steps at 0 h (HR 70, Age 50), 1 h (Temp 37), 2 h (HR 90).
    let r = parse(5, &["00:00,Age,50", "00:10,HR,70", "01:00,Temp,37", "02:05,HR,90"]);
    let s = sequence_from_record(&r, 60);
    assert_eq!(s.times, vec![0.0, 1.0, 2.0]);
    assert_eq!(at(&s, 0, HR), (70.0, 1.0, 0.0, 70.0));
    assert_eq!(at(&s, 1, HR), (0.0, 0.0, 1.0, 70.0));
    assert_eq!(at(&s, 2, HR), (90.0, 1.0, 2.0, 90.0));
    let t0 = at(&s, 0, TEMP);
    assert_eq!((t0.0, t0.1, t0.2), (0.0, 0.0, 0.0));
    assert!(t0.3.is_nan());
    assert_eq!(at(&s, 1, TEMP), (37.0, 1.0, 1.0, 37.0));
    assert_eq!(at(&s, 2, TEMP), (0.0, 0.0, 1.0, 37.0));
    assert_eq!(at(&s, 2, AGE), (0.0, 0.0, 2.0, 50.0));
    let never = at(&s, 2, PH);
    assert_eq!((never.1, never.2), (0.0, 2.0));
    assert!(never.3.is_nan());
}

#[test]
fn static_descriptors_and_weight_observed_at_t0() {
    let d = descriptors("71", "1", "175.3", "2", "82.5");
    let mut lines: Vec<&str> = d.iter().map(String::as_str).collect();
    lines.push("03:30,HR,88");
    let r = parse(6, &lines);
    assert_eq!(r.record_id, 6);
    let s = sequence_from_record(&r, 60);
    assert_eq!(s.times, vec![0.0, 3.0]);
    for (c, v) in [(AGE, 71.0), (GENDER, 1.0), (HEIGHT, 175.3), (ICUTYPE, 2.0), (WEIGHT, 82.5)] {
        assert_eq!(at(&s, 0, c).0, v, "{}", channels::channel_name(c));
        assert_eq!(at(&s, 0, c).1, 1.0);
        assert_eq!(at(&s, 1, c).1, 0.0);
    }
    assert!(s.has_series());
    assert_eq!(ch("Weight"), WEIGHT);
    assert_eq!(ch("Age"), AGE);
}

#[test]
fn every_malformed_line_kind_is_an_error_naming_file_line_and_content() {
    let cases = [
        ("00:07,HR", "expected 3 comma-separated fields"),
        ("00:07,HR,80,1", "expected 3 comma-separated fields"),
        ("12:7x,HR,80", "bad time"),
        ("99,HR,80", "bad time"),
        ("12:60,HR,80", "bad time"),
        ("48:01,HR,80", "bad time"),
        ("00:07,HR,abc", "non-numeric"),
        ("00:07,HR,nan", "non-numeric"),
        ("00:07,HeartRate,80", "unknown parameter \"HeartRate\""),
    ];
    for (bad, why) in cases {
        let text = rec(7, &["00:05,HR,70", bad, "00:09,HR,72"]);
        let err = parse_record_text("set-t/7.txt", &text, false).unwrap_err().to_string();
        assert!(err.starts_with("set-t/7.txt line 4:"), "{err}");
        assert!(err.contains(why), "{err}");
        assert!(err.contains(&format!("{bad:?}")), "{err}");
        // Lenient: skipped, counted, the valid lines around it kept.
        let (r, iss) = parse_record_text("set-t/7.txt", &text, true).unwrap();
        assert_eq!(iss.count(), 1, "{bad}");
        assert_eq!(iss.lines[0].line, 4);
        assert_eq!(iss.lines[0].content, bad);
        assert_eq!(r.obs.len(), 2);
    }
    let err = parse_record_text("set-t/7.txt", "00:00,RecordID,7\n00:05,HR,70\n", false).unwrap_err().to_string();
    assert!(err.contains("line 1") && err.contains("header"), "{err}");
    let err = parse_record_text("set-t/7.txt", "00:00,HeartRate,7\n", false);
    assert!(err.is_err());
    let unknown = parse_record_text("x/8.txt", &rec(8, &["00:07,Foo,1"]), false).unwrap_err().to_string();
    assert!(unknown.contains("42 known names") && unknown.contains("channels.rs"), "{unknown}");
    // A RecordID that disagrees with the file name is an error even when lenient.
    let e = parse_record_text("set-t/9.txt", &rec(10, &[]), true).unwrap_err().to_string();
    assert!(e.contains("does not match"), "{e}");
}

#[test]
fn lenient_reading_skips_counts_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let good = rec(11, &["00:05,HR,70"]);
    let bad = rec(12, &["00:05,HR,70", "00:06,HR", "xx:07,HR,1", "00:08,HR,75"]);
    let (rp, op) = write_set(dir.path(), &[(11, good), (12, bad)], &[(11, 5.0, 0), (12, 5.0, 1)]);
    let strict = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, ..Default::default() }).unwrap_err();
    let msg = format!("{strict:#}");
    assert!(msg.contains("set-t/12.txt line 4") && msg.contains("\"00:06,HR\""), "{msg}");
    let set = read_records(&rp, true).unwrap();
    assert_eq!(set.lines_skipped(), 2);
    assert_eq!(set.issues.len(), 1);
    assert_eq!(set.issues[0].file, "set-t/12.txt");
    let d = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, lenient: true, ..Default::default() }).unwrap();
    assert_eq!(d.report.lines_skipped, 2);
    assert_eq!(d.report.files_with_skipped_lines, 1);
    assert!(d.report.skipped_lines_first[0].contains("set-t/12.txt line 4"));
    let s = &d.sequences[1];
    assert_eq!(s.record_id, 12);
    assert_eq!(s.times.len(), 1);
    assert_eq!(at(s, 0, HR).0, 72.5); // 70 at 00:05 and 75 at 00:08 share the first hour
}

#[test]
fn records_without_outcome_and_outcomes_without_record_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<(u32, String)> = (20..26).map(|i| (i, rec(i, &["00:05,HR,70"]))).collect();
    let outs = [(20, 5.0, 0), (21, 5.0, 1), (22, 5.0, 0), (23, 5.0, 1), (90, 5.0, 0), (91, 5.0, 1)];
    let (rp, op) = write_set(dir.path(), &files, &outs);
    let d = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, ..Default::default() }).unwrap();
    assert_eq!(d.report.record_files, 6);
    assert_eq!(d.report.records, 4);
    assert_eq!(d.report.records_without_outcome, 2);
    assert_eq!(d.report.records_without_outcome_first, vec![24, 25]);
    assert_eq!(d.report.outcomes_without_record, 2);
    assert_eq!(d.report.outcomes_without_record_first, vec![90, 91]);
    assert_eq!(d.sequences.iter().map(|s| s.record_id).collect::<Vec<_>>(), vec![20, 21, 22, 23]);
    assert_eq!(d.report.deaths, 2);
}

#[test]
fn records_with_no_series_stay_in() {
    let dir = tempfile::tempdir().unwrap();
    let d1 = descriptors("54", "0", "-1", "4", "-1");
    let only_desc = rec(30, &d1.iter().map(String::as_str).collect::<Vec<_>>());
    let d2 = descriptors("-1", "-1", "-1", "-1", "-1");
    let nothing = rec(31, &d2.iter().map(String::as_str).collect::<Vec<_>>());
    let series = rec(32, &["00:05,HR,70"]);
    let (rp, op) = write_set(dir.path(), &[(30, only_desc), (31, nothing), (32, series)], &[(30, 5.0, 0), (31, 5.0, 0), (32, 5.0, 1)]);
    let d = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, ..Default::default() }).unwrap();
    assert_eq!(d.sequences.len(), 3);
    assert_eq!(d.report.records_with_no_series, 2);
    assert_eq!(d.report.records_with_no_series_first, vec![30, 31]);
    assert_eq!(d.report.records_with_nothing_observed, 1);
    let s30 = &d.sequences[0];
    assert_eq!(s30.times, vec![0.0]);
    assert!(!s30.has_series());
    assert_eq!(at(s30, 0, AGE).1, 1.0);
    let s31 = &d.sequences[1];
    assert_eq!(s31.times, vec![0.0]);
    assert_eq!(s31.observation_count(), 0);
    assert!(s31.carried().x_last.iter().all(|v| v.is_nan()));
    assert!(d.sequences[2].has_series());
}

#[test]
fn label_rules() {
    let dir = tempfile::tempdir().unwrap();
    let mk = |id: u32, icu: &str| {
        let d = descriptors("60", "1", "170", icu, "70");
        rec(id, &d.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let files = vec![(41, mk(41, "1")), (42, mk(42, "2")), (43, mk(43, "3")), (44, mk(44, "4")), (45, mk(45, "4"))];
    let outs = [(41, -1.0, 1), (42, 2.0, 0), (43, 3.0, 0), (44, 0.0, 1), (45, 2.9, 0)];
    let (rp, op) = write_set(dir.path(), &files, &outs);
    let d = PreparedData::prepare(&rp, &op, &PrepSettings { n_folds: 2, ..Default::default() }).unwrap();
    assert_eq!(
        d.labels,
        vec![[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0]]
    );
    assert_eq!(d.report.length_of_stay_unknown, 1);
    let prev: Vec<usize> = d.report.tasks.iter().map(|t| t.positives).collect();
    assert_eq!(prev, vec![2, 3, 2, 3]);
}

#[test]
fn folds_are_stratified_seeded_and_partition() {
    let n = 1000;
    let labels: Vec<bool> = (0..n).map(|i| (i * 7919) % 100 < 14).collect();
    let rate = labels.iter().filter(|&&y| y).count() as f64 / n as f64;
    let folds = stratified_folds(&labels, 5, 8, 42).unwrap();
    assert_eq!(folds.len(), 5);
    let mut test_count = vec![0; n];
    for f in &folds {
        for part in [&f.train, &f.val, &f.test] {
            assert!(part.windows(2).all(|w| w[0] < w[1]), "sorted");
            let r = part.iter().filter(|&&i| labels[i]).count() as f64 / part.len() as f64;
            assert!((r - rate).abs() < 0.015, "rate {r} vs {rate}");
        }
        assert_eq!(f.test.len(), 200);
        assert_eq!(f.val.len(), 100);
        assert_eq!(f.train.len() + f.val.len() + f.test.len(), n);
        for &i in &f.test {
            test_count[i] += 1;
            assert!(!f.train.contains(&i) && !f.val.contains(&i));
        }
        assert!(f.val.iter().all(|i| !f.train.contains(i)));
    }
    assert!(test_count.iter().all(|&c| c == 1));
    assert_eq!(folds, stratified_folds(&labels, 5, 8, 42).unwrap());
    assert_ne!(folds, stratified_folds(&labels, 5, 8, 43).unwrap());
}

#[test]
fn normalizer_uses_the_training_indices_only() {
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<(u32, String)> =
        (100..140).map(|i| (i, rec(i, &[&format!("00:05,HR,{}", i - 60), &format!("01:05,HR,{}", i - 40), "00:05,Temp,37"]))).collect();
    let outs: Vec<(u32, f32, u8)> = (100..140).map(|i| (i, 5.0, (i % 4 == 0) as u8)).collect();
    let (rp, op) = write_set(dir.path(), &files, &outs);
    let d = PreparedData::prepare(&rp, &op, &PrepSettings::default()).unwrap();
    for (f, norm) in d.folds.iter().zip(&d.normalizers) {
        let vals: Vec<f64> = f.train.iter().flat_map(|&i| {
            let id = d.sequences[i].record_id as f64;
            [id - 60.0, id - 40.0]
        }).collect();
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64;
        assert!((norm.mean[HR] as f64 - mean).abs() < 1e-3, "{} vs {mean}", norm.mean[HR]);
        assert!((norm.std[HR] as f64 - var.sqrt()).abs() < 1e-3);
        assert_eq!(norm.mean[TEMP], 37.0);
        assert_eq!(norm.std[TEMP], 1.0, "constant channel -> std 1");
        assert_eq!(norm.mean[PH], 0.0);
        assert_eq!(norm, &Normalizer::fit(&d, &f.train));
        assert_ne!(norm, &Normalizer::fit(&d, &(0..d.sequences.len()).collect::<Vec<_>>()));
    }
}

fn build_tar_gz(dir: &Path, files: &[(u32, String)]) -> PathBuf {
    let path = dir.join("set-t.tar.gz");
    let f = std::fs::File::create(&path).unwrap();
    let gz = flate2::write::GzEncoder::new(f, flate2::Compression::default());
    let mut b = tar::Builder::new(gz);
    let mut h = tar::Header::new_gnu();
    h.set_entry_type(tar::EntryType::Directory);
    h.set_size(0);
    h.set_mode(0o755);
    b.append_data(&mut h, "set-t/", std::io::empty()).unwrap();
    for (id, text) in files {
        let mut h = tar::Header::new_gnu();
        h.set_size(text.len() as u64);
        h.set_mode(0o644);
        b.append_data(&mut h, format!("set-t/{id}.txt"), text.as_bytes()).unwrap();
    }
    b.into_inner().unwrap().finish().unwrap();
    path
}

#[test]
fn tar_gz_and_folder_give_the_same_data() {
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<(u32, String)> = (200..212).map(|i| (i, rec(i, &["00:00,Age,40", &format!("00:{:02},HR,{}", i - 190, i - 120)]))).collect();
    let outs: Vec<(u32, f32, u8)> = (200..212).map(|i| (i, 4.0, (i % 3 == 0) as u8)).collect();
    let (rp, op) = write_set(dir.path(), &files, &outs);
    let tgz = build_tar_gz(dir.path(), &files);
    let s = PrepSettings { n_folds: 3, resolution_minutes: 1, ..Default::default() };
    let a = PreparedData::prepare(&rp, &op, &s).unwrap();
    let b = PreparedData::prepare(&tgz, &op, &s).unwrap();
    assert_eq!(a.sequences.len(), 12);
    for (x, y) in a.sequences.iter().zip(&b.sequences) {
        assert_eq!(x.record_id, y.record_id);
        assert_eq!(x, y);
    }
    assert_eq!(a.folds, b.folds);
    assert_eq!(a.labels, b.labels);
    assert_ne!(a.input_checksums.records_sha256, b.input_checksums.records_sha256);
    assert_eq!(b.input_checksums.records_sha256, odegrud::data::source::file_sha256(&tgz).unwrap());
    // Strict errors from a tar name the entry.
    std::fs::create_dir_all(dir.path().join("bad")).unwrap();
    let bad = build_tar_gz(&dir.path().join("bad"), &[]);
    assert!(read_records(&bad, false).unwrap_err().to_string().contains("no record files"));
}

#[test]
fn a_sequence_keeps_only_observed_entries_and_gives_back_the_dense_arrays() {
    use odegrud::data::Sequence;
    // Two steps of three channels; the 9.0 sits where the mask says unobserved.
    let (times, x, m) = ([0.0f32, 1.5], [1.0f32, 9.0, 3.0, 0.0, 5.0, 0.0], [1u8, 0, 1, 0, 1, 0]);
    let s = Sequence::from_dense(7, &times, &x, &m, 3).unwrap();
    assert_eq!((s.len(), s.num_channels(), s.observation_count()), (2, 3, 3));
    assert_eq!(s.step(0).collect::<Vec<_>>(), [(0, 1.0), (2, 3.0)]);
    assert_eq!((s.value(1, 1), s.value(0, 1)), (Some(5.0), None));
    assert_eq!(s.dense(), (vec![1.0, 0.0, 3.0, 0.0, 5.0, 0.0], m.to_vec()));
    // Built step by step, the same sequence.
    let mut t = Sequence::empty(7, 3);
    t.push_step(0.0, [(0, 1.0), (2, 3.0)]);
    t.push_step(1.5, [(1, 5.0)]);
    assert_eq!(s, t);
    let bad_mask = Sequence::from_dense(7, &times, &x, &[1, 0, 2, 0, 1, 0], 3).unwrap_err().to_string();
    assert!(bad_mask.contains("record 7") && bad_mask.contains("mask value 2"), "{bad_mask}");
    let short = Sequence::from_dense(7, &times, &x[..5], &m[..5], 3).unwrap_err().to_string();
    assert!(short.contains("record 7") && short.contains("5 values"), "{short}");
}
