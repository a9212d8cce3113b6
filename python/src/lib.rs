//! `odegrud._odegrud`: the Rust half of the Python package. Each function calls the
//! library functions the command line calls (`odegrud::cli::*`, `odegrud::train::*`), so a
//! number from Python is the number the CLI prints; python/odegrud/ wraps them in the
//! public API (DataFrames in, numpy out, exceptions, progress).
//!
//! Every call that trains, prepares or predicts releases the GIL and runs on a thread with
//! a large stack (candle's backward recurses once per graph node).

mod columns;
mod errors;
mod session;

use std::path::PathBuf;

use pyo3::prelude::*;

use errors::{to_py, Step};

/// Runs `f` without the GIL on a thread with the stack training needs.
pub(crate) fn detached<T: Send + 'static>(py: Python<'_>, f: impl FnOnce() -> T + Send + 'static) -> T {
    py.detach(move || odegrud::util::stack::with_big_stack(f))
}

/// Held while a call may build or replace a data cache: the library's cache writer names its
/// temporary file by the process id, so two threads of one process preparing the same cache
/// (two `train` calls into one output folder) wrote one temporary file and failed ("unable
/// to truncate a file which is already open", "No such file or directory"). One at a time,
/// the second finds the cache the first wrote.
static DATA_CACHE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `f` holding [`DATA_CACHE`] (call it without the GIL: the wait may be long).
pub(crate) fn one_cache_writer<T>(f: impl FnOnce() -> T) -> T {
    // A panic while another thread held it leaves nothing half-done that the lock protects.
    let _held = DATA_CACHE.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    f()
}

/// Reads and checks a long-format dataset card and its tables (as `odegrud prepare` does)
/// and returns a JSON summary: records, channels, tasks, positives per task, folds.
#[pyfunction]
#[pyo3(signature = (card, lenient = false))]
fn prepare_card(py: Python<'_>, card: PathBuf, lenient: bool) -> PyResult<String> {
    detached(py, move || -> anyhow::Result<String> {
        let loaded = odegrud::data::dataset_card::LoadedCard::load(&card)?;
        let settings = odegrud::data::PrepSettings { lenient, ..odegrud::data::PrepSettings::default() };
        let data = odegrud::data::long_format::prepare_card(&loaded, &settings)?;
        Ok(data_summary(&data).to_string())
    })
    .map_err(|e| to_py(Step::Data, e))
}

/// Reads PhysioNet 2012 records and outcomes (a folder with `set-<set>.tar.gz` and
/// `Outcomes-<set>.txt`) and returns the same JSON summary as [`prepare_card`].
#[pyfunction]
#[pyo3(signature = (dir, set = "a".to_string(), lenient = false))]
fn prepare_physionet(py: Python<'_>, dir: PathBuf, set: String, lenient: bool) -> PyResult<String> {
    detached(py, move || -> anyhow::Result<String> {
        let paths = odegrud::data::DataPaths::resolve(Some(&dir), None, None, None, &set)?;
        let settings = odegrud::data::PrepSettings { lenient, ..odegrud::data::PrepSettings::default() };
        let data = odegrud::data::PreparedData::prepare(&paths.records, &paths.outcomes, &settings)?;
        Ok(data_summary(&data).to_string())
    })
    .map_err(|e| to_py(Step::Data, e))
}

fn data_summary(data: &odegrud::data::PreparedData) -> serde_json::Value {
    let tasks = data.labels.first().map_or(0, |l| l.len());
    let positives: Vec<usize> = (0..tasks).map(|k| data.labels.iter().filter(|l| l[k] == 1.0).count()).collect();
    serde_json::json!({
        "records": data.sequences.len(),
        "channels": data.channels,
        "tasks": data.label_names,
        "positives": positives,
        "folds": data.folds.len(),
        // Per-time labels (a card with `online: true`): how many label rows; null otherwise.
        "label_rows": data.online.as_ref().map(|o| o.rows.iter().map(Vec::len).sum::<usize>()),
    })
}

/// `odegrud evaluate --json` of run folders (`--run` once per entry of `runs`; several: the
/// mean of their probabilities): the test fold, or every record of another set (`records`
/// and `outcomes`); returns the JSON text the CLI prints.
#[pyfunction]
#[pyo3(signature = (runs, records = None, outcomes = None, exclude_trained = false, bootstrap = 1000))]
fn evaluate(
    py: Python<'_>,
    runs: Vec<PathBuf>,
    records: Option<PathBuf>,
    outcomes: Option<PathBuf>,
    exclude_trained: bool,
    bootstrap: usize,
) -> PyResult<String> {
    let args = odegrud::cli::evaluate::EvaluateArgs {
        run: runs,
        data: odegrud::data::DataArgs { data_dir: None, records, outcomes },
        exclude_trained,
        bootstrap,
        json: true,
        predictions: None,
    };
    let runs = args.run.clone();
    detached(py, move || runs.iter().try_for_each(|run| odegrud::train::session::TrainedModel::from_run(run, &candle_core::Device::Cpu).map(|_| ())))
        .map_err(|e| to_py(Step::Model, e))?;
    detached(py, move || -> anyhow::Result<String> {
        let eval = one_cache_writer(|| odegrud::cli::evaluate::score(&args))?;
        Ok(serde_json::to_string_pretty(&eval)?)
    })
    .map_err(|e| to_py(Step::Evaluate, e))
}

/// `odegrud export`: the run's best model as one self-contained file.
#[pyfunction]
fn export(py: Python<'_>, run: PathBuf, out: PathBuf) -> PyResult<()> {
    detached(py, move || odegrud::train::export::export_run(&run, &out)).map_err(|e| to_py(Step::Model, e))
}

/// `odegrud export --run A --run B ...`: the runs' best models as one ensemble file.
#[pyfunction]
fn export_ensemble(py: Python<'_>, runs: Vec<PathBuf>, out: PathBuf) -> PyResult<()> {
    detached(py, move || odegrud::ensemble::export_ensemble(&runs, &out)).map_err(|e| to_py(Step::Model, e))
}

/// An exported model file's card (channels, tasks, config, provenance) and, for a model
/// trained on a dataset card, that card (the format `predict` reads), as JSON
/// `{"card": ..., "members": [...], "dataset": ... or null}` (`members`: every member's
/// card, one for a single model; `card` is the first); checks the file's checksum as `predict` does.
#[pyfunction]
fn model_card(py: Python<'_>, model: PathBuf) -> PyResult<String> {
    detached(py, move || -> anyhow::Result<String> {
        let m = odegrud::ensemble::ModelFile::load(&model, &candle_core::Device::Cpu)?;
        let card = &m.lead().card;
        let dataset = odegrud::train::session::model_dataset_card(card, &model.display().to_string())?;
        let members: Vec<_> = m.members.iter().map(|t| &t.card).collect();
        Ok(serde_json::json!({"card": card, "members": members, "dataset": dataset.map(|d| d.card)}).to_string())
    })
    .map_err(|e| to_py(Step::Model, e))
}

/// `odegrud predict --json`: per-record probabilities of an exported model for the records
/// under `path` (PhysioNet record files, or an observations table in the format of the
/// dataset card the model carries). Returns (task names, record ids, probabilities flat
/// in record-major order).
#[pyfunction]
#[pyo3(signature = (model, path, lenient = false))]
fn predict(py: Python<'_>, model: PathBuf, path: PathBuf, lenient: bool) -> PyResult<(Vec<String>, Vec<u32>, Vec<f64>)> {
    // One thread for both steps (a loaded model does not cross threads); the error says which failed.
    detached(py, move || -> Result<_, (Step, anyhow::Error)> {
        let loaded = odegrud::ensemble::ModelFile::load(&model, &candle_core::Device::Cpu).map_err(|e| (Step::Model, e))?;
        let (names, rows) = odegrud::cli::predict::predict_with(&loaded, &model, &path, lenient).map_err(|e| (Step::Predict, e))?;
        let ids = rows.iter().map(|(id, _)| *id).collect();
        let probs = rows.into_iter().flat_map(|(_, p)| p).collect();
        Ok((names, ids, probs))
    })
    .map_err(|(step, e)| to_py(step, e))
}

/// `odegrud predict --label-times` of a model of per-time labels: the task names, and per
/// prediction row its record id, time (hours) and K probabilities (flattened).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn predict_at_times(py: Python<'_>, model: PathBuf, path: PathBuf, label_times: PathBuf, lenient: bool) -> PyResult<(Vec<String>, Vec<u32>, Vec<f32>, Vec<f64>)> {
    detached(py, move || -> Result<_, (Step, anyhow::Error)> {
        let loaded = odegrud::ensemble::ModelFile::load(&model, &candle_core::Device::Cpu).map_err(|e| (Step::Model, e))?;
        let (names, rows) =
            odegrud::cli::predict::predict_at_times_with(&loaded, &model, &path, &label_times, lenient).map_err(|e| (Step::Predict, e))?;
        let ids = rows.iter().map(|r| r.0).collect();
        let times = rows.iter().map(|r| r.1).collect();
        let probs = rows.into_iter().flat_map(|r| r.2).collect();
        Ok((names, ids, times, probs))
    })
    .map_err(|(step, e)| to_py(step, e))
}

/// The library's version (the `odegrud --version` of the same build).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _odegrud(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Runs trained from Python draw their curves.svg as the CLI's do.
    odegrud::plots::run_curves::install();
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(prepare_card, m)?)?;
    m.add_function(wrap_pyfunction!(prepare_physionet, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(export, m)?)?;
    m.add_function(wrap_pyfunction!(export_ensemble, m)?)?;
    m.add_function(wrap_pyfunction!(model_card, m)?)?;
    m.add_function(wrap_pyfunction!(predict, m)?)?;
    m.add_function(wrap_pyfunction!(predict_at_times, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(columns::write_observations, m)?)?;
    m.add_class::<session::TrainSession>()?;
    Ok(())
}
