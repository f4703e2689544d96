//! Quadratic soft tissue inside the whole-body fit (issue #17's "step
//! beyond"): on every bone with at least `min_markers` attached markers,
//! the paper's quadratic deformation per frame (eqs. 17–22) between the
//! bone and its markers, with the prior toward rigid of the per-segment fit.
//!
//! **Model.** Bone b's markers have rest offsets m_k (bone frame, the
//! shared marker offsets of `params`). The bone's local marker frame, as
//! `fit::frame` makes a segment's (the quadratic basis depends on it),
//! follows the current offsets m: centre c(m) (their centroid), scale σ(m)
//! (their RMS distance to c) and axes E(m) = Q(m) E₀, E₀ the principal axes
//! (`fit::principal_axes`, columns in the bone frame) of the rigid body
//! fit's offsets m₀ and Q(m) the Kabsch rotation of m₀ − c(m₀) onto
//! m − c(m). The frame must follow the offsets: the body fit has exact or
//! near-null directions that move all of a bone's offsets together (a
//! hinge's centre along its axis; a constant added to a hinge angle with
//! the offsets turned back), along which its LM crawls when it stops at
//! the iteration limit. With a fixed frame such a move changes the deformed
//! positions: on OTTAWA walking the shank's offsets moved 250 mm and turned
//! 69° in one (b) and J doubled (fixed c, E; 18 Dec 2026). With u_k = Eᵀ(m_k − c)/σ and the
//! frame's coefficients A_i = [Γ_i Ω_i Λ_i] (`fit::deformation_matrix`, Γ
//! upper triangular, Γ11Γ22Γ33 = 1, every entry within `bound` of rigid:
//! `fit::coefficient_bounds` and the same projection as the segment fit),
//! marker k is at
//!
//! ```text
//! q_k(i) = c + σ E A_i s̃(u_k)            (bone frame; rigid A: q = m_k)
//! x_k(i) = p_b(i) + R_b(i) q_k(i)         (world)
//! ```
//!
//! **Joint objective** (capture units):
//!
//! ```text
//! J = ½ Σ_i Σ_k |x_k(i) − y_k(i)|² + body priors (problem::Prior)
//!     + Σ_b Σ_i ½ σ_b² ρ n_bi Σ_free (A_i − A_rigid)²
//! ```
//!
//! with n_bi the visible markers of b at frame i (the per-segment prior,
//! `fit::Regularization`, ρ the same relative weight: the σ² only converts
//! the normalised units to capture units). Frames where fewer than
//! `min_markers` of a bone's markers are visible keep A rigid.
//!
//! **Block-coordinate descent** (`kinematic::fit` runs the rounds):
//! (a) `fit_deformations`: given the body state, per bone and frame a
//! bounded, regularised least squares in the 17 free coefficients — the
//! residual in the local frame, σ(A s̃(u_k) − v_k) with
//! v_k = Eᵀ(R_bᵀ(y_k − p_b) − c)/σ, has the same norm as the world residual —
//! by a projected Levenberg–Marquardt started from the current
//! coefficients that accepts only steps that lower the frame's cost, so J
//! cannot rise; (b) given the coefficients, the articulated LM on the
//! de-deformed targets y′_k(i) = y_k(i) − R_b(i)(q_k(i) − m_k) (`targets`,
//! R_b at the current state), whose rigid residual at the current state is
//! exactly the deformed one. (b) minimises J with the deformation's
//! displacement frozen in the bone's current orientation, so `fit` checks J
//! after it and keeps the new state only when J fell (else it stops).
//! The deformation blocks are not in the body's Schur system: that joint
//! formulation (issue #17) is the better end state.
//!
//! **Shape keys** (`rounds` 0, `SoftTissueOptions::shape_keys`, on for
//! `fit_body(method="body")` with the quadratic model): one (a) on the
//! rigid body fit, which stays as it was; the body rig's meshes carry the
//! coefficients as keys (`rig_build::body_soft`). Measured 19 Dec 2026:
//! synthetic leg (`tests/body_rig_soft.rs`) J 3829 → 1912, markers 0.83 mm
//! RMS from the observed against the rigid body's 1.35; CMU 01_01
//! (`examples/body_soft`: pelvis, thorax, head) 7.08 → 4.14 mm on those
//! bones, 0.26 s.
//!
//! **Measured** (18 Dec 2026): J falls in every round and no (b) was
//! rejected on the synthetic chains (seeds 1–2) and on all 13 bone-pin
//! takes at every ρ of 0.03–1 (e.g. OTTAWA walking, ρ = 0.03: J 2046 →
//! 376 in 4 rounds). The bone poses are not better: synthetic chains (4–8
//! markers a bone, 15 mm soft tissue, 90 % of it quadratic) 1.40° / 2.62
//! mm against the rigid body fit's 1.07° / 2.47 (Kabsch 1.70° / 3.89);
//! bone pins `docs/bonepins.md` (better in sample at ρ = 0.03, worse with ρ
//! chosen leave one lab out). The prior does not rescue it on the chains
//! (seeds 1–2, no gaps, ρ fixed for every bone): rigid body 0.983° /
//! 2.264 mm; ρ = 0.03 1.438° / 2.782, 0.3 1.207° / 2.320, 1 1.064° /
//! 2.243, 3 1.008° / 2.246 (Kabsch 1.497° / 3.516): it approaches the
//! rigid fit from above in rotation as ρ grows. Synthetic humanoid
//! (`clusters`: 4-marker plates on thighs and shanks; 7 deforming bones;
//! seeds 1–2, 200 frames, 4 gaps; bones with ≥ 3 markers): soft 1.860° /
//! 3.774 mm against the rigid body's 1.891° / 3.727 (Kabsch 1.507° /
//! 3.386), no (b) rejected. A likely cause (not measured): Γ's upper
//! triangle and the Ω terms can take up part of a bone's rotation and
//! translation per frame, which the prior only partly resists.

use crate::error::{Error, Result};
use crate::fit::linalg::nearest_rotation;
use crate::fit::{
    basis, deformation_matrix, principal_axes, project_coefficients, Regularization,
    COEFFICIENT_POSITIONS, GAMMA_33, RIGID_COEFFICIENTS,
};
use crate::kinematic::params::{BodyState, Layout};
use crate::kinematic::problem::pose;
use crate::markers::Positions;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

/// Options of the soft-tissue term (`ArticulatedOptions::soft_tissue`).
#[derive(Clone, Debug, PartialEq)]
pub struct SoftTissueOptions {
    /// ρ of the prior toward rigid, as the per-segment fit's
    /// (`Regularization::Auto`: 0.1 up to 8 markers, falling to 0 at 20).
    pub prior: Regularization,
    /// Half-width of the coefficient bounds around rigid (paper: 0.5).
    pub bound: f64,
    /// Bones with fewer attached markers stay rigid (4: 12 measurements a
    /// frame for 17 coefficients is already held only by the prior).
    pub min_markers: usize,
    /// Most rounds of (a) + (b); 0: one (a) on the rigid body fit, which
    /// is left as it is (the shape keys of a body rig, `shape_keys`).
    pub rounds: usize,
    /// Stop when a round lowers J by less than this fraction.
    pub tolerance: f64,
}

impl Default for SoftTissueOptions {
    fn default() -> Self {
        SoftTissueOptions {
            prior: Regularization::Auto,
            bound: 0.5,
            min_markers: 4,
            rounds: 4,
            tolerance: 1e-3,
        }
    }
}

impl SoftTissueOptions {
    /// The soft tissue of a body rig's shape keys for the per-segment
    /// options `fit` (`fit_body(method="body")`: the same `model`, `bound`
    /// and `regularization` as its segments): with the quadratic model one
    /// half-step (a) on the rigid body fit (`rounds` 0), else none. The
    /// volume constraint is always on here (`fit_deformations`).
    pub fn shape_keys(fit: &crate::fit::FitOptions) -> Option<SoftTissueOptions> {
        (fit.model == crate::fit::Model::Quadratic).then(|| SoftTissueOptions {
            prior: fit.regularization,
            bound: fit.bound,
            rounds: 0,
            ..SoftTissueOptions::default()
        })
    }

    pub fn validate(&self) -> Result<()> {
        if let Regularization::Fixed(v) = self.prior {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "soft_tissue prior must be a non-negative finite number, got {v}"
                )));
            }
        }
        if !(self.bound.is_finite() && self.bound > 0.0 && self.bound < 1.0) {
            return Err(Error::invalid(format!(
                "soft_tissue bound must be in (0, 1) (Γ's diagonal must stay positive), got {}",
                self.bound
            )));
        }
        if self.min_markers < 4 {
            return Err(Error::invalid(format!(
                "soft_tissue min_markers must be at least 4, got {}",
                self.min_markers
            )));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::invalid(format!(
                "soft_tissue tolerance must be a non-negative finite number, got {}",
                self.tolerance
            )));
        }
        Ok(())
    }
}

/// One deforming bone: its local marker frame and per-frame coefficients.
#[derive(Clone, Debug)]
pub struct SoftBone {
    pub bone: usize,
    /// Its markers, as indices into `ArticulatedFit::markers`.
    pub markers: Vec<usize>,
    /// Local marker frame in the bone's frame: centre, axes (columns) and
    /// scale (module docs), capture units.
    pub centre: Vector3<f64>,
    pub axes: Matrix3<f64>,
    pub scale: f64,
    /// ρ used for this bone.
    pub prior: f64,
    /// The centred offsets when the axes were chosen (module docs).
    reference: Vec<Vector3<f64>>,
    /// The axes then.
    axes0: Matrix3<f64>,
    /// Per frame, the 18 entries in `fit::COEFFICIENT_NAMES` order (rigid
    /// where fewer than `min_markers` markers are visible).
    pub coefficients: Vec<[f64; 18]>,
}

impl SoftBone {
    /// Where a point of rest offset `m` (bone frame) is at frame i, bone
    /// frame: q = c + σ E A_i s̃(Eᵀ(m − c)/σ).
    pub fn deformed(&self, i: usize, m: &Vector3<f64>) -> Vector3<f64> {
        self.deformed_in(i, m, &(self.centre, self.axes, self.scale))
    }

    fn deformed_in(&self, i: usize, m: &Vector3<f64>, f: &LocalFrame) -> Vector3<f64> {
        let (c, e, sc) = f;
        let u = e.transpose() * (m - c) / *sc;
        let s = SVector::<f64, 9>::from(basis(&u));
        c + e * (deformation_matrix(&self.coefficients[i]) * s) * *sc
    }

    /// The local marker frame at state x: centre and scale of the current
    /// offsets, axes turned with them (Kabsch from `reference`).
    fn frame(&self, x: &BodyState) -> LocalFrame {
        let m: Vec<Vector3<f64>> = self.markers.iter().map(|&k| x.shared.markers[k]).collect();
        let (c, sc) = centre_scale(&m);
        let mut h = Matrix3::zeros();
        for (v, r) in m.iter().zip(&self.reference) {
            h += (v - c) * r.transpose();
        }
        (c, nearest_rotation(&h) * self.axes0, sc)
    }
}

/// Centre, axes (columns) and scale of a local marker frame.
type LocalFrame = (Vector3<f64>, Matrix3<f64>, f64);

/// Centroid and RMS distance to it.
fn centre_scale(m: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let centre = m.iter().sum::<Vector3<f64>>() / m.len() as f64;
    let ss = m.iter().map(|v| (v - centre).norm_squared()).sum::<f64>();
    (centre, (ss / m.len() as f64).sqrt())
}

/// The soft-tissue part of an articulated fit.
#[derive(Clone, Debug)]
pub struct SoftTissueFit {
    pub bones: Vec<SoftBone>,
    /// Joint cost J (module docs): at the rigid fit, then after each
    /// half-step (a), (b) of every round; never increasing.
    pub costs: Vec<f64>,
    /// Rounds run; `rejected` is true when the last (b) raised J and its
    /// state was not kept.
    pub rounds: usize,
    pub rejected: bool,
    min_markers: usize,
    bound: f64,
}

/// The free coefficient slots (Γ33 = 1/(Γ11Γ22) is dependent).
const FREE: [usize; 17] = [0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17];

impl SoftTissueFit {
    /// The deforming bones of layout `l` at state `x` (their local frames
    /// from the current offsets), rigid in all `frames`.
    pub fn new(l: &Layout, x: &BodyState, o: &SoftTissueOptions, frames: usize) -> SoftTissueFit {
        let mut bones = Vec::new();
        for b in 0..l.bones.len() {
            let markers: Vec<usize> = (0..l.marker_bone.len())
                .filter(|&k| l.marker_bone[k] == b)
                .collect();
            if markers.len() < o.min_markers {
                continue;
            }
            let m: Vec<Vector3<f64>> = markers.iter().map(|&k| x.shared.markers[k]).collect();
            let (centre, scale) = centre_scale(&m);
            let rel: Vec<Vector3<f64>> = m.iter().map(|v| v - centre).collect();
            if !(scale > 0.0 && scale.is_finite()) {
                continue;
            }
            let axes = principal_axes(&rel);
            bones.push(SoftBone {
                bone: b,
                prior: o.prior.weight(markers.len()),
                markers,
                centre,
                axes,
                scale,
                reference: rel,
                axes0: axes,
                coefficients: vec![RIGID_COEFFICIENTS; frames],
            });
        }
        SoftTissueFit {
            bones,
            costs: Vec::new(),
            rounds: 0,
            rejected: false,
            min_markers: o.min_markers,
            bound: o.bound,
        }
    }

    /// Step (a): every deforming bone's coefficients at every frame, given
    /// the body state (module docs).
    pub fn fit_deformations(&mut self, l: &Layout, x: &BodyState, pos: &Positions) {
        let (min, bound) = (self.min_markers, self.bound);
        self.refresh(x);
        for sb in &mut self.bones {
            let b = sb.bone;
            let rest: Vec<[f64; 9]> = sb
                .markers
                .iter()
                .map(|&k| {
                    basis(&(sb.axes.transpose() * (x.shared.markers[k] - sb.centre) / sb.scale))
                })
                .collect();
            let sbr = &*sb;
            let new: Vec<[f64; 18]> = (0..pos.frames())
                .into_par_iter()
                .map(|i| {
                    let p = pose(l, x, i);
                    let (mut s, mut v) = (Vec::new(), Vec::new());
                    for (j, &k) in sbr.markers.iter().enumerate() {
                        if let Some(y) = pos.get(i, l.marker_column[k]) {
                            let local = p.r[b].transpose() * (y - p.p[b]);
                            s.push(rest[j]);
                            v.push(sbr.axes.transpose() * (local - sbr.centre) / sbr.scale);
                        }
                    }
                    if s.len() < min {
                        return RIGID_COEFFICIENTS;
                    }
                    let w = sbr.prior * s.len() as f64;
                    frame_lm(&s, &v, w, bound, sbr.coefficients[i])
                })
                .collect();
            sb.coefficients = new;
        }
    }

    /// The take with every deforming bone's samples de-deformed at state x:
    /// y′ = y − R_b (q − m) (module docs).
    pub fn targets(&self, l: &Layout, x: &BodyState, pos: &Positions) -> Positions {
        let mut out = pos.clone();
        let frames: Vec<LocalFrame> = self.bones.iter().map(|sb| sb.frame(x)).collect();
        for i in 0..pos.frames() {
            let p = pose(l, x, i);
            for (sb, f) in self.bones.iter().zip(&frames) {
                for &k in &sb.markers {
                    let c = l.marker_column[k];
                    if let Some(y) = pos.get(i, c) {
                        let m = x.shared.markers[k];
                        let q = sb.deformed_in(i, &m, f);
                        out.set(i, c, Some(y - p.r[sb.bone] * (q - m)));
                    }
                }
            }
        }
        out
    }

    /// Each bone's local frame from its rest offsets at state x.
    pub fn refresh(&mut self, x: &BodyState) {
        for sb in &mut self.bones {
            (sb.centre, sb.axes, sb.scale) = sb.frame(x);
        }
    }

    /// The prior part of J at state x (module docs).
    pub fn prior_cost(&self, l: &Layout, x: &BodyState, pos: &Positions) -> f64 {
        let mut total = 0.0;
        for sb in &self.bones {
            let scale = sb.frame(x).2;
            for (i, c) in sb.coefficients.iter().enumerate() {
                let n = sb
                    .markers
                    .iter()
                    .filter(|&&k| pos.get(i, l.marker_column[k]).is_some())
                    .count();
                if n >= self.min_markers {
                    total += 0.5 * scale * scale * sb.prior * n as f64 * deviation(c);
                }
            }
        }
        total
    }

    /// Half-width of the coefficient bounds around rigid.
    pub fn bound(&self) -> f64 {
        self.bound
    }

    /// Scale every length by `s` (the coefficients are unit-free).
    pub fn scale_lengths(&mut self, s: f64) {
        for sb in &mut self.bones {
            sb.centre *= s;
            sb.scale *= s;
        }
        for c in &mut self.costs {
            *c *= s * s;
        }
    }
}

/// Σ over the free coefficients of (c − rigid)².
fn deviation(c: &[f64; 18]) -> f64 {
    FREE.iter()
        .map(|&k| (c[k] - RIGID_COEFFICIENTS[k]).powi(2))
        .sum()
}

/// ½ Σ |A s̃_k − v_k|² + ½ w Σ_free (c − rigid)², normalised units.
fn frame_cost(s: &[[f64; 9]], v: &[Vector3<f64>], w: f64, c: &[f64; 18]) -> f64 {
    let a = deformation_matrix(c);
    let data: f64 = s
        .iter()
        .zip(v)
        .map(|(sk, vk)| (a * SVector::<f64, 9>::from(*sk) - vk).norm_squared())
        .sum();
    0.5 * (data + w * deviation(c))
}

/// Projected LM on one bone's frame from `c0` (feasible): each step
/// (JᵀJ + λ·diag) δ = −Jᵀr in the free coefficients, projected onto the
/// bounds and the volume constraint, kept only if it lowers the cost.
fn frame_lm(s: &[[f64; 9]], v: &[Vector3<f64>], w: f64, bound: f64, c0: [f64; 18]) -> [f64; 18] {
    let mut c = c0;
    project_coefficients(&mut c, bound, true);
    let start = frame_cost(s, v, w, &c0);
    let mut cost = frame_cost(s, v, w, &c);
    if cost > start {
        c = c0;
        cost = start;
    }
    let mut lambda = 1e-4;
    for _ in 0..50 {
        let a = deformation_matrix(&c);
        let mut h = SMatrix::<f64, 17, 17>::zeros();
        let mut g = SVector::<f64, 17>::zeros();
        for (sk, vk) in s.iter().zip(v) {
            let r = a * SVector::<f64, 9>::from(*sk) - vk;
            // ∂r/∂c_j: 3 rows per free coefficient.
            let mut jac = SMatrix::<f64, 3, 17>::zeros();
            for (q, &k) in FREE.iter().enumerate() {
                let (row, col) = COEFFICIENT_POSITIONS[k];
                jac[(row, q)] = sk[col];
            }
            // Γ33 = 1/(Γ11Γ22): ∂Γ33/∂Γ11 = −Γ33/Γ11, ∂Γ33/∂Γ22 = −Γ33/Γ22.
            jac[(2, 0)] -= c[GAMMA_33] / c[0] * sk[2];
            jac[(2, 3)] -= c[GAMMA_33] / c[3] * sk[2];
            h += jac.transpose() * jac;
            g += jac.transpose() * r;
        }
        for (q, &k) in FREE.iter().enumerate() {
            h[(q, q)] += w;
            g[q] += w * (c[k] - RIGID_COEFFICIENTS[k]);
        }
        if g.amax() < 1e-14 {
            break;
        }
        let mut improved = false;
        while lambda < 1e10 {
            let mut hd = h;
            for q in 0..17 {
                hd[(q, q)] += lambda * h[(q, q)].max(1e-9) + 1e-15;
            }
            let Some(d) = hd.cholesky().map(|ch| ch.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let mut y = c;
            for (q, &k) in FREE.iter().enumerate() {
                y[k] += d[q];
            }
            project_coefficients(&mut y, bound, true);
            let cy = frame_cost(s, v, w, &y);
            if cy < cost {
                let done = cost - cy <= 1e-12 * cost;
                c = y;
                cost = cy;
                lambda = (lambda / 4.0).max(1e-8);
                improved = !done;
                break;
            }
            lambda *= 8.0;
        }
        if !improved {
            break;
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::coefficient_bounds;

    /// Markers of a bone, normalised, with a known deformation.
    fn case(coef: &[f64; 18]) -> (Vec<[f64; 9]>, Vec<Vector3<f64>>) {
        let pts = [
            Vector3::new(1.2, 0.1, -0.2),
            Vector3::new(-0.9, 0.4, 0.3),
            Vector3::new(0.1, -1.1, 0.2),
            Vector3::new(-0.3, 0.5, -0.9),
            Vector3::new(0.6, 0.7, 0.8),
            Vector3::new(-0.7, -0.6, 0.1),
            Vector3::new(0.2, 0.9, -0.5),
            Vector3::new(0.4, -0.3, 1.0),
        ];
        let a = deformation_matrix(coef);
        let s: Vec<[f64; 9]> = pts.iter().map(basis).collect();
        let v = s.iter().map(|b| a * SVector::<f64, 9>::from(*b)).collect();
        (s, v)
    }

    #[test]
    fn frame_fit_recovers_a_known_deformation_and_never_raises_the_cost() {
        let mut truth = RIGID_COEFFICIENTS;
        truth[0] = 1.1;
        truth[3] = 0.95;
        truth[5] = 1.0 / (1.1 * 0.95);
        truth[1] = 0.05;
        truth[7] = -0.08;
        truth[12] = 0.06;
        truth[16] = -0.04;
        let (s, v) = case(&truth);
        let c = frame_lm(&s, &v, 0.0, 0.5, RIGID_COEFFICIENTS);
        for k in 0..18 {
            assert!(
                (c[k] - truth[k]).abs() < 1e-6,
                "{k}: {} vs {}",
                c[k],
                truth[k]
            );
        }
        // With a prior the fit is between rigid and the truth, and lower in
        // its own cost than both.
        let w = 0.1 * s.len() as f64;
        let c = frame_lm(&s, &v, w, 0.5, RIGID_COEFFICIENTS);
        let f = frame_cost(&s, &v, w, &c);
        assert!(f < frame_cost(&s, &v, w, &RIGID_COEFFICIENTS));
        assert!(f < frame_cost(&s, &v, w, &truth));
        assert!(deviation(&c) < deviation(&truth));
        // Started at the optimum it stays there.
        let again = frame_lm(&s, &v, w, 0.5, c);
        assert!(frame_cost(&s, &v, w, &again) <= f);
    }

    #[test]
    fn frame_fit_stays_in_the_bounds() {
        let mut truth = RIGID_COEFFICIENTS;
        truth[7] = 0.9;
        let (s, v) = case(&truth);
        let c = frame_lm(&s, &v, 0.0, 0.5, RIGID_COEFFICIENTS);
        for (k, v) in c.iter().enumerate() {
            let (lo, hi) = coefficient_bounds(k, 0.5);
            assert!(*v >= lo - 1e-12 && *v <= hi + 1e-12, "{k} {v}");
        }
        assert!((c[0] * c[3] * c[5] - 1.0).abs() < 1e-12);
        assert!((c[7] - 0.5).abs() < 1e-9, "{}", c[7]);
    }

    #[test]
    fn options_are_checked() {
        let bad = [
            SoftTissueOptions {
                prior: Regularization::Fixed(-1.0),
                ..Default::default()
            },
            SoftTissueOptions {
                bound: 1.0,
                ..Default::default()
            },
            SoftTissueOptions {
                min_markers: 3,
                ..Default::default()
            },
            SoftTissueOptions {
                tolerance: -1.0,
                ..Default::default()
            },
        ];
        for o in bad {
            assert!(o.validate().is_err(), "{o:?}");
        }
        assert!(SoftTissueOptions::default().validate().is_ok());
        // The body rig's shape keys: one half-step with the segments' bound
        // and prior, only for the quadratic model.
        let fit = crate::fit::FitOptions {
            bound: 0.3,
            regularization: Regularization::Fixed(0.2),
            ..Default::default()
        };
        let keys = SoftTissueOptions::shape_keys(&fit).unwrap();
        assert_eq!((keys.rounds, keys.bound), (0, 0.3));
        assert_eq!(keys.prior, Regularization::Fixed(0.2));
        assert!(keys.validate().is_ok());
        let rigid = crate::fit::FitOptions {
            model: crate::fit::Model::Rigid,
            ..Default::default()
        };
        assert!(SoftTissueOptions::shape_keys(&rigid).is_none());
    }
}
