//! Butcher tableaux of the explicit Runge-Kutta methods, as plain data.
//!
//! A method is fully described by its tableau; the single generic stepper in
//! [`super::step`] interprets it. Coefficients are written as exact fractions so
//! that the invariants (row sums, weight sums) hold to roundoff.

/// An explicit Runge-Kutta method (c, A, b) with an optional embedded error estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct ButcherTableau {
    /// Method name as it appears in configs and error messages (e.g. "dopri5").
    pub name: &'static str,
    /// Stage times as fractions of the step, `c[i]`; `c[0] == 0`.
    pub c: Vec<f64>,
    /// Strictly lower-triangular stage coefficients: `a[i]` has `i` entries
    /// (row 0 is empty).
    pub a: Vec<Vec<f64>>,
    /// Solution weights (the propagated, higher-order solution).
    pub b: Vec<f64>,
    /// Error weights `b - b_hat` (embedded lower-order solution), if adaptive.
    pub b_err: Option<Vec<f64>>,
    /// Order of the propagated solution `b`.
    pub order: usize,
    /// Order of the error estimator's lower-order solution (4 for dopri5);
    /// the controller's exponent is `-1 / (error_order + 1)`.
    pub error_order: Option<usize>,
    /// First Same As Last: the last stage is evaluated at `(t + h, y_new)`, so it
    /// is the first stage of the next step.
    pub fsal: bool,
}

impl ButcherTableau {
    /// Number of stages (right-hand-side evaluations per step without FSAL reuse).
    pub fn stages(&self) -> usize {
        self.c.len()
    }
}

/// Forward Euler: order 1, one stage.
pub fn euler() -> ButcherTableau {
    ButcherTableau {
        name: "euler",
        c: vec![0.0],
        a: vec![vec![]],
        b: vec![1.0],
        b_err: None,
        order: 1,
        error_order: None,
        fsal: false,
    }
}

/// Explicit midpoint rule: order 2, two stages.
pub fn midpoint() -> ButcherTableau {
    ButcherTableau {
        name: "midpoint",
        c: vec![0.0, 1.0 / 2.0],
        a: vec![vec![], vec![1.0 / 2.0]],
        b: vec![0.0, 1.0],
        b_err: None,
        order: 2,
        error_order: None,
        fsal: false,
    }
}

/// The classical fourth-order Runge-Kutta method.
pub fn rk4() -> ButcherTableau {
    ButcherTableau {
        name: "rk4",
        c: vec![0.0, 1.0 / 2.0, 1.0 / 2.0, 1.0],
        a: vec![vec![], vec![1.0 / 2.0], vec![0.0, 1.0 / 2.0], vec![0.0, 0.0, 1.0]],
        b: vec![1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
        b_err: None,
        order: 4,
        error_order: None,
        fsal: false,
    }
}

/// Dormand-Prince 5(4) (Dormand and Prince 1980; Hairer, Norsett, Wanner, Table II.5.2):
/// seven stages, FSAL, fifth-order solution with a fourth-order embedded estimate.
pub fn dopri5() -> ButcherTableau {
    let b = vec![
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
        0.0,
    ];
    let b_hat = [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ];
    let b_err = b.iter().zip(b_hat.iter()).map(|(x, y)| x - y).collect();
    ButcherTableau {
        name: "dopri5",
        c: vec![0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0],
        a: vec![
            vec![],
            vec![1.0 / 5.0],
            vec![3.0 / 40.0, 9.0 / 40.0],
            vec![44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
            vec![19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0],
            vec![
                9017.0 / 3168.0,
                -355.0 / 33.0,
                46732.0 / 5247.0,
                49.0 / 176.0,
                -5103.0 / 18656.0,
            ],
            // FSAL: the last stage is evaluated at the fifth-order solution.
            b[..6].to_vec(),
        ],
        b,
        b_err: Some(b_err),
        order: 5,
        error_order: Some(4),
        fsal: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all() -> Vec<ButcherTableau> {
        vec![euler(), midpoint(), rk4(), dopri5()]
    }

    #[test]
    fn shapes_are_consistent() {
        for t in all() {
            let s = t.stages();
            assert_eq!(t.a.len(), s, "{}", t.name);
            assert_eq!(t.b.len(), s, "{}", t.name);
            for (i, row) in t.a.iter().enumerate() {
                assert_eq!(row.len(), i, "{}: row {i} must be strictly lower-triangular", t.name);
            }
            if let Some(e) = &t.b_err {
                assert_eq!(e.len(), s, "{}", t.name);
            }
        }
    }

    #[test]
    fn rows_of_a_sum_to_c_and_c0_is_zero() {
        for t in all() {
            assert_eq!(t.c[0], 0.0, "{}", t.name);
            for (i, row) in t.a.iter().enumerate() {
                let s: f64 = row.iter().sum();
                assert!((s - t.c[i]).abs() < 1e-14, "{}: row {i} sums to {s}, c = {}", t.name, t.c[i]);
            }
        }
    }

    #[test]
    fn weights_sum_to_one_and_error_weights_to_zero() {
        for t in all() {
            let s: f64 = t.b.iter().sum();
            assert!((s - 1.0).abs() < 1e-14, "{}: b sums to {s}", t.name);
            if let Some(e) = &t.b_err {
                let s: f64 = e.iter().sum();
                assert!(s.abs() < 1e-14, "{}: error weights sum to {s}", t.name);
                assert!(e.iter().any(|x| x.abs() > 1e-6), "{}: error weights all zero", t.name);
            }
        }
    }

    #[test]
    fn order_conditions_up_to_the_stated_order() {
        // sum b_i c_i^(q-1) = 1/q for q <= order (the bushy-tree conditions), a
        // necessary check that catches a mistyped b or c.
        for t in all() {
            for q in 1..=t.order {
                let s: f64 = t.b.iter().zip(&t.c).map(|(b, c)| b * c.powi(q as i32 - 1)).sum();
                assert!((s - 1.0 / q as f64).abs() < 1e-13, "{}: q = {q}: {s}", t.name);
            }
        }
    }

    #[test]
    fn dopri5_is_fsal() {
        let t = dopri5();
        assert!(t.fsal);
        assert_eq!(*t.c.last().unwrap(), 1.0);
        let last = t.a.last().unwrap();
        for (j, a) in last.iter().enumerate() {
            assert_eq!(*a, t.b[j], "a[6][{j}] must equal b[{j}]");
        }
        assert_eq!(*t.b.last().unwrap(), 0.0, "FSAL stage has zero weight in b");
        assert_eq!(t.error_order, Some(4));
    }
}
