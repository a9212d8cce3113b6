//! The classification head shared by every model: dropout, then linear H -> K.

use candle_core::{Result, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};

use crate::models::ForwardCtx;
use super::dropout::dropout;

/// Parameters: `linear.weight` (K, H), `linear.bias` (K).
#[derive(Debug, Clone)]
pub struct Head {
    linear: Linear,
    dropout: f64,
}

impl Head {
    pub fn new(hidden: usize, tasks: usize, dropout: f64, vb: VarBuilder) -> Result<Self> {
        Ok(Self { linear: linear(hidden, tasks, vb.pp("linear"))?, dropout })
    }

    /// `h` (B, H) -> logits (B, K).
    pub fn forward(&self, h: &Tensor, ctx: &mut ForwardCtx) -> Result<Tensor> {
        let h = dropout(h, self.dropout, ctx.train, ctx.rng)?;
        self.linear.forward(&h)
    }
}
