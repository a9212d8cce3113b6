//! Observation dropout (`training.obs_dropout`): a training-time augmentation that hides
//! each observed value with probability p, as if that measurement had not been taken.
//!
//! It acts on the sequence, before masks, deltas and carried-forward values are made from
//! it, so every model sees a consistent record with fewer measurements (GRU-D's decays
//! grow where a value was hidden). A step whose values are all hidden is removed: the
//! grid holds only steps with an observation. A record keeps at least one observation, so
//! no training record becomes empty. Validation and test records are never thinned.

use crate::data::Sequence;
use crate::util::rng::Rng;

/// `seq` with each observation kept with probability 1 - `p`, drawn from `rng` in the
/// order (step, channel). `p = 0` returns an identical copy without drawing.
pub fn thin_observations(seq: &Sequence, p: f64, rng: &mut Rng) -> Sequence {
    if p <= 0.0 {
        return seq.clone();
    }
    let mut out = Sequence::empty(seq.record_id, seq.num_channels());
    for t in 0..seq.len() {
        let kept: Vec<(usize, f32)> = seq.step(t).filter(|_| rng.uniform() >= p).collect();
        if !kept.is_empty() {
            out.push_step(seq.times[t], kept);
        }
    }
    if out.observation_count() == 0 && seq.observation_count() > 0 {
        // Keep the first observation rather than hand the model an empty record.
        let first = (0..seq.len()).find(|&t| seq.step(t).next().is_some()).expect("an observation exists");
        out.push_step(seq.times[first], seq.step(first).take(1));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> Sequence {
        let mut s = Sequence::empty(7, 3);
        for t in 0..200 {
            s.push_step(t as f32, [(0, t as f32), (2, -(t as f32))]);
        }
        s
    }

    #[test]
    fn hides_about_p_of_the_values_and_keeps_the_rest_unchanged() {
        let seq = record();
        let out = thin_observations(&seq, 0.3, &mut Rng::new(1));
        let kept = out.observation_count() as f64 / seq.observation_count() as f64;
        assert!((kept - 0.7).abs() < 0.05, "kept {kept}");
        // Every kept value is the original one at its original time and channel.
        for t in 0..out.len() {
            let src = seq.times.iter().position(|&x| x == out.times[t]).expect("a time of the record");
            for (c, v) in out.step(t) {
                assert_eq!(seq.value(src, c), Some(v));
            }
            assert!(out.step(t).next().is_some(), "no empty step at {}", out.times[t]);
        }
        assert_eq!(out.record_id, 7);
    }

    #[test]
    fn zero_is_the_identity_and_a_record_never_loses_all_values() {
        let seq = record();
        assert_eq!(thin_observations(&seq, 0.0, &mut Rng::new(1)), seq);
        let all_but_one = thin_observations(&seq, 1.0, &mut Rng::new(1));
        assert_eq!(all_but_one.observation_count(), 1);
        assert_eq!(all_but_one.step(0).collect::<Vec<_>>(), vec![(0, 0.0)]);
    }

    #[test]
    fn the_same_stream_thins_the_same_way() {
        let seq = record();
        let a = thin_observations(&seq, 0.5, &mut Rng::derive(3, "obs-dropout-4"));
        let b = thin_observations(&seq, 0.5, &mut Rng::derive(3, "obs-dropout-4"));
        let c = thin_observations(&seq, 0.5, &mut Rng::derive(3, "obs-dropout-5"));
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
