//! The quadratic segment model as a `solver::Problem`: its cost (eq. 25
//! plus the prior toward rigid), the damped step by Schur elimination of
//! the per-frame blocks (`solver::schur`), and how a step is applied and
//! projected onto the bounds.

use super::gauge::{constraints, gauge_centre, state_norm};
use super::jacobian::{linearise, row_patterns, RowGram, RowPattern};
use super::structured::{mono_table, monomial_matrix, CouplingFactor, NC};
use super::{FrameSys, LmSettings, Mf, Vf, DAMP_FLOOR, NF};
use crate::fit::coeffs::{bounds, project};
use crate::fit::data::{Samples, State};
use crate::fit::linalg::exp_so3;
use crate::fit::{basis, deformation_matrix, GAMMA_33, RIGID_COEFFICIENTS};
use crate::solver::schur::{
    model_decrease, project_out, solve_reduced, BatchedCoupling, FrameGroups, Reduced,
    SharedBasisCoupling,
};
use crate::solver::{DampedStep, Problem};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

/// Keep the per-frame factors between the two passes of a step while they
/// take at most this many bytes (≈ 5 kB per frame: 13,000 frames); longer
/// takes recompute each frame's system in the back-substitution (one more
/// linearisation and 24×24 Cholesky per frame and step) so that memory
/// stays O(1) per frame beyond the data and the state.
pub(super) const FACTOR_BUDGET: usize = 64 << 20;

pub(super) struct SegmentProblem<'a> {
    pub s: &'a Samples,
    pub set: &'a LmSettings,
    /// The solvable frames, in order.
    pub frames: Vec<usize>,
    pub groups: FrameGroups,
    /// 3P + 1 shared parameters: the rest shape and σ.
    pub ns: usize,
    /// Keep the frame factors between the passes (see `FACTOR_BUDGET`).
    pub store: bool,
    /// One slot per solvable frame when `store`, else empty.
    pub ws: Vec<FrameSys>,
}

/// What one frame's linearisation shares with every other frame of a pass.
pub(super) struct Pass<'a> {
    pub st: &'a State,
    pub lambda: f64,
    /// Q⊗I₃ with Q = Σ_j φ_jφ_jᵀ over the rest shape (complete frames).
    pub qk: SMatrix<f64, 30, 30>,
    pub mono: [[usize; 4]; 10],
    pub rows: [RowPattern; 3],
}

/// Where a frame's coupling to the rest shape goes: rows of a batched
/// buffer (general path: W_i itself) or the factor N_i (structured path).
pub(super) enum Coupling<'b> {
    Rows {
        y: &'b mut DMatrix<f64>,
        row0: usize,
    },
    Factor(&'b mut CouplingFactor),
}

/// The shared block's own sums: H_ss per marker (3×3), its σ coupling and
/// σσ term, and the gradient g_s (3P + 1).
pub(super) struct ShapeSums {
    pub hss: Vec<Matrix3<f64>>,
    pub hsu: Vec<Vector3<f64>>,
    pub huu: f64,
    pub gs: DVector<f64>,
}

impl ShapeSums {
    fn new(np: usize, ns: usize) -> Self {
        ShapeSums {
            hss: vec![Matrix3::zeros(); np],
            hsu: vec![Vector3::zeros(); np],
            huu: 0.0,
            gs: DVector::zeros(ns),
        }
    }

    /// One sample of marker j: shape Jacobian `js`, σ column `u`, residual `r`.
    #[inline]
    pub fn add_sample(
        &mut self,
        j: usize,
        ns: usize,
        js: &Matrix3<f64>,
        u: &Vector3<f64>,
        r: &Vector3<f64>,
    ) {
        let jst = js.transpose();
        self.hss[j] += jst * js;
        self.hsu[j] += jst * u;
        self.huu += u.norm_squared();
        let gsj = jst * r;
        for c in 0..3 {
            self.gs[3 * j + c] += gsj[c];
        }
        self.gs[ns - 1] += u.dot(r);
    }

    fn add(&mut self, o: &ShapeSums) {
        for j in 0..self.hss.len() {
            self.hss[j] += o.hss[j];
            self.hsu[j] += o.hsu[j];
        }
        self.huu += o.huu;
        self.gs += &o.gs;
    }

    /// Diagonal entry a of H_ss (the σσ entry last).
    fn diag(&self, a: usize) -> f64 {
        if a / 3 < self.hss.len() {
            self.hss[a / 3][(a % 3, a % 3)]
        } else {
            self.huu
        }
    }
}

/// Everything one group of frames contributes to a step.
pub(super) struct GroupSum {
    /// −Σ Y_iᵀY_i and Σ Y_iᵀz_i of the general-path frames.
    pub red: Reduced,
    /// Σ N̄ᵀN̄ and Σ N̄ᵀz of the structured-path frames.
    pub basis: SharedBasisCoupling<NF, NC>,
    pub shape: ShapeSums,
    pub cost: f64,
    pub bounds_active: usize,
    pub gproj: f64,
}

impl GroupSum {
    fn new(np: usize, ns: usize) -> Self {
        GroupSum {
            red: Reduced::new(ns),
            basis: SharedBasisCoupling::new(),
            shape: ShapeSums::new(np, ns),
            cost: 0.0,
            bounds_active: 0,
            gproj: 0.0,
        }
    }

    fn add(&mut self, p: GroupSum) {
        self.red.add(p.red);
        self.shape.add(&p.shape);
        self.cost += p.cost;
        self.bounds_active += p.bounds_active;
        self.gproj = self.gproj.max(p.gproj);
        self.basis.add(&p.basis);
    }
}

/// A solved damped step.
pub(super) struct Step {
    pub frame_steps: Vec<Vf>,
    pub ds: DVector<f64>,
    pub predicted: f64,
    pub bounds_active: usize,
    pub gproj: f64,
}

impl DampedStep for Step {
    fn predicted_decrease(&self) -> f64 {
        self.predicted
    }
    fn gradient_max_norm(&self) -> f64 {
        self.gproj
    }
    fn bounds_active(&self) -> usize {
        self.bounds_active
    }
}

impl<'a> SegmentProblem<'a> {
    pub fn new(s: &'a Samples, set: &'a LmSettings) -> Self {
        let frames: Vec<usize> = s.valid_frames().collect();
        let groups = FrameGroups::new(frames.len());
        let store = frames.len() * std::mem::size_of::<FrameSys>() <= FACTOR_BUDGET;
        let ws = if store {
            vec![FrameSys::empty(); frames.len()]
        } else {
            Vec::new()
        };
        SegmentProblem {
            s,
            set,
            frames,
            groups,
            ns: 3 * s.markers + 1,
            store,
            ws,
        }
    }

    /// ½ Σ |e_ij|² (eq. 25) plus the prior, over the solvable frames.
    pub fn cost(&self, st: &State) -> f64 {
        let parts: Vec<f64> = self
            .groups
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

    pub fn pass<'s>(&self, st: &'s State, lambda: f64) -> Pass<'s> {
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
        Pass {
            st,
            lambda,
            qk,
            mono: mono_table(),
            rows: row_patterns(self.set.volume),
        }
    }

    /// Frame f takes the structured path (all markers visible).
    #[inline]
    pub fn complete(&self, f: usize) -> bool {
        !self.set.dense_schur && self.s.range(f).len() == self.s.markers
    }

    /// General path: JᵀJ (per-row Gram sums), the gradient and W_i summed
    /// per sample; W_i is added to rows `row0..row0+24` of `y`.
    fn general_frame(
        &self,
        pass: &Pass,
        f: usize,
        out: &mut GroupSum,
        sys: &mut FrameSys,
        y: &mut DMatrix<f64>,
        row0: usize,
    ) {
        let (st, ns) = (pass.st, self.ns);
        let d = deformation_matrix(&st.coef[f]);
        sys.chol.fill(0.0);
        sys.g.fill(0.0);
        let mut gram = RowGram::new();
        let mut wsig = Vf::zeros();
        for k in self.s.range(f) {
            let j = self.s.marker[k] as usize;
            let l = linearise(st, f, &d, &self.s.w[k], j, self.set.volume);
            let jft = l.jf.transpose();
            gram.add(&pass.rows, &l.jf);
            sys.g += jft * l.r;
            let wb = jft * l.js;
            let mut blk = y.fixed_view_mut::<NF, 3>(row0, 3 * j);
            blk += wb;
            wsig += jft * l.ju;
            out.shape.add_sample(j, ns, &l.js, &l.ju, &l.r);
            out.cost += 0.5 * l.r.norm_squared();
        }
        let mut col = y.fixed_view_mut::<NF, 1>(row0, ns - 1);
        col += wsig;
        gram.scatter(&pass.rows, &mut sys.chol);
    }

    /// Prior residuals √λ_i (c_k − c_rigid,k): per-frame diagonal terms of
    /// the frame block and gradient (no coupling).
    fn add_prior(&self, st: &State, f: usize, out: &mut GroupSum, h: &mut Mf, g: &mut Vf) {
        let pw = self.prior_weight(f);
        if pw > 0.0 {
            for k in 0..18 {
                if self.free(k) {
                    h[(6 + k, 6 + k)] += pw;
                    g[6 + k] += pw * (st.coef[f][k] - RIGID_COEFFICIENTS[k]);
                }
            }
            out.cost += self.prior_cost(st, f);
        }
    }

    /// The active set of frame f: fixed slots (the gauge-fixed rotation,
    /// the dependent Γ33) and coefficients at a bound whose gradient points
    /// outwards (projected LM, module docs).
    fn active_set(&self, st: &State, f: usize, g: &Vf, out: &mut GroupSum) -> [bool; NF] {
        let mut active = [true; NF];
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
            let gk = g[6 + k];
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
        active
    }

    /// Linearise frame f, add the prior, fix the active set, damp and factor
    /// its 24×24 block into `sys`; its coupling goes where `coupling` says
    /// (inactive rows zeroed). Shape-side sums go to `out`. False if the
    /// damped block is not positive definite.
    pub fn frame_factor(
        &self,
        pass: &Pass,
        f: usize,
        out: &mut GroupSum,
        sys: &mut FrameSys,
        mut coupling: Coupling,
    ) -> bool {
        let st = pass.st;
        match &mut coupling {
            Coupling::Factor(n) => {
                let d = deformation_matrix(&st.coef[f]);
                self.structured_frame(pass, f, &d, out, sys, n)
            }
            Coupling::Rows { y, row0 } => self.general_frame(pass, f, out, sys, y, *row0),
        }
        self.add_prior(st, f, out, &mut sys.chol, &mut sys.g);
        sys.active = self.active_set(st, f, &sys.g, out);
        let ns = self.ns;
        let gmax = sys.damp_and_factor(pass.lambda, DAMP_FLOOR, |a| match &mut coupling {
            Coupling::Factor(n) => n.row_mut(a).fill(0.0),
            Coupling::Rows { y, row0 } => y.view_mut((*row0 + a, 0), (1, ns)).fill(0.0),
        });
        match gmax {
            Some(g) => {
                out.gproj = out.gproj.max(g);
                true
            }
            None => false,
        }
    }

    /// Eliminate: linearise, damp and factor the frame blocks of one group
    /// into its reduced-system sums; the factors go to `keep` (one slot per
    /// frame of the group) if given.
    fn group_pass(
        &self,
        pass: &Pass,
        g: std::ops::Range<usize>,
        mut keep: Option<&mut [FrameSys]>,
    ) -> Option<GroupSum> {
        let mut out = GroupSum::new(self.s.markers, self.ns);
        let frames = &self.frames[g];
        let incomplete = frames.iter().any(|&f| !self.complete(f));
        let mut batch = BatchedCoupling::<NF>::new(self.ns, incomplete);
        let mut scratch = FrameSys::empty();
        let mut nfac = CouplingFactor::zeros();
        for (q, &f) in frames.iter().enumerate() {
            let sys = match keep.as_deref_mut() {
                Some(k) => &mut k[q],
                None => &mut scratch,
            };
            let complete = self.complete(f);
            let row0 = batch.row0();
            let coupling = if complete {
                Coupling::Factor(&mut nfac)
            } else {
                Coupling::Rows {
                    y: &mut batch.y,
                    row0,
                }
            };
            if !self.frame_factor(pass, f, &mut out, sys, coupling) {
                return None;
            }
            let z = sys.forward_gradient()?;
            if complete {
                if !out.basis.push(&sys.chol, &mut nfac, &z) {
                    return None;
                }
            } else {
                batch.push(&sys.chol, &z, &mut out.red);
            }
        }
        batch.flush(&mut out.red);
        Some(out)
    }

    /// W_i δ of frame f from kept factors (δ = [δs; δσ], `xds` = X δ for
    /// complete frames).
    fn coupling_times(
        &self,
        st: &State,
        f: usize,
        ds: &DVector<f64>,
        xds: &SVector<f64, NC>,
        pass: &Pass,
    ) -> Vf {
        use super::structured::{add_phi_kron, coupling_factor, frame_jacobian_factors};
        let d = deformation_matrix(&st.coef[f]);
        if self.complete(f) {
            let a = frame_jacobian_factors(st, f, &d, self.set.volume);
            let mut n = CouplingFactor::zeros();
            coupling_factor(st, &d, &a, &pass.mono, &mut n);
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

    /// Eliminate every group in parallel and sum them in group order.
    fn eliminate(&self, pass: &Pass, ws: &mut [FrameSys]) -> Option<GroupSum> {
        let parts: Vec<Option<GroupSum>> = if self.store {
            self.groups
                .groups
                .par_iter()
                .zip(ws.par_chunks_mut(self.groups.per))
                .map(|(g, k)| self.group_pass(pass, g.clone(), Some(k)))
                .collect()
        } else {
            self.groups
                .groups
                .par_iter()
                .map(|g| self.group_pass(pass, g.clone(), None))
                .collect()
        };
        let mut it = parts.into_iter();
        let mut tot = it.next()??;
        for p in it {
            tot.add(p?);
        }
        Some(tot)
    }

    /// The reduced matrix S = H_ss(damped) − Σ YᵀY − XᵀTX and its
    /// right-hand side −g_s + Σ Yᵀz + Xᵀv.
    fn reduced_system(
        &self,
        tot: GroupSum,
        xm: &DMatrix<f64>,
        lambda: f64,
    ) -> (DMatrix<f64>, DVector<f64>, ShapeSums) {
        let ns = self.ns;
        let (mut s, red_rhs) = tot.red.into_matrix(ns);
        let rhs_fast = tot.basis.reduce(xm, &mut s);
        let sh = tot.shape;
        for (j, b) in sh.hss.iter().enumerate() {
            for u in 0..3 {
                for v in 0..3 {
                    s[(3 * j + u, 3 * j + v)] += b[(u, v)];
                }
                s[(3 * j + u, ns - 1)] += sh.hsu[j][u];
                s[(ns - 1, 3 * j + u)] += sh.hsu[j][u];
            }
        }
        s[(ns - 1, ns - 1)] += sh.huu;
        for a in 0..ns {
            s[(a, a)] += lambda * sh.diag(a).max(DAMP_FLOOR);
        }
        let rhs = &red_rhs + &rhs_fast - &sh.gs;
        (s, rhs, sh)
    }

    /// Back-substitute every frame, δ_i = −L_iᵀ⁻¹L_i⁻¹(g_i + W_i δs) (with
    /// W_i δs = N_i (X δs) on complete frames), recomputing the factors that
    /// were not kept. Returns the frame steps and Σ gᵀδ, Σ δᵀ(λD)δ.
    fn back_substitute(
        &self,
        pass: &Pass,
        ds: &DVector<f64>,
        xds: &SVector<f64, NC>,
        ws: &[FrameSys],
    ) -> Option<Vec<(Vec<Vf>, f64, f64)>> {
        let (st, ns) = (pass.st, self.ns);
        self.groups
            .groups
            .par_iter()
            .enumerate()
            .map(|(gi, g)| {
                let first = gi * self.groups.per;
                let mut steps = Vec::with_capacity(g.len());
                let (mut gd, mut dd) = (0.0, 0.0);
                // Recompute mode: scratch sums and coupling rows.
                let mut scratch = GroupSum::new(if self.store { 0 } else { self.s.markers }, ns);
                let mut yc = DMatrix::<f64>::zeros(if self.store { 0 } else { NF }, ns);
                let mut owned = FrameSys::empty();
                let mut nfac = CouplingFactor::zeros();
                for (q, &f) in self.frames[g.clone()].iter().enumerate() {
                    let (sys, wd) = if self.store {
                        (&ws[first + q], self.coupling_times(st, f, ds, xds, pass))
                    } else {
                        yc.fill(0.0);
                        let complete = self.complete(f);
                        let coupling = if complete {
                            Coupling::Factor(&mut nfac)
                        } else {
                            Coupling::Rows {
                                y: &mut yc,
                                row0: 0,
                            }
                        };
                        if !self.frame_factor(pass, f, &mut scratch, &mut owned, coupling) {
                            return None;
                        }
                        let wd = if complete {
                            nfac * xds
                        } else {
                            Vf::from_iterator((&yc * ds).iter().copied())
                        };
                        (&owned, wd)
                    };
                    let dx = sys.back_substitute(wd);
                    let (a, b) = sys.decrease_terms(&dx);
                    gd += a;
                    dd += b;
                    steps.push(dx);
                }
                Some((steps, gd, dd))
            })
            .collect()
    }

    /// One damped step: eliminate → solve the reduced system with the gauge
    /// constraints → back-substitute (`solver::schur`).
    pub fn step(&self, st: &State, lambda: f64, ws: &mut [FrameSys]) -> Option<Step> {
        let pass = self.pass(st, lambda);
        let tot = self.eliminate(&pass, ws)?;
        let (bounds_active, gproj_frames) = (tot.bounds_active, tot.gproj);
        let xm = monomial_matrix(&st.shape);
        let (s, rhs, sh) = self.reduced_system(tot, &xm, lambda);
        let (ca, cc) = constraints(&st.shape, self.set.principal);
        let sol = solve_reduced(s, &rhs, &ca, &cc)?;
        let ds = sol.ds;
        // Projected shape gradient (constraint normals removed).
        let gproj = gproj_frames.max(project_out(&sh.gs, &ca).amax());
        let xds = &xm * &ds;
        let xds = SVector::<f64, NC>::from_column_slice(xds.as_slice());
        let per = self.back_substitute(&pass, &ds, &xds, ws)?;
        let mut frame_steps = Vec::with_capacity(self.frames.len());
        let mut gd = sh.gs.dot(&ds);
        let mut dd = 0.0;
        for a in 0..self.ns {
            dd += lambda * sh.diag(a).max(DAMP_FLOOR) * ds[a] * ds[a];
        }
        for (st_, g_, d_) in per {
            frame_steps.extend(st_);
            gd += g_;
            dd += d_;
        }
        Some(Step {
            frame_steps,
            ds,
            predicted: model_decrease(gd, dd, &sol.mu, &cc),
            bounds_active,
            gproj,
        })
    }

    /// x ⊞ δ: R ← R exp([θ]×), t ← t + R δt, coefficients projected onto the
    /// bounds (and the volume constraint), the rest shape and σ added.
    pub fn apply(&self, st: &State, step: &Step) -> (State, f64) {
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

impl Problem for SegmentProblem<'_> {
    type State = State;
    type Step = Step;

    fn cost(&self, x: &State) -> f64 {
        SegmentProblem::cost(self, x)
    }

    fn solve_step(&mut self, x: &State, damping: f64) -> Option<Step> {
        let mut ws = std::mem::take(&mut self.ws);
        let step = self.step(x, damping, &mut ws);
        self.ws = ws;
        step
    }

    fn apply(&self, x: &State, step: &Step) -> (State, f64) {
        SegmentProblem::apply(self, x, step)
    }

    fn norm(&self, x: &State) -> f64 {
        state_norm(x, &self.frames)
    }

    /// The exact per-axis scaling gauge (module docs); the prior breaks
    /// that symmetry (it fixes the gauge instead), so only when ρ = 0.
    fn after_accept(&self, x: &mut State) -> Option<f64> {
        let moved =
            self.set.prior == 0.0 && gauge_centre(x, &self.frames, self.set.bound, self.set.volume);
        moved.then(|| SegmentProblem::cost(self, x))
    }
}
