//! The structured path for complete frames of larger segments (eqs. 17–19
//! expanded in monomials). A complete frame's Jacobian is affine in
//! φ = [1, s̃]: J_ij = Σ_m φ_m(ŝ_j) A_m, so its block is
//! H_i = Aᵀ(Q⊗I₃)A with Q = Σ_j φ_jφ_jᵀ (one 30×30 product instead of a
//! sum over P markers), and its coupling to the rest shape factors as
//! W_i = N_i X through the NC = 61 columns of the monomials of degree ≤ 3
//! (X: NC × (3P+1), shared by all frames; `schur::SharedBasisCoupling`
//! eliminates it in that basis). Independent of P, so cheaper than the
//! general path beyond 20 markers (`structured_path_slower`).

use super::problem::{GroupSum, Pass, SegmentProblem};
use super::{FrameSys, NF};
use crate::fit::data::State;
use crate::fit::linalg::skew;
use crate::fit::{basis, basis_jacobian as dbasis, COEFFICIENT_POSITIONS, GAMMA_33};
use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};

/// Exponents of φ = [1, s̃] = [1 x y z x² y² z² xy yz zx]; ψ = φ[..4].
const PHI_EXP: [[u8; 3]; 10] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [0, 0, 1],
    [2, 0, 0],
    [0, 2, 0],
    [0, 0, 2],
    [1, 1, 0],
    [0, 1, 1],
    [1, 0, 1],
];
/// The 20 monomials of degree ≤ 3 in (x, y, z).
pub(super) const NMONO: usize = 20;
/// Columns of the per-frame factor N: 3 per monomial, plus σ.
pub(super) const NC: usize = 3 * NMONO + 1;

pub(super) fn monomials() -> [[u8; 3]; NMONO] {
    let mut out = [[0u8; 3]; NMONO];
    let mut n = 0;
    for d in 0..=3u8 {
        for a in (0..=d).rev() {
            for b in (0..=d - a).rev() {
                out[n] = [a, b, d - a - b];
                n += 1;
            }
        }
    }
    out
}

/// MONO[m][n] = index of the monomial φ_m·ψ_n.
pub(super) fn mono_table() -> [[usize; 4]; 10] {
    let mono = monomials();
    let mut t = [[0usize; 4]; 10];
    for m in 0..10 {
        for n in 0..4 {
            let e = [
                PHI_EXP[m][0] + PHI_EXP[n][0],
                PHI_EXP[m][1] + PHI_EXP[n][1],
                PHI_EXP[m][2] + PHI_EXP[n][2],
            ];
            t[m][n] = mono.iter().position(|x| *x == e).unwrap();
        }
    }
    t
}

/// X (NC × ns): X[3μ+c, 3j+c] = monomial μ at ŝ_j, X[NC−1, ns−1] = 1, so that
/// a complete frame's coupling block is W_i = N_i X.
pub(super) fn monomial_matrix(shape: &[Vector3<f64>]) -> DMatrix<f64> {
    let mono = monomials();
    let ns = 3 * shape.len() + 1;
    let mut x = DMatrix::zeros(NC, ns);
    for (j, p) in shape.iter().enumerate() {
        for (mu, e) in mono.iter().enumerate() {
            let v = p.x.powi(e[0] as i32) * p.y.powi(e[1] as i32) * p.z.powi(e[2] as i32);
            for c in 0..3 {
                x[(3 * mu + c, 3 * j + c)] = v;
            }
        }
    }
    x[(NC - 1, ns - 1)] = 1.0;
    x
}

/// The frame Jacobian of a sample is affine in φ: J = Σ_m φ_m A_m; returns
/// the stacked A (30×24).
pub(super) fn frame_jacobian_factors(
    st: &State,
    f: usize,
    d: &SMatrix<f64, 3, 9>,
    volume: bool,
) -> SMatrix<f64, 30, NF> {
    let sig = st.sigma;
    let mut a = SMatrix::<f64, 30, NF>::zeros();
    for e in 0..3 {
        a[(e, 3 + e)] = 1.0;
    }
    for c in 0..9 {
        let col: Vector3<f64> = d.column(c).into();
        let sk = skew(&col) * (-sig);
        a.fixed_view_mut::<3, 3>(3 * (c + 1), 0).copy_from(&sk);
    }
    for (k, &(row, col)) in COEFFICIENT_POSITIONS.iter().enumerate() {
        a[(3 * (col + 1) + row, 6 + k)] = sig;
    }
    if volume {
        let c = &st.coef[f];
        let g33 = c[GAMMA_33];
        // Γ33 multiplies z = φ_3, row 2.
        a[(3 * 3 + 2, 6)] -= sig * g33 / c[0];
        a[(3 * 3 + 2, 6 + 3)] -= sig * g33 / c[3];
        a[(3 * 3 + 2, 6 + GAMMA_33)] = 0.0;
    }
    a
}

/// The per-frame factor N_i (24×NC) of a complete frame's coupling.
pub(super) type CouplingFactor = SMatrix<f64, NF, NC>;

impl SegmentProblem<'_> {
    /// Complete frame, structured: H_i = Aᵀ(Q⊗I₃)A with Q = Σ_j φ_jφ_jᵀ
    /// (`pass.qk`), the gradient and σ column from per-sample sums of φ⊗r
    /// and φ⊗u, and the coupling factor N_i with W_i = N_i X into `n`.
    /// JᵀJ and the gradient go to `sys`, shape-side sums to `out`.
    pub(super) fn structured_frame(
        &self,
        pass: &Pass,
        f: usize,
        d: &SMatrix<f64, 3, 9>,
        out: &mut GroupSum,
        sys: &mut FrameSys,
        n: &mut CouplingFactor,
    ) {
        let st = pass.st;
        let sig = st.sigma;
        let ns = self.ns;
        let a = frame_jacobian_factors(st, f, d, self.set.volume);
        let rt = st.rot[f].transpose();
        let mut gr = SVector::<f64, 30>::zeros();
        let mut gu = SVector::<f64, 30>::zeros();
        for k in self.s.range(f) {
            let j = self.s.marker[k] as usize;
            let p = st.shape[j];
            let b = basis(&p);
            let u = d * SVector::<f64, 9>::from(b);
            let r = u * sig + rt * (st.trans[f] - self.s.w[k]);
            add_phi_kron(&mut gr, &b, &r);
            add_phi_kron(&mut gu, &b, &u);
            let js = (d * dbasis(&p)) * sig;
            out.shape.add_sample(j, ns, &js, &u, &r);
            out.cost += 0.5 * r.norm_squared();
        }
        let at = a.transpose();
        sys.chol.copy_from(&(at * (pass.qk * a)));
        sys.g.copy_from(&(at * gr));
        coupling_factor(st, d, &a, &pass.mono, n);
        n.set_column(NC - 1, &(at * gu));
    }
}

/// g += φ ⊗ v with φ = [1, s̃] (s̃ = `b`, the basis at a rest point).
#[inline]
pub(super) fn add_phi_kron(g: &mut SVector<f64, 30>, b: &[f64; 9], v: &Vector3<f64>) {
    for e in 0..3 {
        g[e] += v[e];
    }
    for (m, bm) in b.iter().enumerate() {
        for e in 0..3 {
            g[3 * (m + 1) + e] += bm * v[e];
        }
    }
}

/// The coupling factor N_i (24×NC, W_i = N_i X) of a complete frame from
/// its stacked Jacobian factors A, without its σ column (the last one,
/// Aᵀ Σ_j φ_j⊗u_j, which needs the samples: see `fast_frame`).
pub(super) fn coupling_factor(
    st: &State,
    d: &SMatrix<f64, 3, 9>,
    a: &SMatrix<f64, 30, NF>,
    mono: &[[usize; 4]; 10],
    n: &mut SMatrix<f64, NF, NC>,
) {
    let sig = st.sigma;
    // Shape Jacobian σ D K(ŝ) = Σ_n ψ_n B_n.
    let k0 = dbasis(&Vector3::zeros());
    let mut bn = [Matrix3::zeros(); 4];
    bn[0] = (d * k0) * sig;
    for c in 0..3 {
        let mut e = Vector3::zeros();
        e[c] = 1.0;
        bn[c + 1] = (d * (dbasis(&e) - k0)) * sig;
    }
    n.fill(0.0);
    for m in 0..10 {
        let am = a.fixed_view::<3, NF>(3 * m, 0).transpose();
        for (q, b) in bn.iter().enumerate() {
            let mu = mono[m][q];
            let mut blk = n.fixed_view_mut::<NF, 3>(0, 3 * mu);
            blk += am * b;
        }
    }
}
