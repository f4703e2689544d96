//! Time the paper's cube case: `cargo run --release --example cube_fit`.
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model};
use quadrig::synth::cube::{synthetic_cube, CubeOptions};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let d = args.first().copied().unwrap_or(0.3);
    let cube = synthetic_cube(&CubeOptions {
        deformation: d,
        noise: args.get(1).copied().unwrap_or(0.0),
        missing: args.get(2).copied().unwrap_or(0.0),
        gap: args.get(3).copied().unwrap_or(0.0) as usize,
        ..Default::default()
    });
    for model in [Model::Rigid, Model::Weighted, Model::Quadratic] {
        let opts = FitOptions {
            model,
            frame: LocalFrame::First,
            ..Default::default()
        };
        let t = std::time::Instant::now();
        let fit = fit_segment(&cube.positions, &opts).unwrap();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "{model:?}: error {:.4}% iterations {} converged {} time {:.3} s",
            fit.error_percent, fit.iterations, fit.converged, dt
        );
        for s in fit.summary.iterations.iter().take(40) {
            println!(
                "  it {} cost {:.6e} step {:.3e} lambda {:.3e} active {} acc {}",
                s.iteration, s.cost, s.step_norm, s.damping, s.bounds_active, s.accepted
            );
        }
    }
}
