//! Adam (Kingma and Ba 2015) with decoupled weight decay and global-norm gradient
//! clipping. Written here because candle's AdamW keeps its moments private, and a
//! resumable run must save and restore them.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

use super::config::OptimizerConfig;

/// Adam over named variables. Moment names are the variables' names.
pub struct Adam {
    cfg: OptimizerConfig,
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Number of updates taken.
    pub step: u64,
    /// The rate of the next updates: `cfg.lr` until [`Self::set_lr`] changes it.
    lr: f64,
}

/// What one update saw.
#[derive(Debug, Clone, Copy)]
pub struct StepReport {
    /// Global L2 norm of the gradient before clipping.
    pub grad_norm: f64,
}

impl Adam {
    /// `vars` must be in a fixed order (sorted by name).
    pub fn new(vars: Vec<(String, Var)>, cfg: &OptimizerConfig) -> Result<Self> {
        let zeros = |v: &Var| v.as_tensor().zeros_like();
        let m = vars.iter().map(|(_, v)| zeros(v)).collect::<candle_core::Result<Vec<_>>>()?;
        let v = vars.iter().map(|(_, v)| zeros(v)).collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { cfg: cfg.clone(), vars, m, v, step: 0, lr: cfg.lr })
    }

    /// Sets the rate of the following updates (a schedule's, [`super::lr_schedule`]).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Clips and applies the gradients of a backward pass. A non-finite gradient
    /// is an error and leaves the weights untouched.
    pub fn apply(&mut self, grads: &GradStore) -> Result<StepReport> {
        let gs = self.collect_grads(grads)?;
        let grad_norm = global_norm(&gs)?;
        if !grad_norm.is_finite() {
            bail!("gradient norm is {grad_norm}: the loss or a parameter became non-finite");
        }
        let scale = match self.cfg.grad_clip {
            Some(c) if grad_norm > c => c / grad_norm,
            _ => 1.0,
        };
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let lr_corr = self.lr * (1.0 - b2.powi(t)).sqrt() / (1.0 - b1.powi(t));
        for (i, g) in gs.iter().enumerate() {
            let g = g.affine(scale, 0.0)?;
            self.m[i] = (self.m[i].affine(b1, 0.0)? + g.affine(1.0 - b1, 0.0)?)?;
            self.v[i] = (self.v[i].affine(b2, 0.0)? + g.sqr()?.affine(1.0 - b2, 0.0)?)?;
            let var = &self.vars[i].1;
            let eps = self.cfg.eps * (1.0 - b2.powi(t)).sqrt();
            let update = (&self.m[i] / self.v[i].sqrt()?.affine(1.0, eps)?)?.affine(lr_corr, 0.0)?;
            let decayed = var.as_tensor().affine(1.0 - self.lr * self.cfg.weight_decay, 0.0)?;
            var.set(&(decayed - update)?)?;
        }
        Ok(StepReport { grad_norm })
    }

    fn collect_grads(&self, grads: &GradStore) -> Result<Vec<Tensor>> {
        self.vars
            .iter()
            .map(|(_, v)| match grads.get(v.as_tensor()) {
                Some(g) => Ok(g.clone()),
                // A parameter the loss does not reach (e.g. an unused head) gets no update.
                None => Ok(v.as_tensor().zeros_like()?),
            })
            .collect()
    }

    /// The moments as named tensors, for saving with the trainer state.
    pub fn state_tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        for (i, (name, _)) in self.vars.iter().enumerate() {
            out.insert(format!("m.{name}"), self.m[i].copy()?);
            out.insert(format!("v.{name}"), self.v[i].copy()?);
        }
        Ok(out)
    }

    /// Restores moments saved by [`Self::state_tensors`] and the step count.
    pub fn load_state(&mut self, tensors: &HashMap<String, Tensor>, step: u64, origin: &Path) -> Result<()> {
        for (i, (name, var)) in self.vars.iter().enumerate() {
            for (prefix, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}.{name}");
                let t = tensors
                    .get(&key)
                    .with_context(|| format!("{}: optimiser state lacks `{key}`", origin.display()))?;
                if t.shape() != var.shape() {
                    bail!("{}: `{key}` has shape {:?}, the model wants {:?}", origin.display(), t.shape(), var.shape());
                }
                *slot = t.to_dtype(var.dtype())?;
            }
        }
        self.step = step;
        Ok(())
    }
}

/// sqrt(sum of squares) over all tensors, as f64.
pub fn global_norm(ts: &[Tensor]) -> Result<f64> {
    let mut total = 0f64;
    for t in ts {
        total += t.to_dtype(candle_core::DType::F64)?.sqr()?.sum_all()?.to_scalar::<f64>()?;
    }
    Ok(total.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn cfg(clip: Option<f64>) -> OptimizerConfig {
        OptimizerConfig { lr: 0.1, weight_decay: 0.0, beta1: 0.9, beta2: 0.999, eps: 1e-8, grad_clip: clip, schedule: Default::default() }
    }

    #[test]
    fn first_adam_step_moves_each_weight_by_lr_against_its_gradient_sign() {
        // After one step, m_hat = g and v_hat = g^2, so the update is lr * g / |g|.
        let w = Var::new(&[1.0f64, -2.0], &Device::Cpu).unwrap();
        let loss = (w.as_tensor() * Tensor::new(&[3.0f64, -0.5], &Device::Cpu).unwrap()).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        let mut adam = Adam::new(vec![("w".into(), w.clone())], &cfg(None)).unwrap();
        let rep = adam.apply(&grads).unwrap();
        let got = w.as_tensor().to_vec1::<f64>().unwrap();
        assert!((got[0] - 0.9).abs() < 1e-6 && (got[1] + 1.9).abs() < 1e-6, "{got:?}");
        assert!((rep.grad_norm - (9.0f64 + 0.25).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn non_finite_gradient_is_an_error_and_leaves_weights() {
        let w = Var::new(&[1.0f64], &Device::Cpu).unwrap();
        let loss = (w.as_tensor() * f64::NAN).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        let mut adam = Adam::new(vec![("w".into(), w.clone())], &cfg(Some(1.0))).unwrap();
        let err = adam.apply(&grads).unwrap_err().to_string();
        assert!(err.contains("non-finite"), "{err}");
        assert_eq!(w.as_tensor().to_vec1::<f64>().unwrap(), vec![1.0]);
    }
}
