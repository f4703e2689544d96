//! Synthetic data with known ground truth, for tests and demos.
//! `cube` reproduces the paper's synthetic cube experiment (Sec. 4.1),
//! `chain` articulated chains, `humanoid` a full body (issue #17).
//! Randomness comes from a small deterministic PRNG (SplitMix64), so the
//! library needs no random-number dependency and a seed fixes everything.

pub mod chain;
// Index loops mirror the construction.
#[allow(clippy::needless_range_loop)]
pub mod cube;
pub mod humanoid;
pub mod rng;

pub use rng::SplitMix64;

use crate::error::{Error, Result};

/// Largest synthetic take, in samples (frames × points): 10 million, about
/// 0.5 GB for the cube's noisy and clean positions (2 × 24 bytes a
/// sample); 64,102 cube frames, 10 minutes at 100 Hz. Larger requests
/// (`frames=10**8`) are refused with an error instead of aborting the
/// process when the allocation fails.
pub const MAX_SYNTHETIC_SAMPLES: usize = 10_000_000;

/// Refuse a synthetic take of `frames` × `points` samples over
/// [`MAX_SYNTHETIC_SAMPLES`]; `what` names the generator in the message.
pub fn check_size(what: &str, frames: usize, points: usize) -> Result<()> {
    match frames.checked_mul(points) {
        Some(n) if n <= MAX_SYNTHETIC_SAMPLES => Ok(()),
        _ => Err(Error::invalid(format!(
            "{what}: {frames} frames x {points} points is more than the \
             {MAX_SYNTHETIC_SAMPLES} samples a synthetic take may hold; ask for at most {} frames",
            MAX_SYNTHETIC_SAMPLES / points.max(1)
        ))),
    }
}
