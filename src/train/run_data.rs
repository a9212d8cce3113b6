//! The data one run sees ([`RunData`]): its fold's index sets, its channels and their
//! normalisation, its labels and the model card made from them.

use anyhow::{bail, Context, Result};

use super::checkpoint::ModelCard;
use super::config::{ExperimentConfig, Problem};
use super::logit_offsets::LogitOffsets;
use super::provenance::Provenance;
use super::training_data::TrainingData;
use crate::data::batch::ChannelView;
use crate::data::{PreparedData, Sequence};
use crate::models::Dims;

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
        Ok(Self { data, view, card, train: split.train.clone(), val: split.val.clone(), test: split.test.clone(), logit_offsets: None })
    }

    pub(super) fn seqs(&self, idx: &[usize]) -> Vec<&'a Sequence> {
        idx.iter().map(|&i| &self.data.sequences[i]).collect()
    }

    pub(super) fn labels(&self, idx: &[usize]) -> Vec<Vec<f32>> {
        idx.iter().map(|&i| task_labels(&self.data.labels[i], self.card.config.data.problem)).collect()
    }
}

/// The label row of one record for a problem.
pub fn task_labels(all: &[f32], problem: Problem) -> Vec<f32> {
    match problem {
        Problem::Mortality => vec![all[0]],
        Problem::Multitask | Problem::Card => all.to_vec(),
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
