//! quadrig: soft-tissue-aware rigs from optical motion capture.
//!
//! The core implements Fayad, Del Bue, Agapito & Aguiar, *Human body
//! modelling using quadratic deformations*: per body segment a rigid
//! factorization (Sec. 2.1), a weighted factorization (Sec. 2.3) and the
//! quadratic deformation model (Sec. 3) fitted by bounded Levenberg–Marquardt,
//! then joints between segments (Sec. 2.2) and the articulated skeleton.
//!
//! The core is pure Rust and never touches Python; `src/py` (feature
//! `python`) is a thin pyo3 layer over it.

pub mod bind;
pub mod body;
pub mod body_skeleton;
pub mod capture;
pub mod error;
#[cfg(feature = "eval")]
pub mod eval;
pub mod export;
pub mod fit;
pub mod io;
pub mod joints;
pub mod kinematic;
pub mod markers;
pub mod motion;
pub mod names;
pub mod progress;
pub mod report;
pub mod rig;
pub mod rig_build;
pub mod segments;
pub mod solver;
pub mod synth;

#[cfg(feature = "python")]
mod py;

pub use error::{Error, Result};

/// The crate version, as the Python module and the add-on report it.
pub fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}
