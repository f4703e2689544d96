//! Synthetic data with known ground truth, for tests and demos.
//! `cube` reproduces the paper's synthetic cube experiment (Sec. 4.1).
//! Randomness comes from a small deterministic PRNG (SplitMix64), so the
//! library needs no random-number dependency and a seed fixes everything.

pub mod chain;
// Index loops mirror the construction.
#[allow(clippy::needless_range_loop)]
pub mod cube;
pub mod rng;

pub use rng::SplitMix64;
