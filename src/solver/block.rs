//! One frame's damped, factored N×N system: the block that Schur
//! elimination (`schur`) removes and back-substitutes, with its active set
//! (parameters held fixed for the step: gauge-fixed slots, dependent
//! parameters, coefficients resting on a bound with the gradient pointing
//! out of the box) and its Marquardt damping λ·max(diag(JᵀJ), floor).
//!
//! The dense kernels are written here, not taken from nalgebra, because an
//! LM step factors one block per frame and pass: nalgebra's
//! `Cholesky::new` takes and returns the matrix by value (two 4.6 kB copies
//! per 24×24 block, measured at ~15 % of a step on 3–5 marker segments) and
//! `solve_lower_triangular_mut` on a dynamic view was 21 % of a step on
//! small segments; the column-oriented loops below on contiguous slices are
//! what removed both.

use nalgebra::{SMatrix, SVector};

/// In-place lower Cholesky factor of a symmetric positive definite block
/// (upper triangle zeroed); false if it is not positive definite.
pub fn cholesky_in_place<const N: usize>(a: &mut SMatrix<f64, N, N>) -> bool {
    // Left-looking, column-oriented: column j of L from the lower part of
    // column j of A minus Σ_{k<j} L[j,k]·L[j.., k], on contiguous slices.
    let m = a.as_mut_slice();
    let mut col = [0.0f64; N];
    for j in 0..N {
        col[j..].copy_from_slice(&m[j * N + j..(j + 1) * N]);
        for k in 0..j {
            let lk = &m[k * N..(k + 1) * N];
            let ljk = lk[j];
            if ljk != 0.0 {
                for (c, l) in col[j..].iter_mut().zip(&lk[j..]) {
                    *c -= ljk * l;
                }
            }
        }
        let d = col[j];
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        let inv = 1.0 / d;
        let out = &mut m[j * N..(j + 1) * N];
        out[..j].fill(0.0);
        out[j] = d;
        for (o, c) in out[j + 1..].iter_mut().zip(&col[j + 1..]) {
            *o = c * inv;
        }
    }
    true
}

/// Y ← L⁻¹Y in place for the `cols` columns of an N-row block of a
/// column-major buffer (`ld` its leading dimension, the block starting at
/// row `off`): column-oriented forward substitution on contiguous slices.
pub fn forward_solve_block<const N: usize>(
    l: &SMatrix<f64, N, N>,
    y: &mut [f64],
    ld: usize,
    off: usize,
    cols: usize,
) {
    let ls = l.as_slice();
    let mut inv = [0.0f64; N];
    for (k, v) in inv.iter_mut().enumerate() {
        *v = 1.0 / ls[k * N + k];
    }
    for c in 0..cols {
        let col = &mut y[c * ld + off..c * ld + off + N];
        for k in 0..N {
            let v = col[k] * inv[k];
            col[k] = v;
            if v != 0.0 {
                let lk = &ls[k * N + k + 1..(k + 1) * N];
                for (ci, li) in col[k + 1..].iter_mut().zip(lk) {
                    *ci -= li * v;
                }
            }
        }
    }
}

/// A frame block: JᵀJ (then its damped Cholesky factor in place), the
/// gradient Jᵀr, the active set and the damping added to the diagonal.
#[derive(Clone)]
pub struct BlockSystem<const N: usize> {
    /// JᵀJ while it is being built; its damped Cholesky factor L after
    /// `damp_and_factor`.
    pub chol: SMatrix<f64, N, N>,
    pub g: SVector<f64, N>,
    pub active: [bool; N],
    /// λ·max(diag, floor) added to the block's diagonal.
    pub damp: SVector<f64, N>,
}

impl<const N: usize> BlockSystem<N> {
    pub fn empty() -> Self {
        BlockSystem {
            chol: SMatrix::zeros(),
            g: SVector::zeros(),
            active: [false; N],
            damp: SVector::zeros(),
        }
    }

    /// Damp the active parameters (λ·max(H_aa, floor)), remove the inactive
    /// ones (row, column and gradient zeroed, unit diagonal; `inactive(a)` is
    /// called for each so the caller can zero its coupling row) and factor.
    /// Returns the max |g_a| over the active parameters, or None if the
    /// damped block is not positive definite.
    pub fn damp_and_factor(
        &mut self,
        lambda: f64,
        floor: f64,
        mut inactive: impl FnMut(usize),
    ) -> Option<f64> {
        let h = &mut self.chol;
        let mut gmax: f64 = 0.0;
        self.damp.fill(0.0);
        for a in 0..N {
            if self.active[a] {
                gmax = gmax.max(self.g[a].abs());
                self.damp[a] = lambda * h[(a, a)].max(floor);
                h[(a, a)] += self.damp[a];
            } else {
                for b in 0..N {
                    h[(a, b)] = 0.0;
                    h[(b, a)] = 0.0;
                }
                h[(a, a)] = 1.0;
                self.g[a] = 0.0;
                inactive(a);
            }
        }
        cholesky_in_place(h).then_some(gmax)
    }

    /// L⁻¹g (the block's share of the reduced right-hand side).
    pub fn forward_gradient(&self) -> Option<SVector<f64, N>> {
        self.chol.solve_lower_triangular(&self.g)
    }

    /// The frame step δ = −H⁻¹(g + W δs) given `wd` = W δs, zero on the
    /// inactive parameters.
    pub fn back_substitute(&self, mut wd: SVector<f64, N>) -> SVector<f64, N> {
        for a in 0..N {
            if !self.active[a] {
                wd[a] = 0.0;
            }
        }
        let rhs = -(self.g + wd);
        let z = self
            .chol
            .solve_lower_triangular(&rhs)
            .unwrap_or(SVector::zeros());
        let mut dx = self
            .chol
            .tr_solve_lower_triangular(&z)
            .unwrap_or(SVector::zeros());
        for a in 0..N {
            if !self.active[a] {
                dx[a] = 0.0;
            }
        }
        dx
    }

    /// (gᵀδ, δᵀDδ) of a frame step, for the model decrease.
    pub fn decrease_terms(&self, dx: &SVector<f64, N>) -> (f64, f64) {
        (self.g.dot(dx), dx.component_mul(&self.damp).dot(dx))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Vector4};

    fn spd(seed: u64) -> Matrix4<f64> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a = Matrix4::from_fn(|_, _| next());
        a * a.transpose() + Matrix4::identity() * 0.1
    }

    #[test]
    fn cholesky_matches_nalgebra_and_refuses_indefinite() {
        let a = spd(3);
        let mut l = a;
        assert!(cholesky_in_place(&mut l));
        let want = a.cholesky().unwrap().l();
        assert!((l - want).amax() < 1e-13);
        let mut bad = a;
        bad[(2, 2)] = -1.0;
        assert!(!cholesky_in_place(&mut bad));
    }

    #[test]
    fn forward_solve_of_a_block_inside_a_buffer() {
        let a = spd(5);
        let mut l = a;
        assert!(cholesky_in_place(&mut l));
        // A 7×2 column-major buffer with the block at rows 2..6.
        let mut y = vec![0.0; 14];
        let b = [1.0, -2.0, 0.5, 3.0];
        for c in 0..2 {
            for k in 0..4 {
                y[c * 7 + 2 + k] = b[k] * (c + 1) as f64;
            }
        }
        forward_solve_block(&l, &mut y, 7, 2, 2);
        let want = l.solve_lower_triangular(&Vector4::from(b)).unwrap();
        for c in 0..2 {
            for k in 0..4 {
                assert!((y[c * 7 + 2 + k] - want[k] * (c + 1) as f64).abs() < 1e-13);
            }
            assert_eq!(y[c * 7], 0.0);
        }
    }

    #[test]
    fn inactive_parameters_are_held_and_damping_is_marquardt() {
        let h = spd(7);
        let g = Vector4::new(1.0, -1.0, 2.0, 0.5);
        let mut b = BlockSystem::<4> {
            chol: h,
            g,
            active: [true, false, true, true],
            damp: Vector4::zeros(),
        };
        let mut seen = Vec::new();
        let gmax = b.damp_and_factor(0.1, 1e-9, |a| seen.push(a)).unwrap();
        assert_eq!(seen, vec![1]);
        assert_eq!(gmax, 2.0);
        assert!((b.damp[0] - 0.1 * h[(0, 0)]).abs() < 1e-15 && b.damp[1] == 0.0);
        let dx = b.back_substitute(Vector4::zeros());
        assert_eq!(dx[1], 0.0);
        // The free part solves (H_ff + D_f) δ_f = −g_f.
        let idx = [0usize, 2, 3];
        let hf = nalgebra::Matrix3::from_fn(|r, c| {
            h[(idx[r], idx[c])] + if r == c { b.damp[idx[r]] } else { 0.0 }
        });
        let want = hf
            .lu()
            .solve(&nalgebra::Vector3::new(-g[0], -g[2], -g[3]))
            .unwrap();
        for (q, &a) in idx.iter().enumerate() {
            assert!((dx[a] - want[q]).abs() < 1e-12);
        }
        let (gd, dd) = b.decrease_terms(&dx);
        assert!((gd - (g[0] * dx[0] + g[2] * dx[2] + g[3] * dx[3])).abs() < 1e-12);
        assert!(dd > 0.0);
    }
}
