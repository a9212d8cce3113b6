//! ODE solver benchmark on a GRU-sized right-hand side (batch 64, hidden 64, f32, CPU).
//!
//! `cargo bench --bench ode_solver` prints, for rk4 and dopri5 (rtol 1e-3, atol 1e-4):
//! right-hand-side evaluations per second forward-only (the tape is built but not
//! used) and forward+backward (loss = sum of the final state), and the memory the
//! tape holds per rk4 step (RSS growth over a long solve kept alive).

use std::time::{Duration, Instant};

use candle_core::{DType, Device, Tensor, Var};
use odegrud::ode::{solve, OdeRhs, SolveStats, SolverConfig};
use odegrud::util::{mem, rng::Rng, stack::with_big_stack};

const BATCH: usize = 64;
const HIDDEN: usize = 64;
/// Each timed measurement runs for about this long.
const BUDGET: Duration = Duration::from_secs(3);

/// f(h) = z * (h_tilde - h), z = sigmoid(h U_z + b_z), r = sigmoid(h U_r + b_r),
/// h_tilde = tanh((r * h) U + b): the ODE-GRU-D hidden dynamics without inputs.
struct GruRhs {
    uz: Var,
    ur: Var,
    u: Var,
    bz: Var,
    br: Var,
    b: Var,
}

fn uniform(rng: &mut Rng, shape: &[usize], bound: f64) -> Var {
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| ((rng.uniform() * 2.0 - 1.0) * bound) as f32).collect();
    Var::from_tensor(&Tensor::from_vec(v, shape, &Device::Cpu).unwrap()).unwrap()
}

impl GruRhs {
    fn new(rng: &mut Rng) -> Self {
        let k = 1.0 / (HIDDEN as f64).sqrt();
        let mut w = || uniform(rng, &[HIDDEN, HIDDEN], k);
        let (uz, ur, u) = (w(), w(), w());
        let mut bias = || uniform(rng, &[HIDDEN], k);
        Self { uz, ur, u, bz: bias(), br: bias(), b: bias() }
    }
}

impl OdeRhs for GruRhs {
    fn eval(&self, _t: f64, h: &Tensor) -> candle_core::Result<Tensor> {
        let z = candle_nn::ops::sigmoid(&h.matmul(self.uz.as_tensor())?.broadcast_add(self.bz.as_tensor())?)?;
        let r = candle_nn::ops::sigmoid(&h.matmul(self.ur.as_tensor())?.broadcast_add(self.br.as_tensor())?)?;
        let h_tilde = (r * h)?.matmul(self.u.as_tensor())?.broadcast_add(self.b.as_tensor())?.tanh()?;
        z * (h_tilde - h)?
    }
}

struct Rate {
    evals_per_s: f64,
    per_solve: SolveStats,
}

/// Repeats `solve (+ backward)` for about [`BUDGET`] and returns RHS evaluations per second.
fn measure(cfg: &SolverConfig, f: &GruRhs, h0: &Tensor, t1: f64, backward: bool) -> Rate {
    let mut total = SolveStats::default();
    let mut per_solve = SolveStats::default();
    let start = Instant::now();
    let mut reps = 0;
    while start.elapsed() < BUDGET || reps < 2 {
        let sol = solve(cfg, f, h0, 0.0, t1).expect("solve");
        if backward {
            let grads = sol.y.sum_all().unwrap().backward().unwrap();
            assert!(grads.get(&f.u).is_some());
        }
        per_solve = sol.stats;
        total += sol.stats;
        reps += 1;
    }
    Rate { evals_per_s: total.nfe as f64 / start.elapsed().as_secs_f64(), per_solve }
}

/// RSS growth per rk4 step while the whole tape of a `steps`-step solve is alive.
fn tape_bytes_per_step(f: &GruRhs, h0: &Tensor, steps: usize) -> Option<f64> {
    let before = mem::current_rss_bytes()?;
    let sol = solve(&SolverConfig::rk4(steps), f, h0, 0.0, 1.0).expect("solve");
    let after = mem::current_rss_bytes()?;
    drop(sol);
    Some(after.saturating_sub(before) as f64 / steps as f64)
}

fn run() {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into());
    println!("ODE solver bench: GRU right-hand side, batch {BATCH}, hidden {HIDDEN}, f32, CPU");
    println!("RAYON_NUM_THREADS = {threads}; available parallelism = {:?}", std::thread::available_parallelism().map(|n| n.get()).ok());
    let mut rng = Rng::new(2012);
    let f = GruRhs::new(&mut rng);
    let h0: Vec<f32> = (0..BATCH * HIDDEN).map(|_| rng.normal() as f32).collect();
    let h0 = Tensor::from_vec(h0, (BATCH, HIDDEN), &Device::Cpu).unwrap();
    assert_eq!(h0.dtype(), DType::F32);

    let t1 = 4.0;
    let cases = [("rk4 (16 steps)", SolverConfig::rk4(16)), ("dopri5 (1e-3, 1e-4)", SolverConfig::dopri5(1e-3, 1e-4))];
    println!();
    println!("solve over t in [0, {t1}]; each row timed for ~{}s", BUDGET.as_secs());
    println!("{:<22} {:>16} {:>22} {:>24}", "method", "forward RHS/s", "forward+backward RHS/s", "per solve (nfe/acc/rej)");
    for (name, cfg) in &cases {
        let fwd = measure(cfg, &f, &h0, t1, false);
        let both = measure(cfg, &f, &h0, t1, true);
        let s = fwd.per_solve;
        println!(
            "{:<22} {:>16.0} {:>22.0} {:>24}",
            name,
            fwd.evals_per_s,
            both.evals_per_s,
            format!("{}/{}/{}", s.nfe, s.accepted, s.rejected)
        );
    }
    let steps = 1000;
    match tape_bytes_per_step(&f, &h0, steps) {
        Some(b) => println!(
            "\ntape memory, rk4 {steps} steps forward, graph kept alive: {:.0} KiB per step ({:.1} KiB per RHS evaluation; state is {} KiB)",
            b / 1024.0,
            b / 4096.0,
            BATCH * HIDDEN * 4 / 1024
        ),
        None => println!("\ntape memory: /proc/self/status not readable on this platform"),
    }
    if let Some(p) = mem::peak_rss_bytes() {
        println!("peak RSS of the bench: {:.0} MiB", p as f64 / (1024.0 * 1024.0));
    }
}

fn main() {
    // Dropping a long solve's tape recurses per node: run on a big stack.
    with_big_stack(run);
}
