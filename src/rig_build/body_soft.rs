//! The whole-body fit's soft tissue as one `SegmentFit` per bone (#17
//! "shape keys as today", #15 Bind Character on the body rig): an adapter,
//! so that the per-segment rig's shape keys (`mesh_keys`), the glTF morph
//! targets, `bind`, `deformation_at` and the far-field rule all work on a
//! `method="body"` fit through the one implementation they have.
//!
//! **Frames.** Bone b's skeleton frame at frame i is T_b(i) = (R_b(i),
//! p_b(i)) (`Animation::world_poses`, origin at its joint centre); the
//! marker offsets m_k and the soft bone's local marker frame (centre c,
//! axes E, a rotation, scale σ: `kinematic::soft`) are in it. The rig bone
//! frame is T_b(i)·B_b (`articulated`, B_b a constant rotation). The soft
//! model puts marker k at x_k(i) = p_b + R_b (c + σ E A_i s̃(Eᵀ(m_k − c)/σ))
//! (`kinematic::soft`, A_i = \[Γ Ω Λ\] at frame i), which is the segment model
//! x = R_i σ A_i s̃(s/σ) + t_i (paper eq. 19, `crate::fit`) with
//!
//! ```text
//! R_i = R_b(i) E,   t_i = p_b(i) + R_b(i) c,   s_k = Eᵀ(m_k − c),   scale σ
//! ```
//!
//! so a deforming bone's `SegmentFit` has that rigid motion, that rest
//! shape, scale σ and the soft coefficients (model quadratic, volume
//! constraint on, its bound and prior). Its rig mesh is in that local frame:
//! offset (mesh → rig bone frame) B_b⁻¹·(E, c), vertices s_k, keys
//! `mesh_keys` of the fit. A bone without soft tissue (fewer than
//! `min_markers` markers, or the rigid model) is a rigid `SegmentFit` in
//! its skeleton frame (rest shape m_k, possibly empty; no keys), so that a
//! character's vertices weighted to it follow it rigidly.
//!
//! **Reconstruction** of the body model (`reconstruction`): x_k(i) above on
//! deforming bones, T_b(i) m_k elsewhere; the rig's meshes evaluate to it
//! (`tests/body_rig_soft.rs`).

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::articulated::build_articulated_rig;
use super::{convex_hull, mesh_keys};
use crate::body::Body;
use crate::error::Result;
use crate::fit::{FitOptions, Model, Regularization, SegmentFit, Summary, RIGID_COEFFICIENTS};
use crate::kinematic::fit::ArticulatedFit;
use crate::kinematic::SoftBone;
use crate::motion::RigidMotion;
use crate::rig::Rig;

/// The soft bone of bone b, if it deforms.
fn soft_bone(fit: &ArticulatedFit, b: usize) -> Option<&SoftBone> {
    fit.soft_tissue
        .as_ref()
        .and_then(|s| s.bones.iter().find(|sb| sb.bone == b))
}

/// The local marker frame (E, c) of a soft bone as an isometry of the
/// skeleton bone frame.
fn local_frame(sb: &SoftBone) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(sb.centre),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(sb.axes)),
    )
}

/// One `SegmentFit` per skeleton bone, in bone order, named after it
/// (module docs).
pub fn bone_fits(fit: &ArticulatedFit) -> Vec<(String, SegmentFit)> {
    let anim = &fit.animation;
    let nf = anim.frames();
    let poses: Vec<Vec<Isometry3<f64>>> = (0..nf).map(|i| anim.world_poses(i)).collect();
    let bound = fit.soft_tissue.as_ref().map_or(0.5, |s| s.bound());
    anim.skeleton
        .bones
        .iter()
        .enumerate()
        .map(|(b, bone)| {
            let offsets: Vec<Vector3<f64>> = fit
                .markers
                .iter()
                .filter(|m| m.bone == b)
                .map(|m| m.offset)
                .collect();
            let soft = soft_bone(fit, b);
            let local = soft.map_or(Isometry3::identity(), local_frame);
            let inv = local.inverse();
            let rest_shape: Vec<Vector3<f64>> = offsets
                .iter()
                .map(|m| (inv * Point3::from(*m)).coords)
                .collect();
            let motion: Vec<Isometry3<f64>> = poses.iter().map(|p| p[b] * local).collect();
            let (model, scale, coefficients, prior) = match soft {
                Some(sb) => (
                    Model::Quadratic,
                    sb.scale,
                    sb.coefficients.clone(),
                    sb.prior,
                ),
                None => {
                    let n = rest_shape.len().max(1) as f64;
                    let rms = (rest_shape.iter().map(|s| s.norm_squared()).sum::<f64>() / n).sqrt();
                    let scale = if rms > 0.0 { rms } else { 1.0 };
                    (Model::Rigid, scale, vec![RIGID_COEFFICIENTS; nf], 0.0)
                }
            };
            let segment = SegmentFit {
                model,
                options: FitOptions {
                    model,
                    volume: true,
                    bound,
                    regularization: Regularization::Fixed(prior),
                    ..FitOptions::default()
                },
                motion: RigidMotion {
                    rotations: motion
                        .iter()
                        .map(|m| *m.rotation.to_rotation_matrix().matrix())
                        .collect(),
                    translations: motion.iter().map(|m| m.translation.vector).collect(),
                    valid: anim.valid.clone(),
                },
                rest_shape,
                scale,
                coefficients,
                error_percent: f64::NAN,
                iterations: 0,
                converged: true,
                summary: Summary::not_run("the whole-body fit's bone"),
                unsolved_frames: (0..nf).filter(|&i| !anim.valid[i]).collect(),
                outliers: Vec::new(),
            };
            (bone.name.clone(), segment)
        })
        .collect()
}

/// The body fit as a per-segment `Body` whose segments are its bones
/// (`bone_fits`), for `crate::bind` (no joints or edges: binding uses the
/// segments and the rig).
pub fn bone_body(fit: &ArticulatedFit) -> Body {
    let bones = &fit.animation.skeleton.bones;
    Body {
        segments: bone_fits(fit),
        markers: (0..bones.len())
            .map(|b| {
                fit.markers
                    .iter()
                    .filter(|m| m.bone == b)
                    .map(|m| m.label.clone())
                    .collect()
            })
            .collect(),
        parents: bones.iter().map(|b| b.parent).collect(),
        joints: Vec::new(),
        edges: Vec::new(),
        root: bones.first().map_or_else(String::new, |b| b.name.clone()),
        warnings: Vec::new(),
    }
}

/// The body model's world position of every attached marker
/// (`ArticulatedFit::markers` order) at frame i: rigid body plus soft
/// tissue (module docs), from `kinematic::soft` directly.
pub fn reconstruction(fit: &ArticulatedFit, i: usize) -> Vec<Vector3<f64>> {
    let poses = fit.animation.world_poses(i);
    let mut local: Vec<Vector3<f64>> = fit.markers.iter().map(|m| m.offset).collect();
    if let Some(s) = &fit.soft_tissue {
        for sb in &s.bones {
            for &k in &sb.markers {
                local[k] = sb.deformed(i, &fit.markers[k].offset);
            }
        }
    }
    fit.markers
        .iter()
        .zip(&local)
        .map(|(m, q)| (poses[m.bone] * Point3::from(*q)).coords)
        .collect()
}

/// The connected rig of a body fit (`build_articulated_rig`) with the soft
/// tissue's shape keys on its deforming bones' meshes (module docs).
pub fn build_body_rig(
    fit: &ArticulatedFit,
    name: &str,
    rate: f64,
    unit_to_metres: f64,
) -> Result<Rig> {
    let mut rig = build_articulated_rig(&fit.animation, &fit.markers, name, rate, unit_to_metres)?;
    if fit.soft_tissue.is_none() {
        return Ok(rig);
    }
    let fits = bone_fits(fit);
    for mesh in &mut rig.meshes {
        let Some(sb) = soft_bone(fit, mesh.bone) else {
            continue;
        };
        let (name, segment) = &fits[mesh.bone];
        let (keys, weights, stretch) = mesh_keys(name, segment)?;
        mesh.offset *= local_frame(sb);
        mesh.faces = convex_hull(&segment.rest_shape);
        mesh.vertices = segment.rest_shape.clone();
        mesh.keys = keys;
        mesh.weights = weights;
        mesh.stretch = stretch;
    }
    Ok(rig)
}
