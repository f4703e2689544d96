//! What the evaluation examples share: their command line.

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
