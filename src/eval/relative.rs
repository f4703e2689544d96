//! Relative-motion errors of a fitted rigid component against the true bone
//! motion. The fitted local frame differs from the bone's, so frame i is
//! compared relative to a reference frame 0 (the first frame valid in
//! both): ΔR_i = R_i R_0ᵀ, and the displacement of a common point, the true
//! bone origin at frame 0 (b_0), under x ↦ ΔR_i (x − t_0) + t_i. The truth
//! maps b_0 to b_i.

use crate::error::{Error, Result};
use crate::joints::system::rotation_angle;
use crate::motion::RigidMotion;

#[derive(Clone, Debug)]
pub struct MotionErrors {
    /// Frames compared (valid in both, reference included).
    pub frames: usize,
    pub mean_rotation_deg: f64,
    pub max_rotation_deg: f64,
    /// Capture units (mm for the ground truth file).
    pub mean_translation: f64,
    pub max_translation: f64,
}

pub fn relative_motion_errors(fit: &RigidMotion, truth: &RigidMotion) -> Result<MotionErrors> {
    if fit.frames() != truth.frames() {
        return Err(Error::invalid(format!(
            "fitted motion has {} frames, truth {}",
            fit.frames(),
            truth.frames()
        )));
    }
    let frames: Vec<usize> = (0..fit.frames())
        .filter(|&i| fit.valid[i] && truth.valid[i])
        .collect();
    let Some(&f0) = frames.first() else {
        return Err(Error::invalid(
            "no frame valid in both the fit and the truth",
        ));
    };
    let b0 = truth.translations[f0];
    let (mut rs, mut ts) = (Vec::new(), Vec::new());
    for &i in &frames {
        let dr_fit = fit.rotations[i] * fit.rotations[f0].transpose();
        let dr_true = truth.rotations[i] * truth.rotations[f0].transpose();
        rs.push(rotation_angle(&(dr_fit * dr_true.transpose())).to_degrees());
        let p_fit = dr_fit * (b0 - fit.translations[f0]) + fit.translations[i];
        ts.push((p_fit - truth.translations[i]).norm());
    }
    let n = frames.len() as f64;
    Ok(MotionErrors {
        frames: frames.len(),
        mean_rotation_deg: rs.iter().sum::<f64>() / n,
        max_rotation_deg: rs.iter().cloned().fold(0.0, f64::max),
        mean_translation: ts.iter().sum::<f64>() / n,
        max_translation: ts.iter().cloned().fold(0.0, f64::max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    fn truth() -> RigidMotion {
        let n = 20;
        RigidMotion {
            rotations: (0..n)
                .map(|i| *Rotation3::from_axis_angle(&Vector3::y_axis(), 0.05 * i as f64).matrix())
                .collect(),
            translations: (0..n)
                .map(|i| Vector3::new(10.0 * i as f64, 5.0, -3.0 * i as f64))
                .collect(),
            valid: vec![true; n],
        }
    }

    #[test]
    fn zero_for_the_same_motion_in_another_local_frame() {
        let t = truth();
        // Fit frame = bone frame composed with a constant local offset:
        // x_bone = A x_fit + d, so R_fit = R A, t_fit = R d + t.
        let a = *Rotation3::from_euler_angles(0.3, -0.7, 1.1).matrix();
        let d = Vector3::new(40.0, -25.0, 100.0);
        let fit = RigidMotion {
            rotations: t.rotations.iter().map(|r| r * a).collect(),
            translations: (0..t.frames())
                .map(|i| t.rotations[i] * d + t.translations[i])
                .collect(),
            valid: t.valid.clone(),
        };
        let e = relative_motion_errors(&fit, &t).unwrap();
        assert_eq!(e.frames, 20);
        assert!(
            e.max_rotation_deg < 1e-6 && e.max_translation < 1e-9,
            "{e:?}"
        );
    }

    #[test]
    fn measures_a_rotation_and_a_shift() {
        let t = truth();
        let mut fit = t.clone();
        let extra = *Rotation3::from_axis_angle(&Vector3::x_axis(), 2f64.to_radians()).matrix();
        fit.rotations[5] = extra * fit.rotations[5];
        fit.translations[7] += Vector3::new(0.0, 3.0, 4.0);
        let e = relative_motion_errors(&fit, &t).unwrap();
        assert!((e.max_rotation_deg - 2.0).abs() < 1e-9, "{e:?}");
        assert!(e.max_translation >= 5.0 - 1e-9, "{e:?}");
    }
}
