//! Joint estimates compared with references: a joint computed from true
//! bone poses (in the true parent bone frame), or per-frame reference points
//! stored in a file (e.g. a gait model's hip / knee centres).

use crate::joints::Joint;
use crate::markers::Positions;
use crate::motion::RigidMotion;
use nalgebra::Vector3;

/// Distance from `p` to the line through `a` with direction `dir`.
pub fn point_line_distance(p: &Vector3<f64>, a: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
    let u = dir.normalize();
    let d = p - a;
    (d - u * d.dot(&u)).norm()
}

/// A world point in a segment's local frame at frame i.
pub fn to_local(m: &RigidMotion, i: usize, x: &Vector3<f64>) -> Vector3<f64> {
    m.rotations[i].transpose() * (x - m.translations[i])
}

/// World hinge axis of a joint at frame i (through the parent's rotation).
pub fn world_axis(j: &Joint, parent: &RigidMotion, i: usize) -> Option<Vector3<f64>> {
    j.axis_parent.map(|a| parent.rotations[i] * a)
}

/// Frames where both fitted segments and the reference parent are valid.
fn frames3(p: &RigidMotion, c: &RigidMotion, r: &RigidMotion) -> Vec<usize> {
    (0..p.frames())
        .filter(|&i| p.valid[i] && c.valid[i] && r.valid[i])
        .collect()
}

#[derive(Clone, Debug, Default)]
pub struct CentreComparison {
    pub frames: usize,
    /// Mean |c_fit − c_ref| (capture units).
    pub mean: f64,
    pub max: f64,
    /// Mean distance perpendicular to the reference axis, when given.
    pub mean_perpendicular: Option<f64>,
}

/// Fitted joint centre (world, per frame) mapped into the reference parent
/// frame and compared with the reference joint's parent-local centre;
/// `axis` (reference parent-local) also gives the part perpendicular to it.
pub fn centre_vs_reference(
    fit: &Joint,
    fit_parent: &RigidMotion,
    fit_child: &RigidMotion,
    reference: &Joint,
    ref_parent: &RigidMotion,
    axis: Option<&Vector3<f64>>,
) -> CentreComparison {
    let frames = frames3(fit_parent, fit_child, ref_parent);
    let (mut d, mut dp) = (Vec::new(), Vec::new());
    for &i in &frames {
        let e = to_local(ref_parent, i, &fit.centre_world[i]) - reference.centre_parent;
        d.push(e.norm());
        if let Some(a) = axis {
            let u = a.normalize();
            dp.push((e - u * e.dot(&u)).norm());
        }
    }
    summarise(&d, &dp, axis.is_some())
}

/// Mean angle (degrees, between lines: sign ignored) of the fitted hinge
/// axis, mapped into the reference parent frame, and the reference axis; and
/// the mean distance of the reference centre from the fitted axis line.
pub fn axis_vs_reference(
    fit: &Joint,
    fit_parent: &RigidMotion,
    fit_child: &RigidMotion,
    reference: &Joint,
    ref_parent: &RigidMotion,
) -> Option<(f64, f64)> {
    let ra = reference.axis_parent?;
    fit.axis_parent?;
    let frames = frames3(fit_parent, fit_child, ref_parent);
    if frames.is_empty() {
        return None;
    }
    let (mut ang, mut dist) = (0.0, 0.0);
    for &i in &frames {
        let a = ref_parent.rotations[i].transpose() * world_axis(fit, fit_parent, i)?;
        ang += a
            .normalize()
            .dot(&ra.normalize())
            .abs()
            .clamp(0.0, 1.0)
            .acos();
        let c = to_local(ref_parent, i, &fit.centre_world[i]);
        dist += point_line_distance(&reference.centre_parent, &c, &a);
    }
    let n = frames.len() as f64;
    Some(((ang / n).to_degrees(), dist / n))
}

/// Mean / max distance between a joint's world centre and a reference point
/// (column `col` of `points`) over frames where both segments are valid and
/// the point is present.
pub fn centre_vs_points(
    fit: &Joint,
    parent: &RigidMotion,
    child: &RigidMotion,
    points: &Positions,
    col: usize,
) -> CentreComparison {
    let mut d = Vec::new();
    for i in 0..parent.frames() {
        if let (true, true, Some(p)) = (parent.valid[i], child.valid[i], points.get(i, col)) {
            d.push((fit.centre_world[i] - p).norm());
        }
    }
    summarise(&d, &[], false)
}

/// Mean / max distance from a reference point to the fitted hinge axis line
/// (through the world centre, direction R_parent · axis_parent) per frame.
pub fn axis_vs_points(
    fit: &Joint,
    parent: &RigidMotion,
    child: &RigidMotion,
    points: &Positions,
    col: usize,
) -> Option<CentreComparison> {
    fit.axis_parent?;
    let mut d = Vec::new();
    for i in 0..parent.frames() {
        if let (true, true, Some(p)) = (parent.valid[i], child.valid[i], points.get(i, col)) {
            d.push(point_line_distance(
                &p,
                &fit.centre_world[i],
                &world_axis(fit, parent, i)?,
            ));
        }
    }
    Some(summarise(&d, &[], false))
}

/// Mean / max of distances `d` (and the mean of `dp` when `perp`).
pub(crate) fn summarise(d: &[f64], dp: &[f64], perp: bool) -> CentreComparison {
    let n = d.len().max(1) as f64;
    CentreComparison {
        frames: d.len(),
        mean: if d.is_empty() {
            f64::NAN
        } else {
            d.iter().sum::<f64>() / n
        },
        max: d.iter().cloned().fold(f64::NAN, f64::max),
        mean_perpendicular: perp.then(|| dp.iter().sum::<f64>() / n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_line_distance_is_perpendicular() {
        let d = point_line_distance(
            &Vector3::new(3.0, 4.0, 7.0),
            &Vector3::new(0.0, 0.0, 1.0),
            &Vector3::new(0.0, 0.0, 5.0),
        );
        assert!((d - 5.0).abs() < 1e-12);
    }
}
