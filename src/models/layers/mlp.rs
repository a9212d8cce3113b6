//! Small tanh MLPs: the ODE right-hand sides of ODE-RNN and the Latent ODE, and
//! the Latent ODE's classifier.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};

use super::activation::tanh;
use super::fused_host::{fused_ops_supported, pack, RowScale};
use super::mlp_adjoint::MlpAdjoint;
use super::mlp_fused::{fused_tanh_mlp, MlpDims};

/// in -> units -> out with tanh between. Parameters: `l0.*`, `l1.*`.
#[derive(Debug, Clone)]
pub struct TanhMlp {
    l0: Linear,
    l1: Linear,
}

impl TanhMlp {
    pub fn new(input: usize, units: usize, output: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self { l0: linear(input, units, vb.pp("l0"))?, l1: linear(units, output, vb.pp("l1"))? })
    }

    /// (B, in) -> (B, out).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.l1.forward(&tanh(&self.l0.forward(x)?)?)
    }
}

impl TanhMlp {
    /// The widths (in, units, out).
    pub fn dims(&self) -> Result<MlpDims> {
        let (units, input) = self.l0.weight().dims2()?;
        Ok(MlpDims { input, units, output: self.l1.weight().dim(0)? })
    }

    /// The parameters in the fused op's order [W0, b0, W1, b1].
    fn params(&self) -> [&Tensor; 4] {
        [
            self.l0.weight(),
            self.l0.bias().expect("TanhMlp layers have biases"),
            self.l1.weight(),
            self.l1.bias().expect("TanhMlp layers have biases"),
        ]
    }
}

/// A [`TanhMlp`] as an ODE right-hand side: one fused op per evaluation
/// ([`super::mlp_fused`]) or recorded op by op on the tape (the reference; f64 and
/// other devices always use it).
#[derive(Debug, Clone)]
pub struct MlpRhs<'a> {
    mlp: &'a TanhMlp,
    /// The packed parameters and widths, when fused (packed once per forward pass).
    packed: Option<(Tensor, MlpDims)>,
}

impl<'a> MlpRhs<'a> {
    /// Fused when `fused` is set and `like` (a tensor of the batch) is f32 on the CPU.
    pub fn new(mlp: &'a TanhMlp, fused: bool, like: &Tensor) -> Result<Self> {
        let packed = if fused && fused_ops_supported(like.dtype(), like.device()) {
            Some((pack(&mlp.params())?, mlp.dims()?))
        } else {
            None
        };
        Ok(Self { mlp, packed })
    }

    pub fn is_fused(&self) -> bool {
        self.packed.is_some()
    }

    /// Row b of the output times `scale_b` (B, out); the taped path ignores `scale`
    /// (the solver scales it), so call it with [`RowScale::none`] there.
    pub fn eval(&self, x: &Tensor, scale: RowScale) -> Result<Tensor> {
        match &self.packed {
            Some((packed, dims)) => fused_tanh_mlp(x, packed, *dims, scale),
            None => self.mlp.forward(x),
        }
    }

    /// The MLP as an adjoint right-hand side over per-row `durations` (B,) and the
    /// parameters it reads (see [`MlpAdjoint`]): the fused op's where it runs.
    pub fn adjoint_rhs(&self, durations: Vec<f64>) -> Result<(MlpAdjoint, Vec<Tensor>)> {
        Ok(match &self.packed {
            Some((packed, dims)) => (MlpAdjoint { dims: *dims, durations, fused: true }, vec![packed.clone()]),
            None => (
                MlpAdjoint { dims: self.mlp.dims()?, durations, fused: false },
                self.mlp.params().iter().map(|p| (*p).clone()).collect(),
            ),
        })
    }
}
