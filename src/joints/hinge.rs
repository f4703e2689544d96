//! Hinge joint by SARA (paper Sec. 2.2.2, eq. 9): the axis a1, a2 fixed in
//! both segments with R1_i a1 = R2_i a2 is the weakest direction of the
//! stacked [R1_i −R2_i]; the point on the axis is the SCoRE solution with
//! that direction dropped, i.e. the minimum-norm local coordinates, which
//! places it level with the midpoint of the two segment centroids along the
//! axis. Sign convention: see `crate::joints`.

use super::system::PairSystem;
use super::{centre_residual, world_centres, Joint, JointKind, JointOptions};
use crate::motion::RigidMotion;
use nalgebra::Vector3;

/// RMS angle (radians) between R1_i a1 and R2_i a2 over the system's frames.
pub(crate) fn off_axis_rms(
    sys: &PairSystem,
    m1: &RigidMotion,
    m2: &RigidMotion,
    a1: &Vector3<f64>,
    a2: &Vector3<f64>,
) -> f64 {
    let ss: f64 = sys
        .frames
        .iter()
        .map(|&i| {
            let u = m1.rotations[i] * a1;
            let v = m2.rotations[i] * a2;
            u.cross(&v).norm().atan2(u.dot(&v)).powi(2)
        })
        .sum();
    (ss / sys.frames.len() as f64).sqrt()
}

pub(crate) fn hinge(
    sys: &PairSystem,
    m1: &RigidMotion,
    m2: &RigidMotion,
    options: &JointOptions,
) -> Joint {
    let (mut a1, mut a2) = sys.weakest_axes();
    // Drop the axis direction, and any other unconstrained one.
    let keep = (0..5)
        .filter(|&k| sys.relative_singular(k) >= options.min_conditioning)
        .count();
    let (d1, d2) = sys.solve_truncated(keep);
    let rotation_deg = sys.rotation_spread.to_degrees();
    let mut warnings = Vec::new();
    let mut degenerate = false;
    if keep < 5 || rotation_deg < options.min_rotation_deg {
        degenerate = true;
        warnings.push(format!(
            "almost no relative rotation ({rotation_deg:.2}° RMS): the hinge axis and point \
             are unconstrained"
        ));
    }
    // Sign: +axis along the mean of u_p × u_c (module docs of crate::joints).
    let mut s = 0.0;
    let mut scale = 0.0;
    for &i in &sys.frames {
        let up = m1.rotations[i] * d1;
        let uc = -(m2.rotations[i] * d2);
        s += (m1.rotations[i] * a1).dot(&up.cross(&uc));
        scale += up.norm() * uc.norm();
    }
    let flip = if s.abs() > 1e-6 * scale.max(1e-300) {
        s < 0.0
    } else {
        let k = a1.iamax();
        a1[k] < 0.0
    };
    if flip {
        a1 = -a1;
        a2 = -a2;
    }
    let off = off_axis_rms(sys, m1, m2, &a1, &a2).to_degrees();
    if off > options.max_off_axis_deg {
        warnings.push(format!(
            "relative rotation strays {off:.1}° RMS off the hinge axis: the motion is not a \
             hinge"
        ));
    }
    Joint {
        parent: String::new(),
        child: String::new(),
        kind: JointKind::Hinge,
        forced: false,
        centre_parent: d1,
        centre_child: d2,
        axis_parent: Some(a1),
        axis_child: Some(a2),
        centre_world: world_centres(m1, m2, &d1, &d2),
        residual: centre_residual(sys, m1, m2, &d1, &d2),
        off_axis_deg: off,
        rotation_deg,
        conditioning: sys.relative_singular(5),
        frames_used: sys.frames.len(),
        degenerate,
        warnings,
    }
}
