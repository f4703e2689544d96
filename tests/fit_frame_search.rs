//! `LocalFrame::Optimal`'s orientation search (`fit::frame_search`, issue 14)
//! on synthetic cubes whose data do not show the true local axes (rest shape
//! subsampled, capture rotated by a fixed random rotation; the measurements
//! of the table are `examples/frame_search.rs`).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use quadrig::fit::{axes_angle, fit_segment, FitOptions, LocalFrame};
use quadrig::markers::Positions;
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use quadrig::synth::SplitMix64;

/// The hidden data and the true axes in capture coordinates per frame (G R_i).
fn hidden_cube_truth(
    seed: u64,
    frames: usize,
    points: usize,
    d: f64,
) -> (Positions, Vec<Matrix3<f64>>) {
    let cube = synthetic_cube(&CubeOptions {
        frames,
        deformation: d,
        seed,
        ..Default::default()
    });
    let mut rng = SplitMix64::new(0x9e37 ^ seed);
    let mut idx: Vec<usize> = (0..156).collect();
    for i in (1..idx.len()).rev() {
        idx.swap(i, rng.below(i + 1));
    }
    let mut keep = idx[..points].to_vec();
    keep.sort_unstable();
    let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    let g = UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner();
    let mut out = Positions::missing(frames, points);
    for f in 0..frames {
        for (j, &k) in keep.iter().enumerate() {
            out.set(f, j, cube.positions.get(f, k).map(|w| g * w));
        }
    }
    let axes = cube.rotations.iter().map(|r| g * r).collect();
    (out, axes)
}

fn hidden_cube(seed: u64, frames: usize, points: usize, d: f64) -> Positions {
    hidden_cube_truth(seed, frames, points, d).0
}

fn fit(p: &Positions, frame: LocalFrame) -> quadrig::fit::SegmentFit {
    let o = FitOptions {
        frame,
        ..Default::default()
    };
    fit_segment(p, &o).unwrap()
}

#[test]
fn axes_angle_is_modulo_the_sign_flips_only() {
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.7, 1.1))
        .to_rotation_matrix()
        .into_inner();
    for d in [(1.0, -1.0, -1.0), (-1.0, 1.0, -1.0), (-1.0, -1.0, 1.0)] {
        let flip = Matrix3::from_diagonal(&Vector3::new(d.0, d.1, d.2));
        assert!(axes_angle(&r, &(r * flip)) < 1e-7);
    }
    // An axis permutation is not a symmetry (Γ upper triangular).
    let swap = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let a = axes_angle(&r, &(r * swap));
    assert!((a - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{a}");
    let small = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1, 0.0))
        .to_rotation_matrix()
        .into_inner();
    assert!((axes_angle(&r, &(r * small)) - 0.1).abs() < 1e-9);
}

#[test]
fn optimal_is_deterministic_and_never_worse_than_principal() {
    for seed in [3, 8] {
        let p = hidden_cube(seed, 40, 60, 0.3);
        let pr = fit(&p, LocalFrame::Principal);
        let op = fit(&p, LocalFrame::Optimal);
        let again = fit(&p, LocalFrame::Optimal);
        println!(
            "seed {seed}: principal {:.3} % optimal {:.3} %",
            pr.error_percent, op.error_percent
        );
        assert_eq!(op.error_percent.to_bits(), again.error_percent.to_bits());
        assert_eq!(op.motion.rotations, again.motion.rotations);
        assert!(op.error_percent <= pr.error_percent * (1.0 + 1e-9));
        let costs: Vec<f64> = op.summary.iterations.iter().map(|s| s.cost).collect();
        assert!(costs.windows(2).all(|w| w[1] <= w[0]));
    }
}

#[test]
fn optimal_recovers_hidden_axes_where_principal_does_not() {
    // 102 of the cube's points, 120 frames, d = 0.3, noise-free; axes hidden.
    let (p, axes) = hidden_cube_truth(2, 120, 102, 0.3);
    let pr = fit(&p, LocalFrame::Principal);
    let op = fit(&p, LocalFrame::Optimal);
    let angle = |f: &quadrig::fit::SegmentFit| {
        (0..axes.len())
            .map(|i| axes_angle(&axes[i], &f.motion.rotations[i]))
            .fold(0.0f64, f64::max)
            .to_degrees()
    };
    println!(
        "principal {:.3} % at {:.1}°, optimal {:.3} % at {:.2}°",
        pr.error_percent,
        angle(&pr),
        op.error_percent,
        angle(&op)
    );
    assert!(angle(&op) < 3.0);
    assert!(op.error_percent < 0.5);
    assert!(angle(&pr) > 10.0 && pr.error_percent > 1.0);
}
