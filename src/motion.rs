//! Per-frame rigid motion of one segment: `x_world = R_i x_local + t_i`.
//! The rigid component every segment fit produces, and what joints and rigs
//! consume.

use nalgebra::{Matrix3, Vector3};

#[derive(Clone, Debug)]
pub struct RigidMotion {
    pub rotations: Vec<Matrix3<f64>>,
    pub translations: Vec<Vector3<f64>>,
    /// False where the frame could not be solved (fewer than 3 visible,
    /// non-collinear markers); R and t there are interpolated or identity and
    /// must not be used as measurements.
    pub valid: Vec<bool>,
}

impl RigidMotion {
    pub fn frames(&self) -> usize {
        self.rotations.len()
    }
    /// Apply frame `i`'s motion to a local point.
    #[inline]
    pub fn apply(&self, i: usize, x: &Vector3<f64>) -> Vector3<f64> {
        self.rotations[i] * x + self.translations[i]
    }
}
