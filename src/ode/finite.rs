//! Cheap detection of NaN/inf in a tensor, off the tape.

use candle_core::{DType, Result, Tensor};

use super::error::NonFiniteKind;

/// `None` if every entry of `x` is finite, else whether a NaN or only infs were found.
///
/// One reduction on the detached tensor in the common case; the element scan
/// (to tell NaN from inf, and to rule out a sum that merely overflowed) only
/// runs when the sum is not finite.
pub fn non_finite(x: &Tensor) -> Result<Option<NonFiniteKind>> {
    let x = x.detach();
    let s = x.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
    if s.is_finite() {
        return Ok(None);
    }
    let v = x.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?;
    if v.iter().any(|a| a.is_nan()) {
        Ok(Some(NonFiniteKind::Nan))
    } else if v.iter().any(|a| a.is_infinite()) {
        Ok(Some(NonFiniteKind::Inf))
    } else {
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn detects_nan_inf_and_overflowing_sums() {
        let d = Device::Cpu;
        let t = |v: &[f32]| Tensor::new(v, &d).unwrap();
        assert_eq!(non_finite(&t(&[1.0, 2.0])).unwrap(), None);
        assert_eq!(non_finite(&t(&[1.0, f32::NAN])).unwrap(), Some(NonFiniteKind::Nan));
        assert_eq!(non_finite(&t(&[f32::INFINITY, 1.0])).unwrap(), Some(NonFiniteKind::Inf));
        assert_eq!(non_finite(&t(&[f32::INFINITY, f32::NEG_INFINITY])).unwrap(), Some(NonFiniteKind::Inf));
        assert_eq!(non_finite(&t(&[f32::MAX, f32::MAX])).unwrap(), None);
    }
}
