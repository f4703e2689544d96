//! A small incremental 3D convex hull for the marker meshes (a few to a few
//! dozen points). Points within `eps` of a face plane count as inside, so
//! coplanar and duplicate points never create slivers; returns no faces when
//! the points are (nearly) coplanar.

use nalgebra::Vector3;

// Long on purpose: the incremental hull (initial tetrahedron, then per
// point the visible faces and their horizon) in one loop over shared state.
/// Outward-oriented (counter-clockwise seen from outside) triangles over the
/// given points, or an empty list when there are fewer than 4 points or they
/// are coplanar within `1e-6` of their extent.
pub fn convex_hull(points: &[Vector3<f64>]) -> Vec<[u32; 3]> {
    let n = points.len();
    if n < 4 {
        return Vec::new();
    }
    let extent = points
        .iter()
        .flat_map(|p| points.iter().map(move |q| (p - q).norm()))
        .fold(0.0, f64::max);
    if extent <= 0.0 || !extent.is_finite() {
        return Vec::new();
    }
    let eps = 1e-6 * extent;
    // Initial tetrahedron: two far points, the farthest from their line,
    // the farthest from their plane.
    let (mut i0, mut i1) = (0, 0);
    let mut best = -1.0;
    for a in 0..n {
        for b in a + 1..n {
            let d = (points[a] - points[b]).norm();
            if d > best {
                best = d;
                i0 = a;
                i1 = b;
            }
        }
    }
    let line = (points[i1] - points[i0]).normalize();
    let i2 = (0..n)
        .max_by(|&a, &b| {
            let da = (points[a] - points[i0]).cross(&line).norm();
            let db = (points[b] - points[i0]).cross(&line).norm();
            da.total_cmp(&db)
        })
        .unwrap();
    if (points[i2] - points[i0]).cross(&line).norm() <= eps {
        return Vec::new();
    }
    let normal = (points[i1] - points[i0])
        .cross(&(points[i2] - points[i0]))
        .normalize();
    let i3 = (0..n)
        .max_by(|&a, &b| {
            let da = (points[a] - points[i0]).dot(&normal).abs();
            let db = (points[b] - points[i0]).dot(&normal).abs();
            da.total_cmp(&db)
        })
        .unwrap();
    if (points[i3] - points[i0]).dot(&normal).abs() <= eps {
        return Vec::new();
    }

    let plane = |f: &[usize; 3]| -> (Vector3<f64>, f64) {
        let nrm = (points[f[1]] - points[f[0]])
            .cross(&(points[f[2]] - points[f[0]]))
            .normalize();
        (nrm, nrm.dot(&points[f[0]]))
    };
    let centroid = (points[i0] + points[i1] + points[i2] + points[i3]) / 4.0;
    let mut faces: Vec<[usize; 3]> = Vec::new();
    for f in [[i0, i1, i2], [i0, i1, i3], [i0, i2, i3], [i1, i2, i3]] {
        let (nrm, d) = plane(&f);
        if nrm.dot(&centroid) - d > 0.0 {
            faces.push([f[0], f[2], f[1]]);
        } else {
            faces.push(f);
        }
    }
    for (p, point) in points.iter().enumerate() {
        if [i0, i1, i2, i3].contains(&p) {
            continue;
        }
        let visible: Vec<bool> = faces
            .iter()
            .map(|f| {
                let (nrm, d) = plane(f);
                nrm.dot(point) - d > eps
            })
            .collect();
        if !visible.iter().any(|&v| v) {
            continue;
        }
        // Horizon: directed edges of visible faces whose twin is not visible.
        let mut horizon = Vec::new();
        for (fi, f) in faces.iter().enumerate() {
            if !visible[fi] {
                continue;
            }
            for e in 0..3 {
                let (a, b) = (f[e], f[(e + 1) % 3]);
                let twin_visible = faces
                    .iter()
                    .enumerate()
                    .any(|(gi, g)| visible[gi] && (0..3).any(|k| g[k] == b && g[(k + 1) % 3] == a));
                if !twin_visible {
                    horizon.push((a, b));
                }
            }
        }
        let mut kept: Vec<[usize; 3]> = faces
            .iter()
            .zip(&visible)
            .filter(|(_, &v)| !v)
            .map(|(f, _)| *f)
            .collect();
        for (a, b) in horizon {
            kept.push([a, b, p]);
        }
        faces = kept;
    }
    faces
        .into_iter()
        .map(|f| [f[0] as u32, f[1] as u32, f[2] as u32])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_hull_is_closed_and_outward() {
        let mut pts = Vec::new();
        for k in 0..8 {
            pts.push(Vector3::new(
                (k & 1) as f64,
                ((k >> 1) & 1) as f64,
                ((k >> 2) & 1) as f64,
            ));
        }
        pts.push(Vector3::new(0.5, 0.5, 0.5)); // interior
        pts.push(Vector3::new(0.5, 0.5, 1.0)); // on a face
        let f = convex_hull(&pts);
        assert_eq!(f.len(), 12);
        let c = Vector3::new(0.5, 0.5, 0.5);
        for t in &f {
            let (a, b, d) = (pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]);
            let n = (b - a).cross(&(d - a));
            assert!(n.dot(&(a - c)) > 0.0, "face {t:?} points inward");
            assert!(!t.contains(&8) && !t.contains(&9));
        }
        // Closed: every directed edge has its twin.
        for t in &f {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                assert!(f
                    .iter()
                    .any(|g| (0..3).any(|k| g[k] == b && g[(k + 1) % 3] == a)));
            }
        }
    }

    #[test]
    fn coplanar_and_small_sets_have_no_faces() {
        let flat: Vec<Vector3<f64>> = (0..6)
            .map(|k| Vector3::new(k as f64, (k * k) as f64, 0.0))
            .collect();
        assert!(convex_hull(&flat).is_empty());
        assert!(convex_hull(&flat[..3]).is_empty());
    }
}
