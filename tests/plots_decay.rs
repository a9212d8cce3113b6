//! Decay curves from trained weights: GRU-D's match its closed form, Extended
//! ODE-GRU-D's come from its decay ODE solves (the input decay never rising while a
//! variable stays unobserved), and models without decays have none.

use candle_core::Device;
use odegrud::models::{Dims, Instance, ModelConfig, ModelKind};
use odegrud::plots::decay_source::{decay_curves, hour_grid};

fn channels(d: usize) -> Vec<String> {
    (0..d).map(|i| format!("V{i}")).collect()
}

#[test]
fn grud_curves_are_its_closed_form_decays() {
    let dims = Dims { channels: 5, tasks: 1 };
    let cfg = ModelConfig::plain(ModelKind::Grud, 6);
    let inst = Instance::new(&cfg, &dims, 11, &Device::Cpu).unwrap();
    let weights = inst.snapshot().unwrap();
    let hours = hour_grid(48);
    let c = decay_curves(&cfg, &dims, &channels(5), &weights, &hours).unwrap().unwrap();
    let w: Vec<f32> = weights["front.decay_x.weight"].to_vec1().unwrap();
    let b: Vec<f32> = weights["front.decay_x.bias"].to_vec1().unwrap();
    let wh: Vec<Vec<f32>> = weights["front.decay_h.weight"].to_vec2().unwrap();
    let bh: Vec<f32> = weights["front.decay_h.bias"].to_vec1().unwrap();
    for d in 0..5 {
        for (i, &h) in hours.iter().enumerate() {
            let want = (-(w[d] as f64 * h + b[d] as f64).max(0.0)).exp();
            assert!((c.input[d][i] - want).abs() < 1e-5, "input V{d} at {h} h: {} vs {want}", c.input[d][i]);
            // Hidden: only variable d's delta is h; mean over the 6 units.
            let hidden = (0..6).map(|u| (-(wh[u][d] as f64 * h + bh[u] as f64).max(0.0)).exp()).sum::<f64>() / 6.0;
            assert!((c.hidden[d][i] - hidden).abs() < 1e-5, "hidden V{d} at {h} h");
        }
    }
}

#[test]
fn extended_curves_come_from_its_decay_odes_and_never_rise() {
    let dims = Dims { channels: 4, tasks: 1 };
    let cfg = ModelConfig::plain(ModelKind::ExtOdeGrud, 6);
    let inst = Instance::new(&cfg, &dims, 5, &Device::Cpu).unwrap();
    let c = decay_curves(&cfg, &dims, &channels(4), &inst.snapshot().unwrap(), &hour_grid(24)).unwrap().unwrap();
    for d in 0..4 {
        for curve in [&c.input[d], &c.hidden[d]] {
            assert!(curve.iter().all(|&g| (0.0..=1.0 + 1e-6).contains(&g)), "{curve:?}");
        }
        // The input rate a_x only grows with elapsed time. (The hidden decay maps a_h
        // through W_h, whose signs are free, so it may rise.)
        let input = &c.input[d];
        assert!(input.windows(2).all(|w| w[1] <= w[0] + 1e-6), "V{d} rises: {input:?}");
        assert!(c.input[d][24] < c.input[d][0], "V{d} decays at all");
    }
    // Models without decays have no curves.
    let plain = ModelConfig::plain(ModelKind::GruMean, 6);
    let inst = Instance::new(&plain, &dims, 5, &Device::Cpu).unwrap();
    assert!(decay_curves(&plain, &dims, &channels(4), &inst.snapshot().unwrap(), &hour_grid(24)).unwrap().is_none());
}
