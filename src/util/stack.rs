//! Run work on a thread with a large stack.
//!
//! candle's backward pass and Tensor drop recurse once per graph node, so a long
//! unrolled ODE solve overflows the default 8 MiB stack. Training, evaluation and
//! long-solve tests run through [`with_big_stack`].

/// Stack size for training threads: 1 GiB of address space (only touched pages cost memory).
pub const BIG_STACK_BYTES: usize = 1 << 30;

/// Runs `f` on a new thread with a [`BIG_STACK_BYTES`] stack and returns its result.
/// A panic in `f` is resumed on the caller's thread.
pub fn with_big_stack<T, F>(f: F) -> T
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    let handle = std::thread::Builder::new()
        .stack_size(BIG_STACK_BYTES)
        .spawn(f)
        .expect("could not spawn a thread with a large stack");
    match handle.join() {
        Ok(v) => v,
        Err(panic) => std::panic::resume_unwind(panic),
    }
}
