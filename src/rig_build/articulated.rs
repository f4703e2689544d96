//! Articulated body → `Rig`: a connected armature from an [`Animation`]
//! (`crate::kinematic::skeleton`), the rig of the whole-body fit (#17).
//!
//! Bones. One rig bone per skeleton bone, same order and parents. Its head
//! is the bone's joint centre (the origin of its frame), its tail
//! `Bone::tail`. The rig bone frame is a constant rotation `B_b` of the
//! skeleton bone frame: y = head → tail; x = the hinge axis (the flexion
//! axis of a two-dof hinge) made perpendicular to y, else the skeleton
//! frame's x (then z, then y: the first not within 0.1 of y), made
//! perpendicular to y; z = x × y. So `pose_i(b) = T_b(i) · B_b` with
//! `T_b(i)` the forward kinematics of `Animation::world_poses`.
//!
//! Rest pose: every local rotation zero (the skeleton's bone frames all
//! parallel to the capture axes, as BVH's rest), the root at its
//! translation of the first valid frame (frame 0 if none is). Then the
//! Blender basis of a non-root bone, `(parent_rest⁻¹·rest)⁻¹ ·
//! parent_pose⁻¹ · pose = B_b⁻¹ · q_b(i) · B_b`, is a pure rotation: bones
//! stay on their joints and the motion is local rotations plus the root's
//! translation.
//!
//! Connected: a bone whose joint centre is its parent's tail (`offset` =
//! parent's `tail` within 1e-9 of the parent's length) has its head on the
//! parent's tail at every frame (Blender's `use_connect`).
//!
//! Joint strings: "root"; "hinge" for a one-axis hinge whose axis is
//! perpendicular to the bone within 1e-6 (then it is the bone's x axis, the
//! add-on's Limit Rotation convention); "universal" otherwise (spherical
//! joints, two-dof hinges, hinges oblique to their bone).
//!
//! Meshes (optional): one per bone with markers, its vertices the markers'
//! offsets in the skeleton bone frame (mesh offset `B_b⁻¹`), faces their
//! convex hull, no shape keys (the rigid body; a body fit's soft tissue
//! adds them: `body_soft::build_body_rig`).

use crate::error::{Error, Result};
use crate::kinematic::{Animation, Bone, Dof, MarkerAttach};
use crate::rig::{Rig, RigBone, RigMesh};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::convex_hull;

/// Rotation B_b of the rig bone frame in the skeleton bone frame, or an
/// error for a bone whose tail is at its joint centre.
fn bone_frame(bone: &Bone) -> Result<UnitQuaternion<f64>> {
    let length = bone.tail.norm();
    if length <= 1e-12 * (1.0 + bone.offset.norm()) {
        return Err(Error::invalid(format!(
            "bone '{}': its tail is at its joint centre (zero length), no rig bone can be drawn",
            bone.name
        )));
    }
    let y = bone.tail / length;
    let axis = match bone.dof {
        Dof::Hinge { axis } => Some(axis.into_inner()),
        Dof::Hinge2 { flex, .. } => Some(flex.into_inner()),
        _ => None,
    };
    let mut x = Vector3::x();
    for c in axis
        .into_iter()
        .chain([Vector3::x(), Vector3::z(), Vector3::y()])
    {
        let o = c - y * c.dot(&y);
        if o.norm() > 0.1 {
            x = o.normalize();
            break;
        }
    }
    let z = x.cross(&y);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(UnitQuaternion::from_rotation_matrix(&r))
}

/// The rig's joint string of a bone (module docs).
fn joint_name(bone: &Bone) -> &'static str {
    match bone.dof {
        Dof::Free => "root",
        Dof::Hinge { axis } if axis.dot(&bone.tail.normalize()).abs() < 1e-6 => "hinge",
        _ => "universal",
    }
}

/// Whether bone b's joint centre is its parent's tail (module docs).
pub fn is_connected(anim: &Animation, b: usize) -> bool {
    let bone = &anim.skeleton.bones[b];
    bone.parent.is_some_and(|p| {
        let tail = anim.skeleton.bones[p].tail;
        (bone.offset - tail).norm() <= 1e-9 * tail.norm()
    })
}

/// Rest world transform of every skeleton bone frame: zero rotations, the
/// root at its translation of the first valid frame.
fn rest_frames(anim: &Animation) -> Vec<Isometry3<f64>> {
    let reference = anim.valid.iter().position(|&v| v).unwrap_or(0);
    let root = anim
        .root_translation
        .get(reference)
        .copied()
        .unwrap_or_else(Vector3::zeros);
    let mut rest: Vec<Isometry3<f64>> = Vec::with_capacity(anim.bones());
    for bone in &anim.skeleton.bones {
        let t = match bone.parent {
            None => Isometry3::translation(root.x, root.y, root.z),
            Some(p) => rest[p] * Translation3::from(bone.offset),
        };
        rest.push(t);
    }
    rest
}

fn meshes(
    anim: &Animation,
    markers: &[MarkerAttach],
    frames: &[Isometry3<f64>],
) -> Result<Vec<RigMesh>> {
    if let Some(m) = markers.iter().find(|m| m.bone >= anim.bones()) {
        return Err(Error::invalid(format!(
            "marker '{}': bone {} does not exist ({} bones)",
            m.label,
            m.bone,
            anim.bones()
        )));
    }
    if let Some(m) = markers
        .iter()
        .find(|m| !m.offset.iter().all(|c| c.is_finite()))
    {
        return Err(Error::invalid(format!(
            "marker '{}': offset is not finite",
            m.label
        )));
    }
    let mut out = Vec::new();
    for (b, bone) in anim.skeleton.bones.iter().enumerate() {
        let on: Vec<&MarkerAttach> = markers.iter().filter(|m| m.bone == b).collect();
        if on.is_empty() {
            continue;
        }
        let vertices: Vec<Vector3<f64>> = on.iter().map(|m| m.offset).collect();
        out.push(RigMesh {
            name: bone.name.clone(),
            bone: b,
            offset: frames[b].inverse(),
            faces: convex_hull(&vertices),
            vertices,
            marker_labels: on.iter().map(|m| m.label.clone()).collect(),
            keys: Vec::new(),
            weights: Vec::new(),
            stretch: None,
        });
    }
    Ok(out)
}

/// Build the connected rig of an animated skeleton (module docs), with one
/// mesh per bone that carries `markers` (may be empty).
pub fn build_articulated_rig(
    anim: &Animation,
    markers: &[MarkerAttach],
    name: &str,
    rate: f64,
    unit_to_metres: f64,
) -> Result<Rig> {
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(Error::invalid(format!(
            "rig rate must be positive, got {rate}"
        )));
    }
    if !(unit_to_metres > 0.0 && unit_to_metres.is_finite()) {
        return Err(Error::invalid(format!(
            "unit_to_metres must be positive, got {unit_to_metres}"
        )));
    }
    anim.check()?;
    let frames: Vec<Isometry3<f64>> = anim
        .skeleton
        .bones
        .iter()
        .map(|b| bone_frame(b).map(|q| Isometry3::from_parts(Translation3::identity(), q)))
        .collect::<Result<_>>()?;
    let rest = rest_frames(anim);
    let mut bones: Vec<RigBone> = anim
        .skeleton
        .bones
        .iter()
        .enumerate()
        .map(|(b, bone)| RigBone {
            name: bone.name.clone(),
            parent: bone.parent,
            head: rest[b].translation.vector,
            tail: (rest[b] * Point3::from(bone.tail)).coords,
            rest: rest[b] * frames[b],
            pose: Vec::with_capacity(anim.frames()),
            joint: joint_name(bone).to_string(),
            connected: is_connected(anim, b),
        })
        .collect();
    for i in 0..anim.frames() {
        for (b, t) in anim.world_poses(i).iter().enumerate() {
            bones[b].pose.push(t * frames[b]);
        }
    }
    Ok(Rig {
        name: name.to_string(),
        rate,
        frames: anim.frames(),
        unit_to_metres,
        bones,
        meshes: meshes(anim, markers, &frames)?,
    })
}
