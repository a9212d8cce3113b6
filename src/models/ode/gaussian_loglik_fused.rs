//! The Latent ODE's reconstruction term (MODELS.md 2.6) as one candle op: per sample,
//! the sum over observed entries of the Gaussian log-density of the data under the
//! decoder's mean, reading the batch's per-step data tensors where they are.
//!
//! Taped ([`super::latent_ode::masked_gaussian_loglik`]) it stacks the data into two
//! (B, T, D) tensors and keeps five more on the tape, and candle's backward pass also
//! computes and keeps gradients for the data tensors themselves: at 1-minute resolution
//! (T of 150) the largest part of that model's training memory besides the solver's tape,
//! so what most limits the adjoint's saving (issue 16). Here the tape keeps the
//! (B,) output only, and the backward pass recomputes the residual.
//!
//! With z = (x - mean) / std and P = m (-z^2 / 2 + log_norm), the op returns
//! `total_b = sum_{t, d} P[b, t, d]`, and from g = dL/dtotal, `dL/dmean = m g z / std`.
//! Both passes do candle's f32 operations in candle's order (the sum by candle's own
//! kernel; the backward pass step by step as candle's backward pass takes the taped
//! chain, `0 + ...` where candle accumulates into a fresh gradient), so the value and the
//! gradient equal the taped ones bit for bit and the study's records stay reproducible:
//! `tests/models_latent.rs` checks that, and that a wrong sign or factor fails.

use candle_core::{CpuStorage, CustomOp1, Device, Layout, Result, Shape, Tensor};

use crate::models::layers::fused_host::{f32_operand, tensor_f32, with_host_f32};

const OP: &str = "fused-masked-gaussian";

/// The op on the decoder's mean (B, T, D) -> per-sample totals (B,).
struct MaskedGaussianOp {
    batch: usize,
    width: usize,
    /// The data x (z-scored, 0 where unobserved) of each step, (B, D) each.
    xs: Vec<Tensor>,
    /// The mask (1 observed, 0 not) of each step, (B, D) each.
    ms: Vec<Tensor>,
    /// 1 / std and log_norm as the taped chain's affine maps round them to f32.
    inv_std: f32,
    log_norm: f32,
}

impl MaskedGaussianOp {
    fn steps(&self) -> usize {
        self.xs.len()
    }

    /// Calls `f(k, x, m)` for every sample b and step t with that row's D data values and
    /// mask entries, where k is the row's offset into a (B, T, D) row-major buffer.
    fn for_each_row(&self, mut f: impl FnMut(usize, &[f32], &[f32])) -> Result<()> {
        let (t_len, d) = (self.steps(), self.width);
        for t in 0..t_len {
            with_host_f32(&self.xs[t], |x| {
                with_host_f32(&self.ms[t], |m| {
                    for b in 0..self.batch {
                        let row = b * d..(b + 1) * d;
                        f((b * t_len + t) * d, &x[row.clone()], &m[row]);
                    }
                })
            })??;
        }
        Ok(())
    }

    /// `z = (x - mean) / std`, as the taped `(x - mean) / std` (an affine map by 1 / std) computes it.
    fn z(&self, x: f32, mean: f32) -> f32 {
        (x - mean) * self.inv_std + 0.0
    }

    /// The per-sample totals: P as the taped chain forms it, summed by candle's kernel.
    fn forward(&self, mean: &[f32]) -> Result<Vec<f32>> {
        let d = self.width;
        let mut p = vec![0f32; mean.len()];
        self.for_each_row(|k, x, m| {
            for j in 0..d {
                let z = self.z(x[j], mean[k + j]);
                p[k + j] = ((z * z) * -0.5 + self.log_norm) * m[j];
            }
        })?;
        Tensor::from_vec(p, (self.batch, self.steps() * d), &Device::Cpu)?.sum(1)?.to_vec1::<f32>()
    }

    /// dL/dmean from g = dL/dtotal (B,), step by step as candle's backward pass takes the
    /// taped chain: the sum, `* m`, the affine map by -1/2, the square, the affine map by
    /// 1 / std, and the subtraction.
    fn backward(&self, mean: &[f32], g: &[f32]) -> Result<Vec<f32>> {
        let (t_len, d) = (self.steps(), self.width);
        let mut d_mean = vec![0f32; mean.len()];
        self.for_each_row(|k, x, m| {
            let g_b = g[k / (t_len * d)];
            for j in 0..d {
                let g_p = 0.0 + g_b;
                let g_per = 0.0 + g_p * m[j];
                let g_sq = 0.0 + (g_per * -0.5 + 0.0);
                let z = self.z(x[j], mean[k + j]);
                let g_z = 0.0 + ((z * g_sq) * 2.0 + 0.0);
                let g_diff = 0.0 + (g_z * self.inv_std + 0.0);
                d_mean[k + j] = 0.0 - g_diff;
            }
        })?;
        Ok(d_mean)
    }
}

impl CustomOp1 for MaskedGaussianOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let mean = f32_operand(OP, "the mean", storage, layout, self.batch * self.steps() * self.width)?;
        Ok((CpuStorage::F32(self.forward(mean)?), Shape::from(self.batch)))
    }

    fn bwd(&self, mean: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let d_mean = with_host_f32(mean, |mean| with_host_f32(grad, |g| self.backward(mean, g)))???;
        Ok(Some(tensor_f32(d_mean, mean.dims())?))
    }
}

/// Per sample, the sum over observed entries of log N(x; mean, std^2), (B,), for the
/// decoder's `mean` (B, T, D) and the batch's step data `xs`, `ms` (T tensors of (B, D):
/// values 0 where unobserved, mask 1 observed and 0 not; not differentiated). Equal bit
/// for bit to the taped sum in [`super::latent_ode::masked_gaussian_loglik`]. f32 on the CPU.
pub fn fused_masked_gaussian_total(mean: &Tensor, xs: &[Tensor], ms: &[Tensor], std: f64) -> Result<Tensor> {
    let (batch, steps, width) = mean.dims3()?;
    if xs.len() != steps || ms.len() != steps {
        candle_core::bail!("{OP}: {} value and {} mask steps for a mean of {steps} steps", xs.len(), ms.len());
    }
    if let Some(bad) = xs.iter().chain(ms).find(|s| s.dims() != [batch, width]) {
        candle_core::bail!("{OP}: a step's data are {:?}, the mean's steps ({batch}, {width})", bad.dims());
    }
    let op = MaskedGaussianOp {
        batch,
        width,
        xs: xs.iter().map(Tensor::contiguous).collect::<Result<_>>()?,
        ms: ms.iter().map(Tensor::contiguous).collect::<Result<_>>()?,
        inv_std: (1.0 / std) as f32,
        log_norm: gaussian_log_norm(std) as f32,
    };
    mean.contiguous()?.apply_op1(op)
}

/// log of the Gaussian density's normaliser, -(ln std + ln(2 pi) / 2).
pub fn gaussian_log_norm(std: f64) -> f64 {
    -(std.ln() + 0.5 * (2.0 * std::f64::consts::PI).ln())
}
