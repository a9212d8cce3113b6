//! Training throughput: samples per second of the optimisation loop alone (no
//! validation, no checkpoints), for comparing implementations and models.

use anyhow::Result;
use serde::Serialize;

use super::config::ExperimentConfig;
use super::optim::Adam;
use super::run_data::RunData;
use super::trainer::train_pass;
use crate::data::PreparedData;
use crate::models::Instance;
use crate::util::gemm::flops_so_far;
use crate::util::mem::peak_rss_bytes;

/// One JSON line of `odegrud bench-train`.
#[derive(Debug, Clone, Serialize)]
pub struct ThroughputReport {
    #[serde(rename = "impl")]
    pub implementation: String,
    pub model: String,
    pub samples_per_sec: f64,
    pub epochs: usize,
    pub n_train: usize,
    pub seconds: f64,
    pub threads: usize,
    /// Right-hand-side evaluations per epoch (forward passes; 0 for discrete models).
    pub nfe_per_epoch: f64,
    /// GFLOP per epoch in the fused kernels' matrix products ([`crate::util::gemm::flops_so_far`]).
    pub gemm_gflop_per_epoch: f64,
    pub peak_rss_mib: f64,
    /// Label rows per epoch (an online problem: every label time of the training stays).
    pub label_rows: usize,
}

/// Trains `epochs` epochs on the config's training fold and times them; `as_windows` (an
/// online problem only) gives each label row its own window ([`RunData::as_windows`]).
pub fn measure_throughput(cfg: &ExperimentConfig, data: &PreparedData, epochs: usize, as_windows: bool) -> Result<ThroughputReport> {
    if epochs == 0 {
        // Zero epochs time nothing: "0 samples/s" would read as a measurement.
        anyhow::bail!("--epochs 0 times nothing: give at least 1 (the default is 2)");
    }
    std::env::set_var("RAYON_NUM_THREADS", cfg.training.threads.to_string());
    let mut rd = RunData::new(cfg, data)?;
    if as_windows && !rd.is_online() {
        anyhow::bail!("--as-windows gives each label row of an online problem its own window; data.problem = {} has one row per stay", cfg.data.problem.name());
    }
    rd.as_windows = as_windows;
    let inst = Instance::new(&cfg.model, &rd.card.dims, cfg.training.seed, &candle_core::Device::Cpu)?;
    let mut adam = Adam::new(inst.named_vars(), &cfg.optimizer)?;
    let (mut seconds, mut samples, mut nfe) = (0f64, 0usize, 0usize);
    let flops_before = flops_so_far();
    for epoch in 0..epochs {
        let pass = train_pass(cfg, &rd, &inst, &mut adam, epoch, None, |_| std::ops::ControlFlow::Continue(()))?;
        seconds += pass.seconds;
        samples += pass.samples;
        nfe += pass.solver.nfe;
        eprintln!("bench epoch {}/{epochs}: {:.1}s, {:.0} samples/s", epoch + 1, pass.seconds, pass.samples as f64 / pass.seconds);
    }
    Ok(ThroughputReport {
        implementation: if as_windows { "odegrud (one window per label row)".into() } else { "odegrud".into() },
        model: cfg.model.label(),
        samples_per_sec: samples as f64 / seconds.max(1e-9),
        epochs,
        n_train: rd.train.len(),
        seconds,
        threads: cfg.training.threads,
        nfe_per_epoch: nfe as f64 / epochs.max(1) as f64,
        gemm_gflop_per_epoch: (flops_so_far() - flops_before) as f64 / 1e9 / epochs.max(1) as f64,
        peak_rss_mib: peak_rss_bytes().unwrap_or(0) as f64 / (1024.0 * 1024.0),
        label_rows: rd.labels(&rd.train).len(),
    })
}
