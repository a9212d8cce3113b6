//! Failures: every error names the solver, the time and the cause.

use candle_core::{DType, Device, Tensor};
use odegrud::ode::{solve, NonFiniteKind, SolveError, SolverConfig};

fn y0() -> Tensor {
    Tensor::new(&[1.0f64, 0.5], &Device::Cpu).unwrap()
}

#[test]
fn nan_rhs_in_fixed_step_reports_solver_and_first_bad_time() {
    // f turns NaN for t > 0.3; rk4 with 10 steps on [0, 1]: the step from 0.3 to 0.4
    // evaluates stages at t > 0.3, so the state at t = 0.4 is the first NaN.
    let f = |t: f64, y: &Tensor| if t > 0.3 + 1e-9 { y.affine(f64::NAN, 0.0) } else { y.neg() };
    let err = solve(&SolverConfig::rk4(10), &f, &y0(), 0.0, 1.0).unwrap_err();
    match &err {
        SolveError::NonFinite { solver, t, kind, .. } => {
            assert_eq!(*solver, "rk4");
            assert!((t - 0.4).abs() < 1e-12, "t = {t}");
            assert_eq!(*kind, NonFiniteKind::Nan);
        }
        e => panic!("expected NonFinite, got {e:?}"),
    }
    let msg = err.to_string();
    assert!(msg.starts_with("rk4: the state became NaN at t = 0.4;"), "{msg}");
    assert_eq!(err.solver(), Some("rk4"));
}

#[test]
fn inf_rhs_says_inf() {
    let f = |_t: f64, y: &Tensor| y.affine(0.0, f64::INFINITY);
    let err = solve(&SolverConfig::euler(4), &f, &y0(), 0.0, 1.0).unwrap_err();
    assert!(err.to_string().contains("euler: the state became inf at t = 0.25;"), "{err}");
}

#[test]
fn dopri5_nan_at_start_and_midway_are_errors() {
    let cfg = SolverConfig::dopri5(1e-6, 1e-8);
    let always = |_t: f64, y: &Tensor| y.affine(f64::NAN, 0.0);
    let err = solve(&cfg, &always, &y0(), 0.0, 1.0).unwrap_err();
    assert!(err.to_string().contains("dopri5: the right-hand side became NaN at t = 0;"), "{err}");
    // NaN only beyond t = 0.3: trial steps across it are rejected and shrunk until
    // min_step; the error must still say NaN (not a step-size failure), near t = 0.3.
    let later = |t: f64, y: &Tensor| if t > 0.3 { y.affine(f64::NAN, 0.0) } else { y.neg() };
    let err = solve(&cfg, &later, &y0(), 0.0, 1.0).unwrap_err();
    match err {
        SolveError::NonFinite { solver: "dopri5", t, kind: NonFiniteKind::Nan, .. } => {
            assert!((t - 0.3).abs() < 1e-6, "t = {t}")
        }
        e => panic!("expected NonFinite near 0.3, got {e:?}"),
    }
}

#[test]
fn stiff_problem_with_few_steps_is_too_many_steps() {
    // y' = -1000 (y - cos t): dopri5's stability limit forces h ~ 3e-3 over [0, 10].
    let f = |t: f64, y: &Tensor| y.affine(-1000.0, 1000.0 * t.cos());
    let mut cfg = SolverConfig::dopri5(1e-6, 1e-8);
    cfg.max_steps = 50;
    let err = solve(&cfg, &f, &y0(), 0.0, 10.0).unwrap_err();
    assert!(matches!(err, SolveError::TooManySteps { solver: "dopri5", max_steps: 50, .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("raise max_steps") && msg.starts_with("dopri5:"), "{msg}");
    let t = err.time().unwrap();
    assert!(t > 0.0 && t < 10.0, "{t}");
    // With enough steps the same problem solves.
    cfg.max_steps = 100_000;
    let sol = solve(&cfg, &f, &y0(), 0.0, 10.0).unwrap();
    assert!(sol.stats.accepted > 50);
}

#[test]
fn blow_up_hits_min_step() {
    // y' = y^2, y(0) = 1 blows up at t = 1: steps shrink like (1 - t).
    let f = |_t: f64, y: &Tensor| y.sqr();
    let mut cfg = SolverConfig::dopri5(1e-6, 1e-8);
    cfg.min_step = 1e-4;
    let err = solve(&cfg, &f, &Tensor::new(&[1.0f64], &Device::Cpu).unwrap(), 0.0, 2.0).unwrap_err();
    match &err {
        SolveError::StepTooSmall { solver: "dopri5", t, h, min_step } => {
            assert!(*t < 1.0 && *t > 0.9, "t = {t}");
            assert!(h < min_step);
        }
        e => panic!("expected StepTooSmall, got {e:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("fell below min_step 1e-4") && msg.contains("stiff"), "{msg}");
}

#[test]
fn dopri5_without_rtol_is_invalid_config() {
    let mut cfg = SolverConfig::dopri5(1e-3, 1e-4);
    cfg.rtol = None;
    assert!(cfg.validate().unwrap_err().contains("`rtol`"));
    let f = |_t: f64, y: &Tensor| Ok(y.clone());
    let err = solve(&cfg, &f, &y0(), 0.0, 1.0).unwrap_err();
    assert!(matches!(err, SolveError::InvalidConfig { solver: "dopri5", .. }));
    assert!(err.to_string().contains("rtol: 1e-3, atol: 1e-4"), "{err}");
    let err = solve(&SolverConfig::rk4(2), &f, &y0(), 1.0, 0.0).unwrap_err();
    assert!(err.to_string().contains("t1 >= t0"), "{err}");
}

#[test]
fn unknown_config_key_is_rejected() {
    let ok: Result<SolverConfig, _> = serde_json::from_str(r#"{"method": "dopri5", "rtol": 1e-3, "atol": 1e-4}"#);
    assert_eq!(ok.unwrap(), SolverConfig::dopri5(1e-3, 1e-4));
    let bad = serde_json::from_str::<SolverConfig>(r#"{"method": "dopri5", "rtol": 1e-3, "atol": 1e-4, "tol": 1e-3}"#);
    assert!(bad.unwrap_err().to_string().contains("unknown field `tol`"));
    assert!(serde_json::from_str::<SolverConfig>(r#"{"method": "RK45"}"#).is_err());
}

#[test]
fn rhs_shape_errors_surface_as_candle_errors() {
    let f = |_t: f64, _y: &Tensor| Tensor::zeros(3, DType::F64, &Device::Cpu);
    let err = solve(&SolverConfig::rk4(2), &f, &y0(), 0.0, 1.0).unwrap_err();
    assert!(matches!(err, SolveError::Candle(_)), "{err:?}");
    let _: anyhow::Error = err.into();
}
