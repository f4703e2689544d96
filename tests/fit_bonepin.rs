//! Bone-pin ground truth (shared `data/groundtruth`, see MANIFEST.md):
//! skin markers of a walking thigh and shank with the true bone poses.
//! A fit is scored by its relative rotation between frames against the
//! bone's: mean over frames i of angle((R_i R_0ᵀ)(B_i B_0ᵀ)ᵀ), degrees.

use nalgebra::Matrix3;
use quadrig::fit::{fit_segment, FitOptions, Model, Regularization};
use quadrig::markers::Positions;
mod common;

use std::path::PathBuf;

fn dir() -> PathBuf {
    common::data("groundtruth")
}

fn truth(segment: &str) -> Vec<Matrix3<f64>> {
    let text = std::fs::read_to_string(dir().join("sta_OTTAWA_walking_truth_poses.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[1] == segment).then(|| {
                let x: Vec<f64> = v[2..11].iter().map(|s| s.parse().unwrap()).collect();
                Matrix3::from_row_slice(&x)
            })
        })
        .collect()
}

fn subset(all: &Positions, idx: &[usize]) -> Positions {
    let mut p = Positions::missing(all.frames(), idx.len());
    for f in 0..all.frames() {
        for (q, &j) in idx.iter().enumerate() {
            p.set(f, q, all.get(f, j));
        }
    }
    p
}

fn relative_rotation_error(fit: &[Matrix3<f64>], bone: &[Matrix3<f64>]) -> f64 {
    let n = fit.len().min(bone.len());
    let mut e = 0.0;
    for i in 0..n {
        let a = fit[i] * fit[0].transpose();
        let b = bone[i] * bone[0].transpose();
        let c = a * b.transpose();
        e += ((c.trace() - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
    }
    e / n as f64
}

/// Rigid vs quadratic rigid components against the bone (a sweep of ρ is
/// printed with --nocapture).
#[test]
fn bone_pin_relative_rotation() {
    let path = dir().join("sta_OTTAWA_walking.trc");
    if !path.exists() {
        eprintln!("skipped: {} not found", path.display());
        return;
    }
    let cap = quadrig::io::read(&path).unwrap();
    for seg in ["R_thigh", "R_shank"] {
        let idx: Vec<usize> = (0..cap.labels.len())
            .filter(|&j| cap.labels[j].starts_with(seg))
            .collect();
        let pos = subset(&cap.positions, &idx);
        let bone = truth(seg);
        let err = |o: FitOptions| {
            let f = fit_segment(&pos, &o).unwrap();
            relative_rotation_error(&f.motion.rotations, &bone)
        };
        let rigid = err(FitOptions {
            model: Model::Rigid,
            ..Default::default()
        });
        let mut line = format!("{seg} ({} markers): rigid {rigid:.3}°", idx.len());
        for r in [0.0, 0.01, 0.03, 0.1, 0.3, 1.0] {
            let q = err(FitOptions {
                regularization: Regularization::Fixed(r),
                ..Default::default()
            });
            line += &format!(", quadratic ρ={r} {q:.3}°");
        }
        let auto = err(FitOptions::default());
        line += &format!(", quadratic auto {auto:.3}°");
        println!("{line}");
        // The prior must keep the quadratic rigid component near the rigid
        // fit's (within 10 %). Measured (4 markers each) with the
        // rigid-constrained weighted initialisation: rigid 5.49° / 3.77°,
        // auto (ρ = 0.1) 5.49° / 4.00°, unregularised 4.81° / 3.56°: on these
        // bone pins the unregularised fit tracks both bones best, so it is
        // printed above (ρ=0), not asserted against; the prior is what keeps the
        // synthetic joints right (tests/joints_synthetic.rs).
        assert!(auto < 1.1 * rigid, "{seg}: auto {auto}° vs rigid {rigid}°");
    }
}
