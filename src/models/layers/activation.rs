//! A fast tanh for the recurrent cells.
//!
//! candle's CPU `tanh` calls libm's `tanhf`, which measured 98 us for a (64, 64) f32
//! tensor here, against 16 us for `exp` (`cargo run --release --example profile_ops`):
//! in GRU-D it was about half of the forward pass. This op computes
//! tanh(x) in f32 from one `exp` (and a short series near 0, where the exp form would
//! cancel); it agrees with libm to a few ulps (`tests/activation.rs`). f64 uses libm. The backward pass is grad * (1 - tanh^2), as candle's.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor, WithDType};

/// Below this |x| a polynomial replaces 1 - exp(-2|x|), which would cancel there.
const SMALL: f32 = 0.0625;

/// tanh x = sign(x) (1 - e) / (1 + e) with e = exp(-2|x|); for |x| < 1/16 the series
/// x - x^3/3 + 2x^5/15 - 17x^7/315, whose next term is below 1e-11 relative.
fn tanh_f32(x: f32) -> f32 {
    let ax = x.abs();
    if ax < SMALL {
        let x2 = x * x;
        return x * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0))));
    }
    let e = (-2.0 * ax).exp();
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

struct FastTanh;

impl CustomOp1 for FastTanh {
    fn name(&self) -> &'static str {
        "fast-tanh"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (start, end) = l
            .contiguous_offsets()
            .ok_or_else(|| candle_core::Error::Msg("fast-tanh: input must be contiguous".into()))?;
        let out = match s {
            CpuStorage::F32(v) => f32::to_cpu_storage_owned(v[start..end].iter().map(|&x| tanh_f32(x)).collect()),
            // f64 is for gradient checks, where exactness matters more than speed.
            CpuStorage::F64(v) => f64::to_cpu_storage_owned(v[start..end].iter().map(|&x| x.tanh()).collect()),
            _ => candle_core::bail!("fast-tanh: only f32 and f64 are supported"),
        };
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some((grad * res.sqr()?.affine(-1.0, 1.0)?)?))
    }
}

/// tanh of any tensor (see the module docs).
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(FastTanh)
}
