//! Per-sample linearisation of the quadratic model (eqs. 23–24) in the
//! frame's local axes: the residual Rᵢᵀe_ij, its 3×24 frame Jacobian (θ,
//! δt, the 18 coefficients with Γ33 = 1/(Γ11Γ22) under the volume
//! constraint), the 3×3 rest-shape Jacobian σ[Γ Ω Λ] ∂s̃/∂ŝ and the σ
//! column; and the sparse per-row Gram sums that build a frame's JᵀJ.

use super::{Jf, Mf};
use crate::fit::data::State;
use crate::fit::linalg::skew;
use crate::fit::{basis, basis_jacobian as dbasis, COEFFICIENT_POSITIONS, GAMMA_33};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Per-sample quantities: local residual, frame Jacobian (3×24), shape
/// Per-sample quantities: local residual, frame Jacobian (3×24), shape
/// Jacobian (3×3) and σ column.
pub(super) struct Lin {
    pub r: Vector3<f64>,
    pub jf: Jf,
    pub js: Matrix3<f64>,
    pub ju: Vector3<f64>,
}

#[inline]
pub(super) fn linearise(
    st: &State,
    f: usize,
    d: &SMatrix<f64, 3, 9>,
    w: &Vector3<f64>,
    j: usize,
    volume: bool,
) -> Lin {
    let sig = st.sigma;
    let p = st.shape[j];
    let b = basis(&p);
    let u = d * SVector::<f64, 9>::from(b);
    let rt = st.rot[f].transpose();
    let r = u * sig + rt * (st.trans[f] - w);
    let mut jf = Jf::zeros();
    let sk = skew(&u) * (-sig);
    jf.fixed_view_mut::<3, 3>(0, 0).copy_from(&sk);
    jf[(0, 3)] = 1.0;
    jf[(1, 4)] = 1.0;
    jf[(2, 5)] = 1.0;
    for (k, &(row, col)) in COEFFICIENT_POSITIONS.iter().enumerate() {
        jf[(row, 6 + k)] = sig * b[col];
    }
    if volume {
        let c = &st.coef[f];
        let g33 = c[GAMMA_33];
        jf[(2, 6)] -= sig * b[2] * g33 / c[0];
        jf[(2, 6 + 3)] -= sig * b[2] * g33 / c[3];
        jf[(2, 6 + GAMMA_33)] = 0.0;
    }
    let js = (d * dbasis(&p)) * sig;
    Lin { r, jf, js, ju: u }
}

/// Non-zero columns of row r of a sample's 3×24 frame Jacobian (see
/// `linearise`): the two rotation columns of [u]× row r, translation 3+r,
/// the coefficients acting on coordinate r and, under the volume
/// constraint, Γ11 and Γ22 in row 2 (through Γ33 = 1/(Γ11Γ22)). At most 12
/// of 24, so JᵀJ is accumulated per row on these only.
#[derive(Clone, Copy)]
pub(super) struct RowPattern {
    n: usize,
    idx: [usize; 12],
}

pub(super) fn row_patterns(volume: bool) -> [RowPattern; 3] {
    let mut out = [RowPattern { n: 0, idx: [0; 12] }; 3];
    for (r, p) in out.iter_mut().enumerate() {
        let mut cols: Vec<usize> = (0..3).filter(|&c| c != r).collect();
        cols.push(3 + r);
        for (k, &(row, _)) in COEFFICIENT_POSITIONS.iter().enumerate() {
            if row == r && !(volume && k == GAMMA_33) {
                cols.push(6 + k);
            }
        }
        if volume && r == 2 {
            cols.push(6);
            cols.push(6 + 3);
        }
        cols.sort_unstable();
        cols.dedup();
        p.n = cols.len();
        p.idx[..cols.len()].copy_from_slice(&cols);
    }
    out
}

/// Per-row Gram sums Σ v vᵀ (packed lower triangles) of a frame's samples
/// over their row patterns; scattered into H once per frame.
pub(super) struct RowGram {
    g: [[f64; 78]; 3],
}

impl RowGram {
    pub fn new() -> Self {
        RowGram { g: [[0.0; 78]; 3] }
    }

    #[inline]
    pub fn add(&mut self, pat: &[RowPattern; 3], jf: &Jf) {
        for (r, p) in pat.iter().enumerate() {
            let mut v = [0.0f64; 12];
            for (a, &c) in p.idx[..p.n].iter().enumerate() {
                v[a] = jf[(r, c)];
            }
            let g = &mut self.g[r];
            let mut o = 0;
            for a in 0..p.n {
                let va = v[a];
                for (gb, vb) in g[o..o + a + 1].iter_mut().zip(&v[..a + 1]) {
                    *gb += va * vb;
                }
                o += a + 1;
            }
        }
    }

    /// Lower triangle of H += the sums (pattern indices are increasing).
    pub fn scatter(&self, pat: &[RowPattern; 3], h: &mut Mf) {
        for (r, p) in pat.iter().enumerate() {
            let mut o = 0;
            for a in 0..p.n {
                for b in 0..=a {
                    h[(p.idx[a], p.idx[b])] += self.g[r][o];
                    o += 1;
                }
            }
        }
    }
}
