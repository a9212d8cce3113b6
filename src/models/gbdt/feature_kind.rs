//! Which features a tree model reads ([`TreeFeatures`]): one row per stay (the stay-level
//! problems' [`SummaryFeatures`]) or one row per label time ([`OnlineFeatures`], the online
//! problems'). A saved model records its kind (`online_features` among its weights, see
//! [`super::gbdt`]), so a loaded model computes the features it was trained on.

use anyhow::{bail, Result};

use super::features::SummaryFeatures;
use super::online_features::OnlineFeatures;
use crate::data::batch::ChannelView;
use crate::data::Sequence;

/// A tree model's input features.
#[derive(Debug, Clone, PartialEq)]
pub enum TreeFeatures {
    /// One row per stay: statistics of the whole stay.
    Summary(SummaryFeatures),
    /// One row per label time: statistics of the steps before it.
    Online(OnlineFeatures),
}

impl From<SummaryFeatures> for TreeFeatures {
    fn from(f: SummaryFeatures) -> Self {
        TreeFeatures::Summary(f)
    }
}

impl From<OnlineFeatures> for TreeFeatures {
    fn from(f: OnlineFeatures) -> Self {
        TreeFeatures::Online(f)
    }
}

impl TreeFeatures {
    /// Number of columns F.
    pub fn width(&self) -> usize {
        match self {
            TreeFeatures::Summary(f) => f.width(),
            TreeFeatures::Online(f) => f.width(),
        }
    }

    /// (F,) column names.
    pub fn names(&self) -> Vec<String> {
        match self {
            TreeFeatures::Summary(f) => f.names(),
            TreeFeatures::Online(f) => f.names(),
        }
    }

    /// (D,) which channels are static.
    pub fn static_mask(&self) -> &[bool] {
        match self {
            TreeFeatures::Summary(f) => f.static_mask(),
            TreeFeatures::Online(f) => f.static_mask(),
        }
    }

    /// Whether the rows are per label time.
    pub fn is_online(&self) -> bool {
        matches!(self, TreeFeatures::Online(_))
    }

    /// (N, F) one row per sequence: the summary of the stay, or (online features) the row
    /// at the end of the stay, when every step is seen.
    pub fn stay_matrix(&self, seqs: &[&Sequence], view: &ChannelView) -> Result<Vec<f32>> {
        match self {
            TreeFeatures::Summary(f) => {
                if view.width() != f.static_mask().len() {
                    bail!("summary features over {} channels, but the view gives {}", f.static_mask().len(), view.width());
                }
                Ok(f.matrix(seqs, view))
            }
            TreeFeatures::Online(f) => {
                let times: Vec<Vec<f32>> = seqs.iter().map(|s| vec![f.end_of_stay(s)]).collect();
                f.matrix(seqs, &times, view)
            }
        }
    }

    /// (R, F) one row per label time of each sequence (sequence order, then time order).
    /// Only online features have rows inside a stay.
    pub fn label_time_matrix(&self, seqs: &[&Sequence], times: &[Vec<f32>], view: &ChannelView) -> Result<Vec<f32>> {
        match self {
            TreeFeatures::Online(f) => f.matrix(seqs, times, view),
            TreeFeatures::Summary(_) => bail!(
                "this tree model reads one summary row per stay (a stay-level problem's model): it cannot predict at label times inside a stay"
            ),
        }
    }
}
