//! `y + c1 k1 (+ c2 k2)` as one candle op: the stage inputs and the new state of an
//! explicit Runge-Kutta step (see [`super::step`]).
//!
//! Written as separate `affine` and `add` nodes, an rk4 step's combinations cost 14
//! graph nodes (and as many backward nodes); with this op they cost 5. The values are
//! the same sums, rounded in the same order as `(y + c1 k1) + c2 k2`; the backward
//! pass is (g, c1 g, c2 g). f32 and f64, any shape, CPU; other devices and dtypes fall
//! back to the ordinary ops.

use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Layout, Result, Shape, Tensor};

/// Contiguous values of an operand (the op makes its inputs contiguous first).
fn values<'a, T: candle_core::WithDType>(storage: &'a [T], layout: &Layout, op: &str) -> Result<&'a [T]> {
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg(format!("{op}: operands must be contiguous")))?;
    Ok(&storage[start..end])
}

/// Whether the fused op handles tensors like `y`.
fn supported(y: &Tensor) -> bool {
    y.device().is_cpu() && matches!(y.dtype(), DType::F32 | DType::F64)
}

struct Axpy {
    c: f64,
}

impl CustomOp2 for Axpy {
    fn name(&self) -> &'static str {
        "rk-axpy"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = match (s1, s2) {
            (CpuStorage::F32(y), CpuStorage::F32(k)) => {
                let c = self.c as f32;
                let (y, k) = (values(y, l1, self.name())?, values(k, l2, self.name())?);
                CpuStorage::F32(y.iter().zip(k).map(|(y, k)| y + c * k).collect())
            }
            (CpuStorage::F64(y), CpuStorage::F64(k)) => {
                let (y, k) = (values(y, l1, self.name())?, values(k, l2, self.name())?);
                CpuStorage::F64(y.iter().zip(k).map(|(y, k)| y + self.c * k).collect())
            }
            _ => candle_core::bail!("rk-axpy: operands must both be f32 or both f64"),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(&self, _y: &Tensor, _k: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        Ok((Some(grad.clone()), Some(grad.affine(self.c, 0.0)?)))
    }
}

struct Axpy2 {
    c1: f64,
    c2: f64,
}

impl CustomOp3 for Axpy2 {
    fn name(&self) -> &'static str {
        "rk-axpy2"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let n = self.name();
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(y), CpuStorage::F32(a), CpuStorage::F32(b)) => {
                let (c1, c2) = (self.c1 as f32, self.c2 as f32);
                let (y, a, b) = (values(y, l1, n)?, values(a, l2, n)?, values(b, l3, n)?);
                CpuStorage::F32(y.iter().zip(a).zip(b).map(|((y, a), b)| (y + c1 * a) + c2 * b).collect())
            }
            (CpuStorage::F64(y), CpuStorage::F64(a), CpuStorage::F64(b)) => {
                let (y, a, b) = (values(y, l1, n)?, values(a, l2, n)?, values(b, l3, n)?);
                CpuStorage::F64(y.iter().zip(a).zip(b).map(|((y, a), b)| (y + self.c1 * a) + self.c2 * b).collect())
            }
            _ => candle_core::bail!("rk-axpy2: operands must all be f32 or all f64"),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(&self, _y: &Tensor, _a: &Tensor, _b: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        Ok((Some(grad.clone()), Some(grad.affine(self.c1, 0.0)?), Some(grad.affine(self.c2, 0.0)?)))
    }
}

/// `y + c k`.
pub fn axpy(y: &Tensor, c: f64, k: &Tensor) -> Result<Tensor> {
    if !supported(y) || y.shape() != k.shape() {
        return y + k.affine(c, 0.0)?;
    }
    y.contiguous()?.apply_op2(&k.contiguous()?, Axpy { c })
}

/// `(y + c1 k1) + c2 k2`.
pub fn axpy2(y: &Tensor, c1: f64, k1: &Tensor, c2: f64, k2: &Tensor) -> Result<Tensor> {
    if !supported(y) || y.shape() != k1.shape() || y.shape() != k2.shape() {
        return (y + k1.affine(c1, 0.0)?)? + k2.affine(c2, 0.0)?;
    }
    y.contiguous()?.apply_op3(&k1.contiguous()?, &k2.contiguous()?, Axpy2 { c1, c2 })
}

/// `base + sum_j c_j k_j`, skipping zero coefficients (common in tableaux), two
/// terms per graph node.
pub fn linear_combination(base: &Tensor, terms: impl Iterator<Item = (f64, Tensor)>) -> Result<Tensor> {
    let terms: Vec<(f64, Tensor)> = terms.filter(|(c, _)| *c != 0.0).collect();
    let mut acc = base.clone();
    for pair in terms.chunks(2) {
        acc = match pair {
            [(c1, k1), (c2, k2)] => axpy2(&acc, *c1, k1, *c2, k2)?,
            [(c, k)] => axpy(&acc, *c, k)?,
            _ => unreachable!("chunks of at most two"),
        };
    }
    Ok(acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn values_and_gradients_match_the_plain_ops() {
        for dtype in [DType::F32, DType::F64] {
            let t = |v: &[f64]| Var::from_tensor(&Tensor::new(v, &Device::Cpu).unwrap().to_dtype(dtype).unwrap()).unwrap();
            let (y, a, b, c) = (t(&[1.0, -2.0, 0.5]), t(&[0.3, 0.1, -4.0]), t(&[2.0, 7.0, 1.5]), t(&[-1.0, 0.25, 3.0]));
            let terms = [(0.5, a.as_tensor().clone()), (0.0, b.as_tensor().clone()), (-2.0, b.as_tensor().clone()), (1.5, c.as_tensor().clone())];
            let fused = linear_combination(y.as_tensor(), terms.iter().cloned()).unwrap();
            let plain = terms.iter().fold(y.as_tensor().clone(), |acc, (k, v)| (acc + v.affine(*k, 0.0).unwrap()).unwrap());
            let host = |x: &Tensor| x.to_dtype(DType::F64).unwrap().to_vec1::<f64>().unwrap();
            for (f, p) in host(&fused).iter().zip(host(&plain)) {
                assert!((f - p).abs() < 1e-6, "{dtype:?}: {f} vs {p}");
            }
            let w = Tensor::new(&[1.0, -3.0, 2.0], &Device::Cpu).unwrap().to_dtype(dtype).unwrap();
            let gf = (&fused * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let gp = (&plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
            for v in [&y, &a, &b, &c] {
                let (f, p) = (host(gf.get(v.as_tensor()).unwrap()), host(gp.get(v.as_tensor()).unwrap()));
                for (f, p) in f.iter().zip(&p) {
                    assert!((f - p).abs() < 1e-6, "{dtype:?} gradient: {f} vs {p}");
                }
            }
        }
    }
}
