//! Evaluation on real capture files: segment maps (label lists per
//! segment), per-segment accuracy of the three models (paper Sec. 2.1, 2.3,
//! 3), relative-motion errors against bone-pin ground truth, and joint
//! comparisons against reference points. Used by `tests/real_*.rs` and
//! the evaluation examples; behind the development feature `eval`, so the
//! library and the wheel do not ship it.

pub mod accuracy;
pub mod bonepin;
pub mod file_joints;
pub mod joint_compare;
pub mod relative;
pub mod segments;
pub mod truth;

use std::path::PathBuf;

/// The shared data directory: `$QUADRIG_SHARED/data` if set, else
/// `<crate>/../shared/data` (as the test helper `tests/common`).
pub fn shared_data_dir() -> PathBuf {
    match std::env::var_os("QUADRIG_SHARED") {
        Some(p) => PathBuf::from(p).join("data"),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"),
    }
}

/// `tests/data/segments` of this crate.
pub fn segment_map_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/segments")
}
