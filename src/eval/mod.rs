//! Evaluation on real capture files: segment maps (label lists per
//! segment), per-segment accuracy of the three models (paper Sec. 2.1, 2.3,
//! 3), relative-motion errors against bone-pin ground truth, and joint
//! comparisons against reference points. Used by `tests/real_*.rs` and
//! `examples/evaluate.rs`.

pub mod accuracy;
pub mod bonepin;
pub mod file_joints;
pub mod joint_compare;
pub mod relative;
pub mod segments;
pub mod truth;

use std::path::PathBuf;

/// The shared data directory: `$QUADRIG_SHARED/data` if set, else
/// `<crate>/../shared/data`, else `/work/shared/data` (as the test helper).
pub fn shared_data_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("QUADRIG_SHARED") {
        return PathBuf::from(p).join("data");
    }
    let local = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    if local.exists() {
        local.join("data")
    } else {
        PathBuf::from("/work/shared/data")
    }
}

/// `tests/data/segments` of this crate.
pub fn segment_map_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/segments")
}

/// `--stride N` on the command line (default 1): every N-th frame, for the
/// evaluation examples.
pub fn stride_from_args() -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--stride")
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
}

/// Run an evaluation example: its error on stderr and exit status 1 on
/// failure.
pub fn run_example(run: impl FnOnce() -> crate::Result<()>) {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
