//! Joints between body segments (paper Sec. 2.2, ref. \[26\]) and the
//! skeleton tree.
//!
//! Everything here consumes only the rigid component of a segment fit
//! (`RigidMotion`: R_i, t_i, valid), so it works the same with rigid,
//! weighted or quadratic fits. Lengths are in capture units; local
//! coordinates are those of each segment's fit (origin at its rest-shape
//! centroid).
//!
//! * Universal (spherical) joint — SCoRE: d1, d2 with R1_i d1 + t1_i =
//!   R2_i d2 + t2_i for all frames valid in both (`universal`).
//! * Hinge — SARA: unit a1, a2 with R1_i a1 = R2_i a2, plus the point on the
//!   axis with the minimum-norm local coordinates (`hinge`).
//!
//! **Hinge axis sign convention.** Let u_p = centre − parent centroid and
//! u_c = child centroid − centre (world). The axis points along the mean of
//! u_p × u_c: rotating the parent's direction u_p about +axis by a positive
//! angle (right-hand rule) turns it toward the child's direction u_c. For a
//! knee or elbow this makes flexion away from the straight limb a positive
//! rotation of the child relative to the parent about +axis. When that mean
//! vanishes (a perfectly straight chain) the largest component of the
//! parent-local axis is made positive.

mod hinge;
pub mod system;
pub mod tree;
mod universal;

pub use system::PairSystem;
pub use tree::{build_tree, Tree, TreeEdge};

use crate::error::Result;
use crate::motion::RigidMotion;
use nalgebra::Vector3;
use serde::Serialize;

/// Serialized as its spelling (`crate::names`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Universal,
    Hinge,
}

impl JointKind {
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Universal => "universal",
            JointKind::Hinge => "hinge",
        }
    }
}

crate::names::named!(
    JointKind,
    "joint kind",
    [JointKind::Universal, JointKind::Hinge]
);

/// Which joint model to fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointChoice {
    /// Hinge when the relative rotation stays about one axis, else universal.
    Auto,
    Forced(JointKind),
}

/// Thresholds of the joint estimates and of the automatic tree.
#[derive(Clone, Debug, Serialize)]
pub struct JointOptions {
    /// A direction of the SCoRE/SARA system whose singular value is below
    /// this fraction of the largest is treated as unconstrained (dropped,
    /// minimum-norm along it, flagged degenerate). 0.05 ≈ 5.7° RMS
    /// rotation off the weak axis.
    pub min_conditioning: f64,
    /// Auto choice: hinge when the RMS angle between the two predictions of
    /// the SARA axis is at most this (degrees).
    pub max_off_axis_deg: f64,
    /// Relative rotation (RMS about its mean, degrees) below which the
    /// motion is "almost no rotation": joint degenerate, pair not a tree
    /// candidate.
    pub min_rotation_deg: f64,
    /// Automatic tree: a pair needs this many frames valid in both.
    pub min_common_frames: usize,
    /// Automatic tree: a pair is plausible when its universal residual is at
    /// most this fraction of the larger segment's size (largest distance of
    /// a rest marker from its centroid).
    pub max_relative_residual: f64,
}

impl Default for JointOptions {
    fn default() -> Self {
        JointOptions {
            min_conditioning: 0.05,
            max_off_axis_deg: 5.0,
            min_rotation_deg: 5.0,
            min_common_frames: 10,
            max_relative_residual: 0.25,
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Joint {
    pub parent: String,
    pub child: String,
    pub kind: JointKind,
    /// True when the kind was forced by the caller.
    pub forced: bool,
    /// Joint centre in the parent's / child's local frame (capture units).
    /// For a hinge: the point on the axis with minimum-norm local
    /// coordinates (its position along the axis is not observable).
    pub centre_parent: Vector3<f64>,
    pub centre_child: Vector3<f64>,
    /// Hinge axis (unit) in the parent's / child's local frame; None for a
    /// universal joint. Sign: see the module docs.
    pub axis_parent: Option<Vector3<f64>>,
    pub axis_child: Option<Vector3<f64>>,
    /// World centre per frame: midpoint of the two predictions where both
    /// segments are valid, the one valid prediction otherwise, NaN where
    /// neither is.
    pub centre_world: Vec<Vector3<f64>>,
    /// RMS over the frames used of |R1 d1 + t1 − R2 d2 − t2| (capture units).
    pub residual: f64,
    /// RMS angle (degrees) between R1 a1 and R2 a2 for the best SARA axis:
    /// how far the relative rotation strays from one axis.
    pub off_axis_deg: f64,
    /// RMS relative rotation about its mean (degrees).
    pub rotation_deg: f64,
    /// Smallest / largest singular value of the SCoRE system.
    pub conditioning: f64,
    /// Frames valid in both segments (used in the estimate).
    pub frames_used: usize,
    /// Part of the estimate is unconstrained by the motion (see warnings).
    pub degenerate: bool,
    pub warnings: Vec<String>,
}

impl Joint {
    /// "parent–child", as used in messages.
    pub fn name(&self) -> String {
        format!("{}-{}", self.parent, self.child)
    }
}

/// Estimate the joint between `parent` (motion `m1`) and `child` (`m2`).
pub fn estimate_joint(
    parent: &str,
    m1: &RigidMotion,
    child: &str,
    m2: &RigidMotion,
    choice: JointChoice,
    options: &JointOptions,
) -> Result<Joint> {
    let sys = PairSystem::new(m1, m2).map_err(|e| name_error(e, parent, child))?;
    let (kind, forced) = match choice {
        JointChoice::Forced(k) => (k, true),
        JointChoice::Auto => (auto_kind(&sys, m1, m2, options), false),
    };
    let mut joint = match kind {
        JointKind::Universal => universal::universal(&sys, m1, m2, options),
        JointKind::Hinge => hinge::hinge(&sys, m1, m2, options),
    };
    joint.parent = parent.to_string();
    joint.child = child.to_string();
    joint.forced = forced;
    let name = joint.name();
    for w in &mut joint.warnings {
        *w = format!("joint {name}: {w}");
    }
    Ok(joint)
}

fn name_error(e: crate::Error, parent: &str, child: &str) -> crate::Error {
    match e {
        crate::Error::InvalidInput(m) => {
            crate::Error::InvalidInput(format!("joint {parent}-{child}: {m}"))
        }
        crate::Error::Unsolvable(m) => {
            crate::Error::Unsolvable(format!("joint {parent}-{child}: {m}"))
        }
        other => other,
    }
}

/// Hinge when the relative rotation is substantial, stays about one axis
/// (off-axis RMS ≤ `max_off_axis_deg`) and that axis is well defined (the
/// second-weakest direction is constrained); universal otherwise.
fn auto_kind(
    sys: &PairSystem,
    m1: &RigidMotion,
    m2: &RigidMotion,
    options: &JointOptions,
) -> JointKind {
    if sys.rotation_spread.to_degrees() < options.min_rotation_deg {
        return JointKind::Universal;
    }
    let (a1, a2) = sys.weakest_axes();
    let off = hinge::off_axis_rms(sys, m1, m2, &a1, &a2).to_degrees();
    if off <= options.max_off_axis_deg && sys.relative_singular(4) >= options.min_conditioning {
        JointKind::Hinge
    } else {
        JointKind::Universal
    }
}

/// Predictions of a local point pair in world at frame i: midpoint where
/// both are valid (see `Joint::centre_world`).
pub(crate) fn world_centres(
    m1: &RigidMotion,
    m2: &RigidMotion,
    d1: &Vector3<f64>,
    d2: &Vector3<f64>,
) -> Vec<Vector3<f64>> {
    (0..m1.frames())
        .map(|i| match (m1.valid[i], m2.valid[i]) {
            (true, true) => (m1.apply(i, d1) + m2.apply(i, d2)) * 0.5,
            (true, false) => m1.apply(i, d1),
            (false, true) => m2.apply(i, d2),
            (false, false) => Vector3::repeat(f64::NAN),
        })
        .collect()
}

/// RMS of |R1 d1 + t1 − R2 d2 − t2| over the system's frames.
pub(crate) fn centre_residual(
    sys: &PairSystem,
    m1: &RigidMotion,
    m2: &RigidMotion,
    d1: &Vector3<f64>,
    d2: &Vector3<f64>,
) -> f64 {
    let ss: f64 = sys
        .frames
        .iter()
        .map(|&i| (m1.apply(i, d1) - m2.apply(i, d2)).norm_squared())
        .sum();
    (ss / sys.frames.len() as f64).sqrt()
}
