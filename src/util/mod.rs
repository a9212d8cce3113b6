//! Small shared helpers: seeded RNG, memory readings, large-stack threads, atomic writes.

pub mod atomic;
pub mod mem;
pub mod rng;
pub mod stack;
