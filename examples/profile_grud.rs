//! Where a GRU-D (or, with the argument `ode`, an ODE-GRU-D) training batch spends its
//! time: batch building, forward, backward, optimiser step (release build, 1 thread).
//! `cargo run --release --example profile_grud [ode]`; reads PHYSIONET_DIR (default
//! ../shared/data/physionet2012) and the cache in checkpoints/cache/.

use std::time::Instant;
use candle_core::Device;
use odegrud::data::batch::{Batch, ChannelView};
use odegrud::data::{PrepSettings, PreparedData, Sequence};
use odegrud::models::{Dims, ForwardCtx, Instance, ModelConfig, ModelKind};
use odegrud::train::loss::bce_with_logits;
use odegrud::train::optim::Adam;
use odegrud::train::config::OptimizerConfig;
use odegrud::util::rng::Rng;
fn main() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let dir = std::path::PathBuf::from(std::env::var("PHYSIONET_DIR").unwrap_or_else(|_| "../shared/data/physionet2012".into()));
    std::fs::create_dir_all("checkpoints/cache").unwrap();
    let data = PreparedData::load_or_prepare(&dir.join("set-a.tar.gz"), &dir.join("Outcomes-a.txt"), std::path::Path::new("checkpoints/cache/set-a-60min-split0.h5"), &PrepSettings::default()).unwrap();
    let view = ChannelView::new((0..41).collect(), &data.normalizers[0]);
    let kind = match std::env::args().nth(1).as_deref() { Some("ode") => ModelKind::OdeGrud, _ => ModelKind::Grud };
    let inst = Instance::new(&ModelConfig::plain(kind, 64), &Dims { channels: 41, tasks: 1 }, 0, &Device::Cpu).unwrap();
    let mut adam = Adam::new(inst.named_vars(), &OptimizerConfig { lr: 1e-3, weight_decay: 0.0, beta1: 0.9, beta2: 0.999, eps: 1e-8, grad_clip: Some(1.0), schedule: Default::default() }).unwrap();
    let idx: Vec<usize> = data.folds[0].train.clone();
    let (mut tb, mut tf, mut tbw, mut ta) = (0.0, 0.0, 0.0, 0.0);
    let n = 30;
    let mut rng = Rng::new(0);
    for (i, chunk) in idx.chunks(64).take(n).enumerate() {
        let t0 = Instant::now();
        let seqs: Vec<&Sequence> = chunk.iter().map(|&i| &data.sequences[i]).collect();
        let labels: Vec<Vec<f32>> = chunk.iter().map(|&i| vec![data.labels[i][0]]).collect();
        let batch = Batch::new(&seqs, &labels, &view, &Device::Cpu).unwrap();
        let t1 = Instant::now();
        let mut ctx = ForwardCtx { train: true, rng: &mut rng, epoch: 0 };
        let out = inst.model.forward(&batch, &mut ctx).unwrap();
        let loss = bce_with_logits(&out.logits, &batch.labels).unwrap();
        let _ = loss.to_scalar::<f32>().unwrap();
        let t2 = Instant::now();
        let grads = loss.backward().unwrap();
        let t3 = Instant::now();
        adam.apply(&grads).unwrap();
        drop(grads); drop(loss); drop(out);
        let t4 = Instant::now();
        if i > 2 { tb += (t1-t0).as_secs_f64(); tf += (t2-t1).as_secs_f64(); tbw += (t3-t2).as_secs_f64(); ta += (t4-t3).as_secs_f64(); }
    }
    let k = (n - 3) as f64 * 1e-3;
    println!("per batch ms: build {:.2} forward {:.2} backward {:.2} adam+drop {:.2}", tb/k, tf/k, tbw/k, ta/k);
}
