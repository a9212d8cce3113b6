//! Small shared helpers: seeded RNG, memory readings, large-stack threads, atomic
//! writes, a checked matrix product on slices, process liveness.

pub mod atomic;
pub mod gemm;
pub mod mem;
pub mod process;
pub mod rng;
pub mod stack;
