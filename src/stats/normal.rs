//! The standard normal distribution function, for two-sided p-values of z statistics.

/// Phi(x) = P(Z <= x) for a standard normal Z, to about 1e-7 absolute
/// (the Chebyshev fit of erfc in Numerical Recipes, 3rd ed., section 6.2).
pub fn cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// The two-sided p-value of a z statistic: P(|Z| >= |z|).
pub fn two_sided_p(z: f64) -> f64 {
    (2.0 * (1.0 - cdf(z.abs()))).clamp(0.0, 1.0)
}

fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07 + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_quantiles_of_the_standard_normal() {
        assert!((cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((cdf(1.959_963_985) - 0.975).abs() < 1e-6);
        assert!((cdf(-1.0) - 0.158_655_254).abs() < 1e-6);
        assert!((two_sided_p(1.959_963_985) - 0.05).abs() < 1e-6);
        assert!((two_sided_p(-2.575_829_3) - 0.01).abs() < 1e-6);
        assert!((two_sided_p(0.0) - 1.0).abs() < 1e-6);
    }
}
