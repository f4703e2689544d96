//! Synthetic motion capture with known ground truth, for tests and demos.

pub mod chain;
pub mod rng;
