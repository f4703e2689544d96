//! Accuracy of the three models on the synthetic cube (paper Sec. 4.1).
//! 200 frames per case keeps the suite fast; the cube and the generator are
//! those of the paper's 500-frame experiment.

use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model, SegmentFit, RIGID_COEFFICIENTS};
use quadrig::markers::Positions;
use quadrig::synth::cube::{synthetic_cube, CubeData, CubeOptions};

fn cube(d: f64, noise: f64, missing: f64, gap: usize, seed: u64) -> CubeData {
    synthetic_cube(&CubeOptions {
        frames: 200,
        deformation: d,
        noise,
        missing,
        gap,
        seed,
    })
}

fn fit(p: &Positions, model: Model) -> SegmentFit {
    fit_segment(
        p,
        &FitOptions {
            model,
            frame: LocalFrame::First,
            ..Default::default()
        },
    )
    .unwrap()
}

/// 100·‖T − Ŵ‖/‖T‖ over every sample of `truth` (registered on the
/// truth's frame centroids), including samples missing from the fit input.
fn error_vs(truth: &Positions, fit: &SegmentFit) -> f64 {
    let rec = fit.reconstruction();
    let (mut num, mut den) = (0.0, 0.0);
    for f in 0..truth.frames() {
        let n = truth.markers();
        let c = (0..n)
            .map(|j| truth.get(f, j).unwrap())
            .sum::<nalgebra::Vector3<f64>>()
            / n as f64;
        for j in 0..n {
            let t = truth.get(f, j).unwrap();
            num += (t - rec.get(f, j).unwrap()).norm_squared();
            den += (t - c).norm_squared();
        }
    }
    100.0 * (num / den).sqrt()
}

#[test]
fn noise_free_quadratic_beats_weighted_and_rigid() {
    println!("| d | rigid % | weighted % | quadratic % | LM iterations |");
    for (i, &d) in [0.1, 0.2, 0.3].iter().enumerate() {
        let c = cube(d, 0.0, 0.0, 0, 10 + i as u64);
        let r = fit(&c.positions, Model::Rigid);
        let w = fit(&c.positions, Model::Weighted);
        let q = fit(&c.positions, Model::Quadratic);
        println!(
            "| {d} | {:.4} | {:.4} | {:.2e} | {} |",
            r.error_percent, w.error_percent, q.error_percent, q.iterations
        );
        assert!(
            q.error_percent < 1.0,
            "d={d}: quadratic {}",
            q.error_percent
        );
        assert!(q.error_percent < w.error_percent && q.error_percent < r.error_percent);
        assert!(q.converged);
    }
}

#[test]
fn noisy_quadratic_reaches_the_noise_floor() {
    let c = cube(0.3, 0.01, 0.0, 0, 21);
    // Noise floor: error_percent of the clean truth against the noisy data.
    let floor = error_vs(&c.positions, &truth_fit(&c));
    let q = fit(&c.positions, Model::Quadratic);
    let vs_clean = error_vs(&c.clean, &q);
    println!(
        "noise 0.01: floor {floor:.4}%  quadratic vs data {:.4}%  vs clean truth {vs_clean:.4}%",
        q.error_percent
    );
    assert!(
        q.error_percent <= 1.5 * floor,
        "{} vs floor {floor}",
        q.error_percent
    );
    assert!(vs_clean < floor);
}

/// A SegmentFit holding the ground truth (for the noise floor).
fn truth_fit(c: &CubeData) -> SegmentFit {
    let mut f = fit(&c.clean, Model::Rigid);
    f.motion.rotations = c.rotations.clone();
    f.motion.translations = c.translations.clone();
    f.rest_shape = c.rest_shape.clone();
    f.scale = c.scale;
    f.coefficients = c.coefficients.clone();
    f
}

#[test]
fn rigid_data_recovered_by_every_model() {
    let c = cube(0.0, 0.0, 0.0, 0, 3);
    for model in [Model::Rigid, Model::Weighted, Model::Quadratic] {
        let f = fit(&c.positions, model);
        let e = error_vs(&c.clean, &f);
        println!("rigid data, {model:?}: {e:.3e}%");
        assert!(e < 1e-6, "{model:?}: {e}"); // 1e-8 relative
        for (i, r) in f.motion.rotations.iter().enumerate() {
            assert!((r - c.rotations[i]).norm() < 1e-8, "{model:?} frame {i}");
        }
        for k in &f.coefficients {
            for (a, b) in k.iter().zip(RIGID_COEFFICIENTS.iter()) {
                assert!((a - b).abs() < 1e-8);
            }
        }
    }
}

#[test]
fn missing_samples_and_gaps() {
    let c = cube(0.3, 0.0, 0.2, 30, 5);
    let r = fit(&c.positions, Model::Rigid);
    let q = fit(&c.positions, Model::Quadratic);
    let e = error_vs(&c.clean, &q);
    println!(
        "20% missing + 30-frame gaps, d=0.3: rigid {:.4}% quadratic {:.4}% (visible) {e:.4}% (all samples vs truth)",
        r.error_percent, q.error_percent
    );
    assert!(e < 2.0, "{e}");
    assert!(q.unsolved_frames.is_empty());
}

/// The truth re-expressed in the fit's gauge for the per-axis scaling of the
/// rest shape (geometric mean of each Γkk over the take = 1, RMS radius =
/// scale). Returns (coefficients, rest shape, scale).
fn truth_in_fit_gauge(c: &CubeData) -> (Vec<[f64; 18]>, Vec<nalgebra::Vector3<f64>>, f64) {
    use quadrig::fit::COEFFICIENT_POSITIONS;
    let n = c.coefficients.len() as f64;
    let a: Vec<f64> = [0usize, 3, 5]
        .iter()
        .map(|&k| (c.coefficients.iter().map(|v| v[k].ln()).sum::<f64>() / n).exp())
        .collect();
    let shape: Vec<nalgebra::Vector3<f64>> = c
        .rest_shape
        .iter()
        .map(|p| nalgebra::Vector3::new(a[0] * p.x, a[1] * p.y, a[2] * p.z) / c.scale)
        .collect();
    let rho = (shape.iter().map(|p| p.norm_squared()).sum::<f64>() / shape.len() as f64).sqrt();
    let div = [
        a[0],
        a[1],
        a[2],
        a[0] * a[0] / rho,
        a[1] * a[1] / rho,
        a[2] * a[2] / rho,
        a[0] * a[1] / rho,
        a[1] * a[2] / rho,
        a[2] * a[0] / rho,
    ];
    let coefs = c
        .coefficients
        .iter()
        .map(|v| {
            let mut o = *v;
            for k in 0..18 {
                o[k] /= div[COEFFICIENT_POSITIONS[k].1];
            }
            o
        })
        .collect();
    let scale = c.scale * rho;
    (
        coefs,
        shape.iter().map(|p| p / rho * scale).collect(),
        scale,
    )
}

#[test]
fn recovers_truth_in_first_frame_gauge() {
    let c = cube(0.2, 0.0, 0.0, 0, 8);
    let q = fit(&c.positions, Model::Quadratic);
    let (coefs, shape, scale) = truth_in_fit_gauge(&c);
    let mut worst: f64 = 0.0;
    for (a, b) in q.coefficients.iter().zip(&coefs) {
        for k in 0..18 {
            worst = worst.max((a[k] - b[k]).abs());
        }
    }
    let rot = q
        .motion
        .rotations
        .iter()
        .zip(&c.rotations)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    println!(
        "max coefficient error {worst:.3e}, rotation error {rot:.3e}, scale {} vs {scale}",
        q.scale
    );
    assert!(rot < 1e-6);
    assert!(worst < 1e-5);
    assert!((q.scale - scale).abs() < 1e-6 * scale);
    for (a, b) in q.rest_shape.iter().zip(&shape) {
        assert!((a - b).norm() < 1e-6 * scale);
    }
}
