//! Gradients through the solvers: the analytic d y(T)/dk of exponential decay
//! in f32 and f64, and central finite differences on a small neural right-hand side.

use candle_core::{DType, Device, Tensor, Var};
use odegrud::ode::{fixed::integrate_fixed, solve, tableau, OdeRhs, Solution, SolverConfig};
use odegrud::util::rng::Rng;

fn configs() -> Vec<(SolverConfig, f64, f64)> {
    // (config, relative tolerance in f64, in f32): discretisation error of the
    // gradient plus roundoff (euler's O(h) gradient error is 3.6e-4 here).
    vec![
        (SolverConfig::euler(2000), 1e-3, 2e-3),
        (SolverConfig::midpoint(200), 3e-5, 1e-4),
        (SolverConfig::rk4(50), 1e-7, 1e-4),
        (SolverConfig::dopri5(1e-8, 1e-10), 1e-6, 1e-3),
    ]
}

#[test]
fn decay_rate_gradient_matches_analytic_f32_and_f64() {
    let (k0, t1) = (0.8, 1.5);
    let y0v = [1.0, 0.5, -2.0];
    for dtype in [DType::F64, DType::F32] {
        for (mut cfg, tol64, tol32) in configs() {
            if dtype == DType::F32 && cfg.rtol.is_some() {
                cfg = SolverConfig::dopri5(1e-5, 1e-7); // f32 cannot resolve 1e-8
            }
            let k = Var::from_tensor(&Tensor::new(&[k0], &Device::Cpu).unwrap().to_dtype(dtype).unwrap()).unwrap();
            let y0 = Tensor::new(&y0v, &Device::Cpu).unwrap().to_dtype(dtype).unwrap();
            let kt = k.as_tensor().clone();
            let f = move |_t: f64, y: &Tensor| y.broadcast_mul(&kt)?.neg();
            let sol = solve(&cfg, &f, &y0, 0.0, t1).unwrap();
            let loss = sol.y.sum_all().unwrap();
            let g = loss.backward().unwrap().get(&k).expect("k has a gradient").to_dtype(DType::F64).unwrap();
            let g = g.to_vec1::<f64>().unwrap()[0];
            let want = -t1 * y0v.iter().sum::<f64>() * (-k0 * t1).exp();
            let tol = if dtype == DType::F64 { tol64 } else { tol32 };
            let rel = ((g - want) / want).abs();
            assert!(rel < tol, "{:?} {dtype:?}: dy/dk = {g}, analytic {want}, rel error {rel:e} > {tol:e}", cfg.method);
        }
    }
}

const T1: f64 = 1.5;

struct Net {
    w: Vec<f64>,
    b: Vec<f64>,
    y0: Tensor,
    c: Tensor,
}

impl Net {
    fn new() -> Self {
        let mut rng = Rng::new(11);
        let w = (0..9).map(|_| rng.normal() * 0.8).collect();
        let b = (0..3).map(|_| rng.normal() * 0.3).collect();
        let y0: Vec<f64> = (0..6).map(|_| rng.normal()).collect();
        let c: Vec<f64> = (0..6).map(|_| rng.normal()).collect();
        let d = Device::Cpu;
        Self { w, b, y0: Tensor::from_vec(y0, (2, 3), &d).unwrap(), c: Tensor::from_vec(c, (2, 3), &d).unwrap() }
    }

    /// loss = sum(c * y(T)) for y' = tanh(y W^T + b); returns the loss and dloss/d(W, b).
    fn run(&self, solver: &dyn Fn(&dyn OdeRhs, &Tensor) -> Solution, w: &[f64], b: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let d = Device::Cpu;
        let wv = Var::from_tensor(&Tensor::from_vec(w.to_vec(), (3, 3), &d).unwrap()).unwrap();
        let bv = Var::from_tensor(&Tensor::from_vec(b.to_vec(), 3, &d).unwrap()).unwrap();
        let (wt, bt) = (wv.as_tensor().t().unwrap(), bv.as_tensor().clone());
        let f = move |_t: f64, y: &Tensor| y.matmul(&wt)?.broadcast_add(&bt)?.tanh();
        let sol = solver(&f, &self.y0);
        let loss = (sol.y * &self.c).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        let flat = |v: &Var| grads.get(v).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
        (loss.to_scalar::<f64>().unwrap(), flat(&wv), flat(&bv))
    }

    /// Max relative difference between the tape gradient and central differences.
    fn fd_mismatch(&self, solver: &dyn Fn(&dyn OdeRhs, &Tensor) -> Solution, eps: f64) -> f64 {
        let (_, gw, gb) = self.run(solver, &self.w, &self.b);
        let tape: Vec<f64> = gw.iter().chain(&gb).copied().collect();
        let params: Vec<f64> = self.w.iter().chain(&self.b).copied().collect();
        let scale = tape.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        let mut worst = 0.0f64;
        for i in 0..params.len() {
            let at = |delta: f64| {
                let mut p = params.clone();
                p[i] += delta;
                self.run(solver, &p[..9], &p[9..]).0
            };
            let fd = (at(eps) - at(-eps)) / (2.0 * eps);
            worst = worst.max((fd - tape[i]).abs() / scale);
        }
        worst
    }
}

#[test]
fn neural_rhs_gradients_match_finite_differences() {
    let net = Net::new();
    for cfg in [SolverConfig::euler(20), SolverConfig::midpoint(10), SolverConfig::rk4(8)] {
        let solver = |f: &dyn OdeRhs, y0: &Tensor| solve(&cfg, f, y0, 0.0, T1).unwrap();
        let m = net.fd_mismatch(&solver, 1e-6);
        eprintln!("{:?}: FD mismatch {m:e}", cfg.method);
        assert!(m < 1e-8, "{:?}: tape vs finite differences differ by {m:e}", cfg.method);
    }
    // The dopri5 tableau at a fixed step: the tape gradient is the exact
    // derivative of the discrete map, so it must match FD to FD accuracy.
    let fixed = |f: &dyn OdeRhs, y0: &Tensor| integrate_fixed(&tableau::dopri5(), 6, f, y0, 0.0, T1).unwrap();
    let m = net.fd_mismatch(&fixed, 1e-6);
    assert!(m < 1e-8, "dopri5 fixed step: {m:e}");
}

#[test]
fn adaptive_dopri5_gradient_matches_finite_differences_at_tight_tolerance() {
    // Step-size selection is not differentiated, and a perturbed parameter may
    // change the accepted steps, so the tape gradient and FD of the adaptive
    // solve agree only to about the tolerance: both approximate the exact
    // gradient. At rtol 1e-10 they agree to 4e-10 relative (measured); the bound is 1e-7.
    let net = Net::new();
    let cfg = SolverConfig::dopri5(1e-10, 1e-12);
    let solver = |f: &dyn OdeRhs, y0: &Tensor| solve(&cfg, f, y0, 0.0, T1).unwrap();
    let m = net.fd_mismatch(&solver, 1e-5);
    eprintln!("adaptive dopri5: FD mismatch {m:e}");
    assert!(m < 1e-7, "adaptive dopri5: tape vs FD differ by {m:e}");
}

#[test]
fn rejected_trial_steps_are_not_on_the_tape() {
    // Tag every right-hand-side evaluation by adding its own zero-valued Var; after
    // backward, an evaluation is on the tape iff its tag has a gradient. On the
    // tape must be exactly the 6 new stages of each accepted step (f(t0, y0) is
    // the first step's k1; the last step's FSAL stage is never used): no stage of
    // a rejected step, and not the initial-step probe.
    use std::cell::RefCell;
    let tags: RefCell<Vec<Var>> = RefCell::new(vec![]);
    let f = |t: f64, y: &Tensor| {
        let tag = Var::zeros(1, DType::F64, &Device::Cpu)?;
        let out = y.affine(-1000.0, 1000.0 * t.cos())?.broadcast_add(tag.as_tensor())?; // tag is 0: values unchanged
        tags.borrow_mut().push(tag);
        Ok(out)
    };
    let y0 = Tensor::new(&[1.0f64, 0.5], &Device::Cpu).unwrap();
    let sol = solve(&SolverConfig::dopri5(1e-6, 1e-8), &f, &y0, 0.0, 0.2).unwrap();
    let s = sol.stats;
    assert!(s.rejected > 0, "the stiff problem should reject some steps: {s:?}");
    let grads = sol.y.sum_all().unwrap().backward().unwrap();
    let tags = tags.borrow();
    assert_eq!(tags.len(), s.nfe);
    let on_tape = tags.iter().filter(|v| grads.get(v).is_some()).count();
    assert_eq!(on_tape, 6 * s.accepted, "{s:?}: {on_tape} evaluations on the tape");
}
