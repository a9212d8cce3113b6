//! The report page: per problem a results table, the forest plot, the learned decays,
//! pooled pictures per model, then every run with its curves, pictures and config.
//! A picture that cannot be made (no predictions, one class in a small fold) becomes a
//! note saying why, never a failed report.

use std::fmt::Write as _;

use anyhow::Result;
use candle_core::Device;

use super::collect::RunRecord;
use super::observations::Observations;
use super::html::{escape, figure, missing, page, pre, table, REPORT_TITLE};
use crate::data::PrepareReport;
use crate::plots::classification::{calibration_svg, pr_svg, roc_svg, Scored, ScoredFigure};
use crate::plots::decay::decay_svg;
use crate::plots::decay_source::{decay_curves, has_decays, hour_grid, DecayCurves};
use crate::plots::forest::{forest_svg, mean_interval, ForestRow};
use crate::plots::online::{auroc_by_hour_svg, trajectories_svg, HourLine, Trajectory};
use crate::plots::training::{curves_svg, CurveMarks};
use crate::models::ModelKind;
use crate::train::checkpoint::{load_checkpoint, RunDir};
use crate::train::metrics::brier;
use crate::train::online_metrics;
use crate::train::predictions::Predictions;
use crate::train::provenance::Provenance;
use crate::train::report::{mean_std, published};

/// What goes into the report besides the runs.
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    /// Where the runs were read from (shown in the header).
    pub source: String,
    /// Bootstrap resamples of the intervals drawn in the pictures.
    pub bootstrap: usize,
    /// `prepare`'s data report, when found.
    pub data_report: Option<PrepareReport>,
    /// Where the online test stays' observations arrive (from the runs' data cache), for
    /// the dots on their risk trajectories; None when no cache was found.
    pub observations: Option<Observations>,
}

/// Hours the decay pictures span.
const DECAY_HOURS: usize = 48;

/// The runs of one entry (model config) of one problem, in folder order.
struct Entry<'a> {
    name: String,
    runs: Vec<&'a RunRecord>,
}

/// Model labels in the order of the results tables (`scripts/make_tables.sh`).
const TABLE_ORDER: [&str; 10] =
    ["grud", "gru_mean", "gru_forward", "gru_simple", "ode_grud", "ext_ode_grud", "ode_rnn", "latent_ode_rnn", "latent_ode_ode", "latent_ode_poisson"];

/// The runs grouped by entry, entries in table order (by model, then name).
fn entries<'a>(runs: &[&'a RunRecord]) -> Vec<Entry<'a>> {
    let mut out: Vec<Entry> = Vec::new();
    for &r in runs {
        match out.iter_mut().find(|e| e.name == r.entry) {
            Some(e) => e.runs.push(r),
            None => out.push(Entry { name: r.entry.clone(), runs: vec![r] }),
        }
    }
    let rank = |e: &Entry| TABLE_ORDER.iter().position(|&m| m == e.runs[0].card.config.model.label()).unwrap_or(TABLE_ORDER.len());
    out.sort_by(|a, b| rank(a).cmp(&rank(b)).then_with(|| a.name.cmp(&b.name)));
    out
}

fn anchor(text: &str) -> String {
    text.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '-' }).collect()
}

fn fmt_mean_sd(values: &[f64]) -> String {
    match values.len() {
        0 => "—".into(),
        1 => format!("{:.4}", values[0]),
        _ => {
            let (m, s) = mean_std(values);
            format!("{m:.4} ± {s:.4}")
        }
    }
}

/// Test predictions of task `t` for one run, as a [`Scored`] set.
fn scored(run: &RunRecord, t: usize, name: String) -> Option<Scored> {
    let p = run.predictions.as_ref()?;
    let (labels, probs) = p.task(t);
    Some(Scored { name, probs, labels })
}

/// ROC, PR and calibration pictures of one figure spec, or notes where they fail.
fn classification_pictures(name: &str, fig: &ScoredFigure) -> String {
    let mut out = String::new();
    type Draw = fn(&ScoredFigure) -> Result<String>;
    let kinds: [(&str, Draw, &str); 3] = [
        ("roc", roc_svg, "ROC curve; AUROC with its 95% bootstrap interval"),
        ("pr", pr_svg, "Precision-recall curve; AUPRC (average precision), dashed: prevalence"),
        ("calibration", calibration_svg, "Reliability diagram (10 bins) and histogram of predicted risks; Brier score"),
    ];
    for (kind, draw, caption) in kinds {
        match draw(fig) {
            Ok(svg) => out.push_str(&figure(&format!("{name}-{kind}"), &svg, caption)),
            Err(e) => out.push_str(&missing(&format!("{kind} for {}: {e:#}", fig.title))),
        }
    }
    out
}

/// The task names of a problem's runs (from the first run's card).
fn task_names(runs: &[&RunRecord]) -> Vec<String> {
    runs.first().map(|r| r.card.task_names.clone()).unwrap_or_default()
}

/// The results table and forest plot of one problem.
fn comparison(problem: &str, entries: &[Entry], first_task: &str) -> String {
    let mut rows = Vec::new();
    let mut forest = Vec::new();
    for e in entries {
        let finished: Vec<_> = e.runs.iter().filter_map(|r| r.summary.as_ref()).collect();
        let auroc: Vec<f64> = finished.iter().map(|s| s.test.mean_auroc).collect();
        let auprc: Vec<f64> = finished.iter().map(|s| s.test.mean_auprc).collect();
        let (m, lo, hi) = mean_interval(&auroc);
        let pooled: Vec<Scored> = e.runs.iter().filter_map(|r| scored(r, 0, String::new())).collect();
        let (p, y): (Vec<f64>, Vec<f64>) = (pooled.iter().flat_map(|s| s.probs.clone()).collect(), pooled.iter().flat_map(|s| s.labels.clone()).collect());
        let pooled_brier = brier(&p, &y).map_or("—".into(), |b| format!("{b:.4}"));
        let model = e.runs[0].card.config.model.label();
        let pubs = published(problem, &model);
        let pub_text = if pubs.is_empty() {
            "—".to_string()
        } else {
            pubs.iter().map(|p| format!("{:.4}{} ({})", p.auroc, p.std.map_or(String::new(), |s| format!(" ± {s:.3}")), p.source)).collect::<Vec<_>>().join("; ")
        };
        let interval = if auroc.len() > 1 { format!("[{lo:.4}, {hi:.4}]") } else { "—".into() };
        rows.push(vec![
            format!("<a href=\"#{}\">{}</a>", anchor(&format!("{problem}-{}", e.name)), escape(&e.name)),
            format!("{} of {}", finished.len(), e.runs.len()),
            fmt_mean_sd(&auroc),
            if auroc.is_empty() { "—".into() } else { format!("{m:.4} {interval}") },
            fmt_mean_sd(&auprc),
            pooled_brier,
            escape(&pub_text),
        ]);
        if !auroc.is_empty() {
            forest.push(ForestRow { name: e.name.clone(), values: auroc, published: pubs.first().map(|p| (p.auroc, p.std)) });
        }
    }
    let mut out = table(
        &["model", "finished runs", "test AUROC (mean ± sd)", "mean [95% interval]", "test AUPRC (mean ± sd)", &format!("pooled Brier ({first_task})"), "published AUROC"],
        &rows,
    );
    if forest.is_empty() {
        out.push_str(&missing("no finished run yet: the forest plot needs summary.json files"));
    } else {
        match forest_svg(&format!("{problem}: test AUROC per model"), &forest) {
            Ok(svg) => out.push_str(&figure(&format!("{problem}-forest"), &svg, "Forest plot: test AUROC of each run (dots), mean and 95% t interval over runs (bar), published value (triangle)")),
            Err(e) => out.push_str(&missing(&format!("forest plot: {e:#}"))),
        }
    }
    out
}

/// Decay curves of the first run of each entry whose model has learned decays.
fn decays(problem: &str, entries: &[Entry]) -> String {
    let mut curves: Vec<DecayCurves> = Vec::new();
    let mut notes = String::new();
    let mut shown_runs = Vec::new();
    // GRU-D first, then ODE-GRU-D, then Extended ODE-GRU-D: GRU-D orders the variables.
    let rank = |e: &&Entry| match e.runs[0].card.config.model.kind() {
        ModelKind::Grud => 0,
        ModelKind::OdeGrud => 1,
        _ => 2,
    };
    let mut with_decays: Vec<&Entry> = entries.iter().filter(|e| has_decays(e.runs[0].card.config.model.kind())).collect();
    with_decays.sort_by_key(rank);
    for e in with_decays {
        let Some(run) = e.runs.iter().find(|r| has_decays(r.card.config.model.kind())) else { continue };
        let loaded = load_checkpoint(&RunDir::new(&run.root).best(), &Device::Cpu).and_then(|ckpt| {
            decay_curves(&run.card.config.model, &run.card.dims, &run.card.channels, &ckpt.weights, &hour_grid(DECAY_HOURS))
        });
        match loaded {
            Ok(Some(mut c)) => {
                c.model = e.name.clone();
                shown_runs.push(format!("{} (fold {}, seed {})", e.name, run.fold(), run.seed()));
                curves.push(c);
            }
            Ok(None) => {}
            Err(err) => {
                // Also on stderr: a damaged best/ should not go unnoticed by one who skims the page.
                eprintln!("warning: no decay picture for {}: {err:#}", run.name);
                notes.push_str(&missing(&format!("decays of {}: {err:#}", run.name)));
            }
        }
    }
    if curves.is_empty() {
        return notes;
    }
    let title = format!("Learned decays · {problem} · {}", shown_runs.join(", "));
    match decay_svg(&title, &curves) {
        Ok(svg) => notes.push_str(&figure(&format!("{problem}-decays"), &svg, "Input decay γx(δ) (solid) and hidden decay (dashed, mean over hidden units, only that variable's δ growing) against hours since the variable was last observed, from each model's best weights")),
        Err(e) => notes.push_str(&missing(&format!("decay picture: {e:#}"))),
    }
    notes
}

/// Why an entry's runs have no `predictions.csv`: unfinished (no `summary.json` yet), or
/// finished by a version that did not write it.
fn no_predictions(entry: &Entry) -> String {
    let run = entry.runs[0].root.display();
    if entry.runs.iter().all(|r| r.summary.is_none()) {
        return "no predictions.csv yet: these runs are unfinished (no summary.json); finish them with `odegrud train ... --resume`".into();
    }
    format!("no predictions.csv in these runs (trained before it was written): run `odegrud evaluate --run {run} --predictions {run}/predictions.csv`")
}

/// How many test stays the trajectories picture draws, of each kind (with and without an
/// onset, or died and survived).
const TRAJECTORIES_EACH: usize = 2;

/// An online problem's pictures: each entry's AUROC by hour (the mean over its runs) and the
/// risk trajectories of a few test stays of the first entry's first run. Empty for a
/// stay-level problem.
fn online(problem: &str, entries: &[Entry], observations: Option<&Observations>) -> String {
    let online_runs = |e: &Entry| e.runs.iter().filter(|r| r.summary.as_ref().is_some_and(|s| s.online.is_some())).count();
    if entries.iter().all(|e| online_runs(e) == 0) {
        return String::new();
    }
    let mut out = format!("<h3 id=\"{}\">{problem}: a prediction at every hour</h3>\n", anchor(&format!("{problem}-online")));
    let lines: Vec<HourLine> = entries.iter().filter(|e| online_runs(e) > 0).map(|e| HourLine { name: format!("{} ({} runs)", e.name, online_runs(e)), points: mean_auroc_by_hour(e) }).collect();
    match auroc_by_hour_svg(&format!("{problem}: test AUROC by hour since admission"), &lines) {
        Ok(svg) => out.push_str(&figure(&format!("{problem}-auroc-by-hour"), &svg, "AUROC of the test label rows at each hour, the mean over each model's runs (docs/online.md)")),
        Err(e) => out.push_str(&missing(&format!("AUROC by hour: {e:#}"))),
    }
    let first = entries.iter().flat_map(|e| e.runs.iter()).find(|r| r.predictions.as_ref().is_some_and(|p| p.times.is_some()));
    let dots = match observations {
        Some(_) => "; a dot marks an hour whose prediction reads new observations (the larger, the more values)",
        None => " (no data cache found beside the runs, so the hours where observations arrive are not marked)",
    };
    match first.map(|r| (r, trajectories(r.predictions.as_ref().expect("found with predictions"), problem == "aki_online", observations))) {
        Some((r, stays)) if !stays.is_empty() => match trajectories_svg(&format!("predicted risk of {} test stays · {}", stays.len(), r.title()), &stays) {
            Ok(svg) => out.push_str(&figure(
                &format!("{problem}-trajectories"),
                &svg,
                &format!("Each stay's predicted probability at every label hour; a dashed line marks an onset (the hour the label rows stop){dots}"),
            )),
            Err(e) => out.push_str(&missing(&format!("trajectories: {e:#}"))),
        },
        _ => out.push_str(&missing("no run with online test predictions to draw trajectories from")),
    }
    out
}

/// The mean over `entry`'s runs of each hour's test AUROC (hours where some run has one).
fn mean_auroc_by_hour(entry: &Entry) -> Vec<(f64, f64)> {
    let mut by_hour: std::collections::BTreeMap<i64, (f64, usize)> = Default::default();
    for s in entry.runs.iter().filter_map(|r| r.summary.as_ref()).filter_map(|s| s.online.as_ref()) {
        for h in &s.auroc_by_hour {
            if let Some(a) = h.auroc {
                let slot = by_hour.entry((h.time as f64 * 60.0).round() as i64).or_default();
                slot.0 += a;
                slot.1 += 1;
            }
        }
    }
    by_hour.into_iter().map(|(minutes, (sum, n))| (minutes as f64 / 60.0, sum / n as f64)).collect()
}

/// A few stays of online `predictions` (rows in record order, then time order), the lowest
/// record ids of each kind: for an onset task those whose rows stop on a positive row (the
/// onset is the next hour) and those without; otherwise positives and negatives.
fn trajectories(predictions: &Predictions, onset_task: bool, observations: Option<&Observations>) -> Vec<Trajectory> {
    // The one stay-outcome online task reads best in its own words.
    let positive_words = if predictions.tasks.first().is_some_and(|t| t == "in_hospital_death") { ("died", "survived") } else { ("label 1", "label 0") };
    let Some(times) = &predictions.times else { return Vec::new() };
    let (labels, probs) = predictions.task(0);
    let mut spans: Vec<(u32, std::ops::Range<usize>)> =
        online_metrics::stay_spans(&predictions.record_ids).into_iter().map(|span| (predictions.record_ids[span.start], span)).collect();
    spans.sort_by_key(|(id, _)| *id);
    let last_hour = times.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let onset_of = |span: &std::ops::Range<usize>| online_metrics::onset_hour(times, &labels, span, last_hour);
    let positive = |span: &std::ops::Range<usize>| if onset_task { onset_of(span).is_some() } else { labels[span.end - 1] == 1.0 };
    let mut out = Vec::new();
    for want in [true, false] {
        for (id, span) in spans.iter().filter(|(_, span)| positive(span) == want).take(TRAJECTORIES_EACH) {
            let onset = if onset_task { onset_of(span).map(f64::from) } else { None };
            let kind = match (onset_task, want) {
                (true, true) => format!("onset at {} h", onset.unwrap_or_default()),
                (true, false) => "no onset in the hours shown".into(),
                (false, true) => positive_words.0.into(),
                (false, false) => positive_words.1.into(),
            };
            let points = span.clone().map(|i| (times[i] as f64, probs[i])).collect();
            let new_values = observations.and_then(|o| o.new_values_at(*id, &times[span.clone()])).unwrap_or_default();
            out.push(Trajectory { name: format!("record {id} ({kind})"), points, onset, new_values });
        }
    }
    out
}

/// Pooled pictures of one entry per task, with its folds drawn thin.
fn pooled(problem: &str, entry: &Entry, tasks: &[String], bootstrap: usize) -> String {
    let mut out = format!("<h3 id=\"{}\">{} — pooled over runs</h3>\n", anchor(&format!("{problem}-{}", entry.name)), escape(&entry.name));
    let with = entry.runs.iter().filter(|r| r.predictions.is_some()).count();
    if with == 0 {
        out.push_str(&missing(&no_predictions(entry)));
        return out;
    }
    for (t, task) in tasks.iter().enumerate() {
        let folds: Vec<Scored> = entry.runs.iter().filter_map(|r| scored(r, t, format!("fold {} seed {}", r.fold(), r.seed()))).collect();
        let main = Scored {
            name: format!("pooled over {} runs", folds.len()),
            probs: folds.iter().flat_map(|f| f.probs.clone()).collect(),
            labels: folds.iter().flat_map(|f| f.labels.clone()).collect(),
        };
        let distinct = |mut v: Vec<u64>| {
            v.sort();
            v.dedup();
            v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
        };
        let with_predictions: Vec<&&RunRecord> = entry.runs.iter().filter(|r| r.predictions.is_some()).collect();
        let fold_list = distinct(with_predictions.iter().map(|r| r.fold() as u64).collect());
        let seed_list = distinct(with_predictions.iter().map(|r| r.seed()).collect());
        let title = format!("{} · {problem} · {task} · fold {fold_list} · seed {seed_list}", entry.name);
        let fig = ScoredFigure { title: &title, main: &main, folds: if folds.len() > 1 { &folds } else { &[] }, bootstrap };
        out.push_str(&classification_pictures(&format!("{problem}-{}-{task}-pooled", entry.name), &fig));
    }
    out
}

/// One run: its numbers, curves, pictures per task and config, folded away.
fn run_section(run: &RunRecord, tasks: &[String], bootstrap: usize) -> String {
    let mut out = String::new();
    let status = match &run.summary {
        Some(s) => format!("test AUROC {:.4}, AUPRC {:.4}, best epoch {} of {} run", s.test.mean_auroc, s.test.mean_auprc, s.best_epoch.map_or("—".into(), |e| e.to_string()), s.epochs_run),
        None => format!("not finished ({} epochs so far)", run.history.len()),
    };
    let _ = writeln!(out, "<details id=\"{}\">\n<summary>{} — {}</summary>", anchor(&run.name), escape(&run.name), escape(&status));
    if let Some(s) = &run.summary {
        let rows: Vec<Vec<String>> = s
            .test
            .tasks
            .iter()
            .map(|(name, m)| vec![escape(name), m.n.to_string(), m.positives.to_string(), format!("{:.4}", m.auroc), format!("{:.4}", m.auprc), format!("{:.4}", m.brier), format!("{:.4}", m.accuracy)])
            .collect();
        out.push_str(&table(&["task", "n", "positives", "AUROC", "AUPRC", "Brier", "accuracy @ 0.5"], &rows));
        let made = s.provenance.as_ref().map_or("an older odegrud (not recorded)".to_string(), |p| format!("odegrud {} ({})", p.odegrud_version, p.git_commit));
        let _ = writeln!(out, "<p>{:.1} s / epoch, {:.0} samples / s, peak RSS {:.0} MiB; trained by {}</p>", s.mean_epoch_seconds, s.train_samples_per_sec, s.peak_rss_mib, escape(&made));
    }
    let marks = CurveMarks { best_epoch: run.summary.as_ref().and_then(|s| s.best_epoch), test_auroc: run.summary.as_ref().map(|s| s.test.mean_auroc) };
    match curves_svg(&run.title(), &run.history, &marks) {
        Ok(svg) => out.push_str(&figure(&format!("{}-curves", run.name), &svg, "Training curves; epochs 0-based as in metrics.jsonl and summary.json")),
        Err(e) => out.push_str(&missing(&format!("training curves: {e:#}"))),
    }
    if run.predictions.is_none() && run.summary.is_some() {
        out.push_str(&missing(&format!("no predictions.csv: run `odegrud evaluate --run {0} --predictions {0}/predictions.csv`", run.root.display())));
    }
    for (t, task) in tasks.iter().enumerate() {
        if let Some(main) = scored(run, t, format!("fold {}", run.fold())) {
            let title = format!("{} · {task}", run.title());
            out.push_str(&classification_pictures(&format!("{}-{task}", run.name), &ScoredFigure { title: &title, main: &main, folds: &[], bootstrap }));
        }
    }
    out.push_str("<p>config.yaml:</p>\n");
    out.push_str(&pre(&run.config_yaml));
    out.push_str("</details>\n");
    out
}

/// The whole report page.
pub fn build_report(runs: &[RunRecord], opts: &ReportOptions) -> Result<String> {
    let here = Provenance::current();
    let mut body = String::from("<h1>odegrud report</h1>\n");
    let _ = writeln!(
        body,
        "<p>{} runs from <code>{}</code>; made by odegrud {} ({}). Intervals in pictures: {} bootstrap resamples.</p>",
        runs.len(),
        escape(&opts.source),
        escape(&here.odegrud_version),
        escape(&here.git_commit),
        opts.bootstrap
    );
    let mut problems: Vec<&str> = runs.iter().map(|r| r.problem()).collect();
    problems.sort();
    problems.dedup();
    body.push_str("<nav>");
    for p in problems.iter().copied().chain(["data"]) {
        let _ = write!(body, "<a href=\"#{p}\">{p}</a>");
    }
    body.push_str("</nav>\n");
    for problem in &problems {
        let these: Vec<&RunRecord> = runs.iter().filter(|r| r.problem() == *problem).collect();
        let entries = entries(&these);
        let tasks = task_names(&these);
        let _ = writeln!(body, "<h2 id=\"{problem}\">{problem}</h2>\n<p>tasks: {}</p>", escape(&tasks.join(", ")));
        body.push_str(&comparison(problem, &entries, tasks.first().map_or("", |t| t.as_str())));
        body.push_str(&decays(problem, &entries));
        body.push_str(&online(problem, &entries, opts.observations.as_ref()));
        for e in &entries {
            body.push_str(&pooled(problem, e, &tasks, opts.bootstrap));
        }
        let _ = writeln!(body, "<h3>{problem}: runs</h3>");
        for r in &these {
            body.push_str(&run_section(r, &tasks, opts.bootstrap));
        }
    }
    body.push_str("<h2 id=\"data\">data</h2>\n");
    match &opts.data_report {
        Some(report) => body.push_str(&pre(&report.to_text())),
        None => body.push_str(&missing(
            "no data report: pass --data-report (a file from `odegrud prepare --json`, or the runs' .h5 cache), or keep the cache at <runs>/cache/",
        )),
    }
    Ok(page(REPORT_TITLE, &body))
}
