//! Tait–Bryan Euler angles in BVH's sense: for a channel order `a b c`
//! (e.g. `Zrotation Xrotation Yrotation`) the rotation is
//!
//! ```text
//! R = R_a(α) · R_b(β) · R_c(γ)
//! ```
//!
//! with column vectors and right-handed rotations (angle positive
//! counter-clockwise looking down the axis), i.e. the axes are applied to a
//! vector last-listed first, each about the frame already turned by the ones
//! before it (intrinsic). This is how Biovision files, MotionBuilder and
//! Blender's importer read the channels (Blender's Euler order string is the
//! reverse, `ZXY` channels being Blender's `YXZ`).
//!
//! Decomposition. With (i, j, k) = (a, b, c) as axis indices and s = +1 for
//! a cyclic order (XYZ, YZX, ZXY), −1 otherwise:
//! `β = atan2(s·R[i][k], √(R[i][i]² + R[i][j]²))`,
//! `α = atan2(−s·R[j][k], R[k][k])`, `γ = atan2(−s·R[i][j], R[i][i])`.
//! At gimbal lock (cos β below 1e-15) only α ± γ is defined: α is read
//! from `R · R_b(−β)` (γ = 0). γ is then always read from what is left,
//! `(R_a(α)·R_b(β))ᵀ·R = R_c(γ)`, so recomposing gives R to rounding even
//! next to the lock, where α and γ are individually ill-conditioned
//! (`tests` in this module: 1e-14 in every order at |β| = 90° − ε, ε from
//! 0 to 1e-4; the closed form for γ alone lost 1e-8 at ε = 1e-9).

use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};

/// The order of the three rotation channels of a BVH joint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EulerOrder {
    Xyz,
    Xzy,
    Yxz,
    Yzx,
    /// Biovision's own order (`Zrotation Xrotation Yrotation`), the default.
    #[default]
    Zxy,
    Zyx,
}

impl EulerOrder {
    /// "XYZ", ... (`FromStr` takes exactly these: `crate::names`).
    pub fn as_str(self) -> &'static str {
        match self {
            EulerOrder::Xyz => "XYZ",
            EulerOrder::Xzy => "XZY",
            EulerOrder::Yxz => "YXZ",
            EulerOrder::Yzx => "YZX",
            EulerOrder::Zxy => "ZXY",
            EulerOrder::Zyx => "ZYX",
        }
    }
    /// Axis indices (0 = X) in channel order.
    pub fn axes(self) -> [usize; 3] {
        match self {
            EulerOrder::Xyz => [0, 1, 2],
            EulerOrder::Xzy => [0, 2, 1],
            EulerOrder::Yxz => [1, 0, 2],
            EulerOrder::Yzx => [1, 2, 0],
            EulerOrder::Zxy => [2, 0, 1],
            EulerOrder::Zyx => [2, 1, 0],
        }
    }
    /// The order with these axes, if they are a permutation of X, Y, Z.
    pub fn from_axes(axes: [usize; 3]) -> Option<EulerOrder> {
        Self::ALL_ORDERS.iter().copied().find(|o| o.axes() == axes)
    }
    const ALL_ORDERS: [EulerOrder; 6] = [
        EulerOrder::Xyz,
        EulerOrder::Xzy,
        EulerOrder::Yxz,
        EulerOrder::Yzx,
        EulerOrder::Zxy,
        EulerOrder::Zyx,
    ];
}

crate::names::named!(
    EulerOrder,
    "Euler order",
    [
        EulerOrder::Xyz,
        EulerOrder::Xzy,
        EulerOrder::Yxz,
        EulerOrder::Yzx,
        EulerOrder::Zxy,
        EulerOrder::Zyx
    ]
);

/// Rotation by `angle` (radians) about axis `axis` (0 = X).
pub fn axis_rotation(axis: usize, angle: f64) -> UnitQuaternion<f64> {
    let mut v = Vector3::zeros();
    v[axis] = 1.0;
    UnitQuaternion::from_axis_angle(&Unit::new_unchecked(v), angle)
}

/// `R_a(α) · R_b(β) · R_c(γ)` for angles (radians) in channel order.
pub fn from_euler(angles: [f64; 3], order: EulerOrder) -> UnitQuaternion<f64> {
    let [a, b, c] = order.axes();
    axis_rotation(a, angles[0]) * axis_rotation(b, angles[1]) * axis_rotation(c, angles[2])
}

/// Angle of a rotation matrix known to be about axis `a` alone.
fn angle_about(a: usize, m: &Matrix3<f64>) -> f64 {
    let (p, q) = ((a + 1) % 3, (a + 2) % 3);
    m[(q, p)].atan2(m[(p, p)])
}

fn matrix(axis: usize, angle: f64) -> Matrix3<f64> {
    *axis_rotation(axis, angle).to_rotation_matrix().matrix()
}

/// Angles (radians, in channel order) of `q` (module docs).
pub fn to_euler(q: &UnitQuaternion<f64>, order: EulerOrder) -> [f64; 3] {
    let r: Matrix3<f64> = *q.to_rotation_matrix().matrix();
    let [i, j, k] = order.axes();
    let s = if j == (i + 1) % 3 { 1.0 } else { -1.0 };
    let cos_b = r[(i, i)].hypot(r[(i, j)]);
    let beta = (s * r[(i, k)]).atan2(cos_b);
    let alpha = if cos_b > 1e-15 {
        (-s * r[(j, k)]).atan2(r[(k, k)])
    } else {
        angle_about(i, &(r * matrix(j, -beta)))
    };
    // γ from what α and β leave: exact recomposition even where α alone
    // is ill-conditioned (next to the lock).
    let rest = (matrix(i, alpha) * matrix(j, beta)).transpose() * r;
    [alpha, beta, angle_about(k, &rest)]
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORDERS: [EulerOrder; 6] = EulerOrder::ALL_ORDERS;

    fn close(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        (a.to_rotation_matrix().matrix() - b.to_rotation_matrix().matrix()).norm()
    }

    #[test]
    fn angles_recompose_the_rotation_in_every_order() {
        for order in ORDERS {
            for n in 0..200 {
                let t = n as f64;
                let q = UnitQuaternion::from_scaled_axis(Vector3::new(
                    (1.3 * t).sin() * 2.5,
                    (0.7 * t + 1.0).cos() * 2.0,
                    (0.31 * t).sin() * 3.0,
                ));
                let e = to_euler(&q, order);
                assert!(close(&from_euler(e, order), &q) < 1e-14, "{order:?} {n}");
            }
            // Known angles come back as they were (inside the principal range).
            let e = [0.4, -0.9, 2.1];
            let got = to_euler(&from_euler(e, order), order);
            for (a, b) in got.iter().zip(&e) {
                assert!((a - b).abs() < 1e-13, "{order:?}: {got:?} vs {e:?}");
            }
        }
    }

    #[test]
    fn channel_order_is_the_product_order() {
        // ZXY: R = Rz(α)·Rx(β)·Ry(γ); with only γ = 90° the x axis goes to −z.
        let q = from_euler([0.0, 0.0, std::f64::consts::FRAC_PI_2], EulerOrder::Zxy);
        assert!((q * Vector3::x() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-15);
        let q = from_euler([0.3, 0.5, 0.0], EulerOrder::Zxy);
        let want = axis_rotation(2, 0.3) * axis_rotation(0, 0.5);
        assert!(close(&q, &want) < 1e-15);
    }

    #[test]
    fn gimbal_lock_and_its_neighbourhood_recompose() {
        use std::f64::consts::FRAC_PI_2;
        for order in ORDERS {
            for mid in [FRAC_PI_2, -FRAC_PI_2] {
                for eps in [0.0f64, 1e-13, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-4] {
                    let e = [0.7, mid - eps.copysign(mid), -1.2];
                    let q = from_euler(e, order);
                    let got = to_euler(&q, order);
                    assert!(got.iter().all(|v| v.is_finite()), "{order:?} {eps}");
                    assert!(
                        close(&from_euler(got, order), &q) < 1e-14,
                        "{order:?} β = {} (ε {eps}): {got:?}",
                        e[1]
                    );
                }
            }
        }
    }

    #[test]
    fn orders_have_one_spelling() {
        for o in ORDERS {
            assert_eq!(o.as_str().parse::<EulerOrder>().unwrap(), o);
            assert_eq!(EulerOrder::from_axes(o.axes()), Some(o));
        }
        assert!("zxy".parse::<EulerOrder>().is_err());
        assert_eq!(EulerOrder::from_axes([0, 0, 1]), None);
    }
}
