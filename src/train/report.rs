//! Cross-validation results tables: test AUROC and AUPRC mean and std over folds
//! per model, beside the published numbers (MODELS.md section 4).

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use super::trainer::RunSummary;

/// A published AUROC (mean, std if reported) and where it comes from.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Published {
    pub auroc: f64,
    pub std: Option<f64>,
    pub source: &'static str,
}

const PAPER: &str = "Habiba & Pearlmutter, Table 1";
const CHE: &str = "Che et al. 2018";

/// The published numbers for a model label on a problem, if any.
pub fn published(problem: &str, label: &str) -> Vec<Published> {
    let p = |auroc, std, source| Published { auroc, std, source };
    match (problem, label) {
        ("mortality", "grud") => vec![p(0.824, Some(0.012), PAPER), p(0.8424, Some(0.012), CHE)],
        ("multitask", "grud") => vec![p(0.8370, Some(0.012), CHE)],
        ("mortality", "gru_mean") => vec![p(0.8195, None, CHE)],
        ("mortality", "gru_forward") => vec![p(0.8162, None, CHE)],
        ("mortality", "gru_simple") => vec![p(0.8155, None, CHE)],
        // The paper's table does not say which problem; it is set beside mortality.
        ("mortality", "ode_rnn") => vec![p(0.833, Some(0.009), PAPER)],
        ("mortality", "latent_ode_rnn") => vec![p(0.781, Some(0.018), PAPER)],
        ("mortality", "latent_ode_ode") => vec![p(0.829, Some(0.004), PAPER)],
        ("mortality", "latent_ode_poisson") => vec![p(0.826, Some(0.007), PAPER)],
        ("mortality", "ode_grud") => vec![p(0.8947, Some(0.001), PAPER)],
        ("mortality", "ext_ode_grud") => vec![p(0.9147, Some(0.005), PAPER)],
        _ => vec![],
    }
}

/// Mean and sample standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n.max(1.0);
    let var = if xs.len() > 1 { xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

/// One row of a results table.
#[derive(Debug, Clone, Serialize)]
pub struct ModelRow {
    /// The entry name (config file stem).
    pub name: String,
    pub model: String,
    pub folds: Vec<usize>,
    pub auroc: Vec<f64>,
    pub auprc: Vec<f64>,
    pub auroc_mean: f64,
    pub auroc_std: f64,
    pub auprc_mean: f64,
    pub auprc_std: f64,
    /// Per task (multi-task): name, AUROC mean, AUROC std.
    pub tasks: Vec<(String, f64, f64)>,
    pub mean_epoch_seconds: f64,
    pub mean_epoch_nfe: f64,
    pub peak_rss_mib: f64,
    pub epochs_run: Vec<usize>,
    pub published: Vec<Published>,
}

impl ModelRow {
    /// Aggregates the summaries of one entry's fold runs.
    pub fn from_summaries(name: &str, problem: &str, runs: &[RunSummary]) -> Self {
        let auroc: Vec<f64> = runs.iter().map(|r| r.test.mean_auroc).collect();
        let auprc: Vec<f64> = runs.iter().map(|r| r.test.mean_auprc).collect();
        let (auroc_mean, auroc_std) = mean_std(&auroc);
        let (auprc_mean, auprc_std) = mean_std(&auprc);
        let task_names: Vec<String> = runs.first().map(|r| r.test.tasks.iter().map(|t| t.0.clone()).collect()).unwrap_or_default();
        let tasks = task_names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let xs: Vec<f64> = runs.iter().map(|r| r.test.tasks[i].1.auroc).collect();
                let (m, s) = mean_std(&xs);
                (n.clone(), m, s)
            })
            .collect();
        let model = runs.first().map(|r| r.model.clone()).unwrap_or_default();
        Self {
            name: name.into(),
            published: published(problem, &model),
            model,
            folds: runs.iter().map(|r| r.fold).collect(),
            auroc,
            auprc,
            auroc_mean,
            auroc_std,
            auprc_mean,
            auprc_std,
            tasks,
            mean_epoch_seconds: mean_std(&runs.iter().map(|r| r.mean_epoch_seconds).collect::<Vec<_>>()).0,
            mean_epoch_nfe: mean_std(&runs.iter().map(|r| r.mean_epoch_nfe).collect::<Vec<_>>()).0,
            peak_rss_mib: runs.iter().map(|r| r.peak_rss_mib).fold(0.0, f64::max),
            epochs_run: runs.iter().map(|r| r.epochs_run).collect(),
        }
    }
}

/// Reads `summary.json` files; the error names the missing run.
pub fn read_summary(path: &Path) -> Result<RunSummary> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {} (did that run finish?)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a run summary", path.display()))
}

fn fmt_published(p: &[Published]) -> String {
    if p.is_empty() {
        return "—".into();
    }
    p.iter()
        .map(|p| match p.std {
            Some(s) => format!("{:.4} ± {:.3} ({})", p.auroc, s, p.source),
            None => format!("{:.4} ({})", p.auroc, p.source),
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The Markdown table of `rows` for `problem`, with `command` (how it was made) in the header.
pub fn markdown(problem: &str, rows: &[ModelRow], command: &str) -> String {
    let mut out = format!("# {problem}: test AUROC and AUPRC over cross-validation folds\n\n");
    out.push_str(&format!("Made by `{command}` (PhysioNet 2012 set-a, stratified 5-fold split, seed 0; mean ± sample std over folds).\n\n"));
    out.push_str("| model | folds | AUROC | AUPRC | published AUROC | s / epoch | RHS evals / epoch | peak RSS MiB | epochs run |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.4} ± {:.4} | {:.4} ± {:.4} | {} | {:.1} | {:.0} | {:.0} | {} |\n",
            r.name,
            r.folds.len(),
            r.auroc_mean,
            r.auroc_std,
            r.auprc_mean,
            r.auprc_std,
            fmt_published(&r.published),
            r.mean_epoch_seconds,
            r.mean_epoch_nfe,
            r.peak_rss_mib,
            r.epochs_run.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(",")
        ));
    }
    if rows.iter().any(|r| r.tasks.len() > 1) {
        out.push_str("\nPer task (test AUROC, mean ± std over folds):\n\n");
        let names: Vec<String> = rows.iter().find(|r| r.tasks.len() > 1).map(|r| r.tasks.iter().map(|t| t.0.clone()).collect()).unwrap_or_default();
        out.push_str(&format!("| model | {} |\n|---|{}\n", names.join(" | "), "---|".repeat(names.len())));
        for r in rows {
            let cells: Vec<String> = r.tasks.iter().map(|(_, m, s)| format!("{m:.4} ± {s:.4}")).collect();
            out.push_str(&format!("| {} | {} |\n", r.name, cells.join(" | ")));
        }
    }
    out
}
