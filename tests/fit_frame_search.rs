//! `LocalFrame::Optimal`'s orientation search (`fit::frame_search`, issue 14)
//! on synthetic cubes whose data do not show the true local axes (rest shape
//! subsampled, capture rotated by a fixed random rotation; the measurements
//! of the table are `examples/frame_search.rs`).

#[path = "../examples/hidden/mod.rs"]
mod hidden;

use hidden::{mean_angle_deg, Case};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use quadrig::fit::{axes_angle, fit_segment, FitOptions, LocalFrame};
use quadrig::markers::Positions;

/// Last session's construction (not re-centred).
fn hidden_cube_truth(
    seed: u64,
    frames: usize,
    points: usize,
    d: f64,
) -> (Positions, Vec<Matrix3<f64>>) {
    let h = hidden::hidden_cube(&Case {
        seed,
        frames,
        points,
        d,
        noise: 0.0,
        missing: 0.0,
        recentred: false,
    });
    (h.positions, h.axes)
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

/// One row of the recovery table: principal, optimal, the true-axes fit of
/// the same data (`first` on the unrotated capture: the floor), and the mean
/// angle of optimal's axes to the true ones modulo the flips.
fn recovery(c: &Case) -> (f64, f64, f64, f64) {
    let h = hidden::hidden_cube(c);
    let pr = fit(&h.positions, LocalFrame::Principal);
    let op = fit(&h.positions, LocalFrame::Optimal);
    let floor = fit(&h.plain, LocalFrame::First);
    let angle = mean_angle_deg(&h, &op.motion.rotations);
    println!(
        "seed {} frames {} points {} d {} noise {} missing {}: principal {:.3} %, optimal {:.3e} % at {:.3}°, true axes {:.3e} %",
        c.seed,
        c.frames,
        c.points,
        c.d,
        c.noise,
        c.missing,
        pr.error_percent,
        op.error_percent,
        angle,
        floor.error_percent
    );
    assert!(op.error_percent <= pr.error_percent * (1.0 + 1e-12));
    (
        pr.error_percent,
        op.error_percent,
        floor.error_percent,
        angle,
    )
}

fn case(seed: u64, frames: usize, points: usize, d: f64, noise: f64, missing: f64) -> Case {
    Case {
        seed,
        frames,
        points,
        d,
        noise,
        missing,
        recentred: true,
    }
}

/// Recovered axes to the true ones, noise-free (exact data: the true axes
/// fit to round-off) and with σ = 0.01.
const ANGLE_NOISE_FREE: f64 = 0.1;
const ANGLE_NOISY: f64 = 0.5;

/// Issue 14's bounds: below 0.5 % at d ≤ 0.3 and 1 % at d = 0.4.
fn bound(d: f64) -> f64 {
    if d <= 0.3 {
        0.5
    } else {
        1.0
    }
}

#[test]
fn recovers_hidden_axes_noise_free() {
    for c in [
        case(0, 120, 102, 0.1, 0.0, 0.0),
        case(1, 160, 80, 0.2, 0.0, 0.0),
        case(2, 120, 102, 0.3, 0.0, 0.0),
        case(3, 160, 60, 0.3, 0.0, 0.0),
        case(1, 120, 102, 0.4, 0.0, 0.0),
        case(4, 160, 80, 0.4, 0.0, 0.0),
    ] {
        let (pr, op, _, angle) = recovery(&c);
        assert!(op < bound(c.d), "{op} %");
        assert!(angle < ANGLE_NOISE_FREE, "{angle}°");
        assert!(pr > op, "principal {pr} %");
    }
}

#[test]
fn recovers_hidden_axes_with_noise_within_the_floor() {
    for c in [
        case(0, 120, 102, 0.2, 0.01, 0.0),
        case(1, 120, 80, 0.4, 0.01, 0.0),
    ] {
        let (_, op, floor, angle) = recovery(&c);
        assert!(op <= 1.2 * floor, "{op} % against the floor {floor} %");
        assert!(angle < ANGLE_NOISY, "{angle}°");
    }
}

#[test]
fn recovers_hidden_axes_with_missing_samples() {
    for c in [
        case(2, 120, 102, 0.3, 0.0, 0.15),
        case(3, 120, 80, 0.4, 0.0, 0.15),
    ] {
        let (_, op, _, angle) = recovery(&c);
        assert!(op < bound(c.d), "{op} %");
        assert!(angle < ANGLE_NOISE_FREE, "{angle}°");
    }
}
