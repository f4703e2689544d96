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

use crate::kinematic::params::{
    apply_step, local_rotation, rot, tangent_basis, BodyState, Kind, Layout,
};
use crate::markers::Positions;
use crate::solver::dynamic::{back_substitute, eliminate, solve_reduced, FrameBlock};
use crate::solver::schur::FrameGroups;
use crate::solver::{DampedStep, Problem};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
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

/// Per-frame normal-equation pieces of one frame.
struct FrameNormal {
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl BodyProblem<'_> {
    /// Visit every visible marker of frame i with its residual and rows.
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
    for a in 0..h.nrows() {
        h[(a, a)] += damping * h[(a, a)].max(DIAG_FLOOR) + 1e-12;
    }
    h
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
