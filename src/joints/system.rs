//! The linear system shared by the universal-joint (SCoRE) and hinge-axis
//! (SARA) estimates between two segments (paper Sec. 2.2, ref. \[26\]).
//!
//! For every frame i valid in both motions,
//!
//! ```text
//! A_i x = b_i,   A_i = [R1_i  −R2_i] (3×6),   x = [d1; d2],   b_i = t2_i − t1_i
//! ```
//!
//! SCoRE solves it in the least-squares sense for the joint centre d1, d2
//! (local coordinates in each segment, the constraint behind eq. 8); SARA
//! takes the right singular vector of the stacked A for its smallest
//! singular value, which satisfies R1_i a1 ≈ R2_i a2 (a hinge axis fixed in
//! both, eq. 9). The normal equations are accumulated frame by frame, so the
//! cost is O(F) and no 3F×6 matrix is formed.

use crate::error::{Error, Result};
use crate::motion::RigidMotion;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

pub type Matrix6 = SMatrix<f64, 6, 6>;
pub type Vector6 = SVector<f64, 6>;

#[derive(Clone, Debug)]
pub struct PairSystem {
    /// Frames valid in both motions.
    pub frames: Vec<usize>,
    /// AᵀA / n and Aᵀb / n.
    pub ata: Matrix6,
    pub atb: Vector6,
    /// Eigenvalues of AᵀA / n in decreasing order (squared singular values
    /// of A / √n) and the matching unit eigenvectors (columns).
    pub eigenvalues: [f64; 6],
    pub eigenvectors: Matrix6,
    /// Mean relative rotation R1ᵀR2 projected onto SO(3).
    pub mean_relative: Matrix3<f64>,
    /// RMS angle (radians) of the relative rotation about its mean: how much
    /// the two segments rotate with respect to each other.
    pub rotation_spread: f64,
}

/// The nearest rotation (polar factor, det +1): one implementation, in
/// `crate::fit::linalg`, re-exported here for the joint code's callers.
pub use crate::fit::linalg::nearest_rotation;

/// Angle (radians) of a rotation matrix.
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// Frames valid in both motions.
pub fn common_frames(m1: &RigidMotion, m2: &RigidMotion) -> Result<Vec<usize>> {
    if m1.frames() != m2.frames() {
        return Err(Error::invalid(format!(
            "joint between motions of different lengths ({} and {} frames)",
            m1.frames(),
            m2.frames()
        )));
    }
    Ok((0..m1.frames())
        .filter(|&i| m1.valid[i] && m2.valid[i])
        .collect())
}

impl PairSystem {
    /// Accumulate the system over the frames valid in both. Errors when fewer
    /// than 2 such frames exist.
    pub fn new(m1: &RigidMotion, m2: &RigidMotion) -> Result<PairSystem> {
        let frames = common_frames(m1, m2)?;
        if frames.len() < 2 {
            return Err(Error::Unsolvable(format!(
                "only {} frame(s) valid in both segments; a joint needs at least 2",
                frames.len()
            )));
        }
        let mut ata = Matrix6::zeros();
        let mut atb = Vector6::zeros();
        let mut rel_sum = Matrix3::zeros();
        for &i in &frames {
            let (r1, r2) = (m1.rotations[i], m2.rotations[i]);
            let b = m2.translations[i] - m1.translations[i];
            let q = r1.transpose() * r2;
            rel_sum += q;
            // AᵢᵀAᵢ = [[I, −R1ᵀR2], [−R2ᵀR1, I]]
            for a in 0..3 {
                ata[(a, a)] += 1.0;
                ata[(a + 3, a + 3)] += 1.0;
                for c in 0..3 {
                    ata[(a, c + 3)] -= q[(a, c)];
                    ata[(c + 3, a)] -= q[(a, c)];
                }
            }
            let top = r1.transpose() * b;
            let bottom = -(r2.transpose() * b);
            for a in 0..3 {
                atb[a] += top[a];
                atb[a + 3] += bottom[a];
            }
        }
        let n = frames.len() as f64;
        ata /= n;
        atb /= n;
        let eig = ata.symmetric_eigen();
        let mut order: Vec<usize> = (0..6).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let mut eigenvalues = [0.0; 6];
        let mut eigenvectors = Matrix6::zeros();
        for (k, &o) in order.iter().enumerate() {
            eigenvalues[k] = eig.eigenvalues[o].max(0.0);
            eigenvectors.set_column(k, &eig.eigenvectors.column(o));
        }
        let mean_relative = nearest_rotation(&(rel_sum / n));
        let spread = (frames
            .iter()
            .map(|&i| {
                let q = m1.rotations[i].transpose() * m2.rotations[i];
                rotation_angle(&(mean_relative.transpose() * q)).powi(2)
            })
            .sum::<f64>()
            / n)
            .sqrt();
        Ok(PairSystem {
            frames,
            ata,
            atb,
            eigenvalues,
            eigenvectors,
            mean_relative,
            rotation_spread: spread,
        })
    }

    /// σ_k / σ_max of the stacked A (k = 0..6, decreasing).
    pub fn relative_singular(&self, k: usize) -> f64 {
        if self.eigenvalues[0] <= 0.0 {
            return 0.0;
        }
        (self.eigenvalues[k] / self.eigenvalues[0]).sqrt()
    }

    /// Least-squares solution keeping only the `keep` strongest directions
    /// (truncated pseudo-inverse): the minimum-norm solution along the
    /// dropped ones. Returns (d1, d2).
    pub fn solve_truncated(&self, keep: usize) -> (Vector3<f64>, Vector3<f64>) {
        let mut x = Vector6::zeros();
        for k in 0..keep.min(6) {
            let lam = self.eigenvalues[k];
            if lam <= 0.0 {
                continue;
            }
            let v = self.eigenvectors.column(k);
            x += v * (v.dot(&self.atb) / lam);
        }
        (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        )
    }

    /// The SARA axis: the smallest eigenvector split into the two local
    /// axes, each normalised (unsigned).
    pub fn weakest_axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let v = self.eigenvectors.column(5);
        let a1 = Vector3::new(v[0], v[1], v[2]);
        let a2 = Vector3::new(v[3], v[4], v[5]);
        (normalise_or_x(a1), normalise_or_x(a2))
    }
}

fn normalise_or_x(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 1e-12 {
        v / n
    } else {
        Vector3::x()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn eigen_of_pure_translation_has_three_zero_directions() {
        let n = 20;
        let m1 = RigidMotion {
            rotations: vec![Matrix3::identity(); n],
            translations: (0..n).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect(),
            valid: vec![true; n],
        };
        let r = *Rotation3::from_euler_angles(0.3, 0.2, 0.1).matrix();
        let m2 = RigidMotion {
            rotations: vec![r; n],
            translations: m1.translations.clone(),
            valid: vec![true; n],
        };
        let s = PairSystem::new(&m1, &m2).unwrap();
        assert!(s.relative_singular(3) < 1e-6);
        assert!(s.relative_singular(2) > 0.9);
        assert!(s.rotation_spread < 1e-9);
    }
}
