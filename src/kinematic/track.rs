//! Per-frame rigid tracks of point sets for the initialisation: Kabsch of
//! the visible points onto a reference shape, refined once by Procrustes
//! (each local point the mean of its back-projected samples), and the
//! two-point case (a joint centre and one marker) that follows the
//! parent's rotation plus the smallest swing onto the measured direction.

use crate::joints::system::nearest_rotation;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Points of a bone per frame: `points[j][f]`.
pub type PointTracks = Vec<Vec<Option<Vector3<f64>>>>;

/// A bone's initial world motion and its points in its own (track) frame.
#[derive(Clone, Debug)]
pub struct Track {
    pub rot: Vec<Matrix3<f64>>,
    pub trans: Vec<Vector3<f64>>,
    pub valid: Vec<bool>,
    pub local: Vec<Vector3<f64>>,
}

impl Track {
    pub fn apply(&self, f: usize, x: &Vector3<f64>) -> Vector3<f64> {
        self.rot[f] * x + self.trans[f]
    }
    pub fn to_local(&self, f: usize, y: &Vector3<f64>) -> Vector3<f64> {
        self.rot[f].transpose() * (y - self.trans[f])
    }
    pub fn motion(&self) -> crate::motion::RigidMotion {
        crate::motion::RigidMotion {
            rotations: self.rot.clone(),
            translations: self.trans.clone(),
            valid: self.valid.clone(),
        }
    }
}

/// Kabsch rotation for centred pairs, None when collinear.
fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Matrix3<f64>> {
    let mut h = Matrix3::zeros();
    let mut spread = Matrix3::zeros();
    for (x, y) in a.iter().zip(b) {
        h += y * x.transpose();
        spread += x * x.transpose();
    }
    let ev = spread.symmetric_eigenvalues();
    let mut e = [ev[0], ev[1], ev[2]];
    e.sort_by(|x, y| x.total_cmp(y));
    (e[1] > 1e-6 * e[2].max(1e-300)).then(|| nearest_rotation(&h))
}

/// Rigid pose mapping `local` onto the visible samples of frame f.
fn pose_at(
    points: &PointTracks,
    local: &[Vector3<f64>],
    f: usize,
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = points
        .iter()
        .zip(local)
        .filter_map(|(p, l)| Some((*l, p[f]?)))
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let ca = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let cb = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let a: Vec<_> = pairs.iter().map(|p| p.0 - ca).collect();
    let b: Vec<_> = pairs.iter().map(|p| p.1 - cb).collect();
    let r = kabsch(&a, &b)?;
    Some((r, cb - r * ca))
}

/// Track of ≥ 3 points; `reference` is used when all points are visible
/// there, else the frame with the most. None when no frame is solvable.
pub fn track_points(points: &PointTracks, frames: usize, reference: usize) -> Option<Track> {
    let visible = |f: usize| points.iter().filter(|p| p[f].is_some()).count();
    let fr = if visible(reference) == points.len() {
        reference
    } else {
        (0..frames).max_by_key(|&f| (visible(f), usize::MAX - f))?
    };
    let seen: Vec<Vector3<f64>> = points.iter().filter_map(|p| p[fr]).collect();
    let c = seen.iter().sum::<Vector3<f64>>() / seen.len().max(1) as f64;
    let mut local: Vec<Vector3<f64>> = points.iter().map(|p| p[fr].map_or(c, |v| v) - c).collect();
    let mut t = solve_frames(points, &local, frames)?;
    for _ in 0..2 {
        local = points
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let (s, n) = (0..frames)
                    .filter(|&f| t.valid[f])
                    .filter_map(|f| Some(t.to_local(f, &p[f]?)))
                    .fold((Vector3::zeros(), 0usize), |(s, n), v| (s + v, n + 1));
                if n > 0 {
                    s / n as f64
                } else {
                    local[j]
                }
            })
            .collect();
        t = solve_frames(points, &local, frames)?;
    }
    Some(t)
}

fn solve_frames(points: &PointTracks, local: &[Vector3<f64>], frames: usize) -> Option<Track> {
    let mut rot = vec![Matrix3::identity(); frames];
    let mut trans = vec![Vector3::zeros(); frames];
    let mut valid = vec![false; frames];
    for f in 0..frames {
        if let Some((r, tr)) = pose_at(points, local, f) {
            rot[f] = r;
            trans[f] = tr;
            valid[f] = true;
        }
    }
    fill_invalid(&mut rot, &mut trans, &valid)?;
    Some(Track {
        rot,
        trans,
        valid,
        local: local.to_vec(),
    })
}

/// Hold the nearest valid frame's pose where a frame is not solvable;
/// None when no frame is.
pub fn fill_invalid(
    rot: &mut [Matrix3<f64>],
    trans: &mut [Vector3<f64>],
    valid: &[bool],
) -> Option<()> {
    let good: Vec<usize> = (0..valid.len()).filter(|&f| valid[f]).collect();
    if good.is_empty() {
        return None;
    }
    let mut k = 0;
    for f in 0..valid.len() {
        while k + 1 < good.len() && good[k + 1] <= f {
            k += 1;
        }
        let near = if k + 1 < good.len() && good[k + 1] - f < f.abs_diff(good[k]) {
            good[k + 1]
        } else {
            good[k]
        };
        if !valid[f] {
            rot[f] = rot[near];
            trans[f] = trans[near];
        }
    }
    Some(())
}

/// The smallest rotation taking the direction of `a` onto that of `b`,
/// by atan2 (finite for any finite input: identity for a zero vector,
/// a half turn about a perpendicular for opposite directions). nalgebra's
/// `rotation_between` gave NaN rotations here on the synthetic humanoid
/// (seeds 6, 7 and 10 of `examples/humanoid_fit`: every frame of a hand
/// NaN, the fit ending with a NaN cost, 18 Dec 2026).
pub fn swing_between(a: &Vector3<f64>, b: &Vector3<f64>) -> Rotation3<f64> {
    let (Some(u), Some(v)) = (a.try_normalize(1e-300), b.try_normalize(1e-300)) else {
        return Rotation3::identity();
    };
    let axis = u.cross(&v);
    let (s, c) = (axis.norm(), u.dot(&v));
    if s > 1e-12 {
        return Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis / s), s.atan2(c));
    }
    if c > 0.0 {
        return Rotation3::identity();
    }
    let k = u.iamin();
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    let perp = nalgebra::Unit::new_normalize(u.cross(&e));
    Rotation3::from_axis_angle(&perp, std::f64::consts::PI)
}

/// Track of a joint centre and one more point: the parent's rotation times
/// the smallest rotation taking the reference direction (carried by the
/// parent) onto the measured one. Local frame: the centre at the origin.
pub fn track_two(
    centre: &[Vector3<f64>],
    point: &[Option<Vector3<f64>>],
    parent_rot: &[Matrix3<f64>],
    reference: usize,
) -> Option<Track> {
    let frames = centre.len();
    let fr = if point[reference].is_some() {
        reference
    } else {
        (0..frames).find(|&f| point[f].is_some())?
    };
    let d_ref = point[fr]? - centre[fr];
    // Direction in the parent's frame at the reference; the bone frame is
    // the parent's frame at the reference.
    let d_par = parent_rot[fr].transpose() * d_ref;
    let mut rot = vec![Matrix3::identity(); frames];
    let mut trans = centre.to_vec();
    let mut valid = vec![false; frames];
    for f in 0..frames {
        let Some(p) = point[f] else { continue };
        let carried = parent_rot[f] * d_par;
        let swing = swing_between(&carried, &(p - centre[f]));
        rot[f] = swing.matrix() * parent_rot[f] * parent_rot[fr].transpose();
        valid[f] = true;
    }
    fill_invalid(&mut rot, &mut trans, &valid)?;
    trans.copy_from_slice(centre);
    let local = vec![Vector3::zeros(), d_ref];
    Some(Track {
        rot,
        trans,
        valid,
        local,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swing_is_finite_and_takes_a_onto_b() {
        let cases = [
            (Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 2.0, 0.0)),
            (
                Vector3::new(1.0, 2.0, 3.0),
                Vector3::new(1.0, 2.0, 3.0) * 5.0,
            ),
            (Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, -2.0, -3.0)),
            (
                Vector3::new(0.3, -0.2, 0.9),
                Vector3::new(0.3, -0.2, 0.9) + Vector3::new(1e-13, 0.0, 0.0),
            ),
        ];
        for (a, b) in cases {
            let r = swing_between(&a, &b);
            assert!(r.matrix().iter().all(|v| v.is_finite()));
            assert!((r * a.normalize() - b.normalize()).norm() < 1e-9, "{a} {b}");
        }
        assert_eq!(
            swing_between(&Vector3::zeros(), &Vector3::x()),
            Rotation3::identity()
        );
    }
}
