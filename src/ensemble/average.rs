//! The ensemble's prediction, the mean of its members' probabilities (the deep-ensemble
//! rule; logits would weigh a confident member more), and its scores on shared records.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::train::evaluate::{score_predictions, Evaluation};

/// The element-wise mean of equally long probability vectors (one per member).
pub fn mean_probabilities(members: &[Vec<f64>]) -> Result<Vec<f64>> {
    let Some(first) = members.first() else { bail!("an ensemble needs at least one member") };
    if members.iter().any(|p| p.len() != first.len()) {
        bail!("the members gave different numbers of probabilities: {:?}", members.iter().map(Vec::len).collect::<Vec<_>>());
    }
    let n = members.len() as f64;
    Ok((0..first.len()).map(|i| members.iter().map(|p| p[i]).sum::<f64>() / n).collect())
}

/// The evaluation of the mean of `members`' predictions (each the evaluation of one run,
/// `runs[i]`, on the same records: the same ids, labels and tasks in the same order, which
/// is checked), with `bootstrap` resamples for the intervals as `odegrud evaluate` draws them.
pub fn average_evaluations(members: Vec<Evaluation>, runs: &[PathBuf], bootstrap: usize) -> Result<Evaluation> {
    let Some(first) = members.first() else { bail!("an ensemble needs at least one run") };
    for (eval, run) in members.iter().zip(runs).skip(1) {
        let same = eval.predictions.record_ids == first.predictions.record_ids
            && eval.predictions.tasks == first.predictions.tasks
            && eval.predictions.labels == first.predictions.labels
            // Online runs: the same label times too (rows are label rows).
            && eval.predictions.times == first.predictions.times;
        if !same {
            bail!(
                "{} scored {} and {} scored {}: an ensemble is scored on records every member is scored on; give runs \
                 of one fold (its seeds) for its test fold, or score another set with --records and --outcomes",
                runs[0].display(),
                first.scored,
                run.display(),
                eval.scored
            );
        }
    }
    let mut predictions = first.predictions.clone();
    predictions.probs = mean_probabilities(&members.iter().map(|e| e.predictions.probs.clone()).collect::<Vec<_>>())?;
    let scored = format!("{}, the mean of {} runs' probabilities", first.scored, members.len());
    score_predictions(predictions, scored, bootstrap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_is_taken_element_wise_and_unequal_members_are_refused() {
        let m = mean_probabilities(&[vec![0.2, 0.9], vec![0.4, 0.5]]).unwrap();
        assert!((m[0] - 0.3).abs() < 1e-15 && (m[1] - 0.7).abs() < 1e-15, "{m:?}");
        assert_eq!(mean_probabilities(&[vec![0.25, 0.5]]).unwrap(), vec![0.25, 0.5], "a member alone is itself");
        assert!(mean_probabilities(&[vec![0.1], vec![0.1, 0.2]]).is_err());
        assert!(mean_probabilities(&[]).is_err());
    }
}
