//! Microbenchmark: the cost of one fused GRU velocity evaluation (forward, backward)
//! against candle's elementwise ops at ODE-GRU-D's sizes (B = 64, H = 64), release build.
//! `cargo run --release --example profile_ode_ops`
use std::time::Instant;
use candle_core::{Device, Tensor, Var};
use odegrud::models::layers::fused_host::RowScale;
use odegrud::models::layers::gru_velocity_fused::fused_gru_velocity;

fn time<F: FnMut()>(name: &str, n: usize, mut f: F) {
    f();
    let t = Instant::now();
    for _ in 0..n { f(); }
    println!("{name}: {:.1} us", t.elapsed().as_secs_f64() * 1e6 / n as f64);
}

fn main() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let dev = Device::Cpu;
    let (b, h) = (64, 64);
    let hs = Var::from_tensor(&(Tensor::randn(0f32, 0.5, (b, h), &dev).unwrap())).unwrap();
    let pre = Var::from_tensor(&Tensor::randn(0f32, 0.5, (b, 3 * h), &dev).unwrap()).unwrap();
    let u = Var::from_tensor(&Tensor::randn(0f32, 0.1, (3 * h, h), &dev).unwrap()).unwrap();
    let x = Tensor::randn(0f32, 1.0, (b, h), &dev).unwrap();
    time("affine (64,64)", 2000, || { let _ = x.affine(0.5, 0.0).unwrap(); });
    time("add (64,64)", 2000, || { let _ = (&x + &x).unwrap(); });
    time("matmul (64,64)x(64,192)", 2000, || { let _ = x.matmul(&u.as_tensor().t().unwrap()).unwrap(); });
    time("fused velocity fwd", 2000, || { let _ = fused_gru_velocity(hs.as_tensor(), pre.as_tensor(), u.as_tensor(), RowScale::none()).unwrap(); });
    time("fused velocity fwd+bwd", 500, || {
        let v = fused_gru_velocity(hs.as_tensor(), pre.as_tensor(), u.as_tensor(), RowScale::none()).unwrap();
        let _ = v.sum_all().unwrap().backward().unwrap();
    });
    time("sum_all+to_scalar (non-finite check)", 2000, || { let _ = x.sum_all().unwrap().to_scalar::<f32>().unwrap(); });
}
