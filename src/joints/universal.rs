//! Universal (spherical) joint centre by SCoRE (paper Sec. 2.2.1, eq. 8):
//! least squares for d1, d2 in R1_i d1 + t1_i = R2_i d2 + t2_i.
//!
//! Degenerate motion: directions of the system whose singular value is below
//! `min_conditioning` × the largest are dropped (truncated pseudo-inverse),
//! so the returned point has minimum-norm local coordinates along them —
//! for a hinge-like motion the point on the axis nearest the two segment
//! centroids, for almost no rotation a point between them — and the joint is
//! flagged degenerate instead of returning a far-away point.

use super::system::PairSystem;
use super::{centre_residual, hinge, world_centres, Joint, JointKind, JointOptions};
use crate::motion::RigidMotion;

pub(crate) fn universal(
    sys: &PairSystem,
    m1: &RigidMotion,
    m2: &RigidMotion,
    options: &JointOptions,
) -> Joint {
    let keep = (0..6)
        .filter(|&k| sys.relative_singular(k) >= options.min_conditioning)
        .count();
    let (d1, d2) = sys.solve_truncated(keep);
    let mut warnings = Vec::new();
    let rotation_deg = sys.rotation_spread.to_degrees();
    let dropped = 6 - keep;
    if dropped > 0 {
        if dropped >= 2 || rotation_deg < options.min_rotation_deg {
            warnings.push(format!(
                "almost no relative rotation ({rotation_deg:.2}° RMS): the centre is \
                 unconstrained; returned the minimum-norm point between the segments"
            ));
        } else {
            warnings.push(format!(
                "hinge-like motion (conditioning {:.3}): the centre is unconstrained along \
                 the axis; returned the point on the axis nearest the segments",
                sys.relative_singular(5)
            ));
        }
    }
    let (a1, a2) = sys.weakest_axes();
    let off = hinge::off_axis_rms(sys, m1, m2, &a1, &a2).to_degrees();
    Joint {
        parent: String::new(),
        child: String::new(),
        kind: JointKind::Universal,
        forced: false,
        centre_parent: d1,
        centre_child: d2,
        axis_parent: None,
        axis_child: None,
        centre_world: world_centres(m1, m2, &d1, &d2),
        residual: centre_residual(sys, m1, m2, &d1, &d2),
        off_axis_deg: off,
        rotation_deg,
        conditioning: sys.relative_singular(5),
        frames_used: sys.frames.len(),
        degenerate: dropped > 0,
        warnings,
    }
}
