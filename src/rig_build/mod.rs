//! Body → `Rig`: one bone per segment (parents first), one mesh per segment
//! whose shape keys are the free entries of the quadratic model. (The
//! connected rig of an articulated skeleton's animation is `articulated`.)
//!
//! Bones. The bone frame is fixed in its segment (a constant transform B,
//! bone frame → segment local frame), so `pose_i = M_i · B` with M_i the
//! segment's rigid motion (x_world = R_i x_local + t_i) and the mesh offset
//! is B⁻¹. Head: the joint centre with the parent (root: the segment's
//! centroid). Tail: the first child joint's centre, or for leaves along the
//! segment's principal axis (made perpendicular to the hinge axis below a
//! hinge), away from the head, reaching the farthest marker (at least the
//! segment size). Frame: y = head → tail; x = the hinge
//! axis for a hinge joint with the parent, else the segment's local x,
//! orthogonalised against y (another local axis when nearly parallel);
//! z = x × y. The rest pose is the pose at the reference frame
//! (`reference_frame`).
//!
//! Meshes. Vertices are the rest-shape markers s_j in the segment frame
//! (= mesh frame). With the convention of `crate::fit` (eqs. 17–19),
//! scale · [Γ Ω Λ] s̃(ŝ_j) = s_j + Σ_k w_k δ_kj with, for entry k at
//! (row, column), δ_kj = scale · e_row · s̃_col(ŝ_j) and w_k the coefficient
//! (Γ diagonal minus 1). Without the volume constraint all 18 entries are
//! keys. With it, Γ33 is the per-frame `stretch` (the rig applies
//! diag(1, 1, Γ33) after the keys) and the other third-row entries' weights
//! are divided by Γ33: 17 keys. Faces: convex hull of the rest shape.

pub mod articulated;
pub mod body_soft;
mod hull;

pub use articulated::build_articulated_rig;
pub use body_soft::build_body_rig;
pub use hull::convex_hull;

use crate::body::{segment_size, Body};
use crate::error::{Error, Result};
use crate::fit::{
    basis, Model, SegmentFit, COEFFICIENT_NAMES, COEFFICIENT_POSITIONS, GAMMA_33,
    RIGID_COEFFICIENTS,
};
use crate::joints::JointKind;
use crate::rig::{Rig, RigBone, RigMesh, ShapeKey};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The rest-pose frame: the first frame where every segment is valid, else
/// the first frame with the most valid segments.
pub fn reference_frame(body: &Body) -> usize {
    let nf = body.frames();
    let count = |i: usize| {
        body.segments
            .iter()
            .filter(|(_, f)| f.motion.valid[i])
            .count()
    };
    let all = body.segments.len();
    (0..nf).find(|&i| count(i) == all).unwrap_or_else(|| {
        (0..nf)
            .max_by(|&a, &b| count(a).cmp(&count(b)).then(b.cmp(&a)))
            .unwrap_or(0)
    })
}

fn isometry(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r)),
    )
}

/// Unit principal axis (largest variance) of the rest shape.
fn principal_axis(fit: &SegmentFit) -> Vector3<f64> {
    let n = fit.rest_shape.len().max(1) as f64;
    let c = fit.rest_shape.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in &fit.rest_shape {
        let d = p - c;
        cov += d * d.transpose();
    }
    let e = cov.symmetric_eigen();
    let k = e.eigenvalues.imax();
    e.eigenvectors.column(k).into_owned()
}

/// Segments in parents-first order: the root's tree, then other roots'.
fn bone_order(body: &Body) -> Result<Vec<usize>> {
    let n = body.segments.len();
    let root = body.segment_index(&body.root).ok_or_else(|| {
        Error::invalid(format!(
            "body root {:?} is not one of its segments",
            body.root
        ))
    })?;
    let mut roots = vec![root];
    roots.extend((0..n).filter(|&s| s != root && body.parents[s].is_none()));
    let mut order = Vec::with_capacity(n);
    for r in roots {
        order.push(r);
        let mut k = order.len() - 1;
        while k < order.len() {
            let x = order[k];
            order.extend((0..n).filter(|&c| body.parents[c] == Some(x)));
            k += 1;
        }
    }
    if order.len() != n {
        return Err(Error::invalid(
            "body parents do not form a tree (a cycle or an unreachable segment)",
        ));
    }
    Ok(order)
}

/// Bone frame in the segment's local frame (B), head and tail (local).
fn bone_frame(body: &Body, s: usize) -> (Isometry3<f64>, Vector3<f64>, Vector3<f64>) {
    let (name, fit) = &body.segments[s];
    let size = segment_size(fit).max(1e-9);
    let np = fit.rest_shape.len().max(1) as f64;
    let centroid = fit.rest_shape.iter().sum::<Vector3<f64>>() / np;
    let parent_joint = body.joint_of_child(name);
    let head = parent_joint.map_or(centroid, |j| j.centre_child);
    let child_tail = body
        .joints
        .iter()
        .find(|j| j.parent == *name)
        .map(|j| j.centre_parent)
        .filter(|t| (t - head).norm() > 1e-3 * size);
    let hinge_axis = parent_joint
        .filter(|j| j.kind == JointKind::Hinge)
        .and_then(|j| j.axis_child);
    let tail = child_tail.unwrap_or_else(|| {
        let mut axis = principal_axis(fit);
        // A leaf below a hinge turns about that axis: keep its bone
        // perpendicular to it so that the bone's x axis is the hinge axis.
        if let Some(h) = hinge_axis {
            let o = axis - h * axis.dot(&h);
            if o.norm() > 0.5 {
                axis = o.normalize();
            }
        }
        let away = centroid - head;
        let flip = if away.norm() > 1e-6 * size {
            axis.dot(&away) < 0.0
        } else {
            axis[axis.iamax()] < 0.0
        };
        if flip {
            axis = -axis;
        }
        let reach = fit
            .rest_shape
            .iter()
            .map(|p| (p - head).dot(&axis))
            .fold(0.0, f64::max);
        head + axis * reach.max(size)
    });
    let y = (tail - head).normalize();
    let candidates = hinge_axis
        .into_iter()
        .chain([Vector3::x(), Vector3::z(), Vector3::y()]);
    let mut x = Vector3::x();
    for c in candidates {
        let o = c - y * c.dot(&y);
        if o.norm() > 0.1 {
            x = o.normalize();
            break;
        }
    }
    let z = x.cross(&y);
    let rot = Matrix3::from_columns(&[x, y, z]);
    (isometry(&rot, &head), head, tail)
}

/// Shape keys, weights and stretch of one segment (module docs).
type KeyData = (Vec<ShapeKey>, Vec<f64>, Option<Vec<f64>>);

fn mesh_keys(name: &str, fit: &SegmentFit) -> Result<KeyData> {
    let nf = fit.coefficients.len();
    let deformable =
        fit.model == Model::Quadratic || fit.coefficients.iter().any(|c| *c != RIGID_COEFFICIENTS);
    if !deformable {
        return Ok((Vec::new(), Vec::new(), None));
    }
    let volume = fit.options.volume;
    let entries: Vec<usize> = (0..18).filter(|&k| !(volume && k == GAMMA_33)).collect();
    let scale = fit.scale;
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(Error::invalid(format!(
            "segment {name:?}: scale {scale} is not a positive length"
        )));
    }
    let bases: Vec<[f64; 9]> = fit.rest_shape.iter().map(|s| basis(&(s / scale))).collect();
    let bound = fit.options.bound.abs();
    let mut keys: Vec<ShapeKey> = entries
        .iter()
        .map(|&k| {
            let (row, col) = COEFFICIENT_POSITIONS[k];
            let deltas = bases
                .iter()
                .map(|b| {
                    let mut d = Vector3::zeros();
                    d[row] = scale * b[col];
                    d
                })
                .collect();
            let base = if volume && row == 2 {
                bound / (1.0 - bound).max(0.1)
            } else {
                bound
            };
            ShapeKey {
                name: COEFFICIENT_NAMES[k].to_string(),
                deltas,
                min: -base,
                max: base,
            }
        })
        .collect();
    let mut weights = Vec::with_capacity(nf * entries.len());
    let mut stretch = volume.then(|| Vec::with_capacity(nf));
    for (i, c) in fit.coefficients.iter().enumerate() {
        let g33 = c[GAMMA_33];
        if volume && !(g33.abs() > 1e-12 && g33.is_finite()) {
            return Err(Error::Unsolvable(format!(
                "segment {name:?}, frame {i}: gamma_33 = {g33} cannot be a stretch"
            )));
        }
        for (slot, &k) in entries.iter().enumerate() {
            let (row, _) = COEFFICIENT_POSITIONS[k];
            let mut w = c[k] - RIGID_COEFFICIENTS[k];
            if volume && row == 2 {
                w = c[k] / g33;
            }
            keys[slot].min = keys[slot].min.min(w);
            keys[slot].max = keys[slot].max.max(w);
            weights.push(w);
        }
        if let Some(s) = stretch.as_mut() {
            s.push(g33);
        }
    }
    Ok((keys, weights, stretch))
}

/// Build the renderer-neutral rig of a fitted body.
pub fn build_rig(body: &Body, name: &str, rate: f64, unit_to_metres: f64) -> Result<Rig> {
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
    if body.segments.is_empty() {
        return Err(Error::invalid(
            "cannot build a rig from a body without segments",
        ));
    }
    let nf = body.frames();
    for (n, f) in &body.segments {
        if f.motion.frames() != nf || f.coefficients.len() != nf {
            return Err(Error::invalid(format!(
                "segment {n:?} has {} motion / {} coefficient frames, expected {nf}",
                f.motion.frames(),
                f.coefficients.len()
            )));
        }
    }
    if body.markers.len() != body.segments.len() {
        return Err(Error::invalid("body markers and segments differ in length"));
    }
    let order = bone_order(body)?;
    let reference = reference_frame(body);
    let mut bone_of = vec![usize::MAX; body.segments.len()];
    let mut bones = Vec::with_capacity(order.len());
    let mut meshes = Vec::with_capacity(order.len());
    for &s in &order {
        let (seg, fit) = &body.segments[s];
        let (b, head, tail) = bone_frame(body, s);
        let motion: Vec<Isometry3<f64>> = (0..nf)
            .map(|i| isometry(&fit.motion.rotations[i], &fit.motion.translations[i]))
            .collect();
        let pose: Vec<Isometry3<f64>> = motion.iter().map(|m| m * b).collect();
        let m_ref = &motion[reference];
        let joint = body
            .joint_of_child(seg)
            .map_or("root".to_string(), |j| j.kind.as_str().to_string());
        let bi = bones.len();
        bone_of[s] = bi;
        bones.push(RigBone {
            name: seg.clone(),
            parent: body.parents[s].map(|p| bone_of[p]),
            head: (m_ref * Point3::from(head)).coords,
            tail: (m_ref * Point3::from(tail)).coords,
            rest: pose[reference],
            pose,
            joint,
            connected: false,
        });
        let (keys, weights, stretch) = mesh_keys(seg, fit)?;
        meshes.push(RigMesh {
            name: seg.clone(),
            bone: bi,
            offset: b.inverse(),
            vertices: fit.rest_shape.clone(),
            marker_labels: body.markers[s].clone(),
            faces: convex_hull(&fit.rest_shape),
            keys,
            weights,
            stretch,
        });
    }
    Ok(Rig {
        name: name.to_string(),
        rate,
        frames: nf,
        unit_to_metres,
        bones,
        meshes,
    })
}
