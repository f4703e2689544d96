//! Time only the default quadratic fit of the paper's cube case (500 frames,
//! 156 points, d = 0.3): `cargo run --release --example cube_quadratic [principal|first|optimal]`.
use quadrig::fit::{fit_segment, FitOptions, LocalFrame};
use quadrig::synth::cube::{synthetic_cube, CubeOptions};

fn main() {
    let frame = match std::env::args().nth(1).as_deref() {
        Some("first") => LocalFrame::First,
        Some("optimal") => LocalFrame::Optimal,
        _ => LocalFrame::Principal,
    };
    let cube = synthetic_cube(&CubeOptions::default());
    let opts = FitOptions {
        frame,
        ..Default::default()
    };
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let fit = fit_segment(&cube.positions, &opts).unwrap();
        println!(
            "quadratic ({frame:?} frame): error {:.2e}% iterations {} converged {} wall {:.3} s",
            fit.error_percent,
            fit.iterations,
            fit.converged,
            t.elapsed().as_secs_f64()
        );
    }
}
