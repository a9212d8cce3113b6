//! `solve_scaled` (per-sample durations, MODELS.md 2.7) against separate solves,
//! and a long solve that backpropagates on a big stack.

use candle_core::{DType, Device, Tensor, Var};
use odegrud::ode::{solve, solve_scaled, SolverConfig};
use odegrud::util::{rng::Rng, stack::with_big_stack};

fn rows(t: &Tensor) -> Vec<Vec<f64>> {
    t.to_dtype(DType::F64).unwrap().to_vec2().unwrap()
}

fn random(rng: &mut Rng, shape: (usize, usize), s: f64) -> Tensor {
    let v: Vec<f64> = (0..shape.0 * shape.1).map(|_| rng.normal() * s).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

#[test]
fn scaled_solve_equals_per_sample_solves() {
    let mut rng = Rng::new(5);
    let wt = random(&mut rng, (3, 3), 0.7);
    let b = random(&mut rng, (1, 3), 0.3);
    let f = move |_t: f64, y: &Tensor| y.matmul(&wt)?.broadcast_add(&b)?.tanh();
    let y0 = random(&mut rng, (5, 3), 1.0);
    let dur = [0.5, 0.0, 1.3, 2.0, 0.0];
    for dtype in [DType::F64, DType::F32] {
        let y0 = y0.to_dtype(dtype).unwrap();
        let f = |t: f64, y: &Tensor| f(t, &y.to_dtype(DType::F64)?)?.to_dtype(dtype);
        let durations = Tensor::new(&dur, &Device::Cpu).unwrap().to_dtype(dtype).unwrap();
        let tol = if dtype == DType::F64 { 1e-12 } else { 1e-5 };
        for (cfg, tol) in [
            (SolverConfig::euler(7), tol),
            (SolverConfig::midpoint(5), tol),
            (SolverConfig::rk4(4), tol),
            // The batch shares dopri5's steps, so compare within the tolerance.
            (SolverConfig::dopri5(1e-7, 1e-9), 1e-5),
        ] {
            let sol = solve_scaled(&cfg, &f, &y0, &durations).unwrap();
            assert_eq!(sol.y.dims(), y0.dims());
            assert_eq!(sol.y.dtype(), dtype);
            let got = rows(&sol.y);
            let start = rows(&y0);
            for (i, d) in dur.iter().enumerate() {
                if *d == 0.0 {
                    assert_eq!(got[i], start[i], "{:?} {dtype:?}: zero duration row {i} changed", cfg.method);
                    continue;
                }
                let one = solve(&cfg, &f, &y0.narrow(0, i, 1).unwrap(), 0.0, *d).unwrap();
                let want = &rows(&one.y)[0];
                for (g, w) in got[i].iter().zip(want) {
                    assert!((g - w).abs() < tol, "{:?} {dtype:?} row {i}: {g} vs {w}", cfg.method);
                }
                assert_ne!(got[i], start[i], "row {i} should move");
            }
        }
    }
}

#[test]
fn zero_duration_is_exact_even_for_signed_zeros_and_all_zero_batches() {
    let y0 = Tensor::new(&[[-0.0f32, 1.0], [2.0, -0.0]], &Device::Cpu).unwrap();
    let f = |_t: f64, y: &Tensor| y.affine(-1.0, 3.0);
    let bits = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let sol = solve_scaled(&SolverConfig::rk4(3), &f, &y0, &Tensor::new(&[0.0f32, 1.0], &Device::Cpu).unwrap()).unwrap();
    assert_eq!(bits(&sol.y)[..2], bits(&y0)[..2]);
    let sol = solve_scaled(&SolverConfig::dopri5(1e-3, 1e-4), &f, &y0, &Tensor::new(&[0.0f32, 0.0], &Device::Cpu).unwrap()).unwrap();
    assert_eq!(bits(&sol.y), bits(&y0));
    assert_eq!(sol.stats.nfe, 0);
}

#[test]
fn scaled_solve_rejects_mismatched_durations() {
    let y0 = Tensor::zeros((3, 2), DType::F32, &Device::Cpu).unwrap();
    let f = |_t: f64, y: &Tensor| Ok(y.clone());
    let err = solve_scaled(&SolverConfig::rk4(1), &f, &y0, &Tensor::zeros(2, DType::F32, &Device::Cpu).unwrap()).unwrap_err();
    assert!(err.to_string().contains("durations must have shape (3,)"), "{err}");
    let nan = Tensor::new(&[0.0f32, f32::NAN, 1.0], &Device::Cpu).unwrap();
    let err = solve_scaled(&SolverConfig::rk4(1), &f, &y0, &nan).unwrap_err();
    assert!(err.to_string().contains("NaN"), "{err}");
}

#[test]
fn long_euler_solve_backpropagates_on_a_big_stack() {
    // 5000 steps leave ~15000 nodes on the tape; backward and drop recurse
    // per node, which overflows the default stack without `with_big_stack`.
    let (g, stats) = with_big_stack(|| {
        let mut rng = Rng::new(9);
        let w32 = Var::from_tensor(&random(&mut rng, (8, 8), 0.3).to_dtype(DType::F32).unwrap()).unwrap();
        let y0 = random(&mut rng, (4, 8), 1.0).to_dtype(DType::F32).unwrap();
        let wt32 = w32.as_tensor().clone();
        let f32rhs = move |_t: f64, y: &Tensor| y.matmul(&wt32)?.tanh();
        let sol = solve(&SolverConfig::euler(5000), &f32rhs, &y0, 0.0, 2.0).unwrap();
        let grads = sol.y.sum_all().unwrap().backward().unwrap();
        let g: Vec<f32> = grads.get(&w32).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        (g, sol.stats)
    });
    assert_eq!(stats.accepted, 5000);
    assert_eq!(stats.nfe, 5000);
    assert!(g.iter().all(|x| x.is_finite()) && g.iter().any(|x| *x != 0.0), "{g:?}");
}
