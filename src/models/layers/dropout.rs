//! Seeded (inverted) dropout: masks come from [`Rng`], not candle's unseedable RNG.
//!
//! On f32 CPU tensors the mask is applied by one op, [`MaskProduct`], whose backward is
//! the input's gradient alone. Candle's taped product would also compute the gradient of
//! the constant mask (a product, a zero tensor and a sum, each as large as the input),
//! which on an online batch (one row per label row, R x H) was most of what dropout cost.
//! The op multiplies as candle's product does, forward and backward, so the values and
//! gradients are the same bits.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

use super::fused_host::{f32_operand, with_host_f32};
use crate::util::rng::Rng;

/// Zeroes each element with probability `p` and scales the rest by 1/(1-p).
/// Identity when `p == 0` or when not training.
///
/// `xs`: any shape; the mask has the same shape.
pub fn dropout(xs: &Tensor, p: f64, train: bool, rng: &mut Rng) -> Result<Tensor> {
    if !train || p <= 0.0 {
        return Ok(xs.clone());
    }
    let scale = 1.0 / (1.0 - p);
    let mask: Vec<f32> = (0..xs.elem_count())
        .map(|_| if rng.uniform() < p { 0.0 } else { scale as f32 })
        .collect();
    let mask = Tensor::from_vec(mask, xs.shape(), xs.device())?.to_dtype(xs.dtype())?;
    if xs.dtype() == DType::F32 && xs.device().is_cpu() && xs.is_contiguous() {
        xs.apply_op1(MaskProduct { mask })
    } else {
        xs * mask
    }
}

/// `xs * mask` for a constant f32 `mask` of the input's shape, differentiated in `xs` only.
struct MaskProduct {
    mask: Tensor,
}

impl CustomOp1 for MaskProduct {
    fn name(&self) -> &'static str {
        "dropout-mask-product"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let xs = f32_operand(self.name(), "the input", storage, layout, self.mask.elem_count())?;
        let out = with_host_f32(&self.mask, |mask| xs.iter().zip(mask).map(|(x, m)| x * m).collect::<Vec<f32>>())?;
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }

    /// d(xs * mask)/dxs = mask: the incoming gradient times the mask, as candle's
    /// product gives its left operand.
    fn bwd(&self, _xs: &Tensor, _out: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.mul(&self.mask)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    /// The op's values and gradient against candle's taped product with the same mask:
    /// the same bits, and a mask that drops about p of the elements.
    #[test]
    fn the_mask_product_is_the_taped_product_bit_for_bit() {
        let cpu = Device::Cpu;
        let mut init = Rng::new(3);
        let values: Vec<f32> = (0..40 * 16).map(|_| init.normal() as f32).collect();
        let x = Var::from_vec(values, (40, 16), &cpu).unwrap();
        let weights = Tensor::from_vec((0..40 * 16).map(|i| (i % 7) as f32 - 3.0).collect::<Vec<f32>>(), (40, 16), &cpu).unwrap();
        let p = 0.3;
        let fused = dropout(x.as_tensor(), p, true, &mut Rng::new(11)).unwrap();
        // The taped reference: the same draws, the mask as a tensor, candle's product.
        let mut rng = Rng::new(11);
        let mask: Vec<f32> = (0..40 * 16).map(|_| if rng.uniform() < p { 0.0 } else { (1.0 / (1.0 - p)) as f32 }).collect();
        let taped = (x.as_tensor() * Tensor::from_vec(mask.clone(), (40, 16), &cpu).unwrap()).unwrap();
        let bits = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(&fused), bits(&taped), "forward values");
        let dropped = mask.iter().filter(|&&m| m == 0.0).count() as f64 / mask.len() as f64;
        assert!((dropped - p).abs() < 0.06, "dropped {dropped}");
        let grad_of = |y: &Tensor| {
            let g = (y * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            g.get(x.as_tensor()).unwrap().clone()
        };
        assert_eq!(bits(&grad_of(&fused)), bits(&grad_of(&taped)), "gradients");
        // Not training, or p = 0: the input itself.
        assert_eq!(bits(&dropout(x.as_tensor(), p, false, &mut Rng::new(1)).unwrap()), bits(x.as_tensor()));
        assert_eq!(bits(&dropout(x.as_tensor(), 0.0, true, &mut Rng::new(1)).unwrap()), bits(x.as_tensor()));
    }
}
