//! Bounds, volume constraint, determinism, unsolved frames, bad input.

use quadrig::fit::{
    coefficient_bounds, fit_segment, fit_segment_with, FitOptions, LocalFrame, Model, GAMMA_33,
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
        let active = f.summary.last().map(|s| s.bounds_active).unwrap_or(0);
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
        let costs: Vec<f64> = f.summary.iter().map(|s| s.cost).collect();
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
