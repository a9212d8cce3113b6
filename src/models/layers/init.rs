//! Seeded parameter initialisation.
//!
//! candle's CPU RNG cannot be seeded, so parameters are created through a
//! [`SeededInit`] backend for `VarBuilder`: every `vb.get_with_hints` call draws
//! from one [`Rng`] stream in construction order, which is fixed by the model's
//! code, so the same seed gives the same weights.

use std::sync::Mutex;

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::{Init, VarBuilder, VarMap};

use crate::util::rng::Rng;

/// A `VarBuilder` backend that creates trainable variables from a seeded RNG
/// and records them in a [`VarMap`] (for the optimiser and for saving).
pub struct SeededInit {
    varmap: VarMap,
    rng: Mutex<Rng>,
}

impl SeededInit {
    /// A `VarBuilder` whose new variables are drawn from `seed` and stored in `varmap`.
    pub fn var_builder(varmap: &VarMap, seed: u64, dtype: DType, device: &Device) -> VarBuilder<'static> {
        let backend = SeededInit { varmap: varmap.clone(), rng: Mutex::new(Rng::derive(seed, "init")) };
        VarBuilder::from_backend(Box::new(backend), dtype, device.clone())
    }

    fn sample(&self, shape: &Shape, init: Init) -> Vec<f64> {
        let n = shape.elem_count();
        let mut rng = self.rng.lock().expect("init rng poisoned");
        match init {
            Init::Const(v) => vec![v; n],
            Init::Uniform { lo, up } => (0..n).map(|_| lo + (up - lo) * rng.uniform()).collect(),
            Init::Randn { mean, stdev } => (0..n).map(|_| mean + stdev * rng.normal()).collect(),
            // PyTorch's nn.Linear/nn.GRU default, U(-1/sqrt(fan_in), 1/sqrt(fan_in)),
            // is what the GRU-D and Latent ODE reference code trained with.
            Init::Kaiming { .. } => {
                let fan_in = shape.dims().get(1).copied().unwrap_or(1).max(1);
                let bound = 1.0 / (fan_in as f64).sqrt();
                (0..n).map(|_| bound * (2.0 * rng.uniform() - 1.0)).collect()
            }
        }
    }
}

impl candle_nn::var_builder::SimpleBackend for SeededInit {
    fn get(&self, shape: Shape, name: &str, init: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.varmap.data().lock().expect("varmap poisoned");
        if let Some(var) = data.get(name) {
            if var.shape() != &shape {
                candle_core::bail!("parameter {name} exists with shape {:?}, asked for {shape:?}", var.shape());
            }
            return Ok(var.as_tensor().clone());
        }
        let values = self.sample(&shape, init);
        let tensor = Tensor::from_vec(values, shape, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&tensor)?;
        data.insert(name.to_string(), var.clone());
        Ok(var.as_tensor().clone())
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        let data = self.varmap.data().lock().expect("varmap poisoned");
        match data.get(name) {
            Some(var) => Ok(var.as_tensor().clone()),
            None => candle_core::bail!("parameter {name} is not initialised"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap.data().lock().map(|d| d.contains_key(name)).unwrap_or(false)
    }
}
