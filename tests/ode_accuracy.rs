//! Known solutions: each method's error bound and its observed order of
//! convergence, and dopri5's global error tracking rtol.

use candle_core::{DType, Device, Tensor};
use odegrud::ode::{fixed::integrate_fixed, solve, tableau, Method, OdeRhs, SolverConfig};

const T1: f64 = 2.0;

fn tensor(v: &[f64], shape: &[usize]) -> Tensor {
    Tensor::from_vec(v.to_vec(), shape, &Device::Cpu).unwrap()
}

fn to_vec(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1().unwrap()
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Solves with `steps` fixed steps of `method` (dopri5 via its tableau at a fixed step).
fn solve_fixed(method: Method, steps: usize, f: &dyn OdeRhs, y0: &Tensor) -> Vec<f64> {
    let y = match method {
        Method::Euler => solve(&SolverConfig::euler(steps), f, y0, 0.0, T1).unwrap().y,
        Method::Midpoint => solve(&SolverConfig::midpoint(steps), f, y0, 0.0, T1).unwrap().y,
        Method::Rk4 => solve(&SolverConfig::rk4(steps), f, y0, 0.0, T1).unwrap().y,
        Method::Dopri5 => integrate_fixed(&tableau::dopri5(), steps, f, y0, 0.0, T1).unwrap().y,
    };
    to_vec(&y)
}

/// Least-squares slope of log(err) against log(h).
fn fitted_order(hs: &[f64], errs: &[f64]) -> f64 {
    let xs: Vec<f64> = hs.iter().map(|h| h.ln()).collect();
    let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

/// Step counts per method: errors well above f64 roundoff, in the asymptotic range.
fn step_counts(m: Method) -> Vec<usize> {
    match m {
        Method::Euler => vec![64, 128, 256, 512],
        Method::Midpoint => vec![32, 64, 128, 256],
        Method::Rk4 => vec![8, 16, 32, 64],
        Method::Dopri5 => vec![16, 24, 32, 48],
    }
}

fn order(m: Method) -> f64 {
    match m {
        Method::Euler => 1.0,
        Method::Midpoint => 2.0,
        Method::Rk4 => 4.0,
        Method::Dopri5 => 5.0,
    }
}

const METHODS: [Method; 4] = [Method::Euler, Method::Midpoint, Method::Rk4, Method::Dopri5];

/// Checks every method's order (within 0.3) and its error at the finest step
/// against `bounds[method]`.
fn check_problem(name: &str, f: &dyn OdeRhs, y0: &Tensor, exact: &[f64], bounds: [f64; 4]) {
    for (m, bound) in METHODS.iter().zip(bounds) {
        let ns = step_counts(*m);
        let errs: Vec<f64> = ns.iter().map(|&n| max_err(&solve_fixed(*m, n, f, y0), exact)).collect();
        let hs: Vec<f64> = ns.iter().map(|&n| T1 / n as f64).collect();
        let p = fitted_order(&hs, &errs);
        eprintln!("{name} {m}: errors {errs:?}, fitted order {p:.3}");
        assert!((p - order(*m)).abs() < 0.3, "{name} {m}: fitted order {p}, expected {}", order(*m));
        let finest = *errs.last().unwrap();
        assert!(finest < bound, "{name} {m}: error {finest:e} above bound {bound:e}");
        assert!(finest > 1e-13, "{name} {m}: error {finest:e} at roundoff, order fit meaningless");
    }
}

#[test]
fn exponential_decay() {
    let k = 1.3;
    let y0v = [1.0, 2.0, -0.5];
    let y0 = tensor(&y0v, &[3]);
    let f = move |_t: f64, y: &Tensor| y.affine(-k, 0.0);
    let exact: Vec<f64> = y0v.iter().map(|y| y * (-k * T1).exp()).collect();
    check_problem("decay", &f, &y0, &exact, [3e-3, 2e-5, 3e-8, 2e-10]);
}

#[test]
fn time_dependent_forcing() {
    // y' = -y + sin(3t): exercises the stage times t + c_i h (the other problems are autonomous).
    // Exact: y = A e^-t + (sin 3t - 3 cos 3t) / 10 with A = y0 + 3/10.
    let y0v = [0.5, -1.0];
    let y0 = tensor(&y0v, &[2]);
    let f = |t: f64, y: &Tensor| y.affine(-1.0, (3.0 * t).sin());
    let exact: Vec<f64> = y0v
        .iter()
        .map(|y| (y + 0.3) * (-T1).exp() + ((3.0 * T1).sin() - 3.0 * (3.0 * T1).cos()) / 10.0)
        .collect();
    check_problem("forced", &f, &y0, &exact, [3e-3, 2e-5, 1e-8, 2e-10]);
}

#[test]
fn harmonic_oscillator() {
    // x' = v, v' = -w^2 x on a batch of two (x, v) states, shape (2, 2).
    let w = 2.0;
    let at = tensor(&[0.0, -w * w, 1.0, 0.0], &[2, 2]); // A^T, so y A^T is row-wise A y
    let f = move |_t: f64, y: &Tensor| y.matmul(&at);
    let y0v = [1.0, 0.0, 0.3, -1.0];
    let y0 = tensor(&y0v, &[2, 2]);
    let mut exact = vec![];
    for s in y0v.chunks(2) {
        let (x0, v0) = (s[0], s[1]);
        let (c, sn) = ((w * T1).cos(), (w * T1).sin());
        exact.push(x0 * c + v0 / w * sn);
        exact.push(-x0 * w * sn + v0 * c);
    }
    check_problem("oscillator", &f, &y0, &exact, [6e-2, 6e-4, 3e-6, 2e-8]);
}

type Mat = [[f64; 3]; 3];

fn matmul(a: &Mat, b: &Mat) -> Mat {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// exp(A) by scaling and squaring with a 30-term Taylor series, in f64.
fn expm(a: &Mat) -> Mat {
    let norm: f64 = a.iter().flatten().map(|x| x.abs()).sum();
    let s = (norm.max(1.0).log2().ceil() as i32 + 4).max(0);
    let scale = 0.5f64.powi(s);
    let b: Mat = a.map(|r| r.map(|x| x * scale));
    let mut term = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut sum = term;
    for k in 1..30 {
        term = matmul(&term, &b).map(|r| r.map(|x| x / k as f64));
        for i in 0..3 {
            for j in 0..3 {
                sum[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..s {
        sum = matmul(&sum, &sum);
    }
    sum
}

#[test]
fn expm_is_right_on_a_diagonalisable_matrix() {
    // A = P diag(-1, -2, 0.5) P^-1 with P unit upper triangular (inverse known exactly).
    let p: Mat = [[1.0, 2.0, 0.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]];
    let pinv: Mat = [[1.0, -2.0, 6.0], [0.0, 1.0, -3.0], [0.0, 0.0, 1.0]];
    let lam = [-1.0, -2.0, 0.5];
    let d: Mat = [[lam[0], 0.0, 0.0], [0.0, lam[1], 0.0], [0.0, 0.0, lam[2]]];
    let a = matmul(&matmul(&p, &d), &pinv);
    let ed: Mat = [[lam[0].exp(), 0.0, 0.0], [0.0, lam[1].exp(), 0.0], [0.0, 0.0, lam[2].exp()]];
    let want = matmul(&matmul(&p, &ed), &pinv);
    let got = expm(&a);
    for i in 0..3 {
        for j in 0..3 {
            assert!((got[i][j] - want[i][j]).abs() < 1e-12, "{i},{j}: {} vs {}", got[i][j], want[i][j]);
        }
    }
}

#[test]
fn linear_system_matches_matrix_exponential() {
    let a: Mat = [[-1.0, 0.5, 0.2], [0.3, -2.0, 0.4], [0.1, -0.3, -0.5]];
    let at: Vec<f64> = (0..3).flat_map(|i| (0..3).map(move |j| a[j][i])).collect();
    let at = tensor(&at, &[3, 3]);
    let f = move |_t: f64, y: &Tensor| y.matmul(&at);
    let y0v = [1.0, -1.0, 2.0];
    let y0 = tensor(&y0v, &[1, 3]);
    let e = expm(&a.map(|r| r.map(|x| x * T1)));
    let exact: Vec<f64> = (0..3).map(|i| (0..3).map(|j| e[i][j] * y0v[j]).sum()).collect();
    check_problem("linear", &f, &y0, &exact, [3e-3, 1.5e-5, 5e-8, 5e-10]);
}

#[test]
fn dopri5_global_error_tracks_rtol() {
    // Logistic y' = y (1 - y), exact y = 1 / (1 + (1/y0 - 1) e^-t), a batch of y0s, t in [0, 8].
    let y0v = [0.05, 0.3, 0.9, 1.5];
    let y0 = tensor(&y0v, &[4]);
    let f = |_t: f64, y: &Tensor| y * y.affine(-1.0, 1.0)?;
    let t1 = 8.0;
    let exact: Vec<f64> = y0v.iter().map(|y| 1.0 / (1.0 + (1.0 / y - 1.0) * f64::exp(-t1))).collect();
    let mut errs = vec![];
    for rtol in [1e-3, 1e-4, 1e-5, 1e-6] {
        let sol = solve(&SolverConfig::dopri5(rtol, rtol * 1e-2), &f, &y0, 0.0, t1).unwrap();
        let e = max_err(&to_vec(&sol.y), &exact);
        eprintln!("rtol {rtol:e}: error {e:.3e}, stats {:?}", sol.stats);
        // Measured: error / rtol = 0.05, 0.04, 0.16, 0.18.
        assert!(e < rtol, "rtol {rtol:e}: error {e:e} is above rtol");
        assert!(sol.stats.accepted > 0);
        assert_eq!(sol.stats.nfe, 2 + 6 * (sol.stats.accepted + sol.stats.rejected), "FSAL: 6 evaluations per trial step");
        errs.push(e);
    }
    // Tolerance proportionality is lumpy with ~10-20 steps (measured ratios per
    // decade 11, 2.5, 9), so assert a strict decrease per decade and > 100x over three.
    for w in errs.windows(2) {
        assert!(w[0] / w[1] > 2.0, "error did not drop by > 2x per decade of rtol: {errs:?}");
    }
    assert!(errs[0] / errs[3] > 100.0, "{errs:?}");
}

#[test]
fn van_der_pol_adaptive_vs_tight_reference() {
    // mu = 1; reference is dopri5 at rtol 1e-12, cross-checked with rk4 at 20000 steps.
    let f = |_t: f64, y: &Tensor| {
        let x = y.narrow(1, 0, 1)?;
        let v = y.narrow(1, 1, 1)?;
        let dv = ((x.sqr()?.affine(-1.0, 1.0)? * &v)? - &x)?;
        Tensor::cat(&[&v, &dv], 1)
    };
    let y0 = tensor(&[2.0, 0.0], &[1, 2]);
    let t1 = 5.0;
    let reference = to_vec(&solve(&SolverConfig::dopri5(1e-12, 1e-14), &f, &y0, 0.0, t1).unwrap().y);
    // 20000 fixed steps: above the default max_steps (10000), which bounds fixed-step solves too.
    let rk4 = to_vec(&solve(&SolverConfig { max_steps: 20_000, ..SolverConfig::rk4(20000) }, &f, &y0, 0.0, t1).unwrap().y);
    assert!(max_err(&reference, &rk4) < 1e-11, "{reference:?} vs {rk4:?}");
    let mut errs = vec![];
    for rtol in [1e-3, 1e-4, 1e-5, 1e-6] {
        let y = to_vec(&solve(&SolverConfig::dopri5(rtol, rtol * 1e-2), &f, &y0, 0.0, t1).unwrap().y);
        errs.push(max_err(&y, &reference));
    }
    eprintln!("van der pol errors {errs:?}");
    // Global error over 5 time units accumulates local errors: measured
    // error / rtol = 14, 1.9, 1.3, 1.1, so the bound is 20x rtol.
    for (e, rtol) in errs.iter().zip([1e-3, 1e-4, 1e-5, 1e-6]) {
        assert!(*e < 20.0 * rtol, "rtol {rtol:e}: error {e:e}");
    }
    for w in errs.windows(2) {
        assert!(w[0] / w[1] > 3.0, "{errs:?}");
    }
    assert!(errs[0] / errs[3] > 1000.0, "{errs:?}");
}

#[test]
fn zero_length_interval_returns_y0_and_f32_works() {
    let y0 = Tensor::new(&[1.0f32, 2.0], &Device::Cpu).unwrap();
    let f = |_t: f64, y: &Tensor| y.neg();
    let sol = solve(&SolverConfig::dopri5(1e-3, 1e-4), &f, &y0, 0.7, 0.7).unwrap();
    assert_eq!(to_vec(&sol.y), vec![1.0, 2.0]);
    assert_eq!(sol.stats.nfe, 0);
    for cfg in [SolverConfig::rk4(10), SolverConfig::dopri5(1e-5, 1e-7)] {
        let sol = solve(&cfg, &f, &y0, 0.0, 1.0).unwrap();
        assert_eq!(sol.y.dtype(), DType::F32);
        let y = to_vec(&sol.y);
        assert!((y[1] - 2.0 * (-1.0f64).exp()).abs() < 1e-5, "{cfg:?}: {y:?}");
    }
}
