//! Per-marker weights in the whole-body fit by iteratively reweighted
//! least squares (`ArticulatedOptions::reweight`, on by default): the
//! paper's Sec. 2.3 weighting (eq. 12, C_j = cov(E_j)⁻¹ from each point's
//! residual against the rigid reconstruction, alternated with the motion
//! and shape updates of eqs. 13–14) carried into the global fit. One
//! difference: the paper takes cov(E_j) of the world-frame residual; here
//! it is taken in the marker's bone frame, so the weight turns with the
//! bone (a marker sliding along the thigh's axis keeps that direction).
//! Soft-tissue artefact is not isotropic noise: some markers slide more
//! than others, and along particular directions in the bone's frame.
//!
//! **Rounds.** After the unweighted fit x₀: estimate the weights from x's
//! residuals, build the row factors S_ik (`problem::RowFactors`, so that
//! the cost of frame i's marker k is ½ rᵀ S_ikᵀ S_ik r), refit the body LM
//! from x with them, and repeat, at most `rounds` times. The weights are
//! frozen during each LM, so each refit is an exact weighted least squares
//! (its Jacobian rows are S J, `problem`).
//!
//! **Kinds** (e_ik = R_b(i)ᵀ r_ik, marker k's residual in its bone's
//! frame at the state the weights are estimated from; n_k its visible
//! frames):
//! - `Covariance`: Σ_k = (1/n_k) Σ_i e_ik e_ikᵀ (about zero: the marker
//!   offset absorbs the mean), eigenvalues floored at f·s̄², s̄² = the mean
//!   over markers of tr Σ_k / 3 (the mean variance per axis) and f =
//!   `floor`, so that no marker and no direction gets more than 1/f times
//!   the mean weight. W_ik = R_b(i) s̄² Σ_k⁻¹ R_b(i)ᵀ, S_ik = s̄
//!   Λ_k^{-1/2} V_kᵀ R_b(i)ᵀ (Σ_k = V Λ Vᵀ): the weight turns with the
//!   bone, R_b(i) taken at the state the weights were estimated from.
//! - `Scalar`: σ_k² = max(tr Σ_k / 3, f·s̄²), S = (s̄/σ_k) I.
//! - `Huber`: per sample, on the residual norm t = |r_ik|, weight
//!   w = min(1, c/t), S = √w I, the IRLS weights of the Huber loss with
//!   c = 1.345 σ̂ (the usual 95 %-efficiency constant) and σ̂ the robust
//!   per-axis scale of the unweighted fit: median t / 1.5382 (the median
//!   of a χ with 3 degrees of freedom). `floor` is not used.
//!
//! **On long takes** (those with a coarse stage, `coarse`, "Reweighting on
//! the subsample"): the rounds run on the coarse subsample, and its
//! weights (the covariances Σ_k and s̄², or Huber's c) become the whole
//! take's row factors at the interpolated poses (`Reweighting::factors`)
//! for one weighted LM of every frame; `Reweighting::frames` says which
//! frames P was summed over.
//!
//! The weights are normalised to a mean of about one (s̄²), so the body's
//! priors (gauge, hip regression, joint markers: `problem::Prior`) keep
//! their weight relative to an average marker.
//!
//! **Stopping rule.** Each kind has an objective in x alone:
//! `Covariance` and `Scalar` the Gaussian negative log-likelihood with the
//! covariances profiled out, P(x) = Σ_k [n_k log det Σ̂_k(x) +
//! Σ_i e_ikᵀ Σ̂_k(x)⁻¹ e_ik] (Σ̂ as above, floored; isotropic for `Scalar`);
//! `Huber` Σ ρ_c(|r_ik|) with c fixed. A refit that raises P is not kept
//! and the rounds stop; they stop too when P falls by less than
//! `tolerance` (relative). `Reweighting::objective` records P after the
//! unweighted fit and after each kept round.
//!
//! **Measured** (19 Dec 2026, default `rounds` 4, `tolerance` 1e-3; mean
//! bone-pose error, degrees / mm):
//! - Bone pins (`examples/bonepin_body`, `BONEPIN_COLUMNS=reweight`, 26
//!   segments, knee hinge2; `docs/bonepins.md`): covariance f = 0.03 /
//!   0.1 / 0.3: 4.62° / 9.42, 4.60° / 9.32, 4.60° / 9.35; scalar (f = 0.1)
//!   4.87° / 9.39; Huber 4.76° / 9.51; against the unweighted body 4.83° /
//!   9.78 and Kabsch 4.90° / 10.24. Leave one lab out (f chosen on 5 labs:
//!   0.1 on four splits, 0.3 on two) 4.64° / 9.37 (−5.3 % / −8.5 % against
//!   Kabsch, −3.9 % / −4.2 % against the unweighted body), below Kabsch on
//!   LMAM, OTTAWA, S2M and UNIBO, above on FOROIT (1.63° / 5.14 against
//!   1.39° / 4.63) and in rotation on NTU (6.03° against 5.94°; 10.32 mm
//!   against 10.58). Issue #17's bar (below Kabsch on every lab, 20 % below
//!   on average) is not met.
//!   At f = 0.3 (the default until 22 Dec 2026): 4.60° / 9.35, below
//!   Kabsch on every lab but FOROIT (NTU 5.89° / 10.28 against 5.94° /
//!   10.58; FOROIT 1.63° / 5.14 against 1.39° / 4.63). Re-run 22 Dec 2026
//!   (`BONEPIN_COLUMNS=reweight`, main after the coarse-stage changes):
//!   f = 0.03 / 0.1 / 0.3: 4.62° / 9.43, 4.60° / 9.32, 4.60° / 9.35;
//!   leave one lab out 4.63° / 9.38.
//! - Synthetic chains (`tests/body_articulated.rs`, seeds 1–2, 15 mm soft
//!   tissue), f = 0.3 / 0.1: covariance 0.861° / 1.744 mm and 0.870° /
//!   1.779, scalar 0.998° / 2.013 and 1.017° / 2.094, Huber 1.010° / 2.129,
//!   against the unweighted body's 1.073° / 2.468 (Kabsch 1.695° / 3.891);
//!   mean joint centre 2.51 (covariance, f = 0.3) against 3.27 mm, mean
//!   bone-length error 0.68 against 0.45 %.
//! - Humanoid (`examples/humanoid_fit --reweight cov [--floor-percent
//!   10]`, seeds 1–10, 200 frames), f = 0.3: bone pose 1.77° / 1.72 mm
//!   against the unweighted body's 2.19° / 2.49 (Kabsch 2.14° / 3.84: 17 %
//!   / 55 % below it), mean joint centre 9.0 against 10.2 mm, worst joint
//!   per seed 26.1 mm on average (largest 44.4) against 28.8 (51.1), 1.4–5.8
//!   s per seed against 0.8–3.4. With f = 0.1: bone pose 1.47° / 1.32 mm
//!   and mean centre 10.3 mm, but the worst joint 49.0 mm on average (the
//!   hands: seed 7's right hand 182.6 mm against 29.1, seed 9's left 76.8
//!   against 34.5): so the default floor was 0.3. Re-measured 22 Dec 2026
//!   (session 13, after the joint-marker rules and the wrist prior of
//!   `init`): the hands no longer come off at f = 0.1, and f = 0.1 is the
//!   better floor on every measure of the humanoid: bone pose 0.77° /
//!   0.92 mm against 1.07° / 1.36 at f = 0.3 (the unweighted body 1.46° /
//!   2.15, Kabsch 2.14° / 3.84: 64 % / 76 % below Kabsch), mean joint
//!   centre 4.9 against 5.6 mm (unweighted 6.6), worst bone length per
//!   seed 2.75 % on average (largest 4.72) against 3.23 % (5.60;
//!   unweighted 4.05 / 7.28), worst joint 14.4 mm on average (largest
//!   20.8; hands at most 12.1 mm) against 14.7 (20.7). **So the default
//!   floor is 0.1** since then, the value leave one lab out also picks on
//!   four of the six bone-pin splits.
//! - Vicon CGM walk (`tests/body_cgm.rs`, mean distance to CGM 2.4's
//!   centres, mm, f = 0.3 / f = 0.1 / unweighted): hips 23.9 / 26.1 / 21.9
//!   (L) and 37.9 / 36.9 / 40.1 (R), knees 23.7 / 29.7 / 29.9 and 20.4 /
//!   20.7 / 32.8, ankles 15.4 / 14.3 / 18.5 and 9.2 / 9.1 / 11.2 (CGM 2.4's
//!   centres are estimates, not truth). Re-run 22 Dec 2026 (session 13,
//!   after the knee and ankle rules), f = 0.3 / 0.1 / unweighted: hips
//!   22.6 / 24.5 / 21.1 and 39.5 / 38.7 / 42.0, knees 11.4 / 14.9 / 13.6
//!   and 17.0 / 18.8 / 15.6, ankles 5.6 / 8.6 / 6.5 and 6.7 / 7.6 / 7.0:
//!   here f = 0.1 is 1–3 mm farther from CGM 2.4's estimates on 5 of 6.
//!
//! **The default since 22 Dec 2026 (session 14)**: `ArticulatedOptions::
//! default().reweight` is `Some(ReweightOptions::default())`, covariance
//! weights; `ArticulatedOptions::unweighted()` (Python `fit_body(reweight=
//! None)`, the CLI's `--reweight none`, the add-on's Marker Weights: None)
//! is the fit without them. It had been off because it cost 1 + up to 4 LM
//! runs: CMU 01_01 took 33.5 s end to end, then 8.7–9.2 s with the rounds
//! on the coarse subsample, against the 5 s. With the body LM's
//! function tolerance at 1e-5 (`fit`, "Function tolerance 1e-5") the
//! reweighted fit of CMU takes 4.5–4.7 s (65 + 68 + 7 iterations) and the
//! unweighted one 2.9–3.2 s. It is better on every measure above except
//! the CGM centres (farther from CGM 2.4's regression estimates) and the
//! chains' bone lengths. The soft tissue's rounds ≥ 1 refit the body
//! unweighted, so they need `reweight` None (`ArticulatedOptions::
//! validate`); the shape keys' half-step (rounds 0) composes with it.
//! More rounds do not help: at 8 (the objective still fell 0.16 % in the
//! 4th round on CMU) the bone pins (`BONEPIN_COLUMNS=reweight`, f = 0.1)
//! give 4.63° / 9.16 against 4.61° / 9.27 at 4, NTU 6.13° / 10.33 against
//! 6.03° / 10.32, leave one lab out 4.68° / 9.27 against 4.65° / 9.33: the
//! default stays 4.

use crate::error::{Error, Result};
use crate::kinematic::params::{BodyState, Layout};
use crate::kinematic::problem::{marker_rows, pose, BodyProblem, Prior, RowFactors};
use crate::markers::Positions;
use crate::solver::{minimize, MinimizerOptions, Summary};
use nalgebra::{Matrix3, Vector3};

/// Which weights (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReweightKind {
    /// A 3×3 inverse covariance per marker in its bone's frame.
    Covariance,
    /// One inverse variance per marker.
    Scalar,
    /// Huber weights per sample on the residual norm.
    Huber,
}

impl ReweightKind {
    /// The one spelling (`crate::names`): "covariance", "scalar", "huber".
    pub fn as_str(self) -> &'static str {
        match self {
            ReweightKind::Covariance => "covariance",
            ReweightKind::Scalar => "scalar",
            ReweightKind::Huber => "huber",
        }
    }
}

crate::names::named!(
    ReweightKind,
    "reweight kind",
    [
        ReweightKind::Covariance,
        ReweightKind::Scalar,
        ReweightKind::Huber
    ]
);

/// Options of the reweighted body fit (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct ReweightOptions {
    pub kind: ReweightKind,
    /// At most this many weighted refits after the unweighted fit.
    pub rounds: usize,
    /// Eigenvalue floor relative to the mean variance per axis (0 < f ≤ 1).
    /// Default 0.1 (0.3 until 22 Dec 2026, when 0.1 pulled the humanoid's
    /// hands off; re-measured, 0.1 is better there on every measure and
    /// is what leave one lab out picks on four of six bone-pin splits:
    /// module docs).
    pub floor: f64,
    /// Relative decrease of the objective below which the rounds stop.
    pub tolerance: f64,
}

impl Default for ReweightOptions {
    fn default() -> Self {
        ReweightOptions {
            kind: ReweightKind::Covariance,
            rounds: 4,
            floor: 0.1,
            tolerance: 1e-3,
        }
    }
}

impl ReweightOptions {
    pub fn validate(&self) -> Result<()> {
        if self.rounds == 0 {
            return Err(Error::invalid("reweight rounds must be at least 1"));
        }
        if !(self.floor.is_finite() && self.floor > 0.0 && self.floor <= 1.0) {
            return Err(Error::invalid(format!(
                "reweight floor must be in (0, 1], got {}",
                self.floor
            )));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::invalid(format!(
                "reweight tolerance must be a non-negative finite number, got {}",
                self.tolerance
            )));
        }
        Ok(())
    }
}

/// What the rounds did.
#[derive(Clone, Debug)]
pub struct Reweighting {
    /// The weights' kind (`ReweightOptions::kind`).
    pub kind: ReweightKind,
    /// Weighted refits run (kept or not).
    pub rounds: usize,
    /// LM iterations of those refits, all told.
    pub iterations: usize,
    /// The objective P after the unweighted fit and after each kept round.
    pub objective: Vec<f64>,
    /// The last refit raised P and was not kept.
    pub rejected: bool,
    /// Per marker (layout order), the floored residual covariance in its
    /// bone's frame at the final state (capture units²; `Covariance` and
    /// `Scalar`; isotropic for `Scalar`), empty for `Huber`.
    pub covariances: Vec<Matrix3<f64>>,
    /// s̄², the mean variance per axis the weights are normalised by
    /// (module docs; capture units², `Covariance` and `Scalar`).
    pub mean_variance: f64,
    /// Huber's c (capture units; `Huber`).
    pub huber_c: f64,
    /// The frames the rounds ran on: the take's, or its coarse subsample's
    /// (module docs, "On long takes"), which P is summed over.
    pub frames: usize,
}

impl Reweighting {
    /// The row factors of these weights for the take `positions` at state
    /// x (module docs, "On long takes"): the per-marker covariances (or
    /// Huber's c) estimated by the rounds, turned with x's bone rotations.
    pub fn factors(&self, layout: &Layout, x: &BodyState, positions: &Positions) -> RowFactors {
        let res = Residuals::new(layout, x, positions);
        match self.kind {
            ReweightKind::Huber => huber_factors(&res, self.huber_c),
            _ => covariance_factors(&res, &self.covariances, self.mean_variance),
        }
    }
}

/// Markers with fewer visible frames than this get the mean weight.
const MIN_SAMPLES: usize = 6;

/// χ₃ median: the median of |r| over the per-axis standard deviation.
const CHI3_MEDIAN: f64 = 1.5382;

/// Huber's constant in units of σ̂.
const HUBER_K: f64 = 1.345;

/// Residuals of every visible sample at x: per frame, per marker, the
/// world residual and the bone's world rotation.
struct Residuals {
    markers: usize,
    r: Vec<Option<(Vector3<f64>, Matrix3<f64>)>>,
}

impl Residuals {
    fn new(l: &Layout, x: &BodyState, pos: &Positions) -> Residuals {
        let nm = l.marker_bone.len();
        let mut r = Vec::with_capacity(pos.frames() * nm);
        for i in 0..pos.frames() {
            let p = pose(l, x, i);
            for k in 0..nm {
                r.push(
                    pos.get(i, l.marker_column[k])
                        .map(|y| (marker_rows(l, x, &p, i, k, None) - y, p.r[l.marker_bone[k]])),
                );
            }
        }
        Residuals { markers: nm, r }
    }

    fn frames(&self) -> usize {
        self.r.len() / self.markers.max(1)
    }

    fn get(&self, i: usize, k: usize) -> Option<&(Vector3<f64>, Matrix3<f64>)> {
        self.r[i * self.markers + k].as_ref()
    }
}

/// Floored covariances per marker in its bone's frame and the mean
/// variance per axis s̄² (module docs).
fn covariances(res: &Residuals, o: &ReweightOptions) -> (Vec<Matrix3<f64>>, Vec<usize>, f64) {
    let nm = res.markers;
    let mut sum = vec![Matrix3::zeros(); nm];
    let mut n = vec![0usize; nm];
    for i in 0..res.frames() {
        for k in 0..nm {
            if let Some((r, rb)) = res.get(i, k) {
                let e = rb.transpose() * r;
                sum[k] += e * e.transpose();
                n[k] += 1;
            }
        }
    }
    let raw: Vec<Option<Matrix3<f64>>> = sum
        .iter()
        .zip(&n)
        .map(|(s, &c)| (c >= MIN_SAMPLES).then(|| s / c as f64))
        .collect();
    let traces: Vec<f64> = raw.iter().flatten().map(|s| s.trace() / 3.0).collect();
    let mean = if traces.is_empty() {
        1.0
    } else {
        traces.iter().sum::<f64>() / traces.len() as f64
    };
    let mean = if mean > 0.0 && mean.is_finite() {
        mean
    } else {
        1.0
    };
    let lo = o.floor * mean;
    let hi = match std::env::var("QUADRIG_CEIL") {
        Ok(v) => mean * v.parse::<f64>().unwrap(),
        Err(_) => f64::INFINITY,
    };
    let cov = raw
        .into_iter()
        .map(|s| match (s, o.kind) {
            (None, _) => Matrix3::identity() * mean,
            (Some(s), ReweightKind::Scalar) => {
                Matrix3::identity() * (s.trace() / 3.0).clamp(lo, hi)
            }
            (Some(s), _) => {
                let eig = s.symmetric_eigen();
                let l = eig.eigenvalues.map(|v| v.clamp(lo, hi));
                eig.eigenvectors * Matrix3::from_diagonal(&l) * eig.eigenvectors.transpose()
            }
        })
        .collect();
    (cov, n, mean)
}

/// The Gaussian objective P(x) with the covariances profiled out.
fn gaussian_objective(res: &Residuals, cov: &[Matrix3<f64>], n: &[usize]) -> f64 {
    let inv: Vec<Matrix3<f64>> = cov
        .iter()
        .map(|c| c.try_inverse().unwrap_or_else(Matrix3::identity))
        .collect();
    let mut p: f64 = cov
        .iter()
        .zip(n)
        .map(|(c, &m)| m as f64 * c.determinant().max(f64::MIN_POSITIVE).ln())
        .sum();
    for i in 0..res.frames() {
        for (k, w) in inv.iter().enumerate() {
            if let Some((r, rb)) = res.get(i, k) {
                let e = rb.transpose() * r;
                p += e.dot(&(w * e));
            }
        }
    }
    p
}

/// Huber's loss ρ_c(t).
fn huber(t: f64, c: f64) -> f64 {
    if t <= c {
        0.5 * t * t
    } else {
        c * t - 0.5 * c * c
    }
}

fn huber_objective(res: &Residuals, c: f64) -> f64 {
    res.r
        .iter()
        .flatten()
        .map(|(r, _)| huber(r.norm(), c))
        .sum()
}

/// Huber's c from the robust scale of the residuals (module docs).
fn huber_scale(res: &Residuals) -> f64 {
    let mut t: Vec<f64> = res.r.iter().flatten().map(|(r, _)| r.norm()).collect();
    if t.is_empty() {
        return 1.0;
    }
    t.sort_by(f64::total_cmp);
    let med = t[t.len() / 2];
    let c = HUBER_K * med / CHI3_MEDIAN;
    if c > 0.0 && c.is_finite() {
        c
    } else {
        1.0
    }
}

/// The weights at x: row factors and the objective P(x).
struct Weights {
    factors: RowFactors,
    objective: f64,
    covariances: Vec<Matrix3<f64>>,
    mean_variance: f64,
}

/// Huber's per-sample factors S = √min(1, c/|r|) I.
fn huber_factors(res: &Residuals, huber_c: f64) -> RowFactors {
    let (nm, nf) = (res.markers, res.frames());
    let mut s = vec![Matrix3::identity(); nf * nm];
    for i in 0..nf {
        for k in 0..nm {
            if let Some((r, _)) = res.get(i, k) {
                let t = r.norm();
                if t > huber_c {
                    s[i * nm + k] *= (huber_c / t).sqrt();
                }
            }
        }
    }
    RowFactors { markers: nm, s }
}

/// S_ik = A_k R_b(i)ᵀ with A_k = s̄ Λ^{-1/2} Vᵀ, so A_kᵀA_k = s̄² Σ_k⁻¹
/// (bone frame), R_b(i) the rotations of `res`.
fn covariance_factors(res: &Residuals, cov: &[Matrix3<f64>], mean: f64) -> RowFactors {
    let (nm, nf) = (res.markers, res.frames());
    let a: Vec<Matrix3<f64>> = cov
        .iter()
        .map(|c| {
            let eig = c.symmetric_eigen();
            let d = eig.eigenvalues.map(|v| (mean / v).sqrt());
            Matrix3::from_diagonal(&d) * eig.eigenvectors.transpose()
        })
        .collect();
    let mut s = vec![Matrix3::identity(); nf * nm];
    for i in 0..nf {
        for k in 0..nm {
            if let Some((_, rb)) = res.get(i, k) {
                s[i * nm + k] = a[k] * rb.transpose();
            }
        }
    }
    RowFactors { markers: nm, s }
}

fn weights(res: &Residuals, o: &ReweightOptions, huber_c: f64) -> Weights {
    if o.kind == ReweightKind::Huber {
        return Weights {
            factors: huber_factors(res, huber_c),
            objective: huber_objective(res, huber_c),
            covariances: Vec::new(),
            mean_variance: 1.0,
        };
    }
    let (cov, n, mean) = covariances(res, o);
    Weights {
        factors: covariance_factors(res, &cov, mean),
        objective: gaussian_objective(res, &cov, &n),
        covariances: cov,
        mean_variance: mean,
    }
}

/// The reweighted rounds from the unweighted fit x (module docs); returns
/// the summary of the last kept LM, if any, and what the rounds did.
pub fn run(
    layout: &Layout,
    positions: &Positions,
    priors: &[Prior],
    x: &mut BodyState,
    o: &ReweightOptions,
    minimizer: &MinimizerOptions,
    callback: &dyn Fn(usize, f64) -> bool,
) -> Result<(Option<Summary>, Reweighting)> {
    let res = Residuals::new(layout, x, positions);
    let huber_c = huber_scale(&res);
    let mut w = weights(&res, o, huber_c);
    let mut out = Reweighting {
        kind: o.kind,
        rounds: 0,
        iterations: 0,
        objective: vec![w.objective],
        rejected: false,
        covariances: Vec::new(),
        mean_variance: 1.0,
        huber_c,
        frames: positions.frames(),
    };
    let mut last = None;
    for _ in 0..o.rounds {
        let mut problem = BodyProblem {
            layout,
            positions,
            priors: priors.to_vec(),
            factors: Some(&w.factors),
        };
        let mut y = x.clone();
        let summary = minimize(&mut problem, &mut y, minimizer, callback)?;
        out.rounds += 1;
        out.iterations += summary.iterations.len();
        let next = weights(&Residuals::new(layout, &y, positions), o, huber_c);
        let before = w.objective;
        // NaN counts as a rise.
        if next.objective.is_nan() || next.objective > before {
            out.rejected = true;
            break;
        }
        *x = y;
        last = Some(summary);
        out.objective.push(next.objective);
        w = next;
        if before - w.objective <= o.tolerance * before.abs() {
            break;
        }
    }
    out.covariances = w.covariances;
    out.mean_variance = w.mean_variance;
    Ok((last, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The synthetic leg of these tests: 120 frames, 15 mm soft tissue,
    /// 1 mm noise, hip spherical and knee hinge2.
    fn soft_leg() -> (
        crate::synth::chain::SyntheticChain,
        crate::kinematic::skeleton::BodySpec,
    ) {
        use crate::kinematic::skeleton::JointModel;
        use crate::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
        let c = synthetic_chain(&ChainOptions {
            kind: ChainKind::Leg,
            frames: 120,
            soft_tissue_mm: 15.0,
            noise_mm: 1.0,
            ..Default::default()
        })
        .unwrap();
        let joints = [JointModel::Free, JointModel::Spherical, JointModel::Hinge2];
        let spec = c.body_spec(|s| joints[s.min(2)]);
        (c, spec)
    }

    fn residuals(e: &[Vector3<f64>], markers: usize) -> Residuals {
        Residuals {
            markers,
            r: e.iter().map(|v| Some((*v, Matrix3::identity()))).collect(),
        }
    }

    #[test]
    fn covariance_weights_whiten_and_are_floored() {
        // Marker 0 slides 10× more along x than along y, z; marker 1 is
        // isotropic.
        let e: Vec<Vector3<f64>> = (0..200)
            .flat_map(|i| {
                let t = i as f64 * 0.37;
                [
                    Vector3::new(10.0 * t.sin(), t.cos(), (2.0 * t).sin()),
                    Vector3::new(2.0 * (1.3 * t).cos(), 2.0 * (0.7 * t).sin(), 2.0 * t.cos()),
                ]
            })
            .collect();
        let res = residuals(&e, 2);
        let o = ReweightOptions {
            floor: 0.1,
            ..Default::default()
        };
        let w = weights(&res, &o, 1.0);
        let (cov, _, mean) = covariances(&res, &o);
        let eig0 = cov[0].symmetric_eigen().eigenvalues;
        let lo = eig0.min();
        assert!(
            (lo - o.floor * mean).abs() < 1e-9 * mean,
            "floored {lo} vs {}",
            o.floor * mean
        );
        let s = w.factors.get(0, 0);
        let wx = (s * Vector3::x()).norm_squared();
        let wy = (s * Vector3::y()).norm_squared();
        assert!(wx * 20.0 < wy, "x weighted less: {wx} vs {wy}");
        // No direction weighs more than 1/f times the mean (y, z floored).
        let top = (s.transpose() * s).symmetric_eigen().eigenvalues.max();
        assert!((top - 1.0 / o.floor).abs() < 1e-9 / o.floor, "{top}");
        // SᵀS = s̄² Σ⁻¹.
        let m = s.transpose() * s - cov[0].try_inverse().unwrap() * mean;
        assert!(m.norm() < 1e-9 * (s.transpose() * s).norm());
        let sc = weights(
            &res,
            &ReweightOptions {
                kind: ReweightKind::Scalar,
                ..o.clone()
            },
            1.0,
        );
        let s1 = sc.factors.get(0, 1);
        assert!((s1 - Matrix3::identity() * s1[(0, 0)]).norm() < 1e-12);
        assert!(s1[(0, 0)] > sc.factors.get(0, 0)[(0, 0)]);
    }

    #[test]
    fn huber_weights_only_large_residuals() {
        let e = [Vector3::new(0.5, 0.0, 0.0), Vector3::new(0.0, 4.0, 0.0)];
        let res = residuals(&e, 2);
        let o = ReweightOptions {
            kind: ReweightKind::Huber,
            ..Default::default()
        };
        let w = weights(&res, &o, 1.0);
        assert_eq!(*w.factors.get(0, 0), Matrix3::identity());
        assert!((w.factors.get(0, 1)[(1, 1)] - 0.5).abs() < 1e-12);
        assert!((w.objective - (0.125 + 4.0 - 0.5)).abs() < 1e-12);
    }

    /// The leg chain with 15 mm soft tissue, fitted with each kind: the
    /// objective never rises over the kept rounds, the rounds stop within
    /// the limit, and the covariances are per marker.
    #[test]
    fn rounds_lower_the_objective_on_a_chain() {
        use crate::kinematic::fit::{fit_articulated, ArticulatedOptions};
        let (c, spec) = soft_leg();
        for kind in [
            ReweightKind::Covariance,
            ReweightKind::Scalar,
            ReweightKind::Huber,
        ] {
            let o = ReweightOptions {
                kind,
                ..Default::default()
            };
            let options = ArticulatedOptions {
                reweight: Some(o.clone()),
                ..Default::default()
            };
            let fit = fit_articulated(&c.positions, &spec, &options, None).unwrap();
            let r = fit.reweighting.expect("reweighting");
            assert!(r.rounds >= 1 && r.rounds <= o.rounds, "{kind:?}: {r:?}");
            assert_eq!(r.objective.len(), 1 + r.rounds - r.rejected as usize);
            for w in r.objective.windows(2) {
                assert!(w[1] <= w[0], "{kind:?}: objective rose {:?}", r.objective);
            }
            let markers = fit.markers.len();
            let expect = if kind == ReweightKind::Huber {
                0
            } else {
                markers
            };
            assert_eq!(r.covariances.len(), expect);
        }
    }

    /// Reweighting composes with soft tissue's rounds 0 (a body rig's shape
    /// keys: one half-step on the reweighted rigid fit) and is refused with
    /// rounds ≥ 1, whose body refits would drop the weights.
    #[test]
    fn reweight_with_soft_tissue_only_at_rounds_zero() {
        use crate::kinematic::fit::{fit_articulated, ArticulatedOptions};
        use crate::kinematic::soft::SoftTissueOptions;
        let with = |rounds| ArticulatedOptions {
            reweight: Some(ReweightOptions::default()),
            soft_tissue: Some(SoftTissueOptions {
                rounds,
                ..Default::default()
            }),
            ..Default::default()
        };
        for rounds in [1, 4] {
            let e = with(rounds).validate().unwrap_err().to_string();
            assert!(e.contains("reweight") && e.contains("soft_tissue"), "{e}");
        }
        let o = with(0);
        o.validate().unwrap();
        let (c, spec) = soft_leg();
        let fit = fit_articulated(&c.positions, &spec, &o, None).unwrap();
        let r = fit.reweighting.expect("reweighting");
        assert!(r.rounds >= 1, "{r:?}");
        let s = fit.soft_tissue.expect("soft tissue");
        assert!(!s.bones.is_empty(), "no deforming bone");
        // The half-step: J before and after it, not raised.
        assert_eq!(s.costs.len(), 2, "{:?}", s.costs);
        assert!(s.costs[1] <= s.costs[0], "{:?}", s.costs);
    }

    #[test]
    fn options_are_validated() {
        assert!(ReweightOptions::default().validate().is_ok());
        for bad in [
            ReweightOptions {
                rounds: 0,
                ..Default::default()
            },
            ReweightOptions {
                floor: 0.0,
                ..Default::default()
            },
            ReweightOptions {
                floor: 1.5,
                ..Default::default()
            },
            ReweightOptions {
                tolerance: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
