//! Where the observations of online test stays arrive, for the risk trajectories: per
//! record, each step's time and how many values it holds, read from the runs' data cache.
//! A trajectory then marks the label hours whose prediction reads new observations, so a
//! reader sees the risk move where data arrives.

use std::collections::HashMap;

use crate::data::PreparedData;

/// Each record's steps: `(bin start in hours, values observed in the bin)`, in time order.
#[derive(Debug, Clone, Default)]
pub struct Observations {
    pub steps: HashMap<u32, Vec<(f32, usize)>>,
    /// Bin width in hours: a step at s is read by the label times from s + bin_hours on.
    pub bin_hours: f32,
}

impl Observations {
    /// The steps of every sequence of `data`, prepared at `resolution_minutes`.
    pub fn of(data: &PreparedData, resolution_minutes: u32) -> Self {
        let steps = data
            .sequences
            .iter()
            .map(|s| (s.record_id, (0..s.len()).map(|t| (s.times[t], s.step(t).count())).collect()))
            .collect();
        Self { steps, bin_hours: resolution_minutes as f32 / 60.0 }
    }

    /// For `record`'s label times `times` (ascending), how many values each label reads that
    /// the label before it did not (the steps whose bins end in (previous time, time]);
    /// None when the record is not in the data.
    pub fn new_values_at(&self, record: u32, times: &[f32]) -> Option<Vec<usize>> {
        let steps = self.steps.get(&record)?;
        let read_by = |t: f32| steps.partition_point(|&(s, _)| s + self.bin_hours <= t + 1e-6);
        let mut before = 0;
        Some(
            times
                .iter()
                .map(|&t| {
                    let now = read_by(t); // never below `before`: the times ascend
                    let new = steps[before..now].iter().map(|&(_, n)| n).sum();
                    before = now;
                    new
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_label_counts_the_values_of_the_bins_that_ended_since_the_label_before() {
        let mut steps = HashMap::new();
        steps.insert(7, vec![(0.0, 3), (1.0, 1), (4.0, 2), (4.5, 5)]);
        let obs = Observations { steps, bin_hours: 0.5 };
        // Bins end at 0.5, 1.5, 4.5 and 5.0.
        assert_eq!(obs.new_values_at(7, &[1.0, 2.0, 3.0, 4.5, 6.0]), Some(vec![3, 1, 0, 2, 5]));
        assert_eq!(obs.new_values_at(7, &[0.25]), Some(vec![0]));
        assert_eq!(obs.new_values_at(8, &[1.0]), None);
    }
}
