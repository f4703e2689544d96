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
//! [missing] [seeds] [d,d,...]`, defaults 240 102 0 0 1 0.3,0.4. Prints
//! error %, wall time and, for `optimal`, the angle between the recovered
//! and the true axes modulo the model's symmetries (`fit::axes_angle`).
use nalgebra::{Matrix3, UnitQuaternion};
use quadrig::fit::{axes_angle, fit_segment, FitOptions, LocalFrame, SegmentFit};
use quadrig::markers::Positions;
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use quadrig::synth::SplitMix64;
use std::time::Instant;

fn arg<T: std::str::FromStr>(i: usize, default: T) -> T {
    std::env::args()
        .nth(i)
        .and_then(|a| a.parse().ok())
        .unwrap_or(default)
}

fn random_rotation(rng: &mut SplitMix64) -> Matrix3<f64> {
    let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner()
}

/// Keep markers `keep` of `p`, every sample rotated by `g`.
fn hide_axes(p: &Positions, keep: &[usize], g: &Matrix3<f64>) -> Positions {
    let mut out = Positions::missing(p.frames(), keep.len());
    for f in 0..p.frames() {
        for (j, &k) in keep.iter().enumerate() {
            out.set(f, j, p.get(f, k).map(|w| g * w));
        }
    }
    out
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
    println!("frames {frames} points {points} noise {noise} missing {missing}");
    println!("| seed | d | principal | first | optimal | true axes | optimal axes angle | t principal | t optimal |");
    for seed in 0..seeds {
        for d in ds.split(',').map(|x| x.parse::<f64>().expect("d")) {
            let cube = synthetic_cube(&CubeOptions {
                frames,
                deformation: d,
                noise,
                missing,
                gap: 0,
                seed,
            });
            let mut rng = SplitMix64::new(0x9e37 ^ seed);
            let mut idx: Vec<usize> = (0..156).collect();
            for i in (1..idx.len()).rev() {
                idx.swap(i, rng.below(i + 1));
            }
            let mut keep: Vec<usize> = idx[..points.min(156)].to_vec();
            keep.sort_unstable();
            let g = random_rotation(&mut rng);
            let hidden = hide_axes(&cube.positions, &keep, &g);
            let plain = hide_axes(&cube.positions, &keep, &Matrix3::identity());
            let (fp, tp) = fit(&hidden, LocalFrame::Principal);
            let (ff, _) = fit(&hidden, LocalFrame::First);
            let (fo, to) = fit(&hidden, LocalFrame::Optimal);
            let (ft, _) = fit(&plain, LocalFrame::First);
            // True axes in capture coordinates at frame i: G R_i.
            let angle = (0..frames)
                .map(|i| axes_angle(&(g * cube.rotations[i]), &fo.motion.rotations[i]))
                .sum::<f64>()
                / frames as f64;
            println!(
                "| {seed} | {d} | {:.3} % | {:.3} % | {:.3} % | {:.2e} % | {:.2}° | {tp:.2} s | {to:.2} s |",
                fp.error_percent,
                ff.error_percent,
                fo.error_percent,
                ft.error_percent,
                angle.to_degrees(),
            );
        }
    }
}
