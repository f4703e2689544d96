//! The articulated fit as one `solver::Problem`: residuals, Jacobians and
//! the Schur step (`solver::dynamic`).
//!
//! **Residuals.** For marker k on bone b, visible at frame i:
//! r = p_b(i) + R_b(i) m_k − y_k(i) (forward kinematics of
//! `skeleton`, p_b and R_b the bone's world origin and rotation). Missing
//! samples have no residual. Plus linear rows on the shared parameters
//! (`Prior`): the gauge rows and the hip-regression prior (`fit`).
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
//! only if one is an ancestor of the other) factors without fill and L⁻¹
//! keeps a vector on chain(b) on chain(b). So, with Y = L⁻¹W, z = L⁻¹g:
//! the joint columns (offsets, axes; n_j ≈ 44 on CMU) are formed densely
//! (Y_J, N×n_j); a bone's marker columns only on its chain rows
//! (Y_b, d_b×3m_b, `dynamic::solve_lower_on_rows`); and
//! Σ YᵀY is summed block by block: Y_JᵀY_J, Y_J[chain b]ᵀY_b, and
//! Y_bᵀY_c on the rows of chain(lca(b, c)), which is the common suffix of
//! both chains. The same sums as the dense Y_iᵀY_i (N×ns, ns ≈ 167 on
//! CMU), without the products of zeros: per CMU frame ≈ 2.5e5 multiply-adds
//! instead of ≈ 1.4e6. One pass over the markers builds H_i, g_i, W_i and
//! the data part of H_ss, g_s; the buffers are allocated once per frame
//! group (`Work`).

use crate::kinematic::params::{
    apply_step, local_rotation, rot, tangent_basis, BodyState, Kind, Layout,
};
use crate::markers::Positions;
#[cfg(test)]
use crate::solver::dynamic::{back_substitute, eliminate, FrameBlock};
use crate::solver::dynamic::{solve_lower_on_rows, solve_reduced, symmetrize_from_upper};
use crate::solver::schur::FrameGroups;
use crate::solver::{DampedStep, Problem};
use nalgebra::{Cholesky, DMatrix, DVector, Matrix3, Vector3};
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
            Some(par) => (p.r[par], p.p[par] + p.r[par] * x.shared.offsets[b]),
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
        Kind::Hinge => j
            .frame
            .push((f0, (rp * x.shared.axes[c].into_inner()).cross(d))),
        Kind::Hinge2 => {
            j.frame
                .push((f0, (rp * x.shared.axes[c].into_inner()).cross(d)));
            j.frame
                .push((f0 + 1, (r * x.shared.seconds[c].into_inner()).cross(d)));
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
    let _ = i;
}

/// Which shared 3-vector a prior term reads.
#[derive(Clone, Copy, Debug)]
pub enum Ref {
    Offset(usize),
    Marker(usize),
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
        }
    }
    fn col(r: Ref, l: &Layout) -> usize {
        match r {
            Ref::Offset(b) => l.bones[b].offset_col.expect("prior on the root offset"),
            Ref::Marker(k) => l.marker_col[k],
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
            let xw = marker_rows(l, x, &pose, i, k, Some(&mut rows));
            f(&(xw - y), &rows);
        }
    }

    /// ½ Σ r² of frame i.
    fn frame_cost(&self, x: &BodyState, i: usize) -> f64 {
        let l = self.layout;
        let pose = pose(l, x, i);
        (0..l.marker_bone.len())
            .filter_map(|k| {
                let y = self.positions.get(i, l.marker_column[k])?;
                Some(0.5 * (marker_rows(l, x, &pose, i, k, None) - y).norm_squared())
            })
            .sum()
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
        Some((di, rj, jj))
    }

    /// Frame i's share of the reduced system, block-sparse (module docs,
    /// "Sparse elimination"): H_i (leaves-first order), g_i, the joint
    /// columns of W_i densely and each bone's marker columns on its chain
    /// rows only, then Σ Y_iᵀY_i and Σ Y_iᵀz_i on the blocks they touch
    /// (upper triangle), and the data part of H_ss, g_s.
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
        ws.clear();
        let pose = pose(l, x, i);
        for k in 0..l.marker_bone.len() {
            let Some(y) = self.positions.get(i, l.marker_column[k]) else {
                continue;
            };
            let r = marker_rows(l, x, &pose, i, k, Some(&mut ws.rows)) - y;
            let b = l.marker_bone[k];
            let t = 3 * sp.slot_of_marker[k];
            let rows = &ws.rows;
            let (own, joint) = rows.shared.split_at(3);
            let yb = &mut ws.yb[b];
            for (ca, va) in &rows.frame {
                let pa = sp.perm[*ca];
                ws.g[pa] += va.dot(&r);
                for (cb, vb) in &rows.frame {
                    ws.h[(pa, sp.perm[*cb])] += va.dot(vb);
                }
                let s = sp.slot[b][*ca];
                for (a, (_, us)) in own.iter().enumerate() {
                    yb[(s, t + a)] += va.dot(us);
                }
                for (cs, us) in joint {
                    ws.yj[(pa, *cs)] += va.dot(us);
                }
            }
            for (sa, ua) in &rows.shared {
                acc.gs[*sa] += ua.dot(&r);
                for (sb, ub) in &rows.shared {
                    acc.hss[(*sa, *sb)] += ua.dot(ub);
                }
            }
        }
        acc.gmax = acc.gmax.max(ws.g.amax());
        damp_in_place(&mut ws.h, damping);
        let h = std::mem::replace(&mut ws.h, DMatrix::zeros(0, 0));
        ws.h = Cholesky::new(h)?.unpack_dirty();
        let lf = &ws.h;
        lf.solve_lower_triangular_mut(&mut ws.yj);
        lf.solve_lower_triangular_mut(&mut ws.g);
        acc.yty
            .view_mut((0, 0), (nj, nj))
            .gemm_tr(1.0, &ws.yj, &ws.yj, 1.0);
        acc.ytz.rows_mut(0, nj).gemv_tr(1.0, &ws.yj, &ws.g, 1.0);
        for &b in &sp.with_markers {
            let ch = &sp.chain[b];
            solve_lower_on_rows(lf, ch, &mut ws.yb[b]);
            let (gb, zb) = (&mut ws.gather[b], &mut ws.zb[b]);
            for (a, &r) in ch.iter().enumerate() {
                zb[a] = ws.g[r];
                for j in 0..nj {
                    gb[(a, j)] = ws.yj[(r, j)];
                }
            }
        }
        for &b in &sp.with_markers {
            let (yb, c0, w) = (&ws.yb[b], sp.first[b], ws.yb[b].ncols());
            acc.yty
                .view_mut((0, c0), (nj, w))
                .gemm_tr(1.0, &ws.gather[b], yb, 1.0);
            acc.ytz.rows_mut(c0, w).gemv_tr(1.0, yb, &ws.zb[b], 1.0);
            for &c in sp.with_markers.iter().filter(|&&c| c >= b) {
                let yc = &ws.yb[c];
                let d = sp.common[b][c];
                let (ub, uc) = (yb.rows(yb.nrows() - d, d), yc.rows(yc.nrows() - d, d));
                acc.yty
                    .view_mut((c0, sp.first[c]), (w, yc.ncols()))
                    .gemm_tr(1.0, &ub, &uc, 1.0);
            }
        }
        Some(())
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
                    let (a, b) = self.frame_step_sparse(x, i, damping, sp, &ds, &mut ws, &mut out)?;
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
        ws.h.fill(0.0);
        ws.g.fill(0.0);
        let pose = pose(l, x, i);
        for k in 0..l.marker_bone.len() {
            let Some(y) = self.positions.get(i, l.marker_column[k]) else {
                continue;
            };
            let r = marker_rows(l, x, &pose, i, k, Some(&mut ws.rows)) - y;
            let rows = &ws.rows;
            let js: Vector3<f64> = rows.shared.iter().map(|(c, u)| u * ds[*c]).sum();
            let rhs = r + js;
            for (ca, va) in &rows.frame {
                let pa = sp.perm[*ca];
                ws.g[pa] += va.dot(&rhs);
                for (cb, vb) in &rows.frame {
                    ws.h[(pa, sp.perm[*cb])] += va.dot(vb);
                }
            }
        }
        damp_in_place(&mut ws.h, damping);
        let h = std::mem::replace(&mut ws.h, DMatrix::zeros(0, 0));
        let chol = Cholesky::new(h)?;
        chol.solve_mut(&mut ws.g);
        ws.h = chol.unpack_dirty();
        let start = out.len();
        out.extend(sp.perm.iter().map(|&p| -ws.g[p]));
        let di = &out[start..];
        let (mut rj, mut jj) = (0.0, 0.0);
        for k in 0..l.marker_bone.len() {
            let Some(y) = self.positions.get(i, l.marker_column[k]) else {
                continue;
            };
            let r = marker_rows(l, x, &pose, i, k, Some(&mut ws.rows)) - y;
            let rows = &ws.rows;
            let mut jd: Vector3<f64> = rows.shared.iter().map(|(c, u)| u * ds[*c]).sum();
            jd += rows
                .frame
                .iter()
                .map(|(c, v)| v * di[*c])
                .sum::<Vector3<f64>>();
            rj += r.dot(&jd);
            jj += jd.norm_squared();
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
    /// ancestors'), increasing; an ancestor's chain is a suffix of it.
    chain: Vec<Vec<usize>>,
    /// Per bone: frame column → its index in `chain[b]` (MAX off the chain).
    slot: Vec<Vec<usize>>,
    /// Per marker: its index among its bone's markers.
    slot_of_marker: Vec<usize>,
    /// Bones with markers, and each one's first marker column (its markers'
    /// columns are contiguous, `Layout`).
    with_markers: Vec<usize>,
    first: Vec<usize>,
    /// [b][c]: length of the chain of b and c's lowest common ancestor.
    common: Vec<Vec<usize>>,
    /// Markers per bone.
    count: Vec<usize>,
}

impl Sparsity {
    fn new(l: &Layout) -> Sparsity {
        let nb = l.bones.len();
        let mut perm = vec![0; l.n_frame];
        let mut next = 0;
        for bl in l.bones.iter().rev() {
            for a in 0..bl.kind.frame_dofs() {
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
        let mut chain = Vec::with_capacity(nb);
        let mut slot = Vec::with_capacity(nb);
        for b in 0..nb {
            let mut rows: Vec<usize> = ancestors(b)
                .into_iter()
                .flat_map(|c| {
                    let bl = &l.bones[c];
                    (0..bl.kind.frame_dofs()).map(move |a| bl.frame_col + a)
                })
                .map(|col| perm[col])
                .collect();
            rows.sort_unstable();
            let mut s = vec![usize::MAX; l.n_frame];
            for (col, &p) in perm.iter().enumerate() {
                if let Ok(a) = rows.binary_search(&p) {
                    s[col] = a;
                }
            }
            chain.push(rows);
            slot.push(s);
        }
        let mut count = vec![0; nb];
        let mut first = vec![usize::MAX; nb];
        let mut slot_of_marker = vec![0; l.marker_bone.len()];
        for (k, &b) in l.marker_bone.iter().enumerate() {
            slot_of_marker[k] = count[b];
            first[b] = first[b].min(l.marker_col[k]);
            count[b] += 1;
        }
        for (k, &b) in l.marker_bone.iter().enumerate() {
            assert_eq!(
                l.marker_col[k],
                first[b] + 3 * slot_of_marker[k],
                "marker columns grouped by bone (Layout)"
            );
        }
        let with_markers = (0..nb).filter(|&b| count[b] > 0).collect();
        let common = (0..nb)
            .map(|b| {
                let ab = ancestors(b);
                (0..nb)
                    .map(|c| {
                        let ac = ancestors(c);
                        let lca = *ab.iter().find(|a| ac.contains(a)).expect("one root");
                        chain[lca].len()
                    })
                    .collect()
            })
            .collect();
        Sparsity {
            perm,
            chain,
            slot,
            slot_of_marker,
            with_markers,
            first,
            common,
            count,
        }
    }
}

/// One frame group's buffers, allocated once per group and step.
struct Work {
    /// H_i (leaves-first), then its Cholesky factor.
    h: DMatrix<f64>,
    /// g_i (leaves-first), then z_i = L⁻¹g_i.
    g: DVector<f64>,
    /// W_i's joint columns (N×n_joint), then Y_i's.
    yj: DMatrix<f64>,
    /// Per bone: W_i's marker columns on its chain rows, then Y_i's.
    yb: Vec<DMatrix<f64>>,
    /// Per bone: Y_i's joint columns and z_i on its chain rows.
    gather: Vec<DMatrix<f64>>,
    zb: Vec<DVector<f64>>,
    rows: MarkerRows,
}

impl Work {
    fn new(l: &Layout, sp: &Sparsity) -> Work {
        let n = l.n_frame;
        let d = |b: usize| sp.chain[b].len();
        let nb = l.bones.len();
        Work {
            h: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
            yj: DMatrix::zeros(n, l.n_joint),
            yb: (0..nb)
                .map(|b| DMatrix::zeros(d(b), 3 * sp.count[b]))
                .collect(),
            gather: (0..nb).map(|b| DMatrix::zeros(d(b), l.n_joint)).collect(),
            zb: (0..nb).map(|b| DVector::zeros(d(b))).collect(),
            rows: MarkerRows::default(),
        }
    }

    fn clear(&mut self) {
        self.h.fill(0.0);
        self.g.fill(0.0);
        self.yj.fill(0.0);
        for y in &mut self.yb {
            y.fill(0.0);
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
    use crate::kinematic::skeleton::{BodySpec, BoneSpec, JointModel};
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
        let bones = (0..3)
            .map(|s| BoneSpec {
                name: c.segments[s].clone(),
                parent: c.parents[s],
                joint: joints[s],
                markers: c.markers[s]
                    .iter()
                    .map(|l| c.labels.iter().position(|x| x == l).unwrap())
                    .collect(),
            })
            .collect();
        let spec = BodySpec {
            bones,
            labels: c.labels.clone(),
        };
        let o = JointOptions::default();
        let mut init = initialise(
            &c.positions,
            &spec,
            &InitOptions {
                joints: &o,
                hip_prior_weight: 0.0,
                marker_prior_weight: 0.0,
                mm_per_unit: 1.0,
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

    fn check_jacobian(elbow: JointModel) {
        let (init, _) = arm(elbow);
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
            check_jacobian(elbow);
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
            },
        )
        .unwrap();
        for (k, q) in init.state.frames.quats.iter_mut().enumerate() {
            *q *= UnitQuaternion::from_scaled_axis(Vector3::new(0.03, -0.02, 0.05) * (k % 3) as f64);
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
                let r = marker_rows(l, x, &ps, i, k, Some(&mut rows)) - y;
                let cols: Vec<(usize, Vector3<f64>)> = rows
                    .frame
                    .iter()
                    .map(|(c, v)| (i * l.n_frame + c, *v))
                    .chain(rows.shared.iter().map(|(c, v)| (nf * l.n_frame + c, *v)))
                    .collect();
                add(&cols, &r);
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
        a.iter().zip(b).map(|(u, v)| (u - v).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn sparse_step_equals_the_dense_elimination_and_a_dense_solve() {
        let cases = [
            arm(JointModel::Hinge2),
            arm(JointModel::Spherical),
            humanoid(12),
        ];
        for (c, (init, pos)) in cases.iter().enumerate() {
            let mut p = BodyProblem {
                layout: &init.layout,
                positions: pos,
                priors: init.priors.clone(),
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
                assert!(ef < tol && es < tol, "case {c} λ {damping}: frames {ef:.3e}, shared {es:.3e}, scale {scale:.3e}");
                let rel = (sparse.predicted - dense.predicted).abs() / dense.predicted.abs();
                assert!(rel < 1e-9, "case {c} λ {damping}: predicted {rel:.3e}");
                assert!((sparse.gradient - dense.gradient).abs() <= 1e-12 * dense.gradient);
                let kkt = dense_kkt(&p, x, damping);
                let e = max_diff(&all, kkt.as_slice());
                assert!(e < 1e-7 * scale, "case {c} λ {damping}: against the dense KKT {e:.3e} (scale {scale:.3e})");
            }
        }
    }

    #[test]
    fn step_decreases_the_cost_as_predicted() {
        let (init, pos) = arm(JointModel::Hinge2);
        let mut p = BodyProblem {
            layout: &init.layout,
            positions: &pos,
            priors: init.priors.clone(),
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
