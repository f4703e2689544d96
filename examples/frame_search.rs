//! The local frame on unknown axes (issue 14): synthetic cubes whose data
//! never show the true local axes, fitted with `frame = principal`, `first`
//! and `optimal`, against the same data fitted on the true axes.
//!
//! Hiding the axes: the cube's rest shape is subsampled to `points` of its
//! 156 points (seeded; breaks the cube's symmetry so that the principal axes
//! are defined) and the whole capture is rotated by a fixed seeded random
//! rotation G, so no frame (in particular not the first, where the
//! generator's R_0 = I) shows the true axes. "true" fits the unrotated data
//! with `frame = first`, which then are the true axes.
//!
//! `cargo run --release --example frame_search -- [frames] [points] [noise]
//! [missing] [seeds] [d,d,...] [recentred]`, defaults 240 102 0 0 1 0.3,0.4 1
//! (`examples/hidden`: 1 re-centres the subset so the true axes fit
//! exactly, 0 is last session's construction). Prints
//! error %, wall time and, for `optimal`, the angle between the recovered
//! and the true axes modulo the model's symmetries (`fit::axes_angle`).
mod hidden;

use hidden::{hidden_cube, mean_angle_deg, Case};
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, SegmentFit};
use quadrig::markers::Positions;
use std::time::Instant;

fn arg<T: std::str::FromStr>(i: usize, default: T) -> T {
    std::env::args()
        .nth(i)
        .and_then(|a| a.parse().ok())
        .unwrap_or(default)
}

fn fit(p: &Positions, frame: LocalFrame) -> (SegmentFit, f64) {
    let t = Instant::now();
    let opts = FitOptions {
        frame,
        ..Default::default()
    };
    let fit = fit_segment(p, &opts).expect("fit");
    (fit, t.elapsed().as_secs_f64())
}

fn main() {
    let frames: usize = arg(1, 240);
    let points: usize = arg(2, 102);
    let noise: f64 = arg(3, 0.0);
    let missing: f64 = arg(4, 0.0);
    let seeds: u64 = arg(5, 1);
    let ds: String = arg(6, "0.3,0.4".to_string());
    let recentred = arg::<u8>(7, 1) == 1;
    println!(
        "frames {frames} points {points} noise {noise} missing {missing} recentred {recentred}"
    );
    println!("| seed | d | principal | first | optimal | true axes | optimal axes angle | t principal | t optimal |");
    for seed in 0..seeds {
        for d in ds.split(',').map(|x| x.parse::<f64>().expect("d")) {
            let h = hidden_cube(&Case {
                seed,
                frames,
                points,
                d,
                noise,
                missing,
                recentred,
            });
            let (fp, tp) = fit(&h.positions, LocalFrame::Principal);
            let (ff, _) = fit(&h.positions, LocalFrame::First);
            let (fo, to) = fit(&h.positions, LocalFrame::Optimal);
            let (ft, _) = fit(&h.plain, LocalFrame::First);
            println!(
                "| {seed} | {d} | {:.3} % | {:.3} % | {:.3} % | {:.2e} % | {:.2}° | {tp:.2} s | {to:.2} s |",
                fp.error_percent,
                ff.error_percent,
                fo.error_percent,
                ft.error_percent,
                mean_angle_deg(&h, &fo.motion.rotations),
            );
        }
    }
}
