//! What the examples share: their command line, and the CMU 01_01 segment
//! map of `profile_body`, `outlier_cost` and BENCH.md. Each example uses
//! only part of it.
#![allow(dead_code)]

/// `--stride N` on the command line (default 1): every N-th frame.
pub fn stride_from_args() -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--stride")
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
}

/// Run an example: its error on stderr and exit status 1 on failure.
pub fn run_example(run: impl FnOnce() -> quadrig::Result<()>) {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

/// The CMU 01_01 take's segments (labels without the subject prefix).
pub const CMU_SEGMENTS: &[(&str, &[&str])] = &[
    ("head", &["LFHD", "RFHD", "LBHD", "RBHD"]),
    ("torso", &["C7", "T10", "CLAV", "STRN", "RBAC"]),
    ("pelvis", &["LFWT", "RFWT", "LBWT", "RBWT"]),
    ("lleg", &["LTHI", "LKNE", "LSHN", "LANK"]),
    ("rleg", &["RTHI", "RKNE", "RSHN", "RANK"]),
    ("lfoot", &["LHEE", "LTOE", "LMT5"]),
    ("rfoot", &["RHEE", "RTOE", "RMT5"]),
    ("lupperarm", &["LSHO", "LUPA", "LELB"]),
    ("rupperarm", &["RSHO", "RUPA", "RELB"]),
    ("lforearm", &["LFRM", "LWRA", "LWRB", "LFIN"]),
    ("rforearm", &["RFRM", "RWRA", "RWRB", "RFIN"]),
];

/// `CMU_SEGMENTS` as owned (segment, labels) pairs.
pub fn cmu_segments() -> Vec<(String, Vec<String>)> {
    CMU_SEGMENTS
        .iter()
        .map(|(n, m)| (n.to_string(), m.iter().map(|s| s.to_string()).collect()))
        .collect()
}
