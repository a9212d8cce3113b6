//! The fused GRU-D kernel against the taped recurrence it replaces: the same
//! hidden states and the same gradient for every parameter, on a batch whose
//! sequences end at different steps (so padding is exercised) and whose decay
//! rates fall on both sides of zero (so both branches of relu are).

use crate::common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use common::*;
use odegrud::data::batch::Batch;
use odegrud::models::grud::grud::GruD;
use odegrud::models::layers::init::SeededInit;
use odegrud::models::gbdt::features::SummaryFeatures;
use odegrud::models::layers::readout::{batch_summary, pool_states, Readout};
use odegrud::models::{Dims, GrudConfig, ImputedGruConfig, ModelConfig};
use odegrud::util::rng::Rng;

const CHANNELS: usize = 5;
const HIDDEN: usize = 8;

/// [`ragged_sequences`] as a batch (identity normalisation).
fn ragged_batch() -> Batch {
    batch_of(&ragged_sequences(), 1, DType::F32)
}

/// Six irregular sequences of lengths 1 to 11 over five channels, about half observed.
fn ragged_sequences() -> Vec<odegrud::data::Sequence> {
    let mut rng = Rng::new(5);
    let seqs: Vec<_> = [4usize, 11, 1, 7, 11, 2]
        .iter()
        .enumerate()
        .map(|(id, &len)| {
            let mut time = 0.0f32;
            let rows: Vec<(f32, Vec<Option<f32>>)> = (0..len)
                .map(|_| {
                    time += 0.5 + 3.0 * rng.uniform() as f32;
                    let vals = (0..CHANNELS)
                        .map(|_| (rng.uniform() < 0.5).then(|| rng.normal() as f32))
                        .collect();
                    (time, vals)
                })
                .collect();
            sequence(id as u32, &rows)
        })
        .collect();
    seqs
}

/// A seeded GRU-D of `dtype`, with `model.fused` set to `fused`.
fn grud_with(varmap: &VarMap, dtype: DType, fused: Option<bool>) -> GruD {
    let vb = SeededInit::var_builder(varmap, 3, dtype, &Device::Cpu);
    let cfg = GrudConfig { hidden: HIDDEN, dropout: 0.0, fused: fused.unwrap_or(GrudConfig::default().fused), ..Default::default() };
    GruD::new(&cfg, &Dims { channels: CHANNELS, tasks: 1 }, vb).unwrap()
}

/// The default f32 GRU-D with [`spread_decay_rates`] applied.
fn grud_with_spread_decays(varmap: &VarMap) -> GruD {
    let model = grud_with(varmap, DType::F32, None);
    spread_decay_rates(varmap);
    model
}

/// Sets the input decays so that channel 0's rate stays negative at every step
/// (decay 1, zero gradient) and the others' turn positive after a few hours.
fn spread_decay_rates(varmap: &VarMap) {
    let data = varmap.data().lock().unwrap();
    let set = |name: &str, v: &[f32]| data[name].set(&Tensor::new(v, &Device::Cpu).unwrap()).unwrap();
    set("front.decay_x.weight", &[0.01, 0.3, 0.2, 0.1, 0.5]);
    set("front.decay_x.bias", &[-3.0, -0.2, 0.1, 0.4, -1.0]);
}

fn sorted_vars(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = varmap.data().lock().unwrap();
    let mut vars: Vec<_> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// max |a - b| / max(max |b|, floor).
fn relative_gap(a: &[f32], b: &[f32], floor: f32) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(floor, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max) / scale
}

#[test]
fn fused_kernel_matches_the_taped_recurrence_in_value_and_every_gradient() {
    let varmap = VarMap::new();
    let model = grud_with_spread_decays(&varmap);
    let batch = ragged_batch();
    // A loss that weighs every hidden unit of every patient differently.
    let mut rng = Rng::new(9);
    let weights: Vec<f32> = (0..batch.size() * HIDDEN).map(|_| rng.normal() as f32).collect();
    let weights = Tensor::from_vec(weights, (batch.size(), HIDDEN), &Device::Cpu).unwrap();

    let h_fused = model.encode_fused(&batch).unwrap();
    let h_taped = model.encode_taped(&batch).unwrap();
    assert_eq!(h_fused.dims(), &[batch.size(), HIDDEN]);
    let gap = relative_gap(&values(&h_fused), &values(&h_taped), 1e-3);
    assert!(gap < 1e-5, "hidden states differ by {gap} (relative)");

    let g_fused = (&h_fused * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    let g_taped = (&h_taped * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    assert_eq!(sorted_vars(&varmap).len(), 10, "GRU-D's eight recurrent parameters and the head's two");
    assert_front_gradients_match(&varmap, &g_fused, &g_taped);
}

/// Every `front.*` parameter's gradient is the same (relative 1e-4) in both, and not zero.
fn assert_front_gradients_match(varmap: &VarMap, g_fused: &candle_core::backprop::GradStore, g_taped: &candle_core::backprop::GradStore) {
    for (name, var) in sorted_vars(varmap).iter().filter(|(n, _)| n.starts_with("front.")) {
        let fused = values(g_fused.get(var.as_tensor()).unwrap_or_else(|| panic!("fused: no gradient for {name}")));
        let taped = values(g_taped.get(var.as_tensor()).unwrap_or_else(|| panic!("taped: no gradient for {name}")));
        assert!(taped.iter().any(|v| v.abs() > 1e-6), "{name}: the reference gradient is zero, the check would be vacuous");
        let gap = relative_gap(&fused, &taped, 1e-6);
        assert!(gap < 1e-4, "{name}: gradients differ by {gap} (relative)\nfused {fused:?}\ntaped {taped:?}");
    }
}

/// `readout: pooled` reads every step's state: the fused kernel's states (T, B, H) and
/// their gradient, through the pooling the head reads, match the taped scan's, the last
/// step's states are [`GruD::encode`]'s, and the mean and maximum differ from it.
#[test]
fn fused_states_match_the_taped_scan_in_value_and_every_gradient_through_the_pooled_readout() {
    let varmap = VarMap::new();
    let model = grud_with_spread_decays(&varmap);
    let batch = ragged_batch();
    let s_fused = model.states_fused(&batch).unwrap();
    let s_taped = model.states_taped(&batch).unwrap();
    assert_eq!(s_fused.dims(), &[batch.steps(), batch.size(), HIDDEN]);
    let gap = relative_gap(&values(&s_fused), &values(&s_taped), 1e-3);
    assert!(gap < 1e-5, "states differ by {gap} (relative)");
    assert_eq!(values(&s_fused.get(batch.steps() - 1).unwrap()), values(&model.encode_fused(&batch).unwrap()));

    let pooled_fused = pool_states(&s_fused, &batch).unwrap();
    let pooled_taped = pool_states(&s_taped, &batch).unwrap();
    assert_eq!(pooled_fused.dims(), &[batch.size(), 3 * HIDDEN]);
    let (last, mean) = (pooled_fused.narrow(1, 0, HIDDEN).unwrap(), pooled_fused.narrow(1, HIDDEN, HIDDEN).unwrap());
    assert_ne!(values(&last), values(&mean), "the mean of the states is not the last one");
    // Patient 2 has one real step: its mean and maximum are that step's state.
    let row2 = values(&pooled_fused.get(2).unwrap());
    assert_eq!(row2[..HIDDEN], row2[HIDDEN..2 * HIDDEN]);
    assert_eq!(row2[..HIDDEN], row2[2 * HIDDEN..]);

    let mut rng = Rng::new(11);
    let weights: Vec<f32> = (0..batch.size() * 3 * HIDDEN).map(|_| rng.normal() as f32).collect();
    let weights = Tensor::from_vec(weights, (batch.size(), 3 * HIDDEN), &Device::Cpu).unwrap();
    let g_fused = (&pooled_fused * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    let g_taped = (&pooled_taped * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    assert_front_gradients_match(&varmap, &g_fused, &g_taped);
}

/// A pooled GRU-D's head reads 3H inputs, and `readout: last` is not written into a saved
/// config (so configs saved before the key read back as written) while `pooled` is.
#[test]
fn a_pooled_grud_has_a_three_times_wider_head_and_saves_its_readout() {
    let varmap = VarMap::new();
    let vb = SeededInit::var_builder(&varmap, 3, DType::F32, &Device::Cpu);
    let cfg = GrudConfig { hidden: HIDDEN, dropout: 0.0, readout: Readout::Pooled, ..Default::default() };
    GruD::new(&cfg, &Dims { channels: CHANNELS, tasks: 2 }, vb).unwrap();
    let head = varmap.data().lock().unwrap()["head.linear.weight"].as_tensor().dims().to_vec();
    assert_eq!(head, vec![2, 3 * HIDDEN]);
    assert!(serde_json::to_string(&cfg).unwrap().contains(r#""readout":"pooled""#));
    assert!(!serde_json::to_string(&GrudConfig::default()).unwrap().contains("readout"));
}

/// `readout: summary`'s statistics, read from a padded batch, are the trees' summary
/// features of the same sequences (computed from the sequences themselves), scaled for the
/// head: ln(1 + count), hours in days, a never observed channel's NaN as 0.
#[test]
fn the_summary_readout_reads_the_trees_features_from_the_batch() {
    let seqs = ragged_sequences();
    let refs: Vec<_> = seqs.iter().collect();
    let names = (0..CHANNELS).map(|j| format!("c{j}")).collect();
    let trees = SummaryFeatures::new(names, vec![false; CHANNELS]);
    let want = trees.matrix(&refs, &identity_view(CHANNELS));
    let got = values(&batch_summary(&ragged_batch()).unwrap());
    assert_eq!(got.len(), want.len(), "(B, 8D + 3)");
    let stat_names = trees.names();
    for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
        let name = &stat_names[i % stat_names.len()];
        let w = if w.is_nan() {
            0.0
        } else if name.ends_with(".count") || name == "steps" || name == "observations" {
            w.ln_1p()
        } else if name.ends_with("_hours") {
            w / 24.0
        } else {
            w
        };
        assert!((g - w).abs() < 1e-5, "record {}, {name}: batch {g}, trees' {w}", i / stat_names.len());
    }
    assert!(want.iter().any(|v| v.is_nan()), "some channel of some stay is never observed");
}

/// A summary GRU-D's head reads H + 8D + 3 inputs and its config says so.
#[test]
fn a_summary_grud_has_a_head_as_wide_as_state_and_statistics() {
    let varmap = VarMap::new();
    let vb = SeededInit::var_builder(&varmap, 3, DType::F32, &Device::Cpu);
    let cfg = GrudConfig { hidden: HIDDEN, dropout: 0.0, readout: Readout::Summary, ..Default::default() };
    let model = GruD::new(&cfg, &Dims { channels: CHANNELS, tasks: 2 }, vb).unwrap();
    let head = varmap.data().lock().unwrap()["head.linear.weight"].as_tensor().dims().to_vec();
    assert_eq!(head, vec![2, HIDDEN + 8 * CHANNELS + 3]);
    let batch = ragged_batch();
    let input = values(&model.readout(&batch).unwrap());
    let width = HIDDEN + 8 * CHANNELS + 3;
    assert_eq!(&input[..HIDDEN], &values(&model.encode(&batch).unwrap())[..HIDDEN], "the state comes first");
    assert_eq!(&input[HIDDEN..width], &values(&batch_summary(&batch).unwrap())[..width - HIDDEN]);
    assert!(serde_json::to_string(&cfg).unwrap().contains(r#""readout":"summary""#));
}

#[test]
fn input_decay_gradient_is_zero_exactly_where_the_rate_stays_negative() {
    // Channel 0's rate 0.01 delta - 3 stays below zero (deltas here are under 40 h),
    // so its decay is the constant 1 and its parameters get no gradient.
    let varmap = VarMap::new();
    let model = grud_with_spread_decays(&varmap);
    let batch = ragged_batch();
    let h = model.encode_fused(&batch).unwrap();
    let grads = h.sum_all().unwrap().backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let g_bias = values(grads.get(data["front.decay_x.bias"].as_tensor()).unwrap());
    assert_eq!(g_bias[0], 0.0, "channel 0 never decays, its bias gradient must be 0");
    assert!(g_bias[3] != 0.0, "channel 3 decays, its bias gradient must not be 0");
}

#[test]
fn fused_false_in_the_config_selects_the_taped_path() {
    let varmap = VarMap::new();
    let model = grud_with(&varmap, DType::F32, Some(false));
    let batch = ragged_batch();
    let taped = values(&model.encode_taped(&batch).unwrap());
    assert_eq!(values(&model.encode(&batch).unwrap()), taped);
    // The fused kernel rounds differently, so the equality above says which path ran.
    let fused = values(&model.encode_fused(&batch).unwrap());
    assert_ne!(fused, taped, "the two paths round differently; equal values would mean one path ran twice");
}

#[test]
fn f64_models_take_the_taped_path() {
    // The fused kernel is f32 only; f64 (the gradient checks' dtype) must still work.
    let varmap = VarMap::new();
    let model = grud_with(&varmap, DType::F64, None);
    let batch = ragged_batch().to_dtype(DType::F64).unwrap();
    let h = model.encode(&batch).unwrap();
    assert_eq!(h.dtype(), DType::F64);
    let taped = model.encode_taped(&batch).unwrap();
    let diff = (h - taped).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f64>().unwrap();
    assert_eq!(diff, 0.0);
}

/// GRU-Mean, -Forward and -Simple run their GRU as one fused scan
/// (`src/models/layers/gru_scan_fused.rs`): the same loss, logits and every gradient as
/// the step-by-step taped cell (`model.fused: false`), on a ragged real set-a batch.
#[test]
fn the_imputation_baselines_fused_scan_matches_their_taped_recurrence() {
    let data = common::seta::prepared(60);
    let batch = common::seta::batch(&data, 12, DType::F32);
    assert!(batch.lengths.iter().any(|&l| l < batch.steps()), "the batch should be ragged");
    let (fused, taped) = (ImputedGruConfig { hidden: 16, dropout: 0.2, fused: true }, ImputedGruConfig { hidden: 16, dropout: 0.2, fused: false });
    for make in [ModelConfig::GruMean, ModelConfig::GruForward, ModelConfig::GruSimple] {
        let (f, t) = (make(fused.clone()), make(taped.clone()));
        assert_fused_matches_taped(&f, &t, &batch, &f.label(), 1e-4);
    }
}
