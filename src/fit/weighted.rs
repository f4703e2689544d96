//! Weighted factorization (paper Sec. 2.3, eqs. 10–16).
//!
//! Alternation started from the rigid fit:
//! 1. residuals E_j (eq. 11) of each marker against the current rigid
//!    reconstruction, C_j = cov(E_j)⁻¹ (eq. 12), regularised as
//!    cov(E_j) + (1e-3·tr(cov(E_j))/3 + 1e-12)·I (normalised units);
//! 2. shape step (eq. 13): s_j = (Σ_i R_iᵀC_jR_i)⁻¹ Σ_i R_iᵀC_j(w_ij − t_i);
//! 3. motion step (eq. 14): the 12-vector m_i (eq. 15) by weighted least
//!    squares with S_j (eq. 16); the 3×3 block is projected to the nearest
//!    rotation and t_i re-solved for that rotation, so the motion stays rigid;
//! 4. repeat until ‖E‖_F changes by less than 1e-6 relative (at most 20
//!    iterations). Only visible samples of solvable frames take part.
//!
//! The weights live in capture (world) axes as in the paper.

use crate::fit::data::{Samples, State};
use crate::fit::linalg::nearest_rotation;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The alternation re-weights as it goes and need not settle quickly on
/// deforming data (‖E‖ keeps creeping up by ~1e-5 per iteration on the cube);
/// it stops at a relative change of 1e-6 or after 20 iterations.
const MAX_ITERATIONS: usize = 20;
const TOLERANCE: f64 = 1e-6;

pub fn fit_weighted(s: &Samples, rigid: &State) -> State {
    let mut st = rigid.clone();
    let np = s.markers;
    let mut last = f64::INFINITY;
    let mut weights = vec![Matrix3::identity(); np];
    for _it in 0..MAX_ITERATIONS {
        // 1. residuals and weights (eqs. 11–12)
        let mut mean = vec![Vector3::zeros(); np];
        let mut cnt = vec![0usize; np];
        let mut enorm = 0.0;
        for f in s.valid_frames() {
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                let e = st.rot[f] * st.shape[j] * st.sigma + st.trans[f] - s.w[k];
                mean[j] += e;
                cnt[j] += 1;
                enorm += e.norm_squared();
            }
        }
        let enorm = enorm.sqrt();
        if (last.is_finite() && (last - enorm).abs() <= TOLERANCE * last) || enorm < 1e-14 {
            break;
        }
        last = enorm;
        for j in 0..np {
            mean[j] /= cnt[j].max(1) as f64;
        }
        let mut cov = vec![Matrix3::zeros(); np];
        for f in s.valid_frames() {
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                let e = st.rot[f] * st.shape[j] * st.sigma + st.trans[f] - s.w[k] - mean[j];
                cov[j] += e * e.transpose();
            }
        }
        for j in 0..np {
            let c = cov[j] / cnt[j].max(1) as f64;
            let eps = 1e-3 * c.trace() / 3.0 + 1e-12;
            weights[j] = (c + Matrix3::identity() * eps)
                .try_inverse()
                .unwrap_or_else(Matrix3::identity);
        }
        // Common normalisation of the weights (the solution is invariant to it).
        let mt = weights.iter().map(|c| c.trace()).sum::<f64>() / (3 * np) as f64;
        weights.iter_mut().for_each(|c| *c /= mt);

        // 2. shape step (eq. 13)
        let mut lhs = vec![Matrix3::zeros(); np];
        let mut rhs = vec![Vector3::zeros(); np];
        for f in s.valid_frames() {
            let r = st.rot[f] * st.sigma;
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                let rc = r.transpose() * weights[j];
                lhs[j] += rc * r;
                rhs[j] += rc * (s.w[k] - st.trans[f]);
            }
        }
        for j in 0..np {
            if let Some(x) = lhs[j].lu().solve(&rhs[j]) {
                st.shape[j] = x;
            }
        }
        // 3. motion step (eqs. 14–16). With h_j = [s_j; 1] and m ordered as in
        // eq. 15, Σ_j S_jᵀC_jS_j has entries Σ_j C_j[a,b]·h_j[c]·h_j[d]; it is
        // assembled once for all markers and corrected per frame for the
        // markers missing there.
        let contrib = |j: usize, a: &mut SMatrix<f64, 12, 12>, sign: f64| {
            let sj = st.shape[j] * st.sigma;
            let h = [sj.x, sj.y, sj.z, 1.0];
            let c = &weights[j];
            for ra in 0..3 {
                for rb in 0..3 {
                    let cab = c[(ra, rb)] * sign;
                    for (hc, &vc) in h.iter().enumerate() {
                        for (hd, &vd) in h.iter().enumerate() {
                            a[(4 * ra + hc, 4 * rb + hd)] += cab * vc * vd;
                        }
                    }
                }
            }
        };
        let mut a_all = SMatrix::<f64, 12, 12>::zeros();
        let mut c_all = Matrix3::zeros();
        for j in 0..np {
            contrib(j, &mut a_all, 1.0);
            c_all += weights[j];
        }
        for f in s.valid_frames() {
            let mut a = a_all;
            let mut csum = c_all;
            let mut b = SVector::<f64, 12>::zeros();
            let mut next = 0usize;
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                for miss in next..j {
                    contrib(miss, &mut a, -1.0);
                    csum -= weights[miss];
                }
                next = j + 1;
                let sj = st.shape[j] * st.sigma;
                let cw = weights[j] * s.w[k];
                for ra in 0..3 {
                    b[4 * ra] += sj.x * cw[ra];
                    b[4 * ra + 1] += sj.y * cw[ra];
                    b[4 * ra + 2] += sj.z * cw[ra];
                    b[4 * ra + 3] += cw[ra];
                }
            }
            for miss in next..np {
                contrib(miss, &mut a, -1.0);
                csum -= weights[miss];
            }
            let Some(m) = a.lu().solve(&b) else { continue };
            let aff = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            let r = nearest_rotation(&aff);
            let mut tb = Vector3::zeros();
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                tb += weights[j] * (s.w[k] - r * st.shape[j] * st.sigma);
            }
            if let Some(t) = csum.lu().solve(&tb) {
                st.rot[f] = r;
                st.trans[f] = t;
            }
        }
    }
    st.normalise_rigid();
    st
}
