//! `odegrud report`: one self-contained HTML page of a folder of runs (or one run).

use std::path::{Path, PathBuf};

use anyhow::Result;

use crate::data::PrepareReport;
use crate::report::collect::{collect_runs, RunRecord};
use crate::report::data_report::read_data_report;
use crate::report::observations::Observations;
use crate::report::{build_report, ReportOptions};
use crate::train::session::{cache_path, config_where_run_is};
use crate::report::html::is_report;
use crate::train::outputs::ensure_replaceable;
use crate::util::atomic::{remove_stale_temps, write_atomic};

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A folder of run folders (e.g. checkpoints/) or one run folder.
    #[arg(long)]
    pub runs: PathBuf,
    /// The HTML file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// `prepare`'s data report: a file from `odegrud prepare --json` or an .h5 cache
    /// (default: the runs' cache, if it is where their config puts it or in <runs>/cache/).
    #[arg(long)]
    pub data_report: Option<PathBuf>,
    /// Bootstrap resamples for the intervals in the pictures.
    #[arg(long, default_value_t = 200)]
    pub bootstrap: usize,
}

/// The data report: the given file, else the first cache found for the runs.
fn find_data_report(args: &ReportArgs, runs: &[RunRecord]) -> Result<Option<PrepareReport>> {
    if let Some(path) = &args.data_report {
        return read_data_report(path).map(Some);
    }
    let mut candidates: Vec<PathBuf> = runs.iter().map(|r| run_cache(r)).collect();
    if let Ok(dir) = std::fs::read_dir(args.runs.join("cache")) {
        let mut found: Vec<PathBuf> = dir.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|e| e == "h5")).collect();
        found.sort();
        candidates.extend(found);
    }
    Ok(candidates.iter().find(|p| Path::new(p).exists()).and_then(|p| match read_data_report(p) {
        Ok(r) => Some(r),
        Err(e) => {
            eprintln!("warning: no data report from {}: {e:#}", p.display());
            None
        }
    }))
}

/// The data cache of `run` where the run folder is now (a moved run's cache moved with it).
fn run_cache(run: &RunRecord) -> PathBuf {
    cache_path(&config_where_run_is(&run.card.config, &run.root))
}

/// The observations of the first online run's data, from the cache its config names (the
/// stays its trajectories draw come from that run); None without an online run or cache.
fn find_observations(runs: &[RunRecord]) -> Option<Observations> {
    let run = runs.iter().find(|r| r.summary.as_ref().is_some_and(|s| s.online.is_some()))?;
    let path = run_cache(run);
    if !path.exists() {
        return None;
    }
    match crate::data::cache::load(&path) {
        Ok(data) => Some(Observations::of(&data, run.card.config.data.resolution_minutes)),
        Err(e) => {
            eprintln!("warning: the trajectories mark no observations: {} could not be read ({e:#})", path.display());
            None
        }
    }
}

pub fn run(args: ReportArgs) -> Result<()> {
    crate::train::metrics::check_bootstrap_count(args.bootstrap, "--bootstrap")?;
    ensure_replaceable(&args.out, "a report page", &[], is_report, "--out")?;
    remove_stale_temps(&args.out, "odegrud report");
    let runs = collect_runs(&args.runs)?;
    let opts = ReportOptions {
        source: args.runs.display().to_string(),
        bootstrap: args.bootstrap,
        data_report: find_data_report(&args, &runs)?,
        observations: find_observations(&runs),
    };
    let html = build_report(&runs, &opts)?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    write_atomic(&args.out, html.as_bytes())?;
    eprintln!("wrote {} ({} runs, {} KiB)", args.out.display(), runs.len(), html.len() / 1024);
    Ok(())
}
