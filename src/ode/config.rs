//! Solver configuration: which method, its step count or tolerances, and the
//! limits of the adaptive solver. Deserialised from the training config
//! (unknown keys are rejected so that typos do not silently fall back to defaults).

use serde::{Deserialize, Serialize};

use super::tableau::{self, ButcherTableau};

/// The explicit Runge-Kutta methods on offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Forward Euler, order 1, fixed step.
    Euler,
    /// Explicit midpoint, order 2, fixed step.
    Midpoint,
    /// Classical Runge-Kutta, order 4, fixed step.
    Rk4,
    /// Dormand-Prince 5(4), adaptive step (FSAL).
    Dopri5,
}

impl Method {
    /// The name used in configs and error messages ("euler", "midpoint", "rk4", "dopri5").
    pub fn name(self) -> &'static str {
        match self {
            Method::Euler => "euler",
            Method::Midpoint => "midpoint",
            Method::Rk4 => "rk4",
            Method::Dopri5 => "dopri5",
        }
    }

    /// The method's Butcher tableau.
    pub fn tableau(self) -> ButcherTableau {
        match self {
            Method::Euler => tableau::euler(),
            Method::Midpoint => tableau::midpoint(),
            Method::Rk4 => tableau::rk4(),
            Method::Dopri5 => tableau::dopri5(),
        }
    }

    /// Whether the step size is chosen by error control (only dopri5).
    pub fn is_adaptive(self) -> bool {
        matches!(self, Method::Dopri5)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

fn default_steps() -> usize {
    1
}

fn default_max_steps() -> usize {
    10_000
}

fn default_min_step() -> f64 {
    1e-10
}

/// How to solve one interval.
///
/// Fixed-step methods use `steps` equal steps per solve interval and ignore the
/// tolerances; dopri5 uses `rtol`/`atol` (both required), `max_steps` (accepted
/// plus rejected trial steps per solve) and `min_step` (absolute, in the solve's
/// time units; for [`super::solve_scaled`] that is tau in [0, 1]) and ignores `steps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    pub method: Method,
    #[serde(default = "default_steps")]
    pub steps: usize,
    #[serde(default)]
    pub rtol: Option<f64>,
    #[serde(default)]
    pub atol: Option<f64>,
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    #[serde(default = "default_min_step")]
    pub min_step: f64,
}

impl SolverConfig {
    fn fixed(method: Method, steps: usize) -> Self {
        Self {
            method,
            steps,
            rtol: None,
            atol: None,
            max_steps: default_max_steps(),
            min_step: default_min_step(),
        }
    }

    /// Forward Euler with `steps` steps per interval.
    pub fn euler(steps: usize) -> Self {
        Self::fixed(Method::Euler, steps)
    }

    /// Explicit midpoint with `steps` steps per interval.
    pub fn midpoint(steps: usize) -> Self {
        Self::fixed(Method::Midpoint, steps)
    }

    /// Classical RK4 with `steps` steps per interval.
    pub fn rk4(steps: usize) -> Self {
        Self::fixed(Method::Rk4, steps)
    }

    /// Adaptive Dormand-Prince 5(4) with the given tolerances and default limits.
    pub fn dopri5(rtol: f64, atol: f64) -> Self {
        Self {
            rtol: Some(rtol),
            atol: Some(atol),
            ..Self::fixed(Method::Dopri5, 1)
        }
    }

    /// Checks the config; the message says what to change.
    pub fn validate(&self) -> Result<(), String> {
        let m = self.method.name();
        if !self.method.is_adaptive() {
            if self.steps == 0 {
                return Err(format!("{m} needs `steps` >= 1 (steps per solve interval, e.g. steps: 4)"));
            }
            return Ok(());
        }
        let (rtol, atol) = match (self.rtol, self.atol) {
            (Some(r), Some(a)) => (r, a),
            _ => {
                return Err(format!(
                    "{m} needs `rtol` and `atol` (try rtol: 1e-3, atol: 1e-4)"
                ))
            }
        };
        for (name, v) in [("rtol", rtol), ("atol", atol)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{m}: `{name}` must be a positive finite number, got {v}"));
            }
        }
        if self.max_steps == 0 {
            return Err(format!("{m}: `max_steps` must be >= 1 (e.g. max_steps: 10000)"));
        }
        if !(self.min_step.is_finite() && self.min_step >= 0.0) {
            return Err(format!(
                "{m}: `min_step` must be a finite number >= 0 (e.g. min_step: 1e-10), got {}",
                self.min_step
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructors_validate() {
        for c in [SolverConfig::euler(1), SolverConfig::midpoint(2), SolverConfig::rk4(3), SolverConfig::dopri5(1e-3, 1e-4)] {
            assert_eq!(c.validate(), Ok(()), "{c:?}");
        }
    }

    #[test]
    fn bad_configs_name_the_field() {
        assert!(SolverConfig::rk4(0).validate().unwrap_err().contains("steps"));
        let mut c = SolverConfig::dopri5(1e-3, 1e-4);
        c.rtol = None;
        assert!(c.validate().unwrap_err().contains("rtol"));
        assert!(SolverConfig::dopri5(-1.0, 1e-4).validate().unwrap_err().contains("rtol"));
        assert!(SolverConfig::dopri5(1e-3, 0.0).validate().unwrap_err().contains("atol"));
        let mut c = SolverConfig::dopri5(1e-3, 1e-4);
        c.max_steps = 0;
        assert!(c.validate().unwrap_err().contains("max_steps"));
        c.max_steps = 10;
        c.min_step = f64::NAN;
        assert!(c.validate().unwrap_err().contains("min_step"));
    }

    #[test]
    fn json_roundtrip_and_defaults() {
        let c: SolverConfig = serde_json::from_str(r#"{"method": "rk4"}"#).unwrap();
        assert_eq!(c, SolverConfig::rk4(1));
        let d = SolverConfig::dopri5(1e-3, 1e-4);
        let back: SolverConfig = serde_json::from_str(&serde_json::to_string(&d).unwrap()).unwrap();
        assert_eq!(back, d);
        assert_eq!(serde_json::to_string(&Method::Dopri5).unwrap(), "\"dopri5\"");
    }
}
