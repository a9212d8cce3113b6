//! Small shared helpers: seeded RNG, memory readings, large-stack threads, atomic
//! writes, a checked matrix product on slices, the field names of a serde struct,
//! process liveness, input quoted in messages with a size limit, YAML errors in the user's terms.

pub mod atomic;
pub mod excerpt;
pub mod gemm;
pub mod mem;
pub mod process;
pub mod rng;
pub mod serde_fields;
pub mod stack;
pub mod yaml;
