//! The fused kernels' exp, sigmoid and tanh against libm (f64 as the reference).

use odegrud::models::layers::fast_math::{decay, exp, sigmoid, tanh};

/// -100 to 100 in steps of 1/64, plus the clamp edges and special values.
fn grid() -> Vec<f32> {
    let mut xs: Vec<f32> = (-6400..=6400).map(|i| i as f32 / 64.0).collect();
    xs.extend([-87.0, 88.0, 1e-30, -1e-30, 0.0, -0.0, 0.346, -0.347, 1e-7, 20.5, -16.7, 0.0624, 0.0626, -0.0625]);
    xs
}

#[test]
fn exp_is_within_a_few_ulps_of_libm_on_its_range() {
    for x in grid().into_iter().filter(|x| (-87.0..=88.0).contains(x)) {
        let want = (x as f64).exp();
        let got = exp(x) as f64;
        let rel = (got - want).abs() / want;
        assert!(rel <= 4.0 * f32::EPSILON as f64, "exp({x}) = {got}, libm {want}: {rel:e} relative");
    }
}

#[test]
fn exp_saturates_to_finite_normal_values_and_keeps_nan() {
    assert_eq!(exp(-1000.0), exp(-87.0));
    assert_eq!(exp(1000.0), exp(88.0));
    assert!(exp(f32::INFINITY).is_finite() && exp(f32::NEG_INFINITY) > 0.0);
    assert!(exp(-87.0).is_normal());
    assert!(exp(f32::NAN).is_nan(), "a NaN must survive, or a diverging loss would go unnoticed");
    assert!(decay(f32::NAN).is_nan());
}

#[test]
fn sigmoid_and_tanh_match_libm_to_a_few_1e_8() {
    for x in grid() {
        let xd = x as f64;
        let want_sigmoid = 1.0 / (1.0 + (-xd).exp());
        let got = sigmoid(x) as f64;
        assert!((got - want_sigmoid).abs() <= 6e-8 + 4e-7 * want_sigmoid, "sigmoid({x}) = {got}, want {want_sigmoid}");
        assert!((0.0..=1.0).contains(&got));
        let want_tanh = xd.tanh();
        let got = tanh(x) as f64;
        assert!((got - want_tanh).abs() <= 2e-7, "tanh({x}) = {got}, libm {want_tanh}");
        // Relative too, also near 0 (where 2 sigmoid(2x) - 1 would cancel).
        assert!((got - want_tanh).abs() <= 4.0 * f32::EPSILON as f64 * want_tanh.abs(), "tanh({x}) = {got}, libm {want_tanh}");
        assert!((-1.0..=1.0).contains(&got));
    }
}

#[test]
fn decay_is_one_for_negative_rates_and_exp_of_minus_the_rate_otherwise() {
    assert_eq!(decay(-3.0), 1.0);
    assert_eq!(decay(0.0), 1.0);
    for rate in [0.01f32, 0.5, 2.0, 40.0] {
        let want = (-(rate as f64)).exp();
        assert!(((decay(rate) as f64) - want).abs() <= 4.0 * f32::EPSILON as f64 * want, "decay({rate})");
    }
}

#[test]
fn softplus_matches_libm_to_a_few_ulps() {
    use odegrud::models::layers::fast_math::{ln_1p_unit, softplus};
    for i in 0..=4096 {
        let x = i as f32 / 4096.0;
        let (got, want) = (ln_1p_unit(x) as f64, (x as f64).ln_1p());
        assert!((got - want).abs() <= 4.0 * f32::EPSILON as f64 * want.max(f32::MIN_POSITIVE as f64), "ln_1p({x}) = {got}, libm {want}");
    }
    for x in grid() {
        let want = (x as f64).max(0.0) + (-(x as f64).abs()).exp().ln_1p();
        let got = softplus(x) as f64;
        assert!((got - want).abs() <= 4.0 * f32::EPSILON as f64 * want.max(1e-30), "softplus({x}) = {got}, libm {want}");
    }
    assert!(softplus(f32::NAN).is_nan());
}
