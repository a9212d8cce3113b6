//! Losses. candle's `binary_cross_entropy_with_logit` returns NaN for large logits,
//! so the numerically stable form is written out here.

use candle_core::{Result, Tensor};

/// Mean binary cross-entropy with logits over all (B, K) entries:
/// max(l, 0) - l y + log(1 + exp(-|l|)), finite for any finite logit.
pub fn bce_with_logits(logits: &Tensor, labels: &Tensor) -> Result<Tensor> {
    let relu = logits.relu()?;
    let soft = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    let per = ((relu - (logits * labels)?)? + soft)?;
    per.mean_all()
}

/// Sigmoid probabilities of logits, as f64 host values (row-major (B, K)).
pub fn probabilities(logits: &Tensor) -> Result<Vec<f64>> {
    let p = candle_nn::ops::sigmoid(&logits.to_dtype(candle_core::DType::F64)?)?;
    p.flatten_all()?.to_vec1::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn stable_bce_matches_the_definition_and_stays_finite() {
        let dev = Device::Cpu;
        let l = Tensor::new(&[[0.3f64], [-2.0], [500.0], [-500.0]], &dev).unwrap();
        let y = Tensor::new(&[[1.0f64], [0.0], [1.0], [1.0]], &dev).unwrap();
        let got = bce_with_logits(&l, &y).unwrap().to_scalar::<f64>().unwrap();
        let naive = |l: f64, y: f64| {
            let p = 1.0 / (1.0 + (-l).exp());
            -(y * p.ln() + (1.0 - y) * (1.0 - p).ln())
        };
        // The last two terms by hand: l=500,y=1 gives ~0; l=-500,y=1 gives 500.
        let want = (naive(0.3, 1.0) + naive(-2.0, 0.0) + 0.0 + 500.0) / 4.0;
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}
