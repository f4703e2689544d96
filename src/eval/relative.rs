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
