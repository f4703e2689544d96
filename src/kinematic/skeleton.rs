//! Skeleton, joint models and animation, and forward kinematics.
//!
//! **Frames.** Every bone has a frame whose origin is its proximal joint
//! centre (the root: any point of the pelvis, chosen by whoever builds the
//! skeleton). At frame i bone b's world pose is
//!
//! ```text
//! T_root(i) = Trans(t_root(i)) · Rot(q_root(i))
//! T_b(i)    = T_parent(b)(i) · Trans(offset_b) · Rot(q_b(i))
//! ```
//!
//! where `offset_b` is b's joint centre in its parent's frame (constant: the
//! bone length) and `q_b(i)` its local rotation relative to the parent's
//! frame. A marker attached to bone b at `offset` (in b's frame) is at
//! `T_b(i) · offset` when the body is rigid. Lengths are in the capture's
//! units.
//!
//! **Joint models** (`Dof`): the root is free (6 dof); a spherical joint
//! rotates freely (3 dof); a hinge rotates about one axis fixed in the
//! child's frame (which is also fixed in the parent's frame, since the
//! rotation is about it), `q = Rot(axis, θ)`; a two-dof hinge (knee, elbow:
//! flexion plus a small ab/adduction or varus/valgus) is
//! `q = Rot(flex, θ1) · Rot(second, θ2)` with both axes in the child's
//! frame at θ = 0 (i.e. in the parent's frame).

use crate::error::{Error, Result};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// A joint's model as a marker set or the user asks for it, before fitting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointModel {
    /// The root: 3 translations and 3 rotations.
    Free,
    /// 3 rotations about the joint centre (hip, shoulder).
    Spherical,
    /// 1 rotation about an axis fitted from the data (knee, elbow).
    Hinge,
    /// Flexion plus one perpendicular rotation (knee, elbow with laxity).
    Hinge2,
    /// Chosen from the data (universal or hinge, `crate::joints`).
    Auto,
}

impl JointModel {
    pub fn as_str(self) -> &'static str {
        match self {
            JointModel::Free => "free",
            JointModel::Spherical => "spherical",
            JointModel::Hinge => "hinge",
            JointModel::Hinge2 => "hinge2",
            JointModel::Auto => "auto",
        }
    }
}

crate::names::named!(
    JointModel,
    "joint model",
    [
        JointModel::Free,
        JointModel::Spherical,
        JointModel::Hinge,
        JointModel::Hinge2,
        JointModel::Auto
    ]
);

/// A fitted joint's degrees of freedom, with its axes in the bone's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Dof {
    Free,
    Spherical,
    Hinge {
        axis: Unit<Vector3<f64>>,
    },
    Hinge2 {
        flex: Unit<Vector3<f64>>,
        second: Unit<Vector3<f64>>,
    },
}

impl Dof {
    /// Number of per-frame parameters.
    pub fn count(&self) -> usize {
        match self {
            Dof::Free => 6,
            Dof::Spherical => 3,
            Dof::Hinge { .. } => 1,
            Dof::Hinge2 { .. } => 2,
        }
    }
    pub fn model(&self) -> JointModel {
        match self {
            Dof::Free => JointModel::Free,
            Dof::Spherical => JointModel::Spherical,
            Dof::Hinge { .. } => JointModel::Hinge,
            Dof::Hinge2 { .. } => JointModel::Hinge2,
        }
    }
}

/// One bone of a fitted skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct Bone {
    pub name: String,
    /// Index of the parent bone; parents come before their children.
    pub parent: Option<usize>,
    pub dof: Dof,
    /// This bone's joint centre in its parent's frame (zero for the root).
    pub offset: Vector3<f64>,
    /// Display end of the bone in its own frame: its child's joint centre
    /// when it has one child on its long axis, else the far end of its
    /// markers' extent. Used for rig bones and BVH end sites.
    pub tail: Vector3<f64>,
}

/// A fitted or synthetic skeleton: bones, parents first.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub bones: Vec<Bone>,
}

impl Skeleton {
    /// Checks the tree: one root (the first bone, `Dof::Free`), parents
    /// before children, names unique and non-empty.
    pub fn validate(&self) -> Result<()> {
        if self.bones.is_empty() {
            return Err(Error::invalid("skeleton has no bones"));
        }
        for (b, bone) in self.bones.iter().enumerate() {
            if bone.name.is_empty() {
                return Err(Error::invalid(format!("skeleton bone {b} has no name")));
            }
            if self.bones[..b].iter().any(|o| o.name == bone.name) {
                return Err(Error::invalid(format!(
                    "skeleton bone name '{}' is used twice",
                    bone.name
                )));
            }
            match (b, bone.parent, bone.dof) {
                (0, None, Dof::Free) => {}
                (0, _, _) => {
                    return Err(Error::invalid(format!(
                        "skeleton root '{}' must have no parent and a free joint",
                        bone.name
                    )))
                }
                (_, Some(p), dof) if p < b && dof != Dof::Free => {}
                _ => {
                    return Err(Error::invalid(format!(
                    "skeleton bone '{}' must have a parent listed before it and a non-free joint",
                    bone.name
                )))
                }
            }
        }
        Ok(())
    }
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }
    pub fn children(&self, b: usize) -> Vec<usize> {
        (0..self.bones.len())
            .filter(|&c| self.bones[c].parent == Some(b))
            .collect()
    }
    /// Bone length: the norm of each non-root bone's offset, per bone
    /// (None for the root).
    pub fn segment_lengths(&self) -> Vec<Option<f64>> {
        self.bones
            .iter()
            .map(|b| b.parent.map(|_| b.offset.norm()))
            .collect()
    }
}

/// A marker attached to a bone at a constant offset in the bone's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerAttach {
    pub label: String,
    pub bone: usize,
    pub offset: Vector3<f64>,
}

/// A skeleton's motion: per frame a local rotation per bone and the root's
/// translation. `rotations[i * bones + b]` is bone b's `q_b(i)`.
#[derive(Clone, Debug)]
pub struct Animation {
    pub skeleton: Skeleton,
    pub rotations: Vec<UnitQuaternion<f64>>,
    pub root_translation: Vec<Vector3<f64>>,
    /// False where the frame is not determined by the data (interpolated).
    pub valid: Vec<bool>,
    /// Per frame and bone (`[i * bones + b]`), the joint centre's
    /// translation in the parent's frame, added to the bone's offset: its
    /// laxity and its path with flexion (`ArticulatedOptions::joint_laxity`,
    /// `flexion_translation`; `kinematic::params`); empty for fixed
    /// centres. Read by `world_poses` (so the
    /// evaluations see it); the writers (BVH, glTF, the rig) write the
    /// ideal joints, so the option is not offered through Python.
    pub centre_shift: Vec<Vector3<f64>>,
}

impl Animation {
    pub fn new(
        skeleton: Skeleton,
        rotations: Vec<UnitQuaternion<f64>>,
        root_translation: Vec<Vector3<f64>>,
        valid: Vec<bool>,
    ) -> Result<Self> {
        skeleton.validate()?;
        let frames = root_translation.len();
        if rotations.len() != frames * skeleton.bones.len() || valid.len() != frames {
            return Err(Error::invalid(format!(
                "animation: {} rotations and {} valid flags for {} frames of {} bones",
                rotations.len(),
                valid.len(),
                frames,
                skeleton.bones.len()
            )));
        }
        Ok(Animation {
            skeleton,
            rotations,
            root_translation,
            valid,
            centre_shift: Vec::new(),
        })
    }
    /// Bone b's offset from its parent's origin at frame i: its constant
    /// offset plus its centre's shift (`centre_shift`), if any.
    pub fn offset_at(&self, i: usize, b: usize) -> Vector3<f64> {
        let o = self.skeleton.bones[b].offset;
        match self.centre_shift.get(i * self.bones() + b) {
            Some(d) => o + d,
            None => o,
        }
    }
    /// Checks what `new` checks (the tree, the lengths) and that every
    /// number is usable: offsets, tails and root translations finite,
    /// rotations finite unit quaternions (within 1e-6). The error names the
    /// bone and the frame. Writers (BVH, rigs) call this before writing.
    pub fn check(&self) -> Result<()> {
        self.skeleton.validate()?;
        let (nb, nf) = (self.bones(), self.frames());
        if self.rotations.len() != nb * nf || self.valid.len() != nf {
            return Err(Error::invalid(format!(
                "animation: {} rotations and {} valid flags for {nf} frames of {nb} bones",
                self.rotations.len(),
                self.valid.len()
            )));
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
        for bone in &self.skeleton.bones {
            if !finite(&bone.offset) || !finite(&bone.tail) {
                return Err(Error::invalid(format!(
                    "animation: bone '{}' has an offset or tail that is not finite",
                    bone.name
                )));
            }
        }
        for i in 0..nf {
            if !finite(&self.root_translation[i]) {
                return Err(Error::invalid(format!(
                    "animation: root translation at frame {i} is not finite"
                )));
            }
            for (b, bone) in self.skeleton.bones.iter().enumerate() {
                let q = self.local_rotation(i, b).coords;
                if !q.iter().all(|c| c.is_finite()) || (q.norm() - 1.0).abs() > 1e-6 {
                    return Err(Error::invalid(format!(
                        "animation: bone '{}' at frame {i}: rotation (w, x, y, z) = \
                         ({}, {}, {}, {}) is not a finite unit quaternion",
                        bone.name, q.w, q.x, q.y, q.z
                    )));
                }
            }
        }
        Ok(())
    }
    pub fn frames(&self) -> usize {
        self.root_translation.len()
    }
    pub fn bones(&self) -> usize {
        self.skeleton.bones.len()
    }
    /// Bone b's local rotation at frame i.
    pub fn local_rotation(&self, i: usize, b: usize) -> &UnitQuaternion<f64> {
        &self.rotations[i * self.bones() + b]
    }
    /// World pose of every bone at frame i (forward kinematics, module doc).
    pub fn world_poses(&self, i: usize) -> Vec<Isometry3<f64>> {
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(self.bones());
        for (b, bone) in self.skeleton.bones.iter().enumerate() {
            let q = *self.local_rotation(i, b);
            let pose = match bone.parent {
                None => Isometry3::from_parts(Translation3::from(self.root_translation[i]), q),
                Some(p) => {
                    poses[p] * Isometry3::from_parts(Translation3::from(self.offset_at(i, b)), q)
                }
            };
            poses.push(pose);
        }
        poses
    }
    /// World position of every bone's joint centre (its frame origin) at
    /// frame i.
    pub fn joint_positions(&self, i: usize) -> Vec<Vector3<f64>> {
        self.world_poses(i)
            .iter()
            .map(|p| p.translation.vector)
            .collect()
    }
    /// World positions of attached markers at frame i, rigid.
    pub fn marker_positions(&self, i: usize, markers: &[MarkerAttach]) -> Vec<Vector3<f64>> {
        let poses = self.world_poses(i);
        markers
            .iter()
            .map(|m| poses[m.bone] * nalgebra::Point3::from(m.offset))
            .map(|p| p.coords)
            .collect()
    }
}

/// One bone of a body to fit: its name, parent, joint model and markers.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneSpec {
    pub name: String,
    /// Index into `BodySpec::bones`; parents come first. None: the root.
    pub parent: Option<usize>,
    pub joint: JointModel,
    /// Columns of the take's `Positions` attached to this bone (may be
    /// empty or 1–2 markers: such a bone is placed from its parent's joint
    /// and its children).
    pub markers: Vec<usize>,
}

/// A body to fit: bones in a tree with their markers, as resolved against a
/// take's labels (`crate::segments::skeletons` makes these from marker
/// sets and segment maps).
#[derive(Clone, Debug, PartialEq)]
pub struct BodySpec {
    pub bones: Vec<BoneSpec>,
    /// Label of every column of the take, for messages and outputs.
    pub labels: Vec<String>,
}

impl BodySpec {
    /// Checks the tree (one root first, parents before children, unique
    /// names) and the marker columns (in range, each on one bone at most).
    pub fn validate(&self) -> Result<()> {
        if self.bones.is_empty() {
            return Err(Error::invalid("body has no bones"));
        }
        let mut owner: Vec<Option<usize>> = vec![None; self.labels.len()];
        for (b, bone) in self.bones.iter().enumerate() {
            if self.bones[..b].iter().any(|o| o.name == bone.name) {
                return Err(Error::invalid(format!(
                    "body bone name '{}' is used twice",
                    bone.name
                )));
            }
            match bone.parent {
                None if b == 0 => {}
                Some(p) if p < b => {}
                _ => {
                    return Err(Error::invalid(format!(
                        "body bone '{}': only the first bone is the root, and parents come before children",
                        bone.name
                    )))
                }
            }
            for &c in &bone.markers {
                let Some(slot) = owner.get_mut(c) else {
                    return Err(Error::invalid(format!(
                        "body bone '{}': marker column {c} is not in the take ({} columns)",
                        bone.name,
                        self.labels.len()
                    )));
                };
                if let Some(o) = slot.replace(b) {
                    return Err(Error::invalid(format!(
                        "marker '{}' is on two bones, '{}' and '{}'",
                        self.labels[c], self.bones[o].name, bone.name
                    )));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_bones() -> Skeleton {
        Skeleton {
            bones: vec![
                Bone {
                    name: "pelvis".into(),
                    parent: None,
                    dof: Dof::Free,
                    offset: Vector3::zeros(),
                    tail: Vector3::new(0.0, 100.0, 0.0),
                },
                Bone {
                    name: "thigh".into(),
                    parent: Some(0),
                    dof: Dof::Spherical,
                    offset: Vector3::new(80.0, -50.0, 0.0),
                    tail: Vector3::new(0.0, -400.0, 0.0),
                },
            ],
        }
    }

    #[test]
    fn forward_kinematics_composes_parent_offset_and_local_rotation() {
        let sk = two_bones();
        let q0 = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let q1 = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        let anim = Animation::new(
            sk,
            vec![q0, q1],
            vec![Vector3::new(1.0, 2.0, 3.0)],
            vec![true],
        )
        .unwrap();
        let j = anim.joint_positions(0);
        // Root at t; hip at t + Rz(90°)·(80, −50, 0) = t + (50, 80, 0).
        assert!((j[0] - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
        assert!((j[1] - Vector3::new(51.0, 82.0, 3.0)).norm() < 1e-12);
        let poses = anim.world_poses(0);
        assert!((poses[1].rotation.angle_to(&(q0 * q1))).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_bad_bone() {
        let mut sk = two_bones();
        sk.bones[1].parent = Some(1);
        let e = sk.validate().unwrap_err().to_string();
        assert!(e.contains("'thigh'"), "{e}");
        let spec = BodySpec {
            bones: vec![
                BoneSpec {
                    name: "pelvis".into(),
                    parent: None,
                    joint: JointModel::Free,
                    markers: vec![0, 1],
                },
                BoneSpec {
                    name: "thigh".into(),
                    parent: Some(0),
                    joint: JointModel::Spherical,
                    markers: vec![1],
                },
            ],
            labels: vec!["LASI".into(), "RASI".into()],
        };
        let e = spec.validate().unwrap_err().to_string();
        assert!(e.contains("'RASI'") && e.contains("'thigh'"), "{e}");
    }
}
