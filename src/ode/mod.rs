//! ODE solvers written on candle tensors so that the tape differentiates through them.
