//! `odegrud evaluate`: scores a run's best model on its test fold, or on any
//! PhysioNet-format set given by path, with the model's stored normalisation; given
//! several runs, the mean of their probabilities on the records they share ([`crate::ensemble`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::Device;

use crate::data::{long_format, meds};
use crate::data::parquet_text::is_parquet;
use crate::data::source::{file_sha256, records_checksum};
use crate::data::{DataArgs, InputChecksums, PrepSettings, PreparedData};
use crate::ensemble::{average_evaluations, first_repeated};
use crate::train::evaluate::{evaluate, evaluate_online, unseen_records, Evaluation};
use crate::train::metrics::check_bootstrap_count;
use crate::train::outputs::ensure_replaceable;
use crate::train::predictions::{is_predictions_file, Predictions, PREDICTIONS_FILE};
use crate::train::session::{config_where_run_is, input_checksums, load_data_with, model_dataset_card, prep_settings, TrainedModel};
use crate::util::stack::with_big_stack;

#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// Run folder written by `odegrud train`; repeat it (`--run A --run B ...`) to score the
    /// ensemble of those runs (the mean of their probabilities): the seeds of one fold on its
    /// test fold, or any runs on another set (--records).
    #[arg(long, required = true)]
    pub run: Vec<PathBuf>,
    /// --records and --outcomes score every record of that set instead of the test fold
    /// (unless they are the run's own training data: then its test fold; for a model trained
    /// on a dataset card: an observations and an outcomes table in its format);
    /// --data-dir locates the run's own data (else its data.dir, else PHYSIONET_DIR).
    /// The run's test fold is scored only on the data recorded in its model.json.
    #[command(flatten)]
    pub data: DataArgs,
    /// With --records: leave out (and count) the records the run was trained or validated
    /// on, instead of refusing a set that holds some.
    #[arg(long)]
    pub exclude_trained: bool,
    /// Bootstrap resamples for the 95% intervals (at least 20).
    #[arg(long, default_value_t = 1000)]
    pub bootstrap: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write the per-record predictions scored to this CSV file:
    /// record_id,fold,label_<task>...,prob_<task>... (fold empty for another set).
    #[arg(long, value_name = "FILE.csv")]
    pub predictions: Option<PathBuf>,
}

pub fn run(args: EvaluateArgs) -> Result<()> {
    let predictions_path = args.predictions.clone();
    if let Some(path) = &predictions_path {
        // Before scoring: a path that would destroy a file odegrud did not write is refused first.
        let allowed = [PREDICTIONS_FILE];
        let ours = if is_parquet(path) { meds::predictions::is_predictions_file } else { is_predictions_file };
        ensure_replaceable(path, "a predictions file", &allowed, ours, "--predictions")?;
    }
    let run_dir = args.run[0].clone();
    let report = with_big_stack(move || score(&args).map(|r| (r, args.json)))?;
    let (eval, json) = report;
    if let Some(path) = &predictions_path {
        if is_parquet(path) {
            write_meds_predictions(&run_dir, path, &eval.predictions)?;
        } else {
            eval.predictions.write(path)?;
        }
        eprintln!("wrote {} predictions to {}", eval.predictions.record_ids.len(), path.display());
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&eval)?);
    } else {
        println!("{}: n = {}, positives = {}", eval.scored, eval.n, eval.positives);
        println!("{:<28} {:>7} {:>17} {:>7} {:>17}", "task", "AUROC", "95% CI", "AUPRC", "95% CI");
        for (name, t) in &eval.tasks {
            println!(
                "{:<28} {:>7.4} [{:.4}, {:.4}] {:>7.4} [{:.4}, {:.4}]",
                name, t.metrics.auroc, t.auroc_ci95.lo, t.auroc_ci95.hi, t.metrics.auprc, t.auprc_ci95.lo, t.auprc_ci95.hi
            );
        }
        if eval.tasks.len() > 1 {
            println!("{:<28} {:>7.4} {:>17} {:>7.4}", "mean", eval.auroc, "", eval.auprc);
        }
    }
    Ok(())
}

/// `--predictions FILE.parquet` of a model trained on a MEDS card: the schema
/// `meds-evaluation` reads, the samples named by their subject and prediction time.
fn write_meds_predictions(run: &Path, path: &Path, preds: &Predictions) -> Result<()> {
    let model = TrainedModel::from_run(run, &Device::Cpu)?;
    let card = model_dataset_card(&model.card, &run.display().to_string())?.filter(|c| c.meds().is_some());
    let Some(card) = card else {
        anyhow::bail!(
            "{}: a .parquet predictions file is MEDS's schema, for models trained on a meds: dataset card; \
             this run was not: write --predictions FILE.csv",
            path.display()
        );
    };
    if card.is_online() {
        // Per-time labels: each (sample, row) is one label row of the task's files.
        let keys = meds::online_keys(&card)?;
        let rows = online_row_keys(&keys, &preds.record_ids)?;
        let ids: Vec<u32> = (0..rows.len() as u32).collect();
        return meds::predictions::write(path, &rows, &ids, Some(&preds.labels), &preds.probs);
    }
    let keys = meds::sample_keys(&card)?;
    meds::predictions::write(path, &keys, &preds.record_ids, Some(&preds.labels), &preds.probs)
}

/// The (subject_id, prediction_time) of each online prediction row: `record_ids` name each
/// row's episode, whose rows come in time order, as `keys[episode]` lists them.
fn online_row_keys(keys: &[Vec<(i64, i64)>], record_ids: &[u32]) -> Result<Vec<(i64, i64)>> {
    let mut out = Vec::with_capacity(record_ids.len());
    for run in record_ids.chunk_by(|a, b| a == b) {
        let episode = keys.get(run[0] as usize).filter(|k| k.len() == run.len()).with_context(|| {
            format!("sample {} has {} prediction rows, but the card's labels give it another count: the labels changed", run[0], run.len())
        })?;
        out.extend_from_slice(episode);
    }
    Ok(out)
}

/// What `evaluate` scores and prints (the Python package's `Run.evaluate` calls it too):
/// one run's evaluation, or that of the mean of several runs' probabilities.
pub fn score(args: &EvaluateArgs) -> Result<crate::train::evaluate::Evaluation> {
    check_bootstrap_count(args.bootstrap, "--bootstrap")?;
    if let Some(twice) = first_repeated(&args.run) {
        anyhow::bail!("--run {} is given twice: each run is one member of the ensemble", twice.display());
    }
    let members = args.run.iter().map(|run| score_run(args, run)).collect::<Result<Vec<_>>>()?;
    match members.len() {
        1 => Ok(members.into_iter().next().expect("one evaluation")),
        _ => average_evaluations(members, &args.run, args.bootstrap),
    }
}

/// One run's evaluation, as `args` asks.
fn score_run(args: &EvaluateArgs, run: &Path) -> Result<Evaluation> {
    let model = TrainedModel::from_run(run, &Device::Cpu)?;
    let cfg = &model.card.config;
    match (&args.data.records, &args.data.outcomes) {
        (Some(records), Some(outcomes)) => {
            let given = InputChecksums { records_sha256: records_checksum(records)?, outcomes_sha256: file_sha256(outcomes)? };
            if model.card.data.as_ref().is_some_and(|d| d.same_inputs(&given)) {
                eprintln!("{} and {} are the run's training data: scoring its test fold only", records.display(), outcomes.display());
                let data = PreparedData::prepare(records, outcomes, &prep_settings(cfg))?;
                return own_test_fold(args, run, &model, &data, records.display().to_string());
            }
            let settings = PrepSettings { resolution_minutes: cfg.data.resolution_minutes, lenient: cfg.data.lenient, ..PrepSettings::default() };
            let data = match model_dataset_card(&model.card, &run.display().to_string())? {
                // A long-format model scores files in its card's format, over the model's channels.
                Some(card) if card.meds().is_some() => anyhow::bail!(
                    "the model was trained on the MEDS card {}: --records/--outcomes are long-format tables; to score \
                     another MEDS dataset or task, train on (or write) a card for it",
                    card.path.display()
                ),
                Some(card) => {
                    let spec = long_format::fixed_spec(&card, &model.card.channels);
                    long_format::prepare_files(&card, records, None, outcomes, spec, &settings)?
                }
                None => PreparedData::prepare(records, outcomes, &settings)?,
            };
            let run_name = run.display().to_string();
            let (idx, scored) = unseen_records(&model, &data, &records.display().to_string(), args.exclude_trained, &run_name)?;
            evaluate(&model, &data, &idx, scored, args.bootstrap)
        }
        (None, None) => {
            let cfg = &config_where_run_is(cfg, run);
            let card = model_dataset_card(&model.card, &run.display().to_string())?;
            // Before load_data: other data is refused before it replaces the run's cache.
            if let Some(trained_on) = &model.card.data {
                let (given, found) = input_checksums(cfg, &args.data, card.as_ref())?;
                trained_on.ensure_inputs(&given, &found, &run.display().to_string())?;
            }
            let of = match &card {
                Some(card) => format!("dataset {}", card.name()),
                None => format!("set {}", cfg.data.set),
            };
            let data = load_data_with(cfg, &args.data, card)?;
            own_test_fold(args, run, &model, &data, of)
        }
        _ => anyhow::bail!("--records and --outcomes go together: give both to score another set, or neither for the test fold"),
    }
}

/// The run's test fold, after checking that `data` is what the run was trained on.
fn own_test_fold(args: &EvaluateArgs, run: &Path, model: &TrainedModel, data: &PreparedData, of: String) -> Result<Evaluation> {
    match &model.card.data {
        Some(trained_on) => trained_on.ensure_matches(data, &run.display().to_string())?,
        None => eprintln!(
            "warning: {}/model.json does not record its training data (written by an older version): \
             cannot check that this is the data it was trained on",
            run.display()
        ),
    }
    let fold = model.card.config.training.fold;
    let test = match data.folds.get(fold) {
        Some(f) => f.test.clone(),
        None => anyhow::bail!("the run's fold {fold} is not among the data's {} folds", data.folds.len()),
    };
    if model.card.config.data.problem.is_online() {
        return evaluate_online(model, data, &test, Some(fold), format!("label times of test fold {fold} of {of}"), args.bootstrap);
    }
    let mut eval = evaluate(model, data, &test, format!("test fold {fold} of {of}"), args.bootstrap)?;
    eval.predictions.folds = vec![Some(fold); test.len()];
    Ok(eval)
}
