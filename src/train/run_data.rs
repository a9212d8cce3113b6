//! The data one run sees ([`RunData`]): its fold's index sets, its channels and their
//! normalisation, its labels and the model card made from them.

use anyhow::{bail, Context, Result};

use super::checkpoint::ModelCard;
use super::config::{ExperimentConfig, Problem};
use super::logit_offsets::LogitOffsets;
use super::provenance::Provenance;
use super::training_data::TrainingData;
use candle_core::Device;

use crate::data::batch::{Batch, ChannelView, LabelPoints};
use crate::data::online::{steps_seen, OnlineLabels};
use crate::data::{PreparedData, Sequence};
use crate::models::{batch_for, Classifier, Dims};

/// The data a run sees: channel view, labels and the fold's index sets.
pub struct RunData<'a> {
    pub data: &'a PreparedData,
    pub view: ChannelView,
    pub card: ModelCard,
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub test: Vec<usize>,
    /// A residual stack's tree logits, added to the neural member's (none otherwise).
    pub logit_offsets: Option<LogitOffsets>,
    /// An online problem's label rows per prepared sequence (none for a stay-level
    /// problem); the index sets then hold only the stays that have rows.
    pub online: Option<OnlineLabels>,
    /// Benchmarks only (`bench-train --as-windows`): an online problem's label rows each as
    /// its own sample, the window that ends at its time (the way a stay-level model is
    /// given per-time labels, one MEDS label row per window), instead of one pass per stay.
    pub as_windows: bool,
}

impl<'a> RunData<'a> {
    /// Selects the config's fold, channels and normalisation from prepared data.
    pub fn new(cfg: &ExperimentConfig, data: &'a PreparedData) -> Result<Self> {
        let fold = cfg.training.fold;
        let split = data.folds.get(fold).with_context(|| {
            let n = data.folds.len();
            format!("training.fold = {fold}, but the prepared data has {n} folds: valid folds are 0 to {}", n.saturating_sub(1))
        })?;
        let view = channel_view(cfg, data, fold)?;
        let problem = cfg.data.problem;
        let task_names = problem.task_names(&data.label_names);
        let card = ModelCard {
            config: cfg.clone(),
            channels: view.columns.iter().map(|&c| data.channels[c].clone()).collect(),
            mean: view.mean.clone(),
            std: view.std.clone(),
            dims: Dims { channels: view.width(), tasks: task_names.len() },
            task_names,
            data: Some(TrainingData::of_fit(data, &[split.train.as_slice(), split.val.as_slice()].concat())),
            provenance: Some(Provenance::current()),
            dataset_card: super::session::dataset_card_text(cfg)?,
        };
        let online = problem.online_labels(data)?;
        let has_rows = |idx: &[usize]| -> Vec<usize> {
            match &online {
                Some(o) => idx.iter().copied().filter(|&i| !o.rows[i].is_empty()).collect(),
                None => idx.to_vec(),
            }
        };
        let (train, val, test) = (has_rows(&split.train), has_rows(&split.val), has_rows(&split.test));
        for (name, set) in [("training", &train), ("validation", &val), ("test", &test)] {
            if set.is_empty() {
                bail!("fold {fold}'s {name} split has no stay with a label row for data.problem = {}", problem.name());
            }
        }
        Ok(Self { data, view, card, train, val, test, logit_offsets: None, online, as_windows: false })
    }

    /// Whether the run predicts at label times inside each stay.
    pub fn is_online(&self) -> bool {
        self.online.is_some()
    }

    /// An online run's label times of each sequence `idx` (hours, increasing).
    pub(super) fn label_times(&self, idx: &[usize]) -> Option<Vec<Vec<f32>>> {
        let o = self.online.as_ref()?;
        Some(idx.iter().map(|&i| o.rows[i].iter().map(|r| r.time).collect()).collect())
    }

    /// The batch of sequences `seqs` (the records `idx`, possibly thinned) that `model`
    /// reads: one label row per record, or in an online run one per label time.
    pub(super) fn batch(&self, model: &dyn Classifier, seqs: &[&Sequence], idx: &[usize], device: &Device) -> Result<Batch> {
        let Some(times) = self.label_times(idx) else {
            return Ok(batch_for(model, seqs, &self.labels(idx), &self.view, device)?);
        };
        let res = self.card.config.data.resolution_minutes;
        if self.as_windows {
            // Each label row's window as its own sequence (at least the first step).
            let windows: Vec<Sequence> =
                seqs.iter().zip(&times).flat_map(|(s, ts)| ts.iter().map(|&t| s.first_steps(steps_seen(s, t, res).max(1)))).collect();
            let refs: Vec<&Sequence> = windows.iter().collect();
            return Ok(batch_for(model, &refs, &self.labels(idx), &self.view, device)?);
        }
        let stay_rows = vec![vec![0f32; self.card.dims.tasks]; seqs.len()];
        let points = LabelPoints::of(seqs, &times, res);
        Ok(batch_for(model, seqs, &stay_rows, &self.view, device)?.at_label_points(points, &self.labels(idx))?)
    }

    pub(super) fn seqs(&self, idx: &[usize]) -> Vec<&'a Sequence> {
        idx.iter().map(|&i| &self.data.sequences[i]).collect()
    }

    /// The label rows of the records `idx`: one per record, or in an online run one per
    /// label time (record order, then time order).
    pub(super) fn labels(&self, idx: &[usize]) -> Vec<Vec<f32>> {
        match &self.online {
            Some(o) => idx.iter().flat_map(|&i| o.rows[i].iter().map(|r| r.labels.clone())).collect(),
            None => idx.iter().map(|&i| task_labels(&self.data.labels[i], self.card.config.data.problem)).collect(),
        }
    }
}

/// The label row of one record for a problem.
pub fn task_labels(all: &[f32], problem: Problem) -> Vec<f32> {
    match problem {
        Problem::Mortality => vec![all[0]],
        Problem::Multitask | Problem::Card | Problem::CardOnline => all.to_vec(),
        // A stay's label of an online problem is its last row's; callers that score
        // stays refuse online runs first (`evaluate`, the trees).
        Problem::MortalityOnline => vec![all[0]],
        Problem::AkiOnline => vec![f32::NAN],
    }
}

/// The model's input channels: all prepared channels minus `data.exclude_channels`.
pub fn channel_view(cfg: &ExperimentConfig, data: &PreparedData, fold: usize) -> Result<ChannelView> {
    for name in &cfg.data.exclude_channels {
        if !data.channels.iter().any(|c| c == name) {
            bail!("data.exclude_channels names `{name}`, which is not a channel; channels are: {}", data.channels.join(", "));
        }
    }
    let columns: Vec<usize> = (0..data.channels.len())
        .filter(|&c| !cfg.data.exclude_channels.contains(&data.channels[c]))
        .collect();
    if columns.is_empty() {
        bail!(
            "data.exclude_channels excludes all {} channels, which leaves the model no input channel: keep at least one",
            data.channels.len()
        );
    }
    let norm = data.normalizers.get(fold).context("no normaliser for this fold")?;
    Ok(ChannelView::new(columns, norm))
}
