//! The fast tanh agrees with libm's tanh in value (f32 and f64) and in gradient, and
//! in f32 it is exactly the fused kernels' tanh (one implementation).

use candle_core::{Device, Tensor, Var};
use odegrud::models::layers::activation::tanh;
use odegrud::models::layers::fast_math;

fn grid() -> Vec<f64> {
    let mut xs: Vec<f64> = (-4000..=4000).map(|i| i as f64 / 400.0).collect();
    xs.extend([1e-9, -1e-9, 0.0, 0.0624, 0.0626, -0.0625, 30.0, -30.0, 400.0, -400.0, 1e-30]);
    xs
}

#[test]
fn fast_tanh_matches_libm_in_f64_and_f32() {
    let xs = grid();
    let got = tanh(&Tensor::new(xs.as_slice(), &Device::Cpu).unwrap()).unwrap().to_vec1::<f64>().unwrap();
    for (x, g) in xs.iter().zip(&got) {
        let want = x.tanh();
        assert!((g - want).abs() <= 4.0 * f64::EPSILON * want.abs().max(f64::MIN_POSITIVE) + 1e-300, "tanh({x}) = {g}, libm {want}");
    }
    let xs32: Vec<f32> = xs.iter().map(|&x| x as f32).collect();
    let got = tanh(&Tensor::new(xs32.as_slice(), &Device::Cpu).unwrap()).unwrap().to_vec1::<f32>().unwrap();
    for (x, g) in xs32.iter().zip(&got) {
        let want = x.tanh();
        assert!((g - want).abs() <= 4.0 * f32::EPSILON * want.abs().max(f32::MIN_POSITIVE), "tanh({x}) = {g}, libm {want}");
    }
}

#[test]
fn fast_tanh_gradient_is_one_minus_tanh_squared() {
    let xs = [-3.0f64, -0.5, -0.01, 0.0, 0.02, 0.7, 2.5];
    let v = Var::new(&xs, &Device::Cpu).unwrap();
    let y = tanh(v.as_tensor()).unwrap();
    let weights = Tensor::new(&[1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], &Device::Cpu).unwrap();
    let grads = (y * &weights).unwrap().sum_all().unwrap().backward().unwrap();
    let g = grads.get(v.as_tensor()).unwrap().to_vec1::<f64>().unwrap();
    for (i, x) in xs.iter().enumerate() {
        let want = (i + 1) as f64 * (1.0 - x.tanh().powi(2));
        assert!((g[i] - want).abs() < 1e-12, "d tanh({x}): {} vs {want}", g[i]);
    }
    // A non-contiguous input (a transposed view) works too.
    let m = Tensor::new(&[[0.1f32, 0.2], [0.3, 0.4]], &Device::Cpu).unwrap().t().unwrap();
    let out = tanh(&m).unwrap().to_vec2::<f32>().unwrap();
    assert!((out[0][1] - 0.3f32.tanh()).abs() < 1e-7);
}

#[test]
fn f32_op_is_the_fused_kernels_tanh_bit_for_bit() {
    let xs32: Vec<f32> = grid().iter().map(|&x| x as f32).chain([f32::NAN, f32::INFINITY, -0.0]).collect();
    let got = tanh(&Tensor::new(xs32.as_slice(), &Device::Cpu).unwrap()).unwrap().to_vec1::<f32>().unwrap();
    for (x, g) in xs32.iter().zip(&got) {
        assert_eq!(g.to_bits(), fast_math::tanh(*x).to_bits(), "tanh({x}): op {g}, fast_math {}", fast_math::tanh(*x));
    }
}
