//! Bounds, volume constraint, determinism, unsolved frames, bad input.

use quadrig::fit::{
    coefficient_bounds, fit_segment, fit_segment_with, FitOptions, LocalFrame, Model,
    Regularization, GAMMA_33,
};
use quadrig::markers::Positions;
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use quadrig::Error;

fn data(frames: usize, d: f64) -> Positions {
    synthetic_cube(&CubeOptions {
        frames,
        deformation: d,
        seed: 77,
        ..Default::default()
    })
    .positions
}

#[test]
fn bounds_and_volume_hold_with_tight_bounds() {
    // d = 0.3 truth with bound 0.1: many coefficients end on a bound.
    let p = data(30, 0.3);
    for frame in [
        LocalFrame::Principal,
        LocalFrame::First,
        LocalFrame::Optimal,
    ] {
        let o = FitOptions {
            bound: 0.1,
            frame,
            max_iterations: 30,
            ..Default::default()
        };
        let f = fit_segment(&p, &o).unwrap();
        let active = f
            .summary
            .iterations
            .last()
            .map(|s| s.bounds_active)
            .unwrap_or(0);
        println!(
            "{frame:?}: error {:.3}% bounds active {active}",
            f.error_percent
        );
        assert!(active > 0);
        for c in &f.coefficients {
            for (k, v) in c.iter().enumerate() {
                let (lo, hi) = coefficient_bounds(k, 0.1);
                assert!(*v >= lo && *v <= hi, "coefficient {k} = {v}");
            }
            assert!((c[0] * c[3] * c[GAMMA_33] - 1.0).abs() < 1e-12);
        }
        // The cost never increases.
        let costs: Vec<f64> = f.summary.iterations.iter().map(|s| s.cost).collect();
        assert!(costs.windows(2).all(|w| w[1] <= w[0]));
        // Rest shape convention: centred, RMS radius = scale.
        let n = f.rest_shape.len() as f64;
        let c = f.rest_shape.iter().sum::<nalgebra::Vector3<f64>>() / n;
        let rms = (f.rest_shape.iter().map(|s| s.norm_squared()).sum::<f64>() / n).sqrt();
        assert!(c.norm() < 1e-9 * f.scale, "{c}");
        assert!((rms - f.scale).abs() < 1e-9 * f.scale);
    }
}

#[test]
fn volume_off_lets_gamma_diagonal_move_freely() {
    let p = data(40, 0.2);
    let o = FitOptions {
        volume: false,
        ..Default::default()
    };
    let f = fit_segment(&p, &o).unwrap();
    assert!(f.error_percent < 1.0);
    let off = f
        .coefficients
        .iter()
        .map(|c| (c[0] * c[3] * c[5] - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(off > 1e-6);
}

#[test]
fn deterministic() {
    let p = data(50, 0.3);
    let a = fit_segment(&p, &FitOptions::default()).unwrap();
    let b = fit_segment(&p, &FitOptions::default()).unwrap();
    assert_eq!(a.coefficients, b.coefficients);
    assert_eq!(a.rest_shape, b.rest_shape);
    assert_eq!(a.motion.rotations, b.motion.rotations);
    assert_eq!(a.error_percent.to_bits(), b.error_percent.to_bits());
    // Same bits with another thread count (fixed-order reductions).
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = pool.install(|| fit_segment(&p, &FitOptions::default()).unwrap());
    assert_eq!(a.coefficients, c.coefficients);
    assert_eq!(a.rest_shape, c.rest_shape);
}

#[test]
fn unsolved_frames_are_flagged_and_interpolated() {
    let mut p = data(30, 0.1);
    for j in 2..p.markers() {
        p.set(10, j, None);
    }
    for j in 0..p.markers() {
        p.set(11, j, None);
    }
    let f = fit_segment(&p, &FitOptions::default()).unwrap();
    assert_eq!(f.unsolved_frames, vec![10, 11]);
    assert!(!f.motion.valid[10] && !f.motion.valid[11] && f.motion.valid[12]);
    let r = f.motion.rotations[10];
    assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-12);
    assert!(
        (f.motion.translations[10] - f.motion.translations[9]).norm()
            < (f.motion.translations[12] - f.motion.translations[9]).norm() + 1e-12
    );
    assert_eq!(f.coefficients[10], quadrig::fit::RIGID_COEFFICIENTS);
}

#[test]
fn bad_input_is_an_error() {
    let o = FitOptions::default();
    let two = Positions::new(1, 2, vec![0.0; 6]).unwrap();
    assert!(matches!(fit_segment(&two, &o), Err(Error::InvalidInput(_))));
    let empty = Positions::missing(5, 4);
    assert!(fit_segment(&empty, &o).is_err());
    let coincident = Positions::new(2, 3, vec![1.0; 18]).unwrap();
    assert!(fit_segment(&coincident, &o).is_err());
    let p = data(5, 0.1);
    for bad in [0.0, -1.0, f64::NAN, 1.0] {
        let o = FitOptions {
            bound: bad,
            ..Default::default()
        };
        let e = fit_segment(&p, &o).unwrap_err().to_string();
        assert!(e.contains("bound"), "{e}");
    }
    // A marker never seen.
    let mut q = data(5, 0.1);
    for f in 0..5 {
        q.set(f, 7, None);
    }
    let e = fit_segment(&q, &o).unwrap_err().to_string();
    assert!(e.contains("marker 7"), "{e}");
}

#[test]
fn progress_callback_can_cancel() {
    let p = data(20, 0.3);
    let r = fit_segment_with(&p, &FitOptions::default(), &|_, _| false);
    assert!(matches!(r, Err(Error::Cancelled)));
    let o = FitOptions {
        model: Model::Rigid,
        ..Default::default()
    };
    assert!(fit_segment_with(&p, &o, &|_, _| false).is_ok());
}

/// Mean angle (degrees) between the fit's and the truth's relative rotations
/// R_i R_0ᵀ (the local frames differ).
fn relative_rotation_error(
    fit: &quadrig::motion::RigidMotion,
    truth: &quadrig::motion::RigidMotion,
) -> f64 {
    let n = fit.rotations.len();
    let mut e = 0.0;
    for i in 0..n {
        let a = fit.rotations[i] * fit.rotations[0].transpose();
        let b = truth.rotations[i] * truth.rotations[0].transpose();
        let c = a * b.transpose();
        e += ((c.trace() - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
    }
    e / n as f64
}

#[test]
fn sparse_segments_are_regularised_toward_rigid() {
    assert_eq!(Regularization::Auto.weight(4), 0.1);
    assert_eq!(Regularization::Auto.weight(8), 0.1);
    assert!(Regularization::Auto.weight(14) > 0.0 && Regularization::Auto.weight(14) < 0.1);
    assert_eq!(Regularization::Auto.weight(20), 0.0);
    assert_eq!(Regularization::Auto.weight(156), 0.0);
    use quadrig::synth::chain::{synthetic_chain, ChainOptions};
    let c = synthetic_chain(&ChainOptions {
        frames: 150,
        soft_tissue_mm: 15.0,
        noise_mm: 0.3,
        seed: 4,
        markers_per_segment: Some(4),
        ..Default::default()
    })
    .unwrap();
    let s = c.segments.iter().position(|n| n == "shank").unwrap();
    let idx: Vec<usize> = (0..c.labels.len())
        .filter(|&j| c.labels[j].starts_with("shank_"))
        .collect();
    let mut p = Positions::missing(150, idx.len());
    for f in 0..150 {
        for (q, &j) in idx.iter().enumerate() {
            p.set(f, q, c.positions.get(f, j));
        }
    }
    let fit = |r| {
        fit_segment(
            &p,
            &FitOptions {
                regularization: r,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let free = fit(Regularization::Fixed(0.0));
    let auto = fit(Regularization::Auto);
    let (ef, ea) = (
        relative_rotation_error(&free.motion, &c.motions[s]),
        relative_rotation_error(&auto.motion, &c.motions[s]),
    );
    println!(
        "4 markers: unregularised error {:.2e}% rotation {ef:.3}°, auto error {:.3}% rotation {ea:.3}°",
        free.error_percent, auto.error_percent
    );
    // Unregularised, 12 measurements per frame are interpolated exactly.
    assert!(free.error_percent < 1e-3, "{}", free.error_percent);
    // The prior leaves a residual and a rigid component closer to the bone.
    assert!(auto.error_percent > 1e-2, "{}", auto.error_percent);
    assert!(ea < ef, "auto {ea}° vs unregularised {ef}°");
    assert!(auto.converged);
    let bad = fit_segment(
        &p,
        &FitOptions {
            regularization: Regularization::Fixed(-1.0),
            ..Default::default()
        },
    );
    assert!(bad.unwrap_err().to_string().contains("regularization"));
}
