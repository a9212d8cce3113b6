//! Cost of single candle CPU operations at GRU sizes (batch 64, hidden 64), f32, 1 thread:
//! `cargo run --release --example profile_ops`.

use std::time::Instant;
use candle_core::{Device, Tensor, DType};
fn t<F: Fn() -> Tensor>(name: &str, f: F) {
    for _ in 0..50 { let _ = f(); }
    let n = 2000;
    let s = Instant::now();
    for _ in 0..n { let _ = f(); }
    println!("{name:<28} {:>8.2} us", s.elapsed().as_secs_f64() * 1e6 / n as f64);
}
fn main() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let d = Device::Cpu;
    let a = Tensor::randn(0f32, 1., (64, 64), &d).unwrap();
    let b = Tensor::randn(0f32, 1., (64, 64), &d).unwrap();
    let x = Tensor::randn(0f32, 1., (64, 82), &d).unwrap();
    let w = Tensor::randn(0f32, 1., (192, 82), &d).unwrap();
    let wh = Tensor::randn(0f32, 1., (128, 64), &d).unwrap();
    let v = Tensor::randn(0f32, 1., 64, &d).unwrap();
    t("add 64x64", || (&a + &b).unwrap());
    t("mul 64x64", || (&a * &b).unwrap());
    t("broadcast_mul row 64x64", || a.broadcast_mul(&v).unwrap());
    t("exp 64x64", || a.exp().unwrap());
    t("tanh 64x64", || a.tanh().unwrap());
    t("fast tanh 64x64", || odegrud::models::layers::activation::tanh(&a).unwrap());
    t("sigmoid 64x128", || candle_nn::ops::sigmoid(&Tensor::cat(&[&a, &b], 1).unwrap()).unwrap());
    t("relu 64x64", || a.relu().unwrap());
    t("affine 64x64", || a.affine(2.0, 1.0).unwrap());
    t("matmul 64x82 @ 82x192 (t)", || x.matmul(&w.t().unwrap()).unwrap());
    t("matmul 64x64 @ 64x128 (t)", || a.matmul(&wh.t().unwrap()).unwrap());
    t("matmul 64x64 @ 64x64", || a.matmul(&b).unwrap());
    t("cat 2x 64x41", || Tensor::cat(&[&x.narrow(1,0,41).unwrap(), &x.narrow(1,41,41).unwrap()], 1).unwrap());
    t("narrow+contig 64x64 of 128", || Tensor::cat(&[&a, &b], 1).unwrap().narrow(1, 64, 64).unwrap().contiguous().unwrap());
    t("zeros 64x64", || Tensor::zeros((64,64), DType::F32, &d).unwrap());
}
