//! Quadratic deformation model (paper Sec. 3, eqs. 17–25) fitted by a
//! bounded, structure-exploiting Levenberg–Marquardt.
//!
//! Model (normalised units, see `data`): ŵ_ij = σ R_i [Γ_i Ω_i Λ_i] s̃(ŝ_j) + t̂_i
//! (eqs. 18–19, 23), residual e_ij (eq. 24), cost ½ Σ |e_ij|² (eq. 25) over the
//! visible samples of solvable frames.
//!
//! Parameters. Per frame (24 slots): a local rotation update θ
//! (R ← R exp([θ]×)), a local translation update δt (t ← t + R δt) and the 18
//! coefficients (Γ33 is a fixed slot when the volume constraint is on, see
//! `coeffs`). Shared: the rest shape ŝ (3P) and the size σ. The residual is
//! evaluated in the frame's local axes (Rᵀe, same norm), which makes every
//! frame Jacobian independent of R_i.
//!
//! Gauge freedoms. The model is not invariant to moving the rest shape
//! (quadratic terms), but near the rigid case the global translation,
//! rotation and size of ŝ are (near) null directions. They are fixed by
//! linear(ised) equality constraints on the rest-shape step, solved exactly in
//! the reduced (KKT) system: the centroid Σ ŝ_j = 0 (linear, exact at every
//! step), the RMS radius (1/P) Σ |ŝ_j|² = 1 (σ carries the size), and for
//! `LocalFrame::Principal` the three off-diagonal second moments Σ x y,
//! Σ y z, Σ z x = 0 (the rest shape stays on its principal axes). Nonlinear
//! constraints are linearised with their current violation as right-hand
//! side, so they are restored at every step and hold at convergence. For
//! `LocalFrame::First` the rotation of the first solvable frame is fixed at
//! the identity instead. For `LocalFrame::Optimal` the rotation gauge is left
//! free: the common rotation of the local axes is optimised with everything
//! else (this is the 3-parameter orientation of the local axes; LM damping
//! keeps it well posed where the data do not determine it).
//!
//! The model has one more exact gauge: scaling the rest shape along the
//! local axes, ŝ → diag(a)ŝ, with Γ_rc → Γ_rc/a_c, Ω_rc → Ω_rc/a_c²,
//! Λ_r,cd → Λ_r,cd/(a_c a_d) (a1a2a3 = 1 under the volume constraint)
//! reproduces the data exactly. The LM lets damping handle it, and after
//! every accepted step the state is moved along this gauge (exactly, the
//! cost does not change) to the member with Σ_i ln Γkk,i = 0 for each axis
//! — the rest shape is the shape whose per-axis stretches average
//! (geometrically) to 1 over the take — followed by the exact RMS
//! renormalisation. The move is skipped when it would leave the bounds (the
//! bounds break the symmetry), so the condition holds unless bounds are
//! active. See `gauge_centre`.
//!
//! Linear algebra. JᵀJ has one 24×24 block per frame, a block-diagonal rest
//! shape part (plus the σ row) and frame–shape coupling blocks W_i. Frame
//! blocks (damped) are eliminated by their Cholesky factors L_i: with
//! Y_i = L_i⁻¹W_i the reduced matrix is S = H_ss − Σ_i Y_iᵀY_i (a dense
//! (3P+1)² Schur complement), solved by Cholesky with the constraints, then
//! each frame step is back-substituted. Frames are processed in parallel with
//! rayon in a fixed number of contiguous groups whose partial sums are added
//! in group order, so results do not depend on the thread count or schedule.
//! Two paths build a frame's coupling: the general one per sample (W_i has
//! the 3P+1 shape columns; segments of up to 20 markers, and incomplete
//! frames) and a structured one for complete frames of larger segments
//! (W_i = N_i X through the NC = 61 monomial columns, independent of P; see
//! `fast_frame`). The frame factors L_i are kept for the back-substitution
//! within `FACTOR_BUDGET` and recomputed there beyond it (long takes), so
//! memory stays O(1) per frame beyond the data and the state.
//!
//! Prior toward rigid (`FitOptions::regularization`). With the 3–8 markers
//! of real segments a frame has 9–24 measurements for 23 parameters, so the
//! unregularised fit interpolates noise and soft tissue exactly and the
//! deformation absorbs rigid motion (the rigid component R_i, t_i that
//! joints are computed from drifts). Extra residuals √λ_i (c_ik − c_rigid,k)
//! over the free coefficients, λ_i = ρ n_i (n_i visible markers), add
//! λ_i to the diagonal of the frame block and λ_i (c − c_rigid) to its
//! gradient: the Schur structure is unchanged. The prior also fixes the
//! per-axis scaling gauge, so `gauge_centre` is only used when ρ = 0.
//!
//! Bounds: projected LM with an active set. A coefficient at a bound whose
//! gradient points outwards is held fixed for the step (its row and column
//! are removed from the frame block); the trial point is then projected onto
//! the feasible set (box, and the Γ11Γ22 product range under the volume
//! constraint) and accepted only if the true cost decreases (gain ratio > 0),
//! otherwise the damping grows. This keeps every iterate feasible and the
//! cost monotone, and is cheap because it never couples frames. Damping:
//! Marquardt scaling λ·max(diag(JᵀJ), 1e-9), Nielsen update.

use crate::fit::coeffs::{bounds, project};
use crate::fit::data::{Samples, State};
use crate::fit::linalg::{exp_so3, skew};
use crate::fit::{
    basis, deformation_matrix, IterationSummary, COEFFICIENT_POSITIONS, GAMMA_33,
    RIGID_COEFFICIENTS,
};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

pub const NF: usize = 24;
type Mf = SMatrix<f64, NF, NF>;
type Vf = SVector<f64, NF>;
type Jf = SMatrix<f64, 3, NF>;

const DAMP_FLOOR: f64 = 1e-9;
/// Frames per batched Schur update (one GEMM).
const BATCH: usize = 8;
/// Fixed number of frame groups for the deterministic parallel reduction.
const GROUPS: usize = 16;

#[derive(Clone, Debug)]
pub struct LmSettings {
    pub bound: f64,
    pub volume: bool,
    /// Frame whose rotation is held at the identity (`LocalFrame::First`).
    pub fix_rotation: Option<usize>,
    /// Keep the rest shape on its principal axes (`LocalFrame::Principal`).
    pub principal: bool,
    pub max_iterations: usize,
    pub function_tolerance: f64,
    pub step_tolerance: f64,
    pub gradient_tolerance: f64,
    /// Use the general (dense W_i) Schur path for every frame; the structured
    /// path for complete frames gives the same step (tested).
    pub dense_schur: bool,
    /// Relative prior weight ρ (`Regularization`): the cost gains
    /// ½ ρ n_i Σ_k (c_ik − c_rigid,k)² per frame over the free coefficients.
    pub prior: f64,
}

/// The structured path for complete frames (`fast_frame`) works on the NC
/// monomial columns of the coupling instead of the 3P+1 shape columns; for
/// segments with 3P+1 ≤ NC (up to 20 markers) the general path is cheaper.
pub fn structured_path_slower(markers: usize) -> bool {
    3 * markers < NC
}

pub struct LmResult {
    pub iterations: usize,
    pub converged: bool,
    pub summary: Vec<IterationSummary>,
}

struct Problem<'a> {
    s: &'a Samples,
    set: &'a LmSettings,
    frames: Vec<usize>,
    groups: Vec<std::ops::Range<usize>>,
    /// Frames per group (the last group may be shorter).
    per: usize,
    ns: usize,
    /// Keep the frame factors between the passes (see `FACTOR_BUDGET`).
    store: bool,
}

/// K = ∂s̃/∂ŝ (9×3) for the basis order [x y z x² y² z² xy yz zx].
#[inline]
fn dbasis(p: &Vector3<f64>) -> SMatrix<f64, 9, 3> {
    let (x, y, z) = (p.x, p.y, p.z);
    SMatrix::<f64, 9, 3>::from_row_slice(&[
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        2.0 * x,
        0.0,
        0.0,
        0.0,
        2.0 * y,
        0.0,
        0.0,
        0.0,
        2.0 * z,
        y,
        x,
        0.0,
        0.0,
        z,
        y,
        z,
        0.0,
        x,
    ])
}

/// Per-sample quantities: local residual, frame Jacobian (3×24), shape
/// Jacobian (3×3) and σ column.
struct Lin {
    r: Vector3<f64>,
    jf: Jf,
    js: Matrix3<f64>,
    ju: Vector3<f64>,
}

#[inline]
fn linearise(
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
const NMONO: usize = 20;
/// Columns of the per-frame factor N: 3 per monomial, plus σ.
const NC: usize = 3 * NMONO + 1;

fn monomials() -> [[u8; 3]; NMONO] {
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
fn mono_table() -> [[usize; 4]; 10] {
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
fn monomial_matrix(shape: &[Vector3<f64>]) -> DMatrix<f64> {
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
fn frame_jacobian_factors(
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

/// Complete frame, structured: H_i = Aᵀ(Q⊗I₃)A with Q = Σ_j φ_jφ_jᵀ, the
/// gradient and σ column from per-sample sums of φ⊗r and φ⊗u, and the
/// coupling factor N_i (24×NC) with W_i = N_i X. Shape-side sums go to `out`.
#[allow(clippy::too_many_arguments)]
fn fast_frame(
    pb: &Problem,
    st: &State,
    f: usize,
    d: &SMatrix<f64, 3, 9>,
    qk: &SMatrix<f64, 30, 30>,
    mono: &[[usize; 4]; 10],
    out: &mut GroupSum,
    h: &mut Mf,
    gv: &mut Vf,
    n: &mut SMatrix<f64, NF, NC>,
) {
    let sig = st.sigma;
    let ns = pb.ns;
    let a = frame_jacobian_factors(st, f, d, pb.set.volume);
    let rt = st.rot[f].transpose();
    let mut gr = SVector::<f64, 30>::zeros();
    let mut gu = SVector::<f64, 30>::zeros();
    for k in pb.s.range(f) {
        let j = pb.s.marker[k] as usize;
        let p = st.shape[j];
        let b = basis(&p);
        let u = d * SVector::<f64, 9>::from(b);
        let r = u * sig + rt * (st.trans[f] - pb.s.w[k]);
        add_phi_kron(&mut gr, &b, &r);
        add_phi_kron(&mut gu, &b, &u);
        let js = (d * dbasis(&p)) * sig;
        let jst = js.transpose();
        out.hss[j] += jst * js;
        out.hsu[j] += jst * u;
        out.huu += u.norm_squared();
        let gsj = jst * r;
        for c in 0..3 {
            out.gs[3 * j + c] += gsj[c];
        }
        out.gs[ns - 1] += u.dot(&r);
        out.cost += 0.5 * r.norm_squared();
    }
    let at = a.transpose();
    h.copy_from(&(at * (qk * a)));
    gv.copy_from(&(at * gr));
    coupling_factor(st, d, &a, mono, n);
    n.set_column(NC - 1, &(at * gu));
}

/// g += φ ⊗ v with φ = [1, s̃] (s̃ = `b`, the basis at a rest point).
#[inline]
fn add_phi_kron(g: &mut SVector<f64, 30>, b: &[f64; 9], v: &Vector3<f64>) {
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
fn coupling_factor(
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

/// Non-zero columns of row r of a sample's 3×24 frame Jacobian (see
/// `linearise`): the two rotation columns of [u]× row r, translation 3+r,
/// the coefficients acting on coordinate r and, under the volume
/// constraint, Γ11 and Γ22 in row 2 (through Γ33 = 1/(Γ11Γ22)). At most 12
/// of 24, so JᵀJ is accumulated per row on these only.
#[derive(Clone, Copy)]
struct RowPattern {
    n: usize,
    idx: [usize; 12],
}

fn row_patterns(volume: bool) -> [RowPattern; 3] {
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
struct RowGram {
    g: [[f64; 78]; 3],
}

impl RowGram {
    fn new() -> Self {
        RowGram { g: [[0.0; 78]; 3] }
    }

    #[inline]
    fn add(&mut self, pat: &[RowPattern; 3], jf: &Jf) {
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
    fn scatter(&self, pat: &[RowPattern; 3], h: &mut Mf) {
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

/// Y ← L⁻¹Y in place for the `cols` columns of a 24-row block of a
/// column-major buffer (`ld` its leading dimension, the block starting at
/// `off`): column-oriented forward substitution on contiguous slices
/// (nalgebra's `solve_lower_triangular_mut` on a dynamic view was 21 % of
/// an LM step on small segments).
fn forward_solve_block(l: &Mf, y: &mut [f64], ld: usize, off: usize, cols: usize) {
    let ls = l.as_slice();
    let mut inv = [0.0f64; NF];
    for (k, v) in inv.iter_mut().enumerate() {
        *v = 1.0 / ls[k * NF + k];
    }
    for c in 0..cols {
        let col = &mut y[c * ld + off..c * ld + off + NF];
        for k in 0..NF {
            let v = col[k] * inv[k];
            col[k] = v;
            if v != 0.0 {
                let lk = &ls[k * NF + k + 1..(k + 1) * NF];
                for (ci, li) in col[k + 1..].iter_mut().zip(lk) {
                    *ci -= li * v;
                }
            }
        }
    }
}

/// In-place lower Cholesky factor of a symmetric positive definite frame
/// block (upper triangle zeroed); false if it is not positive definite.
/// Written here because nalgebra's `Cholesky::new` takes the matrix by value
/// and returns a new one: two 4.6 kB copies per frame and pass, measured at
/// ~15 % of an LM step on 3–5 marker segments.
fn cholesky_in_place(a: &mut Mf) -> bool {
    // Left-looking, column-oriented: column j of L from the lower part of
    // column j of A minus Σ_{k<j} L[j,k]·L[j.., k], on contiguous slices.
    let m = a.as_mut_slice();
    let mut col = [0.0f64; NF];
    for j in 0..NF {
        col[j..].copy_from_slice(&m[j * NF + j..(j + 1) * NF]);
        for k in 0..j {
            let lk = &m[k * NF..(k + 1) * NF];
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
        let out = &mut m[j * NF..(j + 1) * NF];
        out[..j].fill(0.0);
        out[j] = d;
        for (o, c) in out[j + 1..].iter_mut().zip(&col[j + 1..]) {
            *o = c * inv;
        }
    }
    true
}

/// A frame's damped, factored system, kept from the Schur pass for the
/// back-substitution when it fits the memory budget (`FACTOR_BUDGET`),
/// recomputed there otherwise.
#[derive(Clone)]
struct FrameSys {
    chol: SMatrix<f64, NF, NF>,
    g: Vf,
    active: [bool; NF],
    /// λ·diag added to the frame block.
    damp: Vf,
}

impl FrameSys {
    fn empty() -> Self {
        FrameSys {
            chol: Mf::zeros(),
            g: Vf::zeros(),
            active: [false; NF],
            damp: Vf::zeros(),
        }
    }
}

/// Keep the per-frame factors between the two passes of a step while they
/// take at most this many bytes (≈ 5 kB per frame: 13,000 frames); longer
/// takes recompute each frame's system in the back-substitution (one more
/// linearisation and 24×24 Cholesky per frame and step) so that memory
/// stays O(1) per frame beyond the data and the state.
const FACTOR_BUDGET: usize = 64 << 20;

/// What one frame's linearisation shares with every other frame of a pass.
struct PassCtx {
    /// Q⊗I₃ with Q = Σ_j φ_jφ_jᵀ over the rest shape (complete frames).
    qk: SMatrix<f64, 30, 30>,
    mono: [[usize; 4]; 10],
    rows: [RowPattern; 3],
}

/// Shape-side sums of one group.
struct GroupSum {
    s: DMatrix<f64>,
    rhs: DVector<f64>,
    hss: Vec<Matrix3<f64>>,
    hsu: Vec<Vector3<f64>>,
    huu: f64,
    gs: DVector<f64>,
    cost: f64,
    bounds_active: usize,
    gproj: f64,
    /// Σ NᵀH⁻¹N and Σ NᵀH⁻¹g over complete frames.
    t: SMatrix<f64, NC, NC>,
    v: SVector<f64, NC>,
}

impl GroupSum {
    fn new(np: usize, ns: usize) -> Self {
        GroupSum {
            // Allocated only when the group has incomplete frames.
            s: DMatrix::zeros(0, 0),
            rhs: DVector::zeros(ns),
            hss: vec![Matrix3::zeros(); np],
            hsu: vec![Vector3::zeros(); np],
            huu: 0.0,
            gs: DVector::zeros(ns),
            cost: 0.0,
            bounds_active: 0,
            gproj: 0.0,
            t: SMatrix::zeros(),
            v: SVector::zeros(),
        }
    }
}

impl<'a> Problem<'a> {
    fn new(s: &'a Samples, set: &'a LmSettings) -> Self {
        let frames: Vec<usize> = s.valid_frames().collect();
        let ng = GROUPS.min(frames.len()).max(1);
        let per = frames.len().div_ceil(ng);
        let groups = (0..ng)
            .map(|g| (g * per).min(frames.len())..((g + 1) * per).min(frames.len()))
            .filter(|r| !r.is_empty())
            .collect();
        let store = frames.len() * std::mem::size_of::<FrameSys>() <= FACTOR_BUDGET;
        Problem {
            s,
            set,
            frames,
            groups,
            per: per.max(1),
            ns: 3 * s.markers + 1,
            store,
        }
    }

    fn cost(&self, st: &State) -> f64 {
        let parts: Vec<f64> = self
            .groups
            .par_iter()
            .map(|g| {
                let mut c = 0.0;
                for &f in &self.frames[g.clone()] {
                    c += 2.0 * self.prior_cost(st, f);
                    let m = deformation_matrix(&st.coef[f]) * st.sigma;
                    let (r, t) = (st.rot[f], st.trans[f]);
                    for k in self.s.range(f) {
                        let j = self.s.marker[k] as usize;
                        let b = SVector::<f64, 9>::from(basis(&st.shape[j]));
                        c += (r * (m * b) + t - self.s.w[k]).norm_squared();
                    }
                }
                c
            })
            .collect();
        0.5 * parts.iter().sum::<f64>()
    }

    /// Prior weight λ_i = ρ n_i of frame f (0 when unregularised).
    #[inline]
    fn prior_weight(&self, f: usize) -> f64 {
        self.set.prior * self.s.range(f).len() as f64
    }

    /// Free coefficient slots (Γ33 is dependent under the volume constraint).
    #[inline]
    fn free(&self, k: usize) -> bool {
        !(self.set.volume && k == GAMMA_33)
    }

    /// ½ λ_i Σ_k (c_ik − c_rigid,k)² over the free coefficients.
    fn prior_cost(&self, st: &State, f: usize) -> f64 {
        let w = self.prior_weight(f);
        if w == 0.0 {
            return 0.0;
        }
        let c = &st.coef[f];
        let mut sum = 0.0;
        for k in 0..18 {
            if self.free(k) {
                sum += (c[k] - RIGID_COEFFICIENTS[k]).powi(2);
            }
        }
        0.5 * w * sum
    }

    fn pass_ctx(&self, st: &State) -> PassCtx {
        let mut q = SMatrix::<f64, 10, 10>::zeros();
        for p in &st.shape {
            let b = basis(p);
            let phi = SVector::<f64, 10>::from_fn(|m, _| if m == 0 { 1.0 } else { b[m - 1] });
            q += phi * phi.transpose();
        }
        let mut qk = SMatrix::<f64, 30, 30>::zeros();
        for m in 0..10 {
            for n in 0..10 {
                for e in 0..3 {
                    qk[(3 * m + e, 3 * n + e)] = q[(m, n)];
                }
            }
        }
        PassCtx {
            qk,
            mono: mono_table(),
            rows: row_patterns(self.set.volume),
        }
    }

    /// Frame f takes the structured path (all markers visible).
    #[inline]
    fn complete(&self, f: usize) -> bool {
        !self.set.dense_schur && self.s.range(f).len() == self.s.markers
    }

    /// Linearise frame f, add the prior, fix the active set, damp and factor
    /// its 24×24 block. Shape-side sums go to `out`. The coupling block W_i
    /// of an incomplete frame is added to rows `row0..row0+24` of `yc`
    /// (inactive rows zeroed); a complete frame returns its factor N_i
    /// instead (inactive rows zeroed).
    #[allow(clippy::too_many_arguments)]
    fn frame_factor(
        &self,
        st: &State,
        lambda: f64,
        f: usize,
        ctx: &PassCtx,
        out: &mut GroupSum,
        yc: &mut DMatrix<f64>,
        row0: usize,
        sys: &mut FrameSys,
        nfac: &mut SMatrix<f64, NF, NC>,
    ) -> bool {
        let ns = self.ns;
        let d = deformation_matrix(&st.coef[f]);
        let complete = self.complete(f);
        let h = &mut sys.chol;
        let gv = &mut sys.g;
        if complete {
            fast_frame(self, st, f, &d, &ctx.qk, &ctx.mono, out, h, gv, nfac);
        } else {
            h.fill(0.0);
            gv.fill(0.0);
            let mut gram = RowGram::new();
            let mut wsig = Vf::zeros();
            for k in self.s.range(f) {
                let j = self.s.marker[k] as usize;
                let l = linearise(st, f, &d, &self.s.w[k], j, self.set.volume);
                let jft = l.jf.transpose();
                gram.add(&ctx.rows, &l.jf);
                *gv += jft * l.r;
                let wb = jft * l.js;
                let mut blk = yc.fixed_view_mut::<NF, 3>(row0, 3 * j);
                blk += wb;
                wsig += jft * l.ju;
                let jst = l.js.transpose();
                out.hss[j] += jst * l.js;
                out.hsu[j] += jst * l.ju;
                out.huu += l.ju.norm_squared();
                let gsj = jst * l.r;
                for c in 0..3 {
                    out.gs[3 * j + c] += gsj[c];
                }
                out.gs[ns - 1] += l.ju.dot(&l.r);
                out.cost += 0.5 * l.r.norm_squared();
            }
            let mut col = yc.fixed_view_mut::<NF, 1>(row0, ns - 1);
            col += wsig;
            gram.scatter(&ctx.rows, h);
        }
        // Prior residuals √λ_i (c_k − c_rigid,k): per-frame diagonal
        // terms of the frame block and gradient (no coupling).
        let pw = self.prior_weight(f);
        if pw > 0.0 {
            for k in 0..18 {
                if self.free(k) {
                    h[(6 + k, 6 + k)] += pw;
                    gv[6 + k] += pw * (st.coef[f][k] - RIGID_COEFFICIENTS[k]);
                }
            }
            out.cost += self.prior_cost(st, f);
        }
        // Active set: fixed slots and coefficients held at a bound.
        let active = &mut sys.active;
        *active = [true; NF];
        if self.set.fix_rotation == Some(f) {
            active[0] = false;
            active[1] = false;
            active[2] = false;
        }
        if self.set.volume {
            active[6 + GAMMA_33] = false;
        }
        for k in 0..18 {
            if !active[6 + k] {
                continue;
            }
            let (lo, hi) = bounds(k, self.set.bound);
            let v = st.coef[f][k];
            let gk = gv[6 + k];
            let tol = 1e-12 * (1.0 + v.abs());
            if (v <= lo + tol && gk > 0.0) || (v >= hi - tol && gk < 0.0) {
                active[6 + k] = false;
                out.bounds_active += 1;
            }
        }
        if self.set.volume {
            // Γ33 is dependent: count it when it sits on a bound.
            let (lo, hi) = bounds(GAMMA_33, self.set.bound);
            let v = st.coef[f][GAMMA_33];
            if v <= lo + 1e-12 || v >= hi - 1e-12 {
                out.bounds_active += 1;
            }
        }
        let damp = &mut sys.damp;
        damp.fill(0.0);
        for a in 0..NF {
            if active[a] {
                out.gproj = out.gproj.max(gv[a].abs());
                damp[a] = lambda * h[(a, a)].max(DAMP_FLOOR);
                h[(a, a)] += damp[a];
            } else {
                for b in 0..NF {
                    h[(a, b)] = 0.0;
                    h[(b, a)] = 0.0;
                }
                h[(a, a)] = 1.0;
                gv[a] = 0.0;
                if complete {
                    nfac.row_mut(a).fill(0.0);
                } else {
                    yc.view_mut((row0 + a, 0), (1, ns)).fill(0.0);
                }
            }
        }
        cholesky_in_place(h)
    }

    /// Linearise, damp, eliminate the frame blocks of one group; the frame
    /// factors go to `keep` (one slot per frame of the group) if given.
    fn group_pass(
        &self,
        st: &State,
        lambda: f64,
        g: std::ops::Range<usize>,
        mut keep: Option<&mut [FrameSys]>,
    ) -> Option<GroupSum> {
        let ns = self.ns;
        let mut out = GroupSum::new(self.s.markers, ns);
        let ctx = self.pass_ctx(st);
        let frames = &self.frames[g];
        let incomplete = frames.iter().any(|&f| !self.complete(f));
        let (yr, ycn) = if incomplete { (NF * BATCH, ns) } else { (0, 0) };
        let mut yc = DMatrix::<f64>::zeros(yr, ycn);
        let mut zc = DVector::<f64>::zeros(yr);
        // Incomplete frames are batched BATCH at a time into one GEMM.
        let mut slot = 0usize;
        let flush =
            |yc: &mut DMatrix<f64>, zc: &mut DVector<f64>, slot: usize, out: &mut GroupSum| {
                let rows = NF * slot;
                let yb = yc.rows(0, rows);
                if out.s.nrows() == 0 {
                    out.s = DMatrix::zeros(ns, ns);
                }
                out.s.gemm_tr(-1.0, &yb, &yb, 1.0);
                out.rhs.gemv_tr(1.0, &yb, &zc.rows(0, rows), 1.0);
                yc.fill(0.0);
                zc.fill(0.0);
            };
        let mut scratch = FrameSys::empty();
        let mut nfac = SMatrix::<f64, NF, NC>::zeros();
        for (q, &f) in frames.iter().enumerate() {
            let row0 = NF * slot;
            let sys = match keep.as_deref_mut() {
                Some(k) => &mut k[q],
                None => &mut scratch,
            };
            if !self.frame_factor(st, lambda, f, &ctx, &mut out, &mut yc, row0, sys, &mut nfac) {
                return None;
            }
            let l = &sys.chol;
            let z = l.solve_lower_triangular(&sys.g)?;
            if self.complete(f) {
                if !l.solve_lower_triangular_mut(&mut nfac) {
                    return None;
                }
                out.t.gemm_tr(1.0, &nfac, &nfac, 1.0);
                out.v.gemv_tr(1.0, &nfac, &z, 1.0);
            } else {
                let ld = yc.nrows();
                forward_solve_block(l, yc.as_mut_slice(), ld, row0, ns);
                zc.fixed_rows_mut::<NF>(row0).copy_from(&z);
                slot += 1;
                if slot == BATCH {
                    flush(&mut yc, &mut zc, slot, &mut out);
                    slot = 0;
                }
            }
        }
        if slot > 0 {
            flush(&mut yc, &mut zc, slot, &mut out);
        }
        Some(out)
    }

    /// W_i δ of frame f for the back-substitution (δ = [δs; δσ], `xds` = X δ
    /// for complete frames), recomputing what the Schur pass did not keep.
    fn coupling_times(
        &self,
        st: &State,
        f: usize,
        ds: &DVector<f64>,
        xds: &SVector<f64, NC>,
        ctx: &PassCtx,
    ) -> Vf {
        let d = deformation_matrix(&st.coef[f]);
        if self.complete(f) {
            let a = frame_jacobian_factors(st, f, &d, self.set.volume);
            let mut n = SMatrix::<f64, NF, NC>::zeros();
            coupling_factor(st, &d, &a, &ctx.mono, &mut n);
            // σ column Aᵀ Σ_j φ_j⊗u_j.
            let mut gu = SVector::<f64, 30>::zeros();
            for k in self.s.range(f) {
                let b = basis(&st.shape[self.s.marker[k] as usize]);
                let u = d * SVector::<f64, 9>::from(b);
                add_phi_kron(&mut gu, &b, &u);
            }
            n.set_column(NC - 1, &(a.transpose() * gu));
            return n * xds;
        }
        let ns = self.ns;
        let mut wd = Vf::zeros();
        for k in self.s.range(f) {
            let j = self.s.marker[k] as usize;
            let l = linearise(st, f, &d, &self.s.w[k], j, self.set.volume);
            let dsj = Vector3::new(ds[3 * j], ds[3 * j + 1], ds[3 * j + 2]);
            let v = l.js * dsj + l.ju * ds[ns - 1];
            wd += l.jf.transpose() * v;
        }
        wd
    }

    /// Constraint rows A (k×ns) and right-hand sides c with A δ = c.
    fn constraints(&self, st: &State) -> (DMatrix<f64>, DVector<f64>) {
        let np = self.s.markers;
        let k = if self.set.principal { 7 } else { 4 };
        let mut a = DMatrix::zeros(k, self.ns);
        let mut c = DVector::zeros(k);
        let mut cen = Vector3::zeros();
        let mut ms = 0.0;
        let mut mom = Matrix3::zeros();
        for (j, p) in st.shape.iter().enumerate() {
            cen += p;
            ms += p.norm_squared();
            mom += p * p.transpose();
            for d in 0..3 {
                a[(d, 3 * j + d)] = 1.0;
                a[(3, 3 * j + d)] = 2.0 * p[d] / np as f64;
            }
            if self.set.principal {
                // Σ x y, Σ y z, Σ z x
                for (row, (u, v)) in [(0usize, 1usize), (1, 2), (2, 0)].iter().enumerate() {
                    a[(4 + row, 3 * j + u)] = p[*v];
                    a[(4 + row, 3 * j + v)] = p[*u];
                }
            }
        }
        for d in 0..3 {
            c[d] = -cen[d];
        }
        c[3] = 1.0 - ms / np as f64;
        if self.set.principal {
            c[4] = -mom[(0, 1)];
            c[5] = -mom[(1, 2)];
            c[6] = -mom[(2, 0)];
        }
        (a, c)
    }

    /// One damped step: (frame steps, shape step, gᵀδ, |Jδ|², summary bits).
    #[allow(clippy::type_complexity)]
    /// `ws`: one slot per frame when `self.store`, else empty.
    fn step(&self, st: &State, lambda: f64, ws: &mut [FrameSys]) -> Option<Step> {
        let parts: Vec<Option<GroupSum>> = if self.store {
            self.groups
                .par_iter()
                .zip(ws.par_chunks_mut(self.per))
                .map(|(g, k)| self.group_pass(st, lambda, g.clone(), Some(k)))
                .collect()
        } else {
            self.groups
                .par_iter()
                .map(|g| self.group_pass(st, lambda, g.clone(), None))
                .collect()
        };
        let ws: &[FrameSys] = ws;
        let mut it = parts.into_iter();
        let mut tot = it.next()??;
        for p in it {
            let p = p?;
            if p.s.nrows() > 0 {
                if tot.s.nrows() == 0 {
                    tot.s = p.s;
                } else {
                    tot.s += &p.s;
                }
            }
            tot.rhs += &p.rhs;
            for j in 0..tot.hss.len() {
                tot.hss[j] += p.hss[j];
                tot.hsu[j] += p.hsu[j];
            }
            tot.huu += p.huu;
            tot.gs += &p.gs;
            tot.cost += p.cost;
            tot.bounds_active += p.bounds_active;
            tot.gproj = tot.gproj.max(p.gproj);
            tot.t += p.t;
            tot.v += p.v;
        }
        let ns = self.ns;
        // S = H_ss(damped) − Σ YᵀY; rhs = −g_s + Σ Yᵀz
        let mut s = if tot.s.nrows() == 0 {
            DMatrix::zeros(ns, ns)
        } else {
            tot.s
        };
        let xm = monomial_matrix(&st.shape);
        let tx = DMatrix::from_fn(NC, NC, |a, b| tot.t[(a, b)]) * &xm;
        s.gemm(-1.0, &xm.transpose(), &tx, 1.0);
        let mut rhs_fast = DVector::zeros(ns);
        rhs_fast.gemv(
            1.0,
            &xm.transpose(),
            &DVector::from_column_slice(tot.v.as_slice()),
            0.0,
        );
        for (j, b) in tot.hss.iter().enumerate() {
            for u in 0..3 {
                for v in 0..3 {
                    s[(3 * j + u, 3 * j + v)] += b[(u, v)];
                }
                s[(3 * j + u, ns - 1)] += tot.hsu[j][u];
                s[(ns - 1, 3 * j + u)] += tot.hsu[j][u];
            }
        }
        s[(ns - 1, ns - 1)] += tot.huu;
        for a in 0..ns {
            let dd = diag_shape(&tot.hss, tot.huu, a).max(DAMP_FLOOR);
            s[(a, a)] += lambda * dd;
        }
        let rhs = &tot.rhs + &rhs_fast - &tot.gs;
        let (ca, cc) = self.constraints(st);
        let chol = nalgebra::Cholesky::new(s)?;
        let y = chol.solve(&rhs);
        let x = chol.solve(&ca.transpose());
        let m = &ca * &x;
        let mu = m.lu().solve(&(&ca * &y - &cc))?;
        let ds = &y - &x * &mu;
        // Projected shape gradient (remove constraint normals).
        let aat = &ca * ca.transpose();
        let gsp = match aat.lu().solve(&(&ca * &tot.gs)) {
            Some(l) => &tot.gs - ca.transpose() * l,
            None => tot.gs.clone(),
        };
        let gproj = tot.gproj.max(gsp.amax());
        // Back-substitution: δ_i = −L_iᵀ⁻¹ L_i⁻¹ (g_i + W_i δs), with
        // W_i δs = N_i (X δs) for complete frames.
        let xds = &xm * &ds;
        let xds = SVector::<f64, NC>::from_column_slice(xds.as_slice());
        let per: Option<Vec<(Vec<Vf>, f64, f64)>> = self
            .groups
            .par_iter()
            .enumerate()
            .map(|(gi, g)| {
                let first = gi * self.per;
                let mut steps = Vec::with_capacity(g.len());
                let mut gd = 0.0;
                let mut dd = 0.0;
                let ctx = self.pass_ctx(st);
                // Recompute mode: scratch sums and coupling rows.
                let mut scratch = GroupSum::new(if self.store { 0 } else { self.s.markers }, ns);
                let mut yc = DMatrix::<f64>::zeros(if self.store { 0 } else { NF }, ns);
                let mut owned = FrameSys::empty();
                let mut nfac = SMatrix::<f64, NF, NC>::zeros();
                for (q, &f) in self.frames[g.clone()].iter().enumerate() {
                    let mut wd;
                    let sys = if self.store {
                        wd = self.coupling_times(st, f, &ds, &xds, &ctx);
                        &ws[first + q]
                    } else {
                        yc.fill(0.0);
                        if !self.frame_factor(
                            st,
                            lambda,
                            f,
                            &ctx,
                            &mut scratch,
                            &mut yc,
                            0,
                            &mut owned,
                            &mut nfac,
                        ) {
                            return None;
                        }
                        wd = if self.complete(f) {
                            nfac * xds
                        } else {
                            Vf::from_iterator((&yc * &ds).iter().copied())
                        };
                        &owned
                    };
                    for a in 0..NF {
                        if !sys.active[a] {
                            wd[a] = 0.0;
                        }
                    }
                    let rhs = -(sys.g + wd);
                    let z = sys.chol.solve_lower_triangular(&rhs).unwrap_or(Vf::zeros());
                    let mut dx = sys
                        .chol
                        .tr_solve_lower_triangular(&z)
                        .unwrap_or(Vf::zeros());
                    for a in 0..NF {
                        if !sys.active[a] {
                            dx[a] = 0.0;
                        }
                    }
                    gd += sys.g.dot(&dx);
                    dd += dx.component_mul(&sys.damp).dot(&dx);
                    steps.push(dx);
                }
                Some((steps, gd, dd))
            })
            .collect();
        let per = per?;
        let mut frame_steps = Vec::with_capacity(self.frames.len());
        let mut gd = tot.gs.dot(&ds);
        let mut dd = 0.0;
        for a in 0..ns {
            dd += lambda * diag_shape(&tot.hss, tot.huu, a).max(DAMP_FLOOR) * ds[a] * ds[a];
        }
        for (st_, g_, d_) in per {
            frame_steps.extend(st_);
            gd += g_;
            dd += d_;
        }
        // (H + λD)δ = −g − Aᵀμ with Aδ_s = c gives the model decrease
        // −gᵀδ − ½δᵀHδ = −½gᵀδ + ½λδᵀDδ + ½μᵀc.
        let predicted = -0.5 * gd + 0.5 * dd + 0.5 * mu.dot(&cc);
        Some(Step {
            frame_steps,
            ds,
            predicted,
            bounds_active: tot.bounds_active,
            gproj,
        })
    }

    fn apply(&self, st: &State, step: &Step) -> (State, f64) {
        let mut out = st.clone();
        let mut n2 = 0.0;
        for (q, &f) in self.frames.iter().enumerate() {
            let dx = &step.frame_steps[q];
            let th = Vector3::new(dx[0], dx[1], dx[2]);
            let dt = Vector3::new(dx[3], dx[4], dx[5]);
            out.trans[f] = st.trans[f] + st.rot[f] * dt;
            out.rot[f] = st.rot[f] * exp_so3(&th);
            let mut c = st.coef[f];
            for k in 0..18 {
                c[k] += dx[6 + k];
            }
            project(&mut c, self.set.bound, self.set.volume);
            for k in 0..18 {
                n2 += (c[k] - st.coef[f][k]).powi(2);
            }
            n2 += th.norm_squared() + dt.norm_squared();
            out.coef[f] = c;
        }
        for j in 0..self.s.markers {
            for d in 0..3 {
                out.shape[j][d] += step.ds[3 * j + d];
            }
        }
        out.sigma += step.ds[self.ns - 1];
        n2 += step.ds.norm_squared();
        (out, n2.sqrt())
    }
}

fn diag_shape(hss: &[Matrix3<f64>], huu: f64, a: usize) -> f64 {
    if a / 3 < hss.len() {
        hss[a / 3][(a % 3, a % 3)]
    } else {
        huu
    }
}

struct Step {
    frame_steps: Vec<Vf>,
    ds: DVector<f64>,
    predicted: f64,
    bounds_active: usize,
    gproj: f64,
}

fn state_norm(st: &State, frames: &[usize]) -> f64 {
    let mut n2 = st.sigma * st.sigma;
    for &f in frames {
        n2 += st.trans[f].norm_squared() + st.coef[f].iter().map(|v| v * v).sum::<f64>();
    }
    n2 += st.shape.iter().map(|p| p.norm_squared()).sum::<f64>();
    n2.sqrt()
}

/// Move the state along the exact per-axis scaling gauge (module docs) to
/// Σ_i ln Γkk,i = 0, then renormalise the RMS radius. Returns false (and
/// leaves the state alone) if the result would leave the bounds.
pub fn gauge_centre(st: &mut State, frames: &[usize], bound: f64, volume: bool) -> bool {
    if frames.is_empty() {
        return false;
    }
    let n = frames.len() as f64;
    let mut a = [0.0f64; 3];
    for (q, k) in [0usize, 3, GAMMA_33].iter().enumerate() {
        a[q] = (frames.iter().map(|&f| st.coef[f][*k].ln()).sum::<f64>() / n).exp();
    }
    if a.iter().all(|v| (v - 1.0).abs() < 1e-15) {
        return false;
    }
    let mut out = st.clone();
    for p in out.shape.iter_mut() {
        for d in 0..3 {
            p[d] *= a[d];
        }
    }
    let n2 = out.shape.len() as f64;
    let rho = (out.shape.iter().map(|p| p.norm_squared()).sum::<f64>() / n2).sqrt();
    for p in out.shape.iter_mut() {
        *p /= rho;
    }
    out.sigma *= rho;
    let div = [
        a[0],
        a[1],
        a[2],
        a[0] * a[0] / rho,
        a[1] * a[1] / rho,
        a[2] * a[2] / rho,
        a[0] * a[1] / rho,
        a[1] * a[2] / rho,
        a[2] * a[0] / rho,
    ];
    for &f in frames {
        let c = &mut out.coef[f];
        for k in 0..18 {
            c[k] /= div[COEFFICIENT_POSITIONS[k].1];
        }
        if volume {
            c[GAMMA_33] = 1.0 / (c[0] * c[3]);
        }
        for (k, v) in c.iter().enumerate() {
            let (lo, hi) = bounds(k, bound);
            if *v < lo || *v > hi {
                return false;
            }
        }
    }
    *st = out;
    true
}

/// Initialise the coefficients of every solvable frame by linear least
/// squares on the rigid pose (then projected onto the bounds).
pub fn init_coefficients(s: &Samples, st: &mut State, set: &LmSettings) {
    let mut pts = Vec::new();
    let mut tg = Vec::new();
    for f in 0..s.frames {
        if !s.valid[f] {
            continue;
        }
        pts.clear();
        tg.clear();
        let rt = st.rot[f].transpose();
        for k in s.range(f) {
            pts.push(st.shape[s.marker[k] as usize]);
            tg.push(rt * (s.w[k] - st.trans[f]) / st.sigma);
        }
        let (mut c, tau) = crate::fit::coeffs::linear_init(&pts, &tg, set.prior);
        project(&mut c, set.bound, set.volume);
        st.coef[f] = c;
        st.trans[f] += st.rot[f] * tau * st.sigma;
    }
}

/// Run the bounded LM from `st` (a feasible state); `progress(iteration,
/// cost)` may return false to cancel.
pub fn solve(
    s: &Samples,
    st: &mut State,
    set: &LmSettings,
    progress: &dyn Fn(usize, f64) -> bool,
) -> crate::Result<LmResult> {
    let pb = Problem::new(s, set);
    let mut ws = if pb.store {
        vec![FrameSys::empty(); pb.frames.len()]
    } else {
        Vec::new()
    };
    let (_, den) = crate::fit::data::residual_norms(s, st);
    let tiny = 1e-30 * den.max(f64::MIN_POSITIVE);
    let mut cost = pb.cost(st);
    let mut lambda = 1e-4;
    let mut nu = 2.0;
    let mut summary = Vec::new();
    let mut converged = false;
    let mut iterations = 0;
    if cost <= tiny {
        return Ok(LmResult {
            iterations,
            converged: true,
            summary,
        });
    }
    while iterations < set.max_iterations {
        iterations += 1;
        let step = match pb.step(st, lambda, &mut ws) {
            Some(s) => s,
            None => {
                // Not positive definite at this damping: damp harder.
                lambda *= nu;
                nu *= 2.0;
                summary.push(IterationSummary {
                    iteration: iterations,
                    cost,
                    step_norm: 0.0,
                    damping: lambda,
                    bounds_active: 0,
                    accepted: false,
                });
                if lambda > 1e20 {
                    break;
                }
                continue;
            }
        };
        if step.gproj <= set.gradient_tolerance {
            converged = true;
            summary.push(IterationSummary {
                iteration: iterations,
                cost,
                step_norm: 0.0,
                damping: lambda,
                bounds_active: step.bounds_active,
                accepted: false,
            });
            break;
        }
        let (trial, step_norm) = pb.apply(st, &step);
        let new_cost = pb.cost(&trial);
        let rho = if step.predicted > 0.0 {
            (cost - new_cost) / step.predicted
        } else {
            -1.0
        };
        let accepted = new_cost < cost && rho > 0.0;
        summary.push(IterationSummary {
            iteration: iterations,
            cost: if accepted { new_cost } else { cost },
            step_norm,
            damping: lambda,
            bounds_active: step.bounds_active,
            accepted,
        });
        if accepted {
            let old = cost;
            *st = trial;
            // The prior breaks the scaling gauge (it fixes it instead).
            if set.prior == 0.0 && gauge_centre(st, &pb.frames, set.bound, set.volume) {
                cost = pb.cost(st);
            } else {
                cost = new_cost;
            }
            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            lambda = lambda.max(1e-15);
            nu = 2.0;
            if !progress(iterations, cost) {
                return Err(crate::Error::Cancelled);
            }
            let xn = state_norm(st, &pb.frames);
            if old - cost <= set.function_tolerance * old
                || step_norm <= set.step_tolerance * (xn + set.step_tolerance)
                || cost <= tiny
            {
                converged = true;
                break;
            }
        } else {
            lambda *= nu;
            nu *= 2.0;
            if !progress(iterations, cost) {
                return Err(crate::Error::Cancelled);
            }
            if lambda > 1e20 {
                break;
            }
        }
    }
    Ok(LmResult {
        iterations,
        converged,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::data::Samples;
    use crate::synth::cube::{synthetic_cube, CubeOptions};

    fn setup(dense: bool, prior: f64) -> (Samples, State, LmSettings) {
        let mut c = synthetic_cube(&CubeOptions {
            frames: 4,
            deformation: 0.3,
            seed: 9,
            ..Default::default()
        });
        // Frame 2 incomplete (general path), the others complete.
        for j in [1usize, 5, 40, 100] {
            c.positions.set(2, j, None);
        }
        let s = Samples::new(&c.positions).unwrap();
        let mut st = crate::fit::rigid::fit_rigid(&s);
        crate::fit::frame::orient(&s, &mut st, crate::fit::LocalFrame::First);
        let set = LmSettings {
            bound: 0.5,
            volume: true,
            fix_rotation: Some(0),
            principal: true,
            max_iterations: 10,
            function_tolerance: 1e-10,
            step_tolerance: 1e-10,
            gradient_tolerance: 1e-10,
            dense_schur: dense,
            prior,
        };
        init_coefficients(&s, &mut st, &set);
        // Perturb the shape off its constraints a little.
        for (j, p) in st.shape.iter_mut().enumerate() {
            p.x += 1e-3 * (j as f64).sin();
        }
        (s, st, set)
    }

    /// World residual of sample k of frame f after moving frame slot `a` by h.
    fn world_residual(
        st: &State,
        f: usize,
        w: &Vector3<f64>,
        j: usize,
        a: usize,
        h: f64,
        volume: bool,
    ) -> Vector3<f64> {
        let mut rot = st.rot[f];
        let mut t = st.trans[f];
        let mut c = st.coef[f];
        if a < 3 {
            let mut th = Vector3::zeros();
            th[a] = h;
            rot *= exp_so3(&th);
        } else if a < 6 {
            let mut dt = Vector3::zeros();
            dt[a - 3] = h;
            t += st.rot[f] * dt;
        } else {
            c[a - 6] += h;
            if volume {
                c[GAMMA_33] = 1.0 / (c[0] * c[3]);
            }
        }
        let b = SVector::<f64, 9>::from(basis(&st.shape[j]));
        rot * (deformation_matrix(&c) * b) * st.sigma + t - w
    }

    #[test]
    fn frame_jacobian_matches_finite_differences() {
        let (s, st, set) = setup(false, 0.0);
        let f = 1;
        let d = deformation_matrix(&st.coef[f]);
        for k in s.range(f).take(20) {
            let j = s.marker[k] as usize;
            let l = linearise(&st, f, &d, &s.w[k], j, set.volume);
            for a in 0..NF {
                if a == 6 + GAMMA_33 {
                    continue;
                }
                let h = 1e-6;
                let num = st.rot[f].transpose()
                    * (world_residual(&st, f, &s.w[k], j, a, h, true)
                        - world_residual(&st, f, &s.w[k], j, a, -h, true))
                    / (2.0 * h);
                let an: Vector3<f64> = l.jf.column(a).into();
                assert!((num - an).norm() < 1e-7, "slot {a}: {num} vs {an}");
            }
        }
    }

    /// One damped step by the Schur complement equals the dense KKT solve
    /// of the full normal equations (the test oracle ignores all structure).
    fn check_against_dense(dense_schur: bool, prior: f64) {
        let (s, st, set) = setup(dense_schur, prior);
        let pb = Problem::new(&s, &set);
        let lambda = 1e-3;
        let mut ws = vec![FrameSys::empty(); pb.frames.len()];
        let step = pb.step(&st, lambda, &mut ws).unwrap();
        let nfr = pb.frames.len();
        let ns = pb.ns;
        let n = NF * nfr + ns;
        let mut jt_j = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        for (q, &f) in pb.frames.iter().enumerate() {
            let d = deformation_matrix(&st.coef[f]);
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                let l = linearise(&st, f, &d, &s.w[k], j, set.volume);
                let mut row = DMatrix::<f64>::zeros(3, n);
                row.view_mut((0, NF * q), (3, NF)).copy_from(&l.jf);
                row.view_mut((0, NF * nfr + 3 * j), (3, 3)).copy_from(&l.js);
                row.view_mut((0, n - 1), (3, 1)).copy_from(&l.ju);
                jt_j += row.transpose() * &row;
                g += row.transpose() * DVector::from_column_slice(l.r.as_slice());
            }
            // Prior residuals √λ_i (c_k − c_rigid,k), λ_i = ρ n_i.
            let lam = prior * s.range(f).len() as f64;
            for k in 0..18 {
                if k != GAMMA_33 {
                    let a = NF * q + 6 + k;
                    jt_j[(a, a)] += lam;
                    g[a] += lam * (st.coef[f][k] - RIGID_COEFFICIENTS[k]);
                }
            }
        }
        // Same fixed slots as the solver (no bound is active here).
        let mut inactive = vec![false; n];
        for q in 0..nfr {
            inactive[NF * q + 6 + GAMMA_33] = true;
        }
        inactive[0] = true;
        inactive[1] = true;
        inactive[2] = true;
        let mut hd = jt_j.clone();
        for a in 0..n {
            if inactive[a] {
                hd.row_mut(a).fill(0.0);
                hd.column_mut(a).fill(0.0);
                hd[(a, a)] = 1.0;
                g[a] = 0.0;
            } else {
                hd[(a, a)] += lambda * jt_j[(a, a)].max(DAMP_FLOOR);
            }
        }
        let (ca, cc) = pb.constraints(&st);
        let k = ca.nrows();
        let mut kkt = DMatrix::<f64>::zeros(n + k, n + k);
        kkt.view_mut((0, 0), (n, n)).copy_from(&hd);
        kkt.view_mut((n, NF * nfr), (k, ns)).copy_from(&ca);
        kkt.view_mut((NF * nfr, n), (ns, k))
            .copy_from(&ca.transpose());
        let mut rhs = DVector::<f64>::zeros(n + k);
        rhs.rows_mut(0, n).copy_from(&(-&g));
        rhs.rows_mut(n, k).copy_from(&cc);
        let x = kkt.lu().solve(&rhs).unwrap();
        let scale = x.rows(0, n).amax();
        let mut worst: f64 = 0.0;
        for q in 0..nfr {
            for a in 0..NF {
                worst = worst.max((step.frame_steps[q][a] - x[NF * q + a]).abs());
            }
        }
        for a in 0..ns {
            worst = worst.max((step.ds[a] - x[NF * nfr + a]).abs());
        }
        assert!(
            worst < 1e-8 * scale,
            "dense_schur={dense_schur}: {worst} (scale {scale})"
        );
        let dx = x.rows(0, n).into_owned();
        let pred = -(g.dot(&dx) + 0.5 * dx.dot(&(&jt_j * &dx)));
        assert!(
            (pred - step.predicted).abs() < 1e-8 * pred.abs(),
            "{pred} vs {}",
            step.predicted
        );
    }

    /// Long takes recompute each frame's factor in the back-substitution
    /// (`FACTOR_BUDGET`): the step must equal the one from kept factors, on
    /// complete (structured) and incomplete (general) frames, with and
    /// without the prior and the general path forced.
    #[test]
    fn recomputed_factors_give_the_same_step() {
        for (dense, prior) in [(false, 0.0), (false, 0.1), (true, 0.0)] {
            let (s, st, set) = setup(dense, prior);
            let mut pb = Problem::new(&s, &set);
            assert!(pb.store);
            let mut ws = vec![FrameSys::empty(); pb.frames.len()];
            let kept = pb.step(&st, 1e-3, &mut ws).unwrap();
            pb.store = false;
            let redone = pb.step(&st, 1e-3, &mut []).unwrap();
            let scale = kept.ds.amax().max(1e-300);
            assert!((&kept.ds - &redone.ds).amax() <= 1e-12 * scale);
            for (a, b) in kept.frame_steps.iter().zip(&redone.frame_steps) {
                assert!((a - b).amax() <= 1e-12 * (1.0 + a.amax()), "{a} vs {b}");
            }
            assert!((kept.predicted - redone.predicted).abs() <= 1e-12 * kept.predicted.abs());
            assert_eq!(kept.bounds_active, redone.bounds_active);
        }
    }

    #[test]
    fn structured_schur_step_matches_dense_solve() {
        check_against_dense(false, 0.0);
    }

    #[test]
    fn regularised_step_matches_dense_solve() {
        check_against_dense(false, 0.05);
        check_against_dense(true, 0.05);
    }

    #[test]
    fn general_schur_step_matches_dense_solve() {
        check_against_dense(true, 0.0);
    }
}
