//! The articulated fit as one `solver::Problem`: residuals, Jacobians and
//! the Schur step (`solver::dynamic`).
//!
//! **Residuals.** For marker k on bone b, visible at frame i:
//! r = p_b(i) + R_b(i) m_k − y_k(i) (forward kinematics of
//! `skeleton`, p_b and R_b the bone's world origin and rotation). Missing
//! samples have no residual. Plus linear rows on the shared parameters
//! (`Prior`): the gauge rows and the hip-regression prior (`fit`).
//!
//! **Row factors** (optional, `RowFactors`, built by `reweight`): a 3×3
//! factor S_ik per frame and marker multiplies the marker's residual and
//! its Jacobian rows, r → S r, J → S J, so the cost is ½ Σ rᵀ(SᵀS)r, a
//! weighted least squares with W_ik = SᵀS (the paper's Sec. 2.3 weights,
//! eq. 12, carried into the body fit). The per-frame blocks keep their
//! sparsity (S mixes the 3 rows of one marker only), so the Schur step
//! below is unchanged; without factors S = I.
//!
//! **Jacobian** (world frame; d = x − p_c for an ancestor-or-self c of b):
//! ∂x/∂m_k = R_b; ∂x/∂o_c = R_parent(c); ∂x/∂t_root = I;
//! rotation increment q_c ← q_c·exp(δ): ∂x/∂δ_j = (R_c e_j) × d;
//! hinge θ: (R_parent a) × d; hinge2 θ1: (R_parent f) × d, θ2: (R_c s) × d;
//! axis a ← exp(Bε) a: ∂x/∂ε = ((R_parent − M_c) B) × d, M_c the world
//! rotation after the flexion (R_c for a hinge).
//!
//! **Step.** LM with Marquardt scaling: per frame H_i = J_fᵀJ_f + λ·max(diag, ε),
//! eliminated by Schur onto the shared block; the per-frame blocks are
//! built again (not stored) for the back-substitution, so memory does not
//! grow with the frames × shared size.
//!
//! **Sparse elimination** (`solve_step`; the dense `dynamic::eliminate`
//! is kept as the tests' reference). A marker on bone b has frame rows
//! only on chain(b), b's dofs and its ancestors', and its own offset m_k
//! touches no other marker. With the frame dofs ordered leaves first
//! (bones in reverse tree order), H_i's pattern (dofs of c and c' coupled
//! only if one is an ancestor of the other) factors without fill, and L⁻¹
//! keeps a vector on chain(b) on chain(b). So with Y = L⁻¹W, z = L⁻¹g:
//! the joint columns (offsets, axes; n_j ≈ 44 on CMU) are solved densely,
//! each marker column only on its bone's chain rows
//! (`dynamic::solve_lower_on_rows`), and a row of bone c's dofs is
//! non-zero only on the joint columns and the marker columns of c's
//! subtree, which are contiguous (markers in depth-first bone order,
//! `Layout`). Σ YᵀY is then summed as Y_JᵀY_J plus, per bone c,
//! Y[c, J]ᵀ Y[c, sub c] and Y[c, sub c]ᵀ Y[c, sub c] (GEMMs on views, upper
//! triangle), the same sums as the dense Y_iᵀY_i (N×ns, ns ≈ 167 on CMU)
//! without the products of zeros. One pass over the markers builds H_i,
//! g_i, W_i and the data part of H_ss, g_s; the buffers are allocated once
//! per frame group (`Work`).
//!
//! **Measured** (18 Dec 2026, `examples/body_speed`, release, the 2-core
//! machine shared with 5 other jobs, load average 6–10, so CPU time is
//! reported: `/usr/bin/time` user seconds; per iteration = the difference
//! between `--iterations 3` and `--iterations 1` (50,000: 2 and 1), which
//! removes the initialisation). CPU per frame and iteration, before (dense
//! `dynamic::eliminate`, bea5af5) → after: humanoid 500 frames 0.24 →
//! 0.19 ms, 10,000 frames 0.23 → 0.20 ms, 50,000 frames 0.24 → 0.18 ms
//! (flat in the frame count, both); CMU 01_01 whole fit (50 iterations,
//! the limit; identical iterations and result) 37.4 → 28.7 s CPU (wall
//! 107.7 → 72.5 s under that load; 16.2 s wall on an idle machine before).
//! So ≈ 1.3×, far from the 5 s bar of issue #17. Where the time goes
//! (callgrind, humanoid 500, per frame and iteration, ≈ 2.0e6
//! instructions after against 2.65e6 before): the two passes over the
//! markers that build H_i, W_i (elimination and back-substitution,
//! ≈ 0.8e6), the block products (≈ 0.5e6 in matrixmultiply and the
//! gemv fallback for row blocks of ≤ 5 dofs), two Cholesky factorisations
//! of H_i (≈ 0.16e6) and the dense L⁻¹ on the joint columns. The products
//! of zeros were not the main cost; what remains is overhead per small
//! block. Not done: keeping L_i between the two passes (memory frames ×
//! N²), a tree-structured (supernodal) factorisation instead of the dense
//! Cholesky of H_i.
//!
//! **Measured** (22 Dec 2026): the symmetric products J_fᵀJ_f, J_JᵀJ_J (in
//! `accumulate`) and the diagonal blocks of Σ YᵀY (`add_upper_product`)
//! are formed on one triangle only, and the back-substitution's predicted
//! decrease comes from sums its one pass over the markers already forms
//! (`frame_step_sparse`: the second pass, marker rows and J δ, is gone).
//! Callgrind, humanoid 500 frames (`--iterations 3` less `--iterations
//! 1`): 2.079e6 → 1.864e6 instructions per frame-iteration (−10.3 %).
//! CMU 01_01 (`body_speed --cmu`, before/after back to back twice, load
//! 7–8): 20.5 / 19.8 → 17.5 / 17.2 s CPU (−14 %), the same 151 + 20
//! iterations and cost 1.8127e6; near idle (load 1.7–1.9, back to back
//! twice) less: 12.6 / 13.3 → 12.1 / 11.9 s wall, 23.0 / 24.3 → 22.6 /
//! 21.9 s CPU (−2 to −10 %, so the instructions saved were not where the
//! idle time goes); humanoid 2000 + 10,000 frames (`body_speed
//! --humanoid --sizes 2000,10000`, load 7) 60.9 → 48.3 s CPU (−21 %), the
//! same 61 + 6 and 80 + 22 iterations and costs 1.2000e5 / 5.2332e5;
//! near idle (load 1.5–1.7) no gain: 30.1 → 30.9 s wall, 55.9 → 57.3 s
//! CPU (2000 frames 4.60 → 3.27 s, 10,000 frames 25.4 → 27.5 s).
//! Bone pins (`examples/bonepin_body`) and `examples/humanoid_fit`
//! unchanged to the printed digits. Plain-loop dot products instead of
//! nalgebra's were 1 % more instructions (not kept).
//!
//! **Convergence** (same date): the humanoid at 2000 frames (default seed,
//! 40 gaps) ends with `damping_exploded` after 13 iterations because its
//! initial cost is NaN, not because of the damping: the initialisation
//! gives R_hand a non-finite rotation in every frame and RFIN's offset
//! (marker 38) a NaN (`body_speed --check-init`), so every trial is
//! refused and λ doubles 13 times past 1e20. Seeds 2 and 3 at 2000 frames
//! start finite. At 10,000 frames the first 3 steps are refused (λ 1e-4 →
//! 6.4e-3), then the cost falls 1.27e8 → 5.84e5 in 9 accepted steps.

use crate::kinematic::params::{
    apply_step, local_rotation, rot, tangent_basis, BodyState, Kind, Layout,
};
use crate::markers::Positions;
#[cfg(test)]
use crate::solver::dynamic::{back_substitute, eliminate, FrameBlock};
use crate::solver::dynamic::{solve_lower_on_rows, solve_reduced, symmetrize_from_upper};
use crate::solver::schur::FrameGroups;
use crate::solver::{DampedStep, Problem};
use nalgebra::{Cholesky, DMatrix, DVector, DVectorView, Matrix3, Vector3};
use rayon::prelude::*;

/// Smallest Marquardt scale of a diagonal entry.
const DIAG_FLOOR: f64 = 1e-6;

/// World poses of every bone at one frame.
pub struct Pose {
    pub r: Vec<Matrix3<f64>>,
    pub p: Vec<Vector3<f64>>,
    /// The parent's world rotation (identity for the root).
    pub rp: Vec<Matrix3<f64>>,
    /// World rotation after a hinge's flexion (R_c for a hinge).
    pub m: Vec<Matrix3<f64>>,
}

pub fn pose(l: &Layout, x: &BodyState, i: usize) -> Pose {
    let nb = l.bones.len();
    let mut p = Pose {
        r: Vec::with_capacity(nb),
        p: Vec::with_capacity(nb),
        rp: Vec::with_capacity(nb),
        m: Vec::with_capacity(nb),
    };
    for (b, bl) in l.bones.iter().enumerate() {
        let q = local_rotation(l, x, i, b);
        let (rp, pw) = match bl.parent {
            None => (Matrix3::identity(), x.frames.root[i]),
            Some(par) => {
                let o = x.shared.offset_at(l, b, x.frames.angles[i * nb + b][0]);
                let o = match bl.lax_col {
                    Some(_) => o + x.frames.lax[i * nb + b],
                    None => o,
                };
                (p.r[par], p.p[par] + p.r[par] * o)
            }
        };
        let r = rp * q;
        let m = match bl.kind {
            Kind::Hinge2 => rp * rot(&x.shared.axes[b], x.frames.angles[i * nb + b][0]),
            _ => r,
        };
        p.r.push(r);
        p.p.push(pw);
        p.rp.push(rp);
        p.m.push(m);
    }
    p
}

/// Sparse Jacobian rows of one marker: (column, ∂x/∂column).
#[derive(Default)]
pub struct MarkerRows {
    pub frame: Vec<(usize, Vector3<f64>)>,
    pub shared: Vec<(usize, Vector3<f64>)>,
}

/// World position of marker k and (when `rows` is given) its Jacobian.
/// `rows.shared` starts with the marker's own three offset columns (the
/// sparse elimination reads them there), then its chain's joint columns.
pub fn marker_rows(
    l: &Layout,
    x: &BodyState,
    pose: &Pose,
    i: usize,
    k: usize,
    rows: Option<&mut MarkerRows>,
) -> Vector3<f64> {
    let b = l.marker_bone[k];
    let xw = pose.p[b] + pose.r[b] * x.shared.markers[k];
    let Some(j) = rows else { return xw };
    j.frame.clear();
    j.shared.clear();
    let mc = l.marker_col[k];
    for a in 0..3 {
        j.shared.push((mc + a, pose.r[b].column(a).into_owned()));
    }
    let mut c = Some(b);
    while let Some(cb) = c {
        bone_columns(l, x, pose, i, cb, &(xw - pose.p[cb]), j);
        c = l.bones[cb].parent;
    }
    xw
}

/// The columns of bone c's parameters for a point at d = x − p_c.
fn bone_columns(
    l: &Layout,
    x: &BodyState,
    pose: &Pose,
    i: usize,
    c: usize,
    d: &Vector3<f64>,
    j: &mut MarkerRows,
) {
    let bl = &l.bones[c];
    let f0 = bl.frame_col;
    let (r, rp) = (&pose.r[c], &pose.rp[c]);
    // The centre's path with flexion moves the whole subtree: ∂x/∂θ gains
    // R_parent (A_1 + 2θ A_2), ∂x/∂A_j = R_parent θ^j.
    let theta = x.frames.angles[i * l.bones.len() + c][0];
    let slide = bl.flex_col.map(|_| {
        let [a1, a2] = x.shared.flexion[c];
        rp * (a1 + a2 * (2.0 * theta))
    });
    match bl.kind {
        Kind::Root => {
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = 1.0;
                j.frame.push((f0 + a, e));
                j.frame.push((f0 + 3 + a, r.column(a).cross(d)));
            }
        }
        Kind::Spherical => {
            for a in 0..3 {
                j.frame.push((f0 + a, r.column(a).cross(d)));
            }
        }
        Kind::Hinge => j.frame.push((
            f0,
            (rp * x.shared.axes[c].into_inner()).cross(d) + slide.unwrap_or_default(),
        )),
        Kind::Hinge2 => {
            j.frame.push((
                f0,
                (rp * x.shared.axes[c].into_inner()).cross(d) + slide.unwrap_or_default(),
            ));
            j.frame
                .push((f0 + 1, (r * x.shared.seconds[c].into_inner()).cross(d)));
        }
    }
    if let Some(lc) = bl.lax_col {
        for a in 0..3 {
            j.frame.push((lc + a, rp.column(a).into_owned()));
        }
    }
    if let Some(ac) = bl.axis_col {
        let (b1, b2) = tangent_basis(&x.shared.axes[c]);
        let dm = rp - pose.m[c];
        j.shared.push((ac, (dm * b1).cross(d)));
        j.shared.push((ac + 1, (dm * b2).cross(d)));
    }
    if let Some(oc) = bl.offset_col {
        for a in 0..3 {
            j.shared.push((oc + a, rp.column(a).into_owned()));
        }
    }
    if let Some(fc) = bl.flex_col {
        for (k, t) in [theta, theta * theta].into_iter().enumerate() {
            for a in 0..3 {
                j.shared.push((fc + 3 * k + a, rp.column(a) * t));
            }
        }
    }
}

/// A 3×3 factor per frame and marker applied to the marker's residual and
/// Jacobian rows (module docs, "Row factors"); frame-major, markers in
/// layout order.
#[derive(Clone, Debug)]
pub struct RowFactors {
    pub markers: usize,
    pub s: Vec<Matrix3<f64>>,
}

impl RowFactors {
    pub fn get(&self, i: usize, k: usize) -> &Matrix3<f64> {
        &self.s[i * self.markers + k]
    }
}

/// Which shared 3-vector a prior term reads.
#[derive(Clone, Copy, Debug)]
pub enum Ref {
    Offset(usize),
    Marker(usize),
    /// Bone b's A_{b,j+1} (params, "Centre translation with flexion").
    Flexion(usize, usize),
}

/// Linear rows on shared parameters: r = w (Σ A_t v_t − target).
#[derive(Clone, Debug)]
pub struct Prior {
    pub terms: Vec<(Ref, Matrix3<f64>)>,
    pub target: Vector3<f64>,
    pub weight: f64,
}

impl Prior {
    fn value(r: Ref, x: &BodyState) -> Vector3<f64> {
        match r {
            Ref::Offset(b) => x.shared.offsets[b],
            Ref::Marker(k) => x.shared.markers[k],
            Ref::Flexion(b, j) => x.shared.flexion[b][j],
        }
    }
    fn col(r: Ref, l: &Layout) -> usize {
        match r {
            Ref::Offset(b) => l.bones[b].offset_col.expect("prior on the root offset"),
            Ref::Marker(k) => l.marker_col[k],
            Ref::Flexion(b, j) => l.bones[b].flex_col.expect("prior on a flexion path") + 3 * j,
        }
    }
    pub fn residual(&self, x: &BodyState) -> Vector3<f64> {
        let s: Vector3<f64> = self.terms.iter().map(|(r, a)| a * Self::value(*r, x)).sum();
        (s - self.target) * self.weight
    }
    /// ∂r/∂(shared) as (column, row-vector of the 3 rows) per column.
    fn columns(&self, l: &Layout) -> Vec<(usize, Vector3<f64>)> {
        let mut out = Vec::new();
        for (r, a) in &self.terms {
            let c = Self::col(*r, l);
            for k in 0..3 {
                out.push((c + k, a.column(k) * self.weight));
            }
        }
        out
    }
}

pub struct BodyProblem<'a> {
    pub layout: &'a Layout,
    pub positions: &'a Positions,
    pub priors: Vec<Prior>,
    /// Row factors (None: unweighted).
    pub factors: Option<&'a RowFactors>,
}

pub struct BodyStep {
    df: Vec<f64>,
    ds: DVector<f64>,
    predicted: f64,
    gradient: f64,
}

impl DampedStep for BodyStep {
    fn predicted_decrease(&self) -> f64 {
        self.predicted
    }
    fn gradient_max_norm(&self) -> f64 {
        self.gradient
    }
    fn bounds_active(&self) -> usize {
        0
    }
}

/// Per-frame normal-equation pieces of one frame (the dense reference).
#[cfg(test)]
struct FrameNormal {
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl BodyProblem<'_> {
    /// Marker k's residual and (when given) rows at frame i times its row
    /// factor (module docs, "Row factors").
    fn weigh(&self, i: usize, k: usize, r: &mut Vector3<f64>, rows: Option<&mut MarkerRows>) {
        let Some(f) = self.factors else { return };
        let s = f.get(i, k);
        *r = s * *r;
        if let Some(rows) = rows {
            for (_, v) in rows.frame.iter_mut().chain(rows.shared.iter_mut()) {
                *v = s * *v;
            }
        }
    }

    /// Visit every visible marker of frame i with its residual and rows.
    #[cfg(test)]
    fn visit_frame(&self, x: &BodyState, i: usize, mut f: impl FnMut(&Vector3<f64>, &MarkerRows)) {
        let l = self.layout;
        let pose = pose(l, x, i);
        let mut rows = MarkerRows::default();
        for k in 0..l.marker_bone.len() {
            let Some(y) = self.positions.get(i, l.marker_column[k]) else {
                continue;
            };
            let mut r = marker_rows(l, x, &pose, i, k, Some(&mut rows)) - y;
            self.weigh(i, k, &mut r, Some(&mut rows));
            f(&r, &rows);
        }
    }

    /// ½ Σ r² of frame i, with its laxity rows.
    fn frame_cost(&self, x: &BodyState, i: usize) -> f64 {
        let l = self.layout;
        let pose = pose(l, x, i);
        let data: f64 = (0..l.marker_bone.len())
            .filter_map(|k| {
                let y = self.positions.get(i, l.marker_column[k])?;
                let mut r = marker_rows(l, x, &pose, i, k, None) - y;
                self.weigh(i, k, &mut r, None);
                Some(0.5 * r.norm_squared())
            })
            .sum();
        data + self.laxity_cost(x, i)
    }

    /// ½ Σ_b |w d_b(i)|², the laxity prior of frame i (params, "Joint
    /// laxity"; 0 without).
    fn laxity_cost(&self, x: &BodyState, i: usize) -> f64 {
        let l = self.layout;
        let w2 = l.laxity_weight * l.laxity_weight;
        l.bones
            .iter()
            .enumerate()
            .filter(|(_, bl)| bl.lax_col.is_some())
            .map(|(b, _)| 0.5 * w2 * x.frames.lax[i * l.bones.len() + b].norm_squared())
            .sum()
    }

    /// The laxity rows w·d_b of frame i (Jacobian w·I on d_b's columns):
    /// each visited with its column and its part of Jᵀr (w²·d_a) and JᵀJ
    /// (w²), frame columns in layout order.
    fn laxity_rows(&self, x: &BodyState, i: usize, mut f: impl FnMut(usize, f64, f64)) {
        let l = self.layout;
        let w2 = l.laxity_weight * l.laxity_weight;
        for (b, bl) in l.bones.iter().enumerate() {
            let Some(c) = bl.lax_col else { continue };
            let d = x.frames.lax[i * l.bones.len() + b];
            for a in 0..3 {
                f(c + a, w2 * d[a], w2);
            }
        }
    }

    /// Undamped H_i and g_i; with `w` also W_i (N×ns).
    #[cfg(test)]
    fn frame_normal(
        &self,
        x: &BodyState,
        i: usize,
        mut w: Option<&mut DMatrix<f64>>,
    ) -> FrameNormal {
        let n = self.layout.n_frame;
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        self.visit_frame(x, i, |r, rows| {
            for (ca, va) in &rows.frame {
                g[*ca] += va.dot(r);
                for (cb, vb) in &rows.frame {
                    h[(*ca, *cb)] += va.dot(vb);
                }
                if let Some(w) = w.as_deref_mut() {
                    for (cs, us) in &rows.shared {
                        w[(*ca, *cs)] += va.dot(us);
                    }
                }
            }
        });
        self.laxity_rows(x, i, |c, jr, jj| {
            g[c] += jr;
            h[(c, c)] += jj;
        });
        FrameNormal { h, g }
    }

    /// H_ss, g_s (data and priors) and the max norm of the frame gradients.
    #[cfg(test)]
    fn shared_normal(&self, x: &BodyState) -> (DMatrix<f64>, DVector<f64>, f64) {
        let ns = self.layout.n_shared;
        let groups = FrameGroups::new(self.positions.frames());
        let parts: Vec<(DMatrix<f64>, DVector<f64>, f64)> = groups
            .groups
            .par_iter()
            .map(|range| {
                let mut hs = DMatrix::<f64>::zeros(ns, ns);
                let mut gs = DVector::<f64>::zeros(ns);
                let mut gmax: f64 = 0.0;
                for i in range.clone() {
                    let mut gi = vec![0.0; self.layout.n_frame];
                    self.laxity_rows(x, i, |c, jr, _| gi[c] += jr);
                    self.visit_frame(x, i, |r, rows| {
                        for (ca, va) in &rows.frame {
                            gi[*ca] += va.dot(r);
                        }
                        for (sa, ua) in &rows.shared {
                            gs[*sa] += ua.dot(r);
                            for (sb, ub) in &rows.shared {
                                hs[(*sa, *sb)] += ua.dot(ub);
                            }
                        }
                    });
                    gmax = gi.iter().fold(gmax, |m, v| m.max(v.abs()));
                }
                (hs, gs, gmax)
            })
            .collect();
        let mut hs = DMatrix::<f64>::zeros(ns, ns);
        let mut gs = DVector::<f64>::zeros(ns);
        let mut gmax: f64 = 0.0;
        for (h, g, m) in parts {
            hs += h;
            gs += g;
            gmax = gmax.max(m);
        }
        for p in &self.priors {
            let r = p.residual(x);
            let cols = p.columns(self.layout);
            for (ca, va) in &cols {
                gs[*ca] += va.dot(&r);
                for (cb, vb) in &cols {
                    hs[(*ca, *cb)] += va.dot(vb);
                }
            }
        }
        (hs, gs, gmax)
    }

    /// Back-substitution of frame i; returns δ_i, rᵀJδ and |Jδ|² of its rows.
    #[cfg(test)]
    fn frame_step(
        &self,
        x: &BodyState,
        i: usize,
        damping: f64,
        ds: &DVector<f64>,
    ) -> Option<(DVector<f64>, f64, f64)> {
        let n = self.layout.n_frame;
        let fnorm = self.frame_normal(x, i, None);
        let mut wds = DVector::<f64>::zeros(n);
        self.visit_frame(x, i, |_, rows| {
            let js: Vector3<f64> = rows.shared.iter().map(|(c, u)| u * ds[*c]).sum();
            for (ca, va) in &rows.frame {
                wds[*ca] += va.dot(&js);
            }
        });
        let h = damped(fnorm.h, damping);
        let di = back_substitute(h, &fnorm.g, &wds)?;
        let (mut rj, mut jj) = (0.0, 0.0);
        self.visit_frame(x, i, |r, rows| {
            let mut jd: Vector3<f64> = rows.shared.iter().map(|(c, u)| u * ds[*c]).sum();
            jd += rows
                .frame
                .iter()
                .map(|(c, v)| v * di[*c])
                .sum::<Vector3<f64>>();
            rj += r.dot(&jd);
            jj += jd.norm_squared();
        });
        let w = self.layout.laxity_weight;
        self.laxity_rows(x, i, |c, jr, _| {
            rj += jr * di[c];
            jj += (w * di[c]).powi(2);
        });
        Some((di, rj, jj))
    }

    /// Frame i's share of the reduced system, block-sparse (module docs,
    /// "Sparse elimination"): H_i (leaves-first order, lower triangle),
    /// g_i and W_i, L⁻¹ applied to W_i's joint columns densely and to each
    /// marker column on its bone's chain rows only, then Σ Y_iᵀY_i (upper
    /// triangle) and Σ Y_iᵀz_i from the row blocks of each bone; with the
    /// data part of H_ss and g_s (upper triangle).
    fn eliminate_frame(
        &self,
        x: &BodyState,
        i: usize,
        damping: f64,
        sp: &Sparsity,
        ws: &mut Work,
        acc: &mut Sums,
    ) -> Option<()> {
        let l = self.layout;
        let nj = l.n_joint;
        let pose = pose(l, x, i);
        self.accumulate(x, i, &pose, sp, ws, None, Some(acc));
        acc.gmax = acc.gmax.max(ws.g.amax());
        damp_in_place(&mut ws.h, damping);
        let h = std::mem::replace(&mut ws.h, DMatrix::zeros(0, 0));
        ws.h = Cholesky::new(h)?.unpack_dirty();
        let lf = &ws.h;
        lf.solve_lower_triangular_mut(&mut ws.g);
        lf.solve_lower_triangular_mut(&mut ws.y.columns_mut(0, nj));
        for &b in &sp.with_markers {
            let first = sp.first[b];
            for col in first..first + 3 * sp.count[b] {
                solve_lower_on_rows(lf, &sp.chain[b], ws.y.column_mut(col).as_mut_slice());
            }
        }
        ws.y.transpose_to(&mut ws.yt);
        let (y, yt) = (&ws.y, &ws.yt);
        add_upper_product(
            &mut acc.yty.view_mut((0, 0), (nj, nj)),
            &yt.rows(0, nj),
            &y.columns(0, nj),
        );
        for &(r0, nr, m0, nm) in &sp.blocks {
            let ym = y.view((r0, m0), (nr, nm));
            acc.yty
                .view_mut((0, m0), (nj, nm))
                .gemm(1.0, &yt.view((0, r0), (nj, nr)), &ym, 1.0);
            add_upper_product(
                &mut acc.yty.view_mut((m0, m0), (nm, nm)),
                &yt.view((m0, r0), (nm, nr)),
                &ym,
            );
        }
        acc.ytz.gemv(1.0, yt, &ws.g, 1.0);
        Some(())
    }

    /// One pass over frame i's visible markers, bone by bone: each bone's
    /// markers share their frame columns (its chain) and joint columns, so
    /// their rows are stacked (J_f 3m_b×F_b, J_J 3m_b×S_b) and the products
    /// formed once per bone and scattered: H_i (leaves-first, lower
    /// triangle) and g_i into `ws`; with `sums`, W_i into `ws.y` and the
    /// data part of H_ss (upper triangle) and g_s; with `ds`, g_i is that
    /// of the residual r + J_s δs (the back-substitution's g_i + W_i δs).
    #[allow(clippy::too_many_arguments)]
    fn accumulate(
        &self,
        x: &BodyState,
        i: usize,
        pose: &Pose,
        sp: &Sparsity,
        ws: &mut Work,
        ds: Option<&DVector<f64>>,
        mut sums: Option<&mut Sums>,
    ) {
        let l = self.layout;
        ws.h.fill(0.0);
        ws.g.fill(0.0);
        if sums.is_some() {
            ws.y.fill(0.0);
        }
        if ds.is_some() {
            ws.gr.fill(0.0);
            (ws.ru, ws.uu) = (0.0, 0.0);
        }
        // The laxity rows (no shared columns: u = 0 on them).
        let back = ds.is_some();
        self.laxity_rows(x, i, |c, jr, jj| {
            let pa = sp.perm[c];
            ws.g[pa] += jr;
            ws.h[(pa, pa)] += jj;
            if back {
                ws.gr[pa] += jr;
            }
        });
        for &b in &sp.with_markers {
            let bb = &mut ws.bones[b];
            bb.jf.fill(0.0);
            bb.jj.fill(0.0);
            bb.r.fill(0.0);
            if ds.is_some() {
                bb.r0.fill(0.0);
            }
            let mut any = false;
            for (t, &k) in sp.markers[b].iter().enumerate() {
                bb.visible[t] = false;
                let Some(y) = self.positions.get(i, l.marker_column[k]) else {
                    continue;
                };
                let mut r = marker_rows(l, x, pose, i, k, Some(&mut ws.rows)) - y;
                self.weigh(i, k, &mut r, Some(&mut ws.rows));
                let rows = &ws.rows;
                // ∂r/∂m_k: R_b, times the row factor.
                bb.jm[t] =
                    Matrix3::from_columns(&[rows.shared[0].1, rows.shared[1].1, rows.shared[2].1]);
                if let Some(ds) = ds {
                    let u = rows
                        .shared
                        .iter()
                        .map(|(c, u)| u * ds[*c])
                        .sum::<Vector3<f64>>();
                    ws.ru += r.dot(&u);
                    ws.uu += u.norm_squared();
                    for a in 0..3 {
                        bb.r0[3 * t + a] = r[a];
                    }
                    r += u;
                }
                bb.visible[t] = true;
                any = true;
                for a in 0..3 {
                    bb.r[3 * t + a] = r[a];
                }
                for (j, (c, v)) in rows.frame.iter().enumerate() {
                    bb.fcols[j] = *c;
                    for a in 0..3 {
                        bb.jf[(3 * t + a, j)] = v[a];
                    }
                }
                for (j, (c, u)) in rows.shared[3..].iter().enumerate() {
                    bb.jcols[j] = *c;
                    for a in 0..3 {
                        bb.jj[(3 * t + a, j)] = u[a];
                    }
                }
            }
            if !any {
                continue;
            }
            // Dot products (at these sizes cheaper than a packed GEMM) of the stacked columns (3m_b long, contiguous):
            // J_fᵀr, J_fᵀJ_f (symmetric: one per pair, into H_i's lower
            // triangle, leaves-first rows), with sums J_fᵀJ_J into W_i and
            // J_JᵀJ_J (one per pair, H_ss's upper triangle), J_Jᵀr.
            let m = bb.r.len();
            let (jf, jj, r) = (bb.jf.as_slice(), bb.jj.as_slice(), bb.r.as_slice());
            for (a, &ca) in bb.fcols.iter().enumerate() {
                let pa = sp.perm[ca];
                let fa = col(jf, m, a);
                ws.g[pa] += dot(fa, r);
                if ds.is_some() {
                    ws.gr[pa] += dot(fa, bb.r0.as_slice());
                }
                for (c, &cb) in bb.fcols.iter().enumerate().take(a + 1) {
                    let pb = sp.perm[cb];
                    ws.h[(pa.max(pb), pa.min(pb))] += dot(fa, col(jf, m, c));
                }
            }
            let Some(acc) = sums.as_deref_mut() else {
                continue;
            };
            for (a, &ca) in bb.fcols.iter().enumerate() {
                let pa = sp.perm[ca];
                let fa = col(jf, m, a);
                for (j, &cs) in bb.jcols.iter().enumerate() {
                    ws.y[(pa, cs)] += dot(fa, col(jj, m, j));
                }
            }
            for (j, &cj) in bb.jcols.iter().enumerate() {
                let uj = col(jj, m, j);
                acc.gs[cj] += dot(uj, r);
                for (q, &cq) in bb.jcols.iter().enumerate().take(j + 1) {
                    acc.hss[(cj.min(cq), cj.max(cq))] += dot(uj, col(jj, m, q));
                }
            }
            for (t, &k) in sp.markers[b].iter().enumerate() {
                if !bb.visible[t] {
                    continue;
                }
                let rb = &bb.jm[t];
                let rtr = rb.transpose() * rb;
                let mc = l.marker_col[k];
                let rt = Vector3::new(bb.r[3 * t], bb.r[3 * t + 1], bb.r[3 * t + 2]);
                let go = rb.transpose() * rt;
                for a in 0..3 {
                    acc.gs[mc + a] += go[a];
                    for c in a..3 {
                        acc.hss[(mc + a, mc + c)] += rtr[(a, c)];
                    }
                }
                // Own-offset columns: W = J_fᵀ R_b, H_ss(joint, own) = J_Jᵀ R_b
                // (R_b times the row factor when there is one).
                for (j, &ca) in bb.fcols.iter().enumerate() {
                    let v = Vector3::new(
                        bb.jf[(3 * t, j)],
                        bb.jf[(3 * t + 1, j)],
                        bb.jf[(3 * t + 2, j)],
                    );
                    let w = rb.transpose() * v;
                    let pa = sp.perm[ca];
                    for a in 0..3 {
                        ws.y[(pa, mc + a)] += w[a];
                    }
                }
                for (j, &cj) in bb.jcols.iter().enumerate() {
                    let u = Vector3::new(
                        bb.jj[(3 * t, j)],
                        bb.jj[(3 * t + 1, j)],
                        bb.jj[(3 * t + 2, j)],
                    );
                    let w = rb.transpose() * u;
                    for a in 0..3 {
                        acc.hss[(cj, mc + a)] += w[a];
                    }
                }
            }
        }
    }

    /// The priors' rows added to H_ss and g_s.
    fn add_priors(&self, x: &BodyState, hs: &mut DMatrix<f64>, gs: &mut DVector<f64>) {
        for p in &self.priors {
            let r = p.residual(x);
            let cols = p.columns(self.layout);
            for (ca, va) in &cols {
                gs[*ca] += va.dot(&r);
                for (cb, vb) in &cols {
                    hs[(*ca, *cb)] += va.dot(vb);
                }
            }
        }
    }

    /// δ_i = −H_i⁻¹(g_i + W_i δs) for every frame and the predicted decrease.
    fn back_substitution(
        &self,
        x: &BodyState,
        damping: f64,
        sp: &Sparsity,
        ds: DVector<f64>,
        gradient: f64,
    ) -> Option<BodyStep> {
        let (l, nf) = (self.layout, self.positions.frames());
        let groups = FrameGroups::new(nf);
        let parts: Vec<Option<(Vec<f64>, f64, f64)>> = groups
            .groups
            .par_iter()
            .map(|range| {
                let mut ws = Work::new(l, sp);
                let mut out = Vec::with_capacity(range.len() * l.n_frame);
                let (mut rj, mut jj) = (0.0, 0.0);
                for i in range.clone() {
                    let (a, b) =
                        self.frame_step_sparse(x, i, damping, sp, &ds, &mut ws, &mut out)?;
                    rj += a;
                    jj += b;
                }
                Some((out, rj, jj))
            })
            .collect();
        let (mut df, mut rj, mut jj) = (Vec::with_capacity(nf * l.n_frame), 0.0, 0.0);
        for p in parts {
            let (d, a, b) = p?;
            df.extend(d);
            rj += a;
            jj += b;
        }
        let (pa, pb) = self.prior_predicted(x, &ds);
        Some(BodyStep {
            df,
            ds,
            predicted: -(rj + pa) - 0.5 * (jj + pb),
            gradient,
        })
    }

    /// Frame i's δ_i appended to `out` (frame column order); returns rᵀJδ
    /// and |Jδ|² of its rows.
    #[allow(clippy::too_many_arguments)]
    fn frame_step_sparse(
        &self,
        x: &BodyState,
        i: usize,
        damping: f64,
        sp: &Sparsity,
        ds: &DVector<f64>,
        ws: &mut Work,
        out: &mut Vec<f64>,
    ) -> Option<(f64, f64)> {
        let l = self.layout;
        let pose = pose(l, x, i);
        self.accumulate(x, i, &pose, sp, ws, Some(ds), None);
        for a in 0..l.n_frame {
            ws.dd[a] = damping * ws.h[(a, a)].max(DIAG_FLOOR) + 1e-12;
        }
        damp_in_place(&mut ws.h, damping);
        ws.gd.copy_from(&ws.g);
        let h = std::mem::replace(&mut ws.h, DMatrix::zeros(0, 0));
        let chol = Cholesky::new(h)?;
        chol.solve_mut(&mut ws.g);
        ws.h = chol.unpack_dirty();
        out.extend(sp.perm.iter().map(|&p| -ws.g[p]));
        // With u = J_s δs, g' = J_fᵀ(r + u) and (H + D) δ_i = −g':
        // rᵀJδ = Σ rᵀu + (J_fᵀr)ᵀδ_i and |Jδ|² = Σ|u|² + 2(J_fᵀu)ᵀδ_i +
        // δ_iᵀHδ_i = Σ|u|² + (g' − 2 J_fᵀr)ᵀδ_i − Σ D δ_i², without a
        // second pass over the markers (leaves-first order throughout).
        let (mut rj, mut jj) = (ws.ru, ws.uu);
        for a in 0..l.n_frame {
            let d = -ws.g[a];
            rj += ws.gr[a] * d;
            jj += (ws.gd[a] - 2.0 * ws.gr[a]) * d - ws.dd[a] * d * d;
        }
        Some((rj, jj))
    }

    /// The step by the dense elimination (`dynamic::eliminate`, Y_i formed
    /// N×ns): the reference the sparse `solve_step` is tested against.
    #[cfg(test)]
    fn solve_step_dense(&self, x: &BodyState, damping: f64) -> Option<BodyStep> {
        let (l, nf) = (self.layout, self.positions.frames());
        let (hss, gs, gframe) = self.shared_normal(x);
        let (yty, ytz) = eliminate(nf, l.n_shared, |i| {
            let mut w = DMatrix::<f64>::zeros(l.n_frame, l.n_shared);
            let fnorm = self.frame_normal(x, i, Some(&mut w));
            Some(FrameBlock {
                h: damped(fnorm.h, damping),
                w,
                g: fnorm.g,
            })
        })?;
        let ds = solve_reduced(&damped(hss, damping), &gs, &yty, &ytz)?;
        let groups = FrameGroups::new(nf);
        let parts: Vec<Option<(Vec<f64>, f64, f64)>> = groups
            .groups
            .par_iter()
            .map(|range| {
                let mut out = Vec::with_capacity(range.len() * l.n_frame);
                let (mut rj, mut jj) = (0.0, 0.0);
                for i in range.clone() {
                    let (di, a, b) = self.frame_step(x, i, damping, &ds)?;
                    out.extend(di.iter());
                    rj += a;
                    jj += b;
                }
                Some((out, rj, jj))
            })
            .collect();
        let (mut df, mut rj, mut jj) = (Vec::with_capacity(nf * l.n_frame), 0.0, 0.0);
        for p in parts {
            let (d, a, b) = p?;
            df.extend(d);
            rj += a;
            jj += b;
        }
        let (pa, pb) = self.prior_predicted(x, &ds);
        let gradient = gframe.max(gs.amax());
        Some(BodyStep {
            df,
            ds,
            predicted: -(rj + pa) - 0.5 * (jj + pb),
            gradient,
        })
    }

    fn prior_predicted(&self, x: &BodyState, ds: &DVector<f64>) -> (f64, f64) {
        let (mut rj, mut jj) = (0.0, 0.0);
        for p in &self.priors {
            let r = p.residual(x);
            let jd: Vector3<f64> = p.columns(self.layout).iter().map(|(c, v)| v * ds[*c]).sum();
            rj += r.dot(&jd);
            jj += jd.norm_squared();
        }
        (rj, jj)
    }
}

/// Column a of a column-major matrix with m rows.
fn col(v: &[f64], m: usize, a: usize) -> &[f64] {
    &v[a * m..(a + 1) * m]
}

/// Σ a_j b_j of two equal-length slices (nalgebra's unrolled dot: fewer
/// instructions than a plain loop at these lengths, callgrind).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    DVectorView::from_slice(a, n).dot(&DVectorView::from_slice(b, n))
}

/// Columns per GEMM of `add_upper_product`.
const PANEL: usize = 16;

/// c += aᵀ-rows `at` times `b` (c square, c = atᵀ b symmetric) on c's
/// upper triangle and the panels of PANEL columns it cuts, not the rest
/// of the lower one (`symmetrize_from_upper` copies the upper triangle
/// down once the sums are complete).
fn add_upper_product(
    c: &mut nalgebra::DMatrixViewMut<f64>,
    at: &nalgebra::DMatrixView<f64>,
    b: &nalgebra::DMatrixView<f64>,
) {
    let n = c.ncols();
    let mut c0 = 0;
    while c0 < n {
        let w = PANEL.min(n - c0);
        c.view_mut((0, c0), (c0 + w, w))
            .gemm(1.0, &at.rows(0, c0 + w), &b.columns(c0, w), 1.0);
        c0 += w;
    }
}

/// H + λ·max(diag(H), ε) on the diagonal.
fn damped(mut h: DMatrix<f64>, damping: f64) -> DMatrix<f64> {
    damp_in_place(&mut h, damping);
    h
}

fn damp_in_place(h: &mut DMatrix<f64>, damping: f64) {
    for a in 0..h.nrows() {
        h[(a, a)] += damping * h[(a, a)].max(DIAG_FLOOR) + 1e-12;
    }
}

/// Where the per-frame blocks are non-zero (module docs, "Sparse
/// elimination"), from the layout; built once per step.
struct Sparsity {
    /// Frame column → its row in the leaves-first order (bones in reverse
    /// tree order, so every bone's ancestors come after it).
    perm: Vec<usize>,
    /// Per bone: the leaves-first rows of its chain (its own dofs and its
    /// ancestors'), increasing.
    chain: Vec<Vec<usize>>,
    /// Bones with markers, each one's first marker column and marker
    /// count (its markers' columns are contiguous, `Layout`).
    with_markers: Vec<usize>,
    first: Vec<usize>,
    count: Vec<usize>,
    /// Per bone: its markers (k, in column order) and the number of joint
    /// columns (offsets, axes) of its chain.
    markers: Vec<Vec<usize>>,
    joint_count: Vec<usize>,
    /// Per bone with markers in its subtree: (first leaves-first row of its
    /// dofs, its dof count, first marker column of its subtree, their
    /// count): the rows of Y_i whose marker columns are non-zero there.
    blocks: Vec<(usize, usize, usize, usize)>,
}

impl Sparsity {
    fn new(l: &Layout) -> Sparsity {
        let nb = l.bones.len();
        let mut perm = vec![0; l.n_frame];
        let mut next = 0;
        for bl in l.bones.iter().rev() {
            for a in 0..bl.frame_dofs() {
                perm[bl.frame_col + a] = next;
                next += 1;
            }
        }
        let ancestors = |b: usize| {
            let mut out = vec![b];
            while let Some(p) = l.bones[*out.last().expect("non-empty")].parent {
                out.push(p);
            }
            out
        };
        let pm = &perm;
        let chain = (0..nb)
            .map(|b| {
                let mut rows: Vec<usize> = ancestors(b)
                    .into_iter()
                    .flat_map(|c| {
                        let bl = &l.bones[c];
                        (0..bl.frame_dofs()).map(move |a| pm[bl.frame_col + a])
                    })
                    .collect();
                rows.sort_unstable();
                rows
            })
            .collect();
        let mut count = vec![0; nb];
        let mut first = vec![usize::MAX; nb];
        let mut slot = vec![0; l.marker_bone.len()];
        for (k, &b) in l.marker_bone.iter().enumerate() {
            slot[k] = count[b];
            first[b] = first[b].min(l.marker_col[k]);
            count[b] += 1;
        }
        // Each subtree's marker columns: contiguous by construction (Layout).
        let mut blocks = Vec::new();
        for (c, bl) in l.bones.iter().enumerate() {
            let cols: Vec<usize> = (0..l.marker_bone.len())
                .filter(|&k| ancestors(l.marker_bone[k]).contains(&c))
                .map(|k| l.marker_col[k])
                .collect();
            let (Some(&lo), Some(&hi)) = (cols.iter().min(), cols.iter().max()) else {
                continue;
            };
            assert_eq!(
                hi + 3 - lo,
                3 * cols.len(),
                "subtree marker columns contiguous (Layout)"
            );
            let dofs = bl.frame_dofs();
            blocks.push((perm[bl.frame_col], dofs, lo, 3 * cols.len()));
        }
        for (k, &b) in l.marker_bone.iter().enumerate() {
            assert_eq!(
                l.marker_col[k],
                first[b] + 3 * slot[k],
                "marker columns grouped by bone (Layout)"
            );
        }
        let mut markers = vec![Vec::new(); nb];
        for (k, &b) in l.marker_bone.iter().enumerate() {
            markers[b].push(k);
        }
        for m in &mut markers {
            m.sort_by_key(|&k| l.marker_col[k]);
        }
        let joint_count = (0..nb)
            .map(|b| {
                ancestors(b)
                    .iter()
                    .map(|&c| {
                        let bl = &l.bones[c];
                        2 * bl.axis_col.is_some() as usize
                            + 3 * bl.offset_col.is_some() as usize
                            + 6 * bl.flex_col.is_some() as usize
                    })
                    .sum()
            })
            .collect();
        Sparsity {
            perm,
            chain,
            with_markers: (0..nb).filter(|&b| count[b] > 0).collect(),
            first,
            count,
            markers,
            joint_count,
            blocks,
        }
    }
}

/// One frame group's buffers, allocated once per group and step.
struct Work {
    /// H_i (leaves-first), then its Cholesky factor.
    h: DMatrix<f64>,
    /// g_i (leaves-first), then z_i = L⁻¹g_i.
    g: DVector<f64>,
    /// W_i (N×ns, leaves-first rows), then Y_i = L⁻¹W_i; and Y_iᵀ.
    y: DMatrix<f64>,
    yt: DMatrix<f64>,
    rows: MarkerRows,
    /// With δs (the back-substitution, u = J_s δs per marker): J_fᵀr
    /// (leaves-first), Σ rᵀu and Σ |u|² over the frame's markers.
    gr: DVector<f64>,
    ru: f64,
    uu: f64,
    /// g_i + W_i δs and the damping added to H_i's diagonal.
    gd: DVector<f64>,
    dd: DVector<f64>,
    /// Per bone: its markers' stacked rows and their products.
    bones: Vec<BoneWork>,
}

/// One bone's stacked marker rows (3 per marker, zero when not seen) on
/// its F frame columns and S joint columns, and their products.
struct BoneWork {
    fcols: Vec<usize>,
    jcols: Vec<usize>,
    visible: Vec<bool>,
    /// Per marker: its rows on its own offset (R_b, times the row factor).
    jm: Vec<Matrix3<f64>>,
    r: DVector<f64>,
    /// With δs (the back-substitution): r before J_s δs is added.
    r0: DVector<f64>,
    jf: DMatrix<f64>,
    jj: DMatrix<f64>,
}

impl Work {
    fn new(l: &Layout, sp: &Sparsity) -> Work {
        let n = l.n_frame;
        let bones = (0..l.bones.len())
            .map(|b| {
                let (m, f, s) = (3 * sp.count[b], sp.chain[b].len(), sp.joint_count[b]);
                BoneWork {
                    fcols: vec![0; f],
                    jcols: vec![0; s],
                    visible: vec![false; sp.count[b]],
                    jm: vec![Matrix3::identity(); sp.count[b]],
                    r: DVector::zeros(m),
                    r0: DVector::zeros(m),
                    jf: DMatrix::zeros(m, f),
                    jj: DMatrix::zeros(m, s),
                }
            })
            .collect();
        Work {
            h: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
            y: DMatrix::zeros(n, l.n_shared),
            yt: DMatrix::zeros(l.n_shared, n),
            rows: MarkerRows::default(),
            gr: DVector::zeros(n),
            ru: 0.0,
            uu: 0.0,
            gd: DVector::zeros(n),
            dd: DVector::zeros(n),
            bones,
        }
    }
}

/// Σ Y_iᵀY_i (upper triangle until summed), Σ Y_iᵀz_i, the data part of
/// H_ss and g_s, and the max norm of the frame gradients.
struct Sums {
    yty: DMatrix<f64>,
    ytz: DVector<f64>,
    hss: DMatrix<f64>,
    gs: DVector<f64>,
    gmax: f64,
}

impl Sums {
    fn new(ns: usize) -> Sums {
        Sums {
            yty: DMatrix::zeros(ns, ns),
            ytz: DVector::zeros(ns),
            hss: DMatrix::zeros(ns, ns),
            gs: DVector::zeros(ns),
            gmax: 0.0,
        }
    }

    fn add(&mut self, o: &Sums) {
        self.yty += &o.yty;
        self.ytz += &o.ytz;
        self.hss += &o.hss;
        self.gs += &o.gs;
        self.gmax = self.gmax.max(o.gmax);
    }
}

impl Problem for BodyProblem<'_> {
    type State = BodyState;
    type Step = BodyStep;

    fn cost(&self, x: &BodyState) -> f64 {
        let groups = FrameGroups::new(self.positions.frames());
        let parts: Vec<f64> = groups
            .groups
            .par_iter()
            .map(|r| r.clone().map(|i| self.frame_cost(x, i)).sum())
            .collect();
        let priors: f64 = self
            .priors
            .iter()
            .map(|p| 0.5 * p.residual(x).norm_squared())
            .sum();
        parts.iter().sum::<f64>() + priors
    }

    fn solve_step(&mut self, x: &BodyState, damping: f64) -> Option<BodyStep> {
        let (l, nf) = (self.layout, self.positions.frames());
        let sp = Sparsity::new(l);
        let groups = FrameGroups::new(nf);
        let parts: Vec<Option<Sums>> = groups
            .groups
            .par_iter()
            .map(|range| {
                let mut ws = Work::new(l, &sp);
                let mut acc = Sums::new(l.n_shared);
                for i in range.clone() {
                    self.eliminate_frame(x, i, damping, &sp, &mut ws, &mut acc)?;
                }
                Some(acc)
            })
            .collect();
        let mut acc = Sums::new(l.n_shared);
        for p in parts {
            acc.add(&p?);
        }
        symmetrize_from_upper(&mut acc.yty);
        symmetrize_from_upper(&mut acc.hss);
        self.add_priors(x, &mut acc.hss, &mut acc.gs);
        let ds = solve_reduced(&damped(acc.hss, damping), &acc.gs, &acc.yty, &acc.ytz)?;
        let gradient = acc.gmax.max(acc.gs.amax());
        self.back_substitution(x, damping, &sp, ds, gradient)
    }

    fn apply(&self, x: &BodyState, step: &BodyStep) -> (BodyState, f64) {
        let y = apply_step(self.layout, x, &step.df, step.ds.as_slice());
        let norm = (step.df.iter().map(|v| v * v).sum::<f64>() + step.ds.norm_squared()).sqrt();
        (y, norm)
    }

    fn norm(&self, x: &BodyState) -> f64 {
        let s: f64 = x
            .shared
            .offsets
            .iter()
            .map(|v| v.norm_squared())
            .sum::<f64>()
            + x.shared
                .markers
                .iter()
                .map(|v| v.norm_squared())
                .sum::<f64>()
            + x.frames.root.iter().map(|v| v.norm_squared()).sum::<f64>();
        s.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::joints::JointOptions;
    use crate::kinematic::init::{initialise, InitOptions};
    use crate::kinematic::skeleton::JointModel;
    use crate::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
    use nalgebra::UnitQuaternion;

    /// The arm chain with its elbow as `elbow` and a perturbed state.
    fn arm(elbow: JointModel) -> (crate::kinematic::init::Init, Positions) {
        let c = synthetic_chain(&ChainOptions {
            kind: ChainKind::Arm,
            frames: 20,
            noise_mm: 2.0,
            ..Default::default()
        })
        .unwrap();
        let joints = [JointModel::Free, JointModel::Spherical, elbow];
        let spec = c.body_spec(|s| joints[s]);
        let o = JointOptions::default();
        let mut init = initialise(
            &c.positions,
            &spec,
            &InitOptions {
                joints: &o,
                hip_prior_weight: 0.0,
                marker_prior_weight: 0.0,
                mm_per_unit: 1.0,
                widths: &Default::default(),
            },
        )
        .unwrap();
        // Move away from the initialisation so that every term matters.
        let s = &mut init.state;
        for (k, q) in s.frames.quats.iter_mut().enumerate() {
            *q *= UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.07) * (k % 3) as f64);
        }
        for a in s.frames.angles.iter_mut() {
            a[0] += 0.2;
            a[1] += 0.1;
        }
        s.shared.axes[2] = nalgebra::Unit::new_normalize(
            s.shared.axes[2].into_inner() + Vector3::new(0.1, 0.2, -0.1),
        );
        (init, c.positions)
    }

    /// `init` with lax joints of weight 0.7 and non-zero laxity
    /// translations (params, "Joint laxity").
    fn lax(mut init: crate::kinematic::init::Init) -> crate::kinematic::init::Init {
        init.layout = init.layout.with_laxity(0.7);
        let n = init.state.frames.root.len() * init.layout.bones.len();
        init.state.frames.lax = (0..n)
            .map(|k| Vector3::new(1.5, -2.0, 0.5) * ((k % 5) as f64 - 2.0))
            .collect();
        init
    }

    /// `init` with hinge centres moving with flexion along a non-zero path
    /// (params, "Centre translation with flexion") and its ridge prior.
    fn flexing(mut init: crate::kinematic::init::Init) -> crate::kinematic::init::Init {
        init.layout = init.layout.with_flexion_translation();
        for b in 0..init.layout.bones.len() {
            if init.layout.bones[b].flex_col.is_some() {
                init.state.shared.flexion[b] =
                    [Vector3::new(3.0, -8.0, 2.0), Vector3::new(-1.0, 2.5, 4.0)];
                for j in 0..2 {
                    init.priors.push(Prior {
                        terms: vec![(Ref::Flexion(b, j), Matrix3::identity())],
                        target: Vector3::zeros(),
                        weight: 0.3,
                    });
                }
            }
        }
        init
    }

    fn check_jacobian(elbow: JointModel, laxity: bool, flexion: bool) {
        let (mut init, _) = arm(elbow);
        if flexion {
            init = flexing(init);
            assert_eq!(init.layout.flexes(), elbow != JointModel::Spherical);
        }
        if laxity {
            init = lax(init);
            // Only hinges are lax: the arm's elbow here.
            assert_eq!(init.layout.lax(), elbow != JointModel::Spherical);
        }
        let (l, x) = (&init.layout, &init.state);
        let (i, h) = (3, 1e-6);
        let p0 = pose(l, x, i);
        let mut rows = MarkerRows::default();
        for k in 0..l.marker_bone.len() {
            let x0 = marker_rows(l, x, &p0, i, k, Some(&mut rows));
            let nframes = x.frames.root.len();
            let check = |col: usize, shared: bool, v: &Vector3<f64>| {
                let mut df = vec![0.0; nframes * l.n_frame];
                let mut ds = vec![0.0; l.n_shared];
                if shared {
                    ds[col] = h;
                } else {
                    df[i * l.n_frame + col] = h;
                }
                let y = apply_step(l, x, &df, &ds);
                let x1 = marker_rows(l, &y, &pose(l, &y, i), i, k, None);
                let fd = (x1 - x0) / h;
                assert!(
                    (fd - v).norm() < 1e-4 * (1.0 + v.norm()),
                    "{elbow:?} marker {k} col {col} shared {shared}: {fd} vs {v}"
                );
            };
            for (c, v) in rows.frame.clone() {
                check(c, false, &v);
            }
            for (c, v) in rows.shared.clone() {
                check(c, true, &v);
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for elbow in [JointModel::Spherical, JointModel::Hinge, JointModel::Hinge2] {
            for (laxity, flexion) in [(false, false), (true, false), (false, true), (true, true)] {
                check_jacobian(elbow, laxity, flexion);
            }
        }
    }

    /// The synthetic humanoid (15 bones, a branched tree, gaps) at its
    /// initialisation, perturbed like `arm`.
    fn humanoid(frames: usize) -> (crate::kinematic::init::Init, Positions) {
        use crate::synth::humanoid::{synthetic_humanoid, HumanoidOptions};
        let h = synthetic_humanoid(&HumanoidOptions {
            frames,
            gaps: 3,
            ..Default::default()
        })
        .unwrap();
        let o = JointOptions::default();
        let mut init = initialise(
            &h.positions,
            &h.spec,
            &InitOptions {
                joints: &o,
                hip_prior_weight: 0.05,
                marker_prior_weight: 0.05,
                mm_per_unit: 1.0,
                widths: &Default::default(),
            },
        )
        .unwrap();
        for (k, q) in init.state.frames.quats.iter_mut().enumerate() {
            *q *=
                UnitQuaternion::from_scaled_axis(Vector3::new(0.03, -0.02, 0.05) * (k % 3) as f64);
        }
        (init, h.positions)
    }

    /// The full damped normal equations (every frame's columns, then the
    /// shared ones), built from the rows and solved densely.
    fn dense_kkt(p: &BodyProblem, x: &BodyState, damping: f64) -> DVector<f64> {
        let l = p.layout;
        let nf = p.positions.frames();
        let total = nf * l.n_frame + l.n_shared;
        let mut h = DMatrix::<f64>::zeros(total, total);
        let mut g = DVector::<f64>::zeros(total);
        let mut add = |cols: &[(usize, Vector3<f64>)], r: &Vector3<f64>| {
            for (a, va) in cols {
                g[*a] += va.dot(r);
                for (b, vb) in cols {
                    h[(*a, *b)] += va.dot(vb);
                }
            }
        };
        let mut rows = MarkerRows::default();
        for i in 0..nf {
            let ps = pose(l, x, i);
            for k in 0..l.marker_bone.len() {
                let Some(y) = p.positions.get(i, l.marker_column[k]) else {
                    continue;
                };
                let mut r = marker_rows(l, x, &ps, i, k, Some(&mut rows)) - y;
                p.weigh(i, k, &mut r, Some(&mut rows));
                let cols: Vec<(usize, Vector3<f64>)> = rows
                    .frame
                    .iter()
                    .map(|(c, v)| (i * l.n_frame + c, *v))
                    .chain(rows.shared.iter().map(|(c, v)| (nf * l.n_frame + c, *v)))
                    .collect();
                add(&cols, &r);
            }
            // The laxity rows w·d_b, written out here independently of
            // `laxity_rows`.
            let w = l.laxity_weight;
            for (b, bl) in l.bones.iter().enumerate() {
                let Some(lc) = bl.lax_col else { continue };
                let cols: Vec<(usize, Vector3<f64>)> = (0..3)
                    .map(|a| (i * l.n_frame + lc + a, Vector3::ith(a, w)))
                    .collect();
                add(&cols, &(x.frames.lax[i * l.bones.len() + b] * w));
            }
        }
        for pr in &p.priors {
            let cols: Vec<(usize, Vector3<f64>)> = pr
                .columns(l)
                .into_iter()
                .map(|(c, v)| (nf * l.n_frame + c, v))
                .collect();
            add(&cols, &pr.residual(x));
        }
        let h = damped(h, damping);
        -h.cholesky().expect("positive definite").solve(&g)
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max)
    }

    /// Row factors that are not rotations, nor symmetric, nor the same for
    /// every frame and marker.
    fn some_factors(markers: usize, frames: usize) -> RowFactors {
        let s = (0..markers * frames)
            .map(|n| {
                let t = n as f64;
                Matrix3::new(
                    1.2 + 0.3 * (0.7 * t).sin(),
                    0.2 * (1.3 * t).cos(),
                    -0.1,
                    0.05 * (t + 1.0).sin(),
                    0.6 + 0.2 * (0.4 * t).cos(),
                    0.3,
                    0.0,
                    -0.15 * (0.9 * t).sin(),
                    0.9,
                )
            })
            .collect();
        RowFactors { markers, s }
    }

    #[test]
    fn sparse_step_equals_the_dense_elimination_and_a_dense_solve() {
        let with_lax = |(init, pos)| (lax(init), pos);
        let cases = [
            arm(JointModel::Hinge2),
            arm(JointModel::Spherical),
            humanoid(12),
            with_lax(arm(JointModel::Hinge2)),
            with_lax(humanoid(12)),
            (flexing(arm(JointModel::Hinge).0), arm(JointModel::Hinge).1),
            (flexing(humanoid(12).0), humanoid(12).1),
        ];
        let factors: Vec<RowFactors> = cases
            .iter()
            .map(|(init, pos)| some_factors(init.layout.marker_bone.len(), pos.frames()))
            .collect();
        for (c, ((init, pos), f)) in cases
            .iter()
            .flat_map(|case| [(case, None), (case, Some(()))])
            .zip(factors.iter().flat_map(|f| [f, f]))
            .map(|((case, w), f)| (case, w.map(|_| f)))
            .enumerate()
        {
            let mut p = BodyProblem {
                layout: &init.layout,
                positions: pos,
                priors: init.priors.clone(),
                factors: f,
            };
            let x = &init.state;
            for damping in [1e-6, 1e-2, 10.0] {
                let dense = p.solve_step_dense(x, damping).unwrap();
                let sparse = p.solve_step(x, damping).unwrap();
                let all: Vec<f64> = dense.df.iter().chain(dense.ds.iter()).copied().collect();
                let scale = all.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
                let tol = 1e-9 * scale.max(1e-12);
                assert!(scale > 0.0, "case {c}: a zero step tests nothing");
                let (ef, es) = (
                    max_diff(&sparse.df, &dense.df),
                    max_diff(sparse.ds.as_slice(), dense.ds.as_slice()),
                );
                assert!(
                    ef < tol && es < tol,
                    "case {c} λ {damping}: frames {ef:.3e}, shared {es:.3e}, scale {scale:.3e}"
                );
                let rel = (sparse.predicted - dense.predicted).abs() / dense.predicted.abs();
                assert!(rel < 1e-9, "case {c} λ {damping}: predicted {rel:.3e}");
                assert!((sparse.gradient - dense.gradient).abs() <= 1e-12 * dense.gradient);
                let kkt = dense_kkt(&p, x, damping);
                let e = max_diff(&all, kkt.as_slice());
                assert!(
                    e < 1e-7 * scale,
                    "case {c} λ {damping}: against the dense KKT {e:.3e} (scale {scale:.3e})"
                );
            }
        }
    }

    /// The panelled product fills the upper triangle of aᵀa exactly as
    /// the full GEMM (sizes around PANEL, the joint block's 44 and an
    /// inner size under nalgebra's small-matrix threshold).
    #[test]
    fn upper_product_matches_the_full_product_on_the_upper_triangle() {
        let mut rng = crate::synth::SplitMix64::new(3);
        for (n, k) in [(1, 3), (15, 6), (16, 48), (17, 2), (44, 48), (123, 6)] {
            let a = DMatrix::from_fn(k, n, |_, _| rng.uniform(-1.0, 1.0));
            let at = a.transpose();
            let mut c = DMatrix::from_fn(n, n, |_, _| rng.uniform(-1.0, 1.0));
            let full = &c + &at * &a;
            add_upper_product(
                &mut c.view_mut((0, 0), (n, n)),
                &at.rows(0, n),
                &a.columns(0, n),
            );
            for j in 0..n {
                for i in 0..=j {
                    let e = (c[(i, j)] - full[(i, j)]).abs();
                    assert!(e < 1e-12 * k as f64, "n {n} k {k} ({i}, {j}): {e:.3e}");
                }
            }
        }
    }

    #[test]
    fn step_decreases_the_cost_as_predicted() {
        let (init, pos) = arm(JointModel::Hinge2);
        let f = some_factors(init.layout.marker_bone.len(), pos.frames());
        for factors in [None, Some(&f)] {
            step_decreases(&init, &pos, factors);
        }
        step_decreases(&lax(init), &pos, Some(&f));
        step_decreases(&flexing(arm(JointModel::Hinge2).0), &pos, None);
    }

    fn step_decreases(
        init: &crate::kinematic::init::Init,
        pos: &Positions,
        factors: Option<&RowFactors>,
    ) {
        let mut p = BodyProblem {
            layout: &init.layout,
            positions: pos,
            priors: init.priors.clone(),
            factors,
        };
        let x = init.state.clone();
        let c0 = p.cost(&x);
        let step = p.solve_step(&x, 1e-8).unwrap();
        let (y, _) = p.apply(&x, &step);
        let c1 = p.cost(&y);
        // Far from the minimum the Gauss-Newton step is not exact, but the
        // decrease and its prediction agree to first order.
        assert!(c1 < c0, "{c1} !< {c0}");
        let small = p.solve_step(&x, 1e3).unwrap();
        let (z, _) = p.apply(&x, &small);
        let ratio = (c0 - p.cost(&z)) / small.predicted_decrease();
        assert!((ratio - 1.0).abs() < 0.05, "gain ratio {ratio}");
    }
}
