//! Adjoint gradients ([`solve_rows_adjoint`]) on problems with known solutions:
//! the linear system dy/dt = A y with a diagonal A, where dL/dy0 and dL/dA are in
//! closed form, and a nonlinear one against the taped gradients.
//!
//! Tolerances, from theory: the adjoint's gradient is the exact gradient up to the
//! global errors of the forward and backward solves, so for rk4 with step h it is
//! within C h^4 of the closed form, and for dopri5 within C * rtol (atol = rtol / 10;
//! dopri5's global error tracks the local tolerance). The taped gradient
//! (discretise-then-differentiate) is the exact gradient of the discrete solve,
//! itself within the same order of the closed form, so adjoint and tape agree to the
//! same order.

use std::sync::Arc;

use candle_core::{DType, Device, Tensor, Var};
use odegrud::ode::{solve_rows, solve_rows_adjoint, AdjointRhs, Method, SolverConfig};

/// Per-row durations in model time units: a long row, a short one and padding.
const LENGTHS: [f64; 3] = [2.0, 0.7, 0.0];
/// The eigenvalues of the diagonal A: one decaying mode, one growing.
const LAMBDA: [f64; 2] = [-1.5, 0.7];
const Y0: [f64; 6] = [1.0, -0.5, 0.3, 2.0, -1.2, 0.4];
/// The loss is sum(W * y(T)).
const W: [f64; 6] = [0.5, -1.0, 2.0, 0.25, 1.0, -3.0];

fn tensor(v: &[f64], shape: &[usize]) -> Tensor {
    Tensor::from_vec(v.to_vec(), shape, &Device::Cpu).unwrap()
}

fn to_vec(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1().unwrap()
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Each row's duration times its factor, (B, 1): the scale of a row-wise right-hand side.
fn row_scale(lengths: &[f64], factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
    let scale: Vec<f64> = lengths.iter().zip(factor).map(|(l, f)| l * f).collect();
    Tensor::from_vec(scale, (y.dim(0)?, 1), y.device())
}

/// dy/dtau = L_b * factor_b * (y A^T) for row b: the linear system over each row's
/// duration, in the row-wise form [`solve_rows`] expects. params = [A (2, 2)].
struct Linear {
    lengths: Vec<f64>,
}

impl Linear {
    fn eval(&self, a: &Tensor, factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        let scale = row_scale(&self.lengths, factor, y)?;
        y.matmul(&a.t()?)?.broadcast_mul(&scale)
    }
}

impl AdjointRhs for Linear {
    fn eval_rows(&self, params: &[Tensor], _tau: &[f64], factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        self.eval(&params[0], factor, y)
    }
}

/// The closed-form gradients of sum(W * y(T)) for diagonal A: dL/dy0 (3, 2) and dL/dA (2, 2).
fn closed_form() -> (Vec<f64>, Vec<f64>) {
    let mut gy0 = vec![0.0; 6];
    let mut ga = vec![0.0; 4];
    for (b, &t) in LENGTHS.iter().enumerate() {
        for i in 0..2 {
            gy0[2 * b + i] = W[2 * b + i] * (LAMBDA[i] * t).exp();
            for j in 0..2 {
                // integral over [0, T] of exp(lambda_i (T - s) + lambda_j s) ds
                let integral = if i == j {
                    t * (LAMBDA[i] * t).exp()
                } else {
                    ((LAMBDA[j] * t).exp() - (LAMBDA[i] * t).exp()) / (LAMBDA[j] - LAMBDA[i])
                };
                ga[2 * i + j] += W[2 * b + i] * Y0[2 * b + j] * integral;
            }
        }
    }
    (gy0, ga)
}

/// The end state and (dL/dy0, dL/dA) of one solve, by the adjoint or by the tape.
fn linear_gradients(cfg: &SolverConfig, adjoint: bool) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let y0 = Var::from_tensor(&tensor(&Y0, &[3, 2])).unwrap();
    let a = Var::from_tensor(&tensor(&[LAMBDA[0], 0.0, 0.0, LAMBDA[1]], &[2, 2])).unwrap();
    let rhs = Linear { lengths: LENGTHS.to_vec() };
    let y = if adjoint {
        solve_rows_adjoint(cfg, Arc::new(rhs), &[a.as_tensor().clone()], &y0, &LENGTHS).unwrap().y
    } else {
        let f = |_tau: &[f64], factor: &[f64], y: &Tensor| rhs.eval(&a, factor, y);
        solve_rows(cfg, &f, &y0, &LENGTHS).unwrap().y
    };
    let grads = (&y * tensor(&W, &[3, 2])).unwrap().sum_all().unwrap().backward().unwrap();
    (to_vec(&y), to_vec(grads.get(&y0).unwrap()), to_vec(grads.get(&a).unwrap()))
}

/// The largest closed-form gradient, the scale the errors are measured against.
fn gradient_scale(gy0: &[f64], ga: &[f64]) -> f64 {
    gy0.iter().chain(ga).fold(0.0, |m, x| m.max(x.abs()))
}

/// Largest error of (dL/dy0, dL/dA) against `reference`.
fn gradient_error(g: &(Vec<f64>, Vec<f64>, Vec<f64>), reference: (&[f64], &[f64])) -> f64 {
    max_err(&g.1, reference.0).max(max_err(&g.2, reference.1))
}

#[test]
fn adjoint_forward_values_equal_the_taped_solve() {
    for cfg in [SolverConfig::bounded(Method::Rk4, 0.25), SolverConfig::bounded(Method::Euler, 0.1), SolverConfig::dopri5(1e-5, 1e-6)] {
        let (y_adj, ..) = linear_gradients(&cfg, true);
        let (y_tape, ..) = linear_gradients(&cfg, false);
        assert_eq!(y_adj, y_tape, "{cfg:?}");
    }
}

#[test]
fn rk4_adjoint_error_shrinks_as_h_to_the_fourth() {
    let (gy0, ga) = closed_form();
    let scale = gradient_scale(&gy0, &ga);
    let mut last = f64::INFINITY;
    for h in [0.4, 0.2, 0.1] {
        let cfg = SolverConfig::bounded(Method::Rk4, h);
        let adj = linear_gradients(&cfg, true);
        let tape = linear_gradients(&cfg, false);
        let exact_err = gradient_error(&adj, (&gy0, &ga));
        let tape_err = gradient_error(&adj, (&tape.1, &tape.2));
        eprintln!("rk4 h={h}: |adjoint - exact| = {exact_err:.3e}, |adjoint - tape| = {tape_err:.3e}");
        // C h^4 relative to the gradients' size (max |g| = 4.63): measured C = 0.057,
        // 0.031, 0.019 at these h; the bound 0.1 leaves room for the constant, not for
        // a lower order.
        let bound = 0.1 * scale * h.powi(4);
        assert!(exact_err < bound, "h={h}: {exact_err:e} >= {bound:e}");
        assert!(tape_err < bound, "h={h}: {tape_err:e} >= {bound:e}");
        // Halving h divides the error by about 16; demand at least 8.
        assert!(exact_err < last / 8.0, "h={h}: {exact_err:e} after {last:e}");
        last = exact_err;
    }
}

#[test]
fn dopri5_adjoint_error_shrinks_with_the_tolerance() {
    let (gy0, ga) = closed_form();
    let scale = gradient_scale(&gy0, &ga);
    let mut last = f64::INFINITY;
    for rtol in [1e-3, 1e-5, 1e-7] {
        let cfg = SolverConfig::dopri5(rtol, rtol / 10.0);
        let adj = linear_gradients(&cfg, true);
        let tape = linear_gradients(&cfg, false);
        let exact_err = gradient_error(&adj, (&gy0, &ga));
        let tape_err = gradient_error(&adj, (&tape.1, &tape.2));
        eprintln!("dopri5 rtol={rtol:e}: |adjoint - exact| = {exact_err:.3e}, |adjoint - tape| = {tape_err:.3e}");
        // C * rtol relative to the gradients' size: measured C = 0.81, 0.24, 0.21.
        let bound = 4.0 * scale * rtol;
        assert!(exact_err < bound, "rtol={rtol}: {exact_err:e} >= {bound:e}");
        assert!(tape_err < bound, "rtol={rtol}: {tape_err:e} >= {bound:e}");
        // A 100 times tighter tolerance: measured 341 and 115 times smaller errors.
        assert!(exact_err < last / 20.0, "rtol={rtol}: {exact_err:e} after {last:e}");
        last = exact_err;
    }
}

/// A wrong-direction or wrong-sign adjoint gives exp(-lambda T) instead of exp(lambda T)
/// for dL/dy0 (0.25 instead of 4.06 for the growing mode of row 0) and flips dL/dA's
/// sign; the closed form tells them apart at a coarse step.
#[test]
fn adjoint_runs_backwards_with_the_right_sign() {
    let (gy0, ga) = closed_form();
    for cfg in [SolverConfig::bounded(Method::Rk4, 0.5), SolverConfig::dopri5(1e-4, 1e-5)] {
        let (_, adj_y0, adj_a) = linear_gradients(&cfg, true);
        for (got, want) in adj_y0.iter().zip(&gy0).chain(adj_a.iter().zip(&ga)) {
            assert!((got - want).abs() < 0.02 * want.abs().max(1.0), "{cfg:?}: {got} vs closed form {want}");
        }
    }
}

/// dy/dtau = L_b factor_b tanh(y W^T + b), params [W (2, 2), b (2,), unused (3,)]; W is
/// made on the tape from a variable V (W = 2 V), so the gradient must pass through
/// the packed input to V, and the unused parameter gets a zero gradient.
struct Tanh {
    lengths: Vec<f64>,
}

impl Tanh {
    fn eval(&self, w: &Tensor, bias: &Tensor, factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        let scale = row_scale(&self.lengths, factor, y)?;
        y.matmul(&w.t()?)?.broadcast_add(bias)?.tanh()?.broadcast_mul(&scale)
    }
}

impl AdjointRhs for Tanh {
    fn eval_rows(&self, params: &[Tensor], _tau: &[f64], factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        self.eval(&params[0], &params[1], factor, y)
    }
}

#[test]
fn nonlinear_adjoint_matches_the_tape_through_upstream_ops() {
    for (cfg, tol) in [(SolverConfig::bounded(Method::Rk4, 0.05), 3e-5), (SolverConfig::dopri5(1e-8, 1e-9), 3e-6), (SolverConfig::bounded(Method::Midpoint, 0.01), 1e-3)] {
        let mut results = Vec::new();
        for adjoint in [true, false] {
            let y0 = Var::from_tensor(&tensor(&Y0, &[3, 2])).unwrap();
            let v = Var::from_tensor(&tensor(&[0.4, -1.1, 0.9, 0.3], &[2, 2])).unwrap();
            let bias = Var::from_tensor(&tensor(&[0.2, -0.3], &[2])).unwrap();
            let unused = Var::from_tensor(&tensor(&[1.0, 2.0, 3.0], &[3])).unwrap();
            let w = (v.as_tensor() * 2.0).unwrap();
            let rhs = Tanh { lengths: LENGTHS.to_vec() };
            let y = if adjoint {
                let params = [w.clone(), bias.as_tensor().clone(), unused.as_tensor().clone()];
                solve_rows_adjoint(&cfg, Arc::new(rhs), &params, &y0, &LENGTHS).unwrap().y
            } else {
                let f = |_tau: &[f64], factor: &[f64], y: &Tensor| rhs.eval(&w, &bias, factor, y);
                solve_rows(&cfg, &f, &y0, &LENGTHS).unwrap().y
            };
            // A nonlinear loss of the end state, so grad_y1 varies by element.
            let grads = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            let unused_grad = grads.get(&unused).map(to_vec);
            results.push((to_vec(grads.get(&y0).unwrap()), to_vec(grads.get(&v).unwrap()), to_vec(grads.get(&bias).unwrap()), unused_grad));
        }
        let (adj, tape) = (&results[0], &results[1]);
        for (name, a, t) in [("y0", &adj.0, &tape.0), ("V", &adj.1, &tape.1), ("bias", &adj.2, &tape.2)] {
            let err = max_err(a, t);
            eprintln!("{cfg:?} {name}: |adjoint - tape| = {err:.3e}");
            assert!(err < tol, "{name}: adjoint {a:?} vs tape {t:?}");
            assert!(t.iter().any(|x| x.abs() > 1e-3), "{name}: the gradient should not vanish: {t:?}");
        }
        // The padded row (length 0) passes its gradient straight to y0: d(y^2)/dy0 = 2 y0.
        assert_eq!(&adj.0[4..], &[2.0 * Y0[4], 2.0 * Y0[5]]);
        assert_eq!(adj.3, Some(vec![0.0; 3]), "the unused parameter's gradient is zero");
    }
}

/// dy/dtau = L_b factor_b (-k (y - c)) for row b, params [k (1,), c (1,)]: every row is
/// pulled to c at rate k. Forwards it contracts by exp(-k L); a backward solve that
/// reconstructed y from the end state alone would expand the end state's rounding error
/// by exp(k L) = exp(1000) and overflow (what ODE-GRU-D's velocity did over long gaps).
struct Attractor {
    lengths: Vec<f64>,
}

impl AdjointRhs for Attractor {
    fn eval_rows(&self, params: &[Tensor], _tau: &[f64], factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        let scale = row_scale(&self.lengths, factor, y)?;
        let (k, c) = (&params[0], &params[1]);
        y.broadcast_sub(c)?.broadcast_mul(k)?.neg()?.broadcast_mul(&scale)
    }
}

/// With the forward states checkpointed at every step, the backward solve of a strongly
/// contracting flow stays finite and its gradients match the closed form
/// (y(L) = c + (y0 - c) exp(-k L), loss sum(y(L))):
/// dL/dy0 = exp(-k L), dL/dc = sum_b (1 - exp(-k L_b)), dL/dk = -sum_b L_b (y0_b - c) exp(-k L_b).
#[test]
fn the_backward_solve_of_a_contracting_flow_restarts_from_the_forward_states() {
    let (k, c, lengths, y0) = (50.0f64, 0.3f64, [20.0, 0.01], [1.0, -2.0]);
    let decay: Vec<f64> = lengths.iter().map(|l| (-k * l).exp()).collect();
    let want_y0 = decay.clone();
    let want_c: f64 = decay.iter().map(|d| 1.0 - d).sum();
    let want_k: f64 = lengths.iter().zip(&y0).zip(&decay).map(|((l, y), d)| -l * (y - c) * d).sum();
    // rk4 with k * max_step = 2.5, inside its stability interval; dopri5 adaptive.
    for cfg in [SolverConfig::bounded(Method::Rk4, 0.05), SolverConfig::dopri5(1e-6, 1e-7)] {
        let y0v = Var::from_tensor(&tensor(&y0, &[2, 1])).unwrap();
        let (kv, cv) = (Var::from_tensor(&tensor(&[k], &[1])).unwrap(), Var::from_tensor(&tensor(&[c], &[1])).unwrap());
        let rhs = Arc::new(Attractor { lengths: lengths.to_vec() });
        let sol = solve_rows_adjoint(&cfg, rhs, &[kv.as_tensor().clone(), cv.as_tensor().clone()], &y0v, &lengths).unwrap();
        let grads = sol.y.sum_all().unwrap().backward().expect("the backward solve must stay finite");
        let (gy0, gk, gc) = (to_vec(grads.get(&y0v).unwrap()), to_vec(grads.get(&kv).unwrap())[0], to_vec(grads.get(&cv).unwrap())[0]);
        eprintln!("{:?}: dL/dy0 {gy0:?} (exact {want_y0:?}), dL/dk {gk:e} ({want_k:e}), dL/dc {gc} ({want_c})", cfg.method);
        // The short row (k L = 0.5, one rk4 step) carries the non-zero dL/dy0 and dL/dk,
        // resolved to the solvers' accuracy: rk4's one step at k h = 0.5, about (k h)^4 / 24
        // = 2.6e-3 relative (measured 3e-4 for dL/dy0, 1.1e-3 for dL/dk); dopri5's rtol.
        let tol = if cfg.method == Method::Rk4 { 3e-3 } else { 1e-5 };
        assert!(max_err(&gy0, &want_y0) < tol, "{cfg:?}: dL/dy0 {gy0:?} vs {want_y0:?}");
        assert!((gc - want_c).abs() < tol * want_c, "{cfg:?}: dL/dc {gc} vs {want_c}");
        assert!((gk - want_k).abs() < tol * want_k.abs(), "{cfg:?}: dL/dk {gk} vs {want_k}");
    }
}

/// dy/dtau = -L_b factor_b y: a right-hand side without parameters (the op then has y0 as
/// its only input); dL/dy0 of sum(y(L)) is exp(-L).
struct Decay {
    lengths: Vec<f64>,
}

impl AdjointRhs for Decay {
    fn eval_rows(&self, _params: &[Tensor], _tau: &[f64], factor: &[f64], y: &Tensor) -> candle_core::Result<Tensor> {
        y.broadcast_mul(&row_scale(&self.lengths, factor, y)?)?.neg()
    }
}

#[test]
fn a_right_hand_side_without_parameters_gets_the_initial_state_gradient() {
    let lengths = [1.5, 0.25];
    let y0 = Var::from_tensor(&tensor(&[1.0, -2.0], &[2, 1])).unwrap();
    let sol = solve_rows_adjoint(&SolverConfig::dopri5(1e-8, 1e-9), Arc::new(Decay { lengths: lengths.to_vec() }), &[], &y0, &lengths).unwrap();
    let grads = sol.y.sum_all().unwrap().backward().unwrap();
    let got = to_vec(grads.get(&y0).unwrap());
    let want: Vec<f64> = lengths.iter().map(|l: &f64| (-l).exp()).collect();
    assert!(max_err(&got, &want) < 1e-7, "{got:?} vs {want:?}");
}
