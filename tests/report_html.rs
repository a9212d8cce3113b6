//! `odegrud report` end to end on small synthetic runs: the page is one self-contained
//! HTML file (nothing fetched from anywhere) with the tables, every picture inline, the
//! configs and the data report. `ODEGRUD_REPORT_SAMPLE=/path/report.html` also writes
//! the page there (scripts/check_report_browser.sh opens it in headless Chromium).

use crate::common;

use std::path::Path;

use common::write_synthetic_set;
use odegrud::data::{PrepSettings, PreparedData};
use odegrud::report::collect::collect_runs;
use odegrud::report::{build_report, ReportOptions};
use odegrud::train::checkpoint::RunDir;
use odegrud::train::config::ExperimentConfig;
use odegrud::train::run::train;
use odegrud::train::run_start::TrainOptions;
use odegrud::util::stack::with_big_stack;

fn train_run(runs: &Path, data: &PreparedData, problem: &str, kind: &str, fold: usize) {
    let name = format!("{problem}-{kind}-fold{fold}-seed3");
    let text = format!(
        "data:\n  set: x\n  problem: {problem}\nmodel:\n  kind: {kind}\n  hidden: 8\n  dropout: 0.0\n\
         optimizer:\n  lr: 0.01\ntraining:\n  epochs: 3\n  batch_size: 16\n  patience: 10\n  seed: 3\n  fold: {fold}\n\
         output:\n  dir: {}\n  run_name: {name}\n",
        runs.display()
    );
    let cfg = ExperimentConfig::from_yaml(&text, "test config", &[]).unwrap();
    let data = data.clone();
    with_big_stack(move || train(&cfg, &data, &RunDir::new(cfg.output.dir.join(cfg.run_name())), TrainOptions::default())).unwrap().unwrap();
}

#[test]
fn the_report_is_one_self_contained_page_with_every_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let (records, outcomes) = write_synthetic_set(tmp.path(), 200, 7);
    let data = PreparedData::prepare(&records, &outcomes, &PrepSettings::default()).unwrap();
    let runs = tmp.path().join("runs");
    train_run(&runs, &data, "mortality", "grud", 0);
    train_run(&runs, &data, "mortality", "grud", 1);
    train_run(&runs, &data, "mortality", "ext_ode_grud", 0);
    // An unfinished run (no summary.json yet) is shown as such, not an error.
    let unfinished = runs.join("mortality-grud-fold2-seed3");
    std::fs::create_dir_all(&unfinished).unwrap();
    for f in ["model.json", "config.yaml", "metrics.jsonl"] {
        std::fs::copy(runs.join("mortality-grud-fold0-seed3").join(f), unfinished.join(f)).unwrap();
    }

    let collected = collect_runs(&runs).unwrap();
    assert_eq!(collected.len(), 4);
    let opts = ReportOptions { source: runs.display().to_string(), bootstrap: 50, data_report: Some(data.report.clone()), observations: None };
    let html = build_report(&collected, &opts).unwrap();
    if let Some(path) = std::env::var_os("ODEGRUD_REPORT_SAMPLE") {
        std::fs::write(path, &html).unwrap();
    }

    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    // Self-contained: no scripts, stylesheets, images or frames from anywhere.
    for banned in ["<script", "<link", "<img", "<iframe", "src=", "url(", "https://"] {
        assert!(!html.contains(banned), "the report contains `{banned}`");
    }
    // The only http:// is the SVG namespace, once per picture.
    let pictures = html.matches("<figure class=\"picture\"").count();
    assert_eq!(html.matches("http://").count(), html.matches("xmlns=\"http://www.w3.org/2000/svg\"").count());
    assert_eq!(html.matches("<svg").count(), pictures);
    // Forest plot, decays, pooled ROC/PR/calibration for both models, and per finished
    // run its curves and three pictures; the unfinished run has curves only.
    let expected = 1 + 1 + 2 * 3 + 3 * (1 + 3) + 1;
    assert_eq!(pictures, expected, "pictures: {:?}", html.match_indices("data-picture=\"").map(|(i, _)| &html[i + 14..i + 60]).collect::<Vec<_>>());
    for name in ["mortality-forest", "mortality-decays", "mortality-grud-in_hospital_death-pooled-roc", "mortality-ext_ode_grud-in_hospital_death-pooled-calibration", "mortality-grud-fold1-seed3-curves", "mortality-ext_ode_grud-fold0-seed3-in_hospital_death-pr"] {
        assert!(html.contains(&format!("data-picture=\"{name}\"")), "{name} missing");
    }
    assert!(!html.contains("class=\"missing\""), "a picture could not be made: {}", &html[html.find("class=\"missing\"").unwrap_or(0)..][..300.min(html.len())]);
    // Tables, configs and the data report.
    assert!(html.contains("<td><a href=\"#mortality-grud\">grud</a></td><td>2 of 3</td>"), "comparison row of grud");
    assert!(html.contains("0.8240 ± 0.012 (Habiba &amp; Pearlmutter, Table 1)"), "published AUROC");
    assert!(html.contains("not finished (3 epochs so far)"));
    assert!(html.contains("kind: ext_ode_grud") && html.contains("run_name: mortality-grud-fold1-seed3"), "configs");
    assert!(html.contains("label prevalence:") && html.contains("in_hospital_death"), "data report");
    // The decay picture compares both models.
    let decay = &html[html.find("data-picture=\"mortality-decays\"").unwrap()..];
    let decay = &decay[..decay.find("</figure>").unwrap()];
    assert!(decay.contains("\ngrud\n") && decay.contains("\next_ode_grud\n"), "both models in the decay picture");
}
