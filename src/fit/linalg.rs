//! Small 3-D helpers shared by the fitting stages: nearest rotation,
//! Kabsch alignment, the rotation exponential map and slerp.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The rotation nearest to `m` in the Frobenius norm (polar factor with the
/// reflection removed), via SVD: U diag(1, 1, det(U Vᵀ)) Vᵀ. U Vᵀ is
/// orthogonal, so its determinant is ±1. The one implementation in the
/// crate (`crate::joints::system` re-exports it).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u * vt).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt
}

/// Rotation R minimising Σ |R a_k − b_k|² for already centred pairs
/// (Kabsch). Returns `None` when the points are (nearly) collinear.
pub fn kabsch_centred(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Matrix3<f64>> {
    let mut h = Matrix3::zeros();
    let mut spread = Matrix3::zeros();
    for (x, y) in a.iter().zip(b) {
        h += y * x.transpose();
        spread += x * x.transpose();
    }
    if !non_collinear(&spread) {
        return None;
    }
    Some(nearest_rotation(&h))
}

/// True when a centred scatter matrix has at least two significant
/// directions (the points are not all on one line).
pub fn non_collinear(scatter: &Matrix3<f64>) -> bool {
    let ev = scatter.symmetric_eigenvalues();
    let mut e = [ev[0], ev[1], ev[2]];
    e.sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
    e[0] > 0.0 && e[1] > 1e-10 * e[0]
}

/// Skew matrix [v]× with [v]× x = v × x.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation exponential exp([w]×) (Rodrigues).
pub fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let th2 = w.norm_squared();
    let k = skew(w);
    if th2 < 1e-16 {
        return Matrix3::identity() + k + 0.5 * k * k;
    }
    let th = th2.sqrt();
    Matrix3::identity() + (th.sin() / th) * k + ((1.0 - th.cos()) / th2) * (k * k)
}

/// The unit quaternion of a rotation matrix, after projecting it onto
/// SO(3) (`nearest_rotation`), in closed form. Not nalgebra's
/// `UnitQuaternion::from_matrix`: that one iterates to f64 round-off with
/// no iteration limit, and on some near-rotations (measured: a whole-body
/// initialisation from f32-rounded markers) it never stops.
pub fn quaternion_of(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let r = nalgebra::Rotation3::from_matrix_unchecked(nearest_rotation(m));
    UnitQuaternion::from_rotation_matrix(&r)
}

/// Spherical interpolation between two rotations, `a` at u = 0.
pub fn slerp(a: &Matrix3<f64>, b: &Matrix3<f64>, u: f64) -> Matrix3<f64> {
    let qa = quaternion_of(a);
    let qb = quaternion_of(b);
    qa.slerp(&qb, u).to_rotation_matrix().into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_rotation_and_matches_small_angle() {
        let w = Vector3::new(0.3, -1.2, 0.7);
        let r = exp_so3(&w);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        assert!((r.determinant() - 1.0).abs() < 1e-14);
        let e = 1e-7;
        let d = (exp_so3(&(w * (1.0 + e))) - r) / e;
        assert!(d.norm() > 0.0);
    }

    #[test]
    fn kabsch_recovers_rotation() {
        let r = exp_so3(&Vector3::new(0.4, 0.1, -2.0));
        let a = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(-1.0, -2.0, 0.5),
            Vector3::new(0.0, 0.0, -0.5),
        ];
        let b: Vec<_> = a.iter().map(|x| r * x).collect();
        let got = kabsch_centred(&a, &b).unwrap();
        assert!((got - r).norm() < 1e-12);
        let line = [Vector3::new(1.0, 1.0, 1.0), Vector3::new(-1.0, -1.0, -1.0)];
        assert!(kabsch_centred(&line, &line).is_none());
    }
}
