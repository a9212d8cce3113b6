//! Small shared helpers: seeded RNG, memory readings, large-stack threads, atomic
//! writes, a checked matrix product on slices, the field names of a serde struct,
//! process liveness.

pub mod atomic;
pub mod gemm;
pub mod mem;
pub mod process;
pub mod rng;
pub mod serde_fields;
pub mod stack;
