//! Weighted factorization (paper Sec. 2.3, eqs. 10–16), constrained to
//! rigid motions and made monotone.
//!
//! The paper alternates a shape step (eq. 13) and a motion step (eq. 14)
//! that solves a general 12-parameter affine m_i (eqs. 15–16) per frame,
//! with weights C_j = cov(E_j)⁻¹ (eqs. 11–12). As written this is unsound
//! for small clusters: with 4 visible markers the affine m_i is exactly
//! determined (3 markers: under-determined), the shape and the affine
//! motions share a GL(3) gauge along which the alternation drifts, and the
//! projection of the drifted 3×3 block to a rotation then destroys the fit
//! (measured: 20–300 % error on 3–4 marker clusters where the rigid fit has
//! 1–6 %). Here instead, with σ·s_j written s_j and e_ij = w_ij − R_i s_j − t_i
//! (the negative of E_j of eq. 11):
//!
//! * Objective. Φ(θ) = Σ_j n_j log det A_j(θ), with
//!   A_j = S_j + (ε·tr(S_j)/3 + ε₀)·I and S_j = (1/n_j) Σ_i e_ij e_ijᵀ the
//!   residual covariance of marker j (eq. 12's cov(E_j), taken about zero:
//!   under the model the residuals have zero mean). This is the
//!   per-marker-Gaussian negative log-likelihood with the covariances
//!   profiled out; ε (relative, 1e-2) bounds the anisotropy of a weight,
//!   ε₀ (absolute) bounds the weight of a marker that fits very well. ε₀ is
//!   the noise variance per coordinate, estimated once at the rigid start
//!   from second differences over consecutive frames of the rigid residuals
//!   (white noise survives them, smooth soft-tissue motion does not), and
//!   floored at 1e-2 of the mean rigid residual variance (so the weights
//!   differ at most ~100-fold) and at 1e-24.
//! * Weights (eq. 12). log det is concave, so with A_j linear in S_j,
//!   Φ(θ) ≤ Φ(θ_k) + Σ_{i,j} e_ijᵀ C_j e_ij − const, with
//!   C_j = A_j⁻¹ + (ε/3)·tr(A_j⁻¹)·I evaluated at θ_k: the weighted cost
//!   J(θ) = Σ_{i,j} e_ijᵀ C_j e_ij is a majoriser (MM). Every step that
//!   lowers J at fixed C lowers Φ, so the alternation is monotone in Φ
//!   (C_j → cov(E_j)⁻¹ as ε, ε₀ → 0, the paper's eq. 12).
//! * Shape step (eq. 13) with the rigid R_i:
//!   s_j = (Σ_i R_iᵀ C_j R_i)⁻¹ Σ_i R_iᵀ C_j (w_ij − t_i), the exact minimiser
//!   of J over s_j.
//! * Motion step (eq. 14 restricted to rotations; the registration by t_i,
//!   step 2 of the paper's algorithm, is part of it): per frame,
//!   min over R_i ∈ SO(3), t_i of Σ_j e_ijᵀ C_j e_ij. Started from the better
//!   (in J) of the current pose and the weighted Kabsch pose with the scalar
//!   weights tr(C_j)/3 (closed form), then a few (`GN_STEPS_FIRST`, later
//!   `GN_STEPS`) Gauss–Newton steps on (δ, t) with R ← exp([δ]×) R and t
//!   re-solved in closed form, t = (Σ C_j)⁻¹ Σ C_j (w_ij − R s_j) (with
//!   (Σ C_j)⁻¹ once per frame); a step is kept only if it lowers the frame's
//!   cost (halved up to 8 times), so J never increases.
//!   The closed-form candidate is only tried in the first alternation (the
//!   weights then change most from the rigid start); later ones start from
//!   the previous pose, which is already near the optimum of the new
//!   weights. Frames are independent: the motion step runs them in
//!   parallel (rayon), each frame's arithmetic is the same for any
//!   schedule, so results do not depend on the thread count.
//! * Stop (paper step 5) when Φ decreases by less than `TOLERANCE` per
//!   sample (a relative change of the determinants) or after the
//!   iteration budget; the iterate with the lowest Φ is returned, and since
//!   the alternation starts at the rigid fit, Φ(result) ≤ Φ(rigid start).
//!   MM converges linearly: on CMU 01_01's 3–5 marker segments (2,751
//!   frames) Φ/n falls by 1.7–4.5 in all, by 86–98 % of that within 5
//!   alternations and is still moving by ~1e-4 per sample at 50. As the
//!   weighted model's own result it runs `MAX_ITERATIONS`; as the start of
//!   the quadratic LM (which re-optimises every one of these parameters)
//!   `WARM_START_ITERATIONS` suffice (see `crate::fit::fit_segment_with`):
//!   on those 11 segments the quadratic fits from 5 and from 50
//!   alternations have the same error to 4 digits on 10 of them (head:
//!   1.953 % from 5, 1.964 % from 50) and joint residuals within 0.05 mm.
//!
//! Only visible samples of solvable frames take part. The weights live in
//! capture (world) axes as in the paper.

use crate::fit::data::{Samples, State};
use crate::fit::linalg::{exp_so3, nearest_rotation, skew};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rayon::prelude::*;

pub const MAX_ITERATIONS: usize = 50;
/// Budget when the weighted fit only starts the quadratic LM.
pub const WARM_START_ITERATIONS: usize = 5;
/// Stop when Φ decreases by less than this per visible sample.
const TOLERANCE: f64 = 1e-7;
/// Relative regularisation ε of each covariance (anisotropy bound).
const EPS_REL: f64 = 1e-2;
/// ε₀ is at least this fraction of the mean rigid residual variance.
const EPS_FLOOR: f64 = 1e-2;
/// Gauss–Newton steps per frame and motion step: in the first alternation
/// (which may jump to the closed-form pose) and in later ones.
const GN_STEPS_FIRST: usize = 5;
/// Later alternations start from the previous pose; 2 steps reach the same
/// Φ as 5 to 3e-4 per sample on CMU 01_01 after 50 alternations, at 55 %
/// of the cost.
const GN_STEPS: usize = 2;

/// The weighted fit from the rigid one, at most `max_iterations`
/// alternations.
pub fn fit_weighted(s: &Samples, rigid: &State, max_iterations: usize) -> State {
    fit_weighted_traced(s, rigid, max_iterations).0
}

/// The fit and Φ at the rigid start and after every iteration.
pub(crate) fn fit_weighted_traced(
    s: &Samples,
    rigid: &State,
    max_iterations: usize,
) -> (State, Vec<f64>) {
    let mut st = rigid.clone();
    let eps0 = noise_floor(s, &st);
    let (mut phi, mut weights) = objective(s, &st, eps0);
    let mut trace = vec![phi];
    let mut best = (phi, st.clone());
    let n = s.valid_frames().map(|f| s.range(f).len()).sum::<usize>() as f64;
    for it in 0..max_iterations {
        // Common normalisation of the weights (J's minimiser is invariant).
        let mt = weights.iter().map(|c| c.trace()).sum::<f64>() / (3 * weights.len()) as f64;
        if mt.is_finite() && mt > 0.0 {
            weights.iter_mut().for_each(|c| *c /= mt);
        }
        shape_step(s, &mut st, &weights);
        motion_step(s, &mut st, &weights, it == 0);
        let (p, w) = objective(s, &st, eps0);
        trace.push(p);
        if !p.is_finite() {
            break;
        }
        let decrease = phi - p;
        phi = p;
        weights = w;
        if p < best.0 {
            best = (p, st.clone());
        }
        if decrease < TOLERANCE * n {
            break;
        }
    }
    let mut out = best.1;
    out.normalise_rigid();
    (out, trace)
}

/// Rigid residual e_ij = w_ij − σR_i s_j − t_i.
#[inline]
fn residual(s: &Samples, st: &State, f: usize, k: usize) -> Vector3<f64> {
    let j = s.marker[k] as usize;
    s.w[k] - st.rot[f] * st.shape[j] * st.sigma - st.trans[f]
}

/// ε₀: noise variance per coordinate from second differences of the
/// residuals over consecutive valid frames (E|Δ²e|² = 18σ² for white noise
/// of variance σ² per coordinate), floored (see the module docs).
fn noise_floor(s: &Samples, st: &State) -> f64 {
    let np = s.markers;
    // Residuals of the last three frames only (rolling), so the memory is
    // O(P) whatever the length of the take.
    let mut window: [Vec<Option<Vector3<f64>>>; 3] =
        [vec![None; np], vec![None; np], vec![None; np]];
    let (mut var_sum, mut var_n) = (0.0, 0usize);
    let (mut d2, mut dn) = (0.0, 0usize);
    for f in 0..s.frames {
        window.rotate_left(1);
        let row = &mut window[2];
        row.iter_mut().for_each(|e| *e = None);
        if s.valid[f] {
            for k in s.range(f) {
                let e = residual(s, st, f, k);
                var_sum += e.norm_squared();
                var_n += 1;
                row[s.marker[k] as usize] = Some(e);
            }
        }
        if f >= 2 {
            for j in 0..np {
                if let (Some(a), Some(b), Some(c)) = (window[0][j], window[1][j], window[2][j]) {
                    d2 += (a - 2.0 * b + c).norm_squared();
                    dn += 1;
                }
            }
        }
    }
    let noise = if dn > 0 { d2 / (18.0 * dn as f64) } else { 0.0 };
    let mean_var = var_sum / (3.0 * var_n.max(1) as f64);
    noise.max(EPS_FLOOR * mean_var).max(1e-24)
}

/// Φ = Σ_j n_j log det A_j and the MM weights C_j at the current state.
fn objective(s: &Samples, st: &State, eps0: f64) -> (f64, Vec<Matrix3<f64>>) {
    let np = s.markers;
    let mut cov = vec![Matrix3::zeros(); np];
    let mut cnt = vec![0usize; np];
    for f in s.valid_frames() {
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            let e = residual(s, st, f, k);
            cov[j] += e * e.transpose();
            cnt[j] += 1;
        }
    }
    let mut phi = 0.0;
    let mut weights = vec![Matrix3::identity(); np];
    for j in 0..np {
        if cnt[j] == 0 {
            continue;
        }
        let sj = cov[j] / cnt[j] as f64;
        let a = sj + Matrix3::identity() * (EPS_REL * sj.trace() / 3.0 + eps0);
        let Some(ai) = a.try_inverse() else {
            return (f64::NAN, weights);
        };
        phi += cnt[j] as f64 * a.determinant().ln();
        weights[j] = ai + Matrix3::identity() * (EPS_REL / 3.0 * ai.trace());
        // Exact symmetry for the solves below.
        weights[j] = (weights[j] + weights[j].transpose()) * 0.5;
    }
    (phi, weights)
}

/// Eq. 13 with rigid R_i: the exact weighted least-squares rest point.
fn shape_step(s: &Samples, st: &mut State, c: &[Matrix3<f64>]) {
    let np = s.markers;
    let mut lhs = vec![Matrix3::zeros(); np];
    let mut rhs = vec![Vector3::zeros(); np];
    for f in s.valid_frames() {
        let r = st.rot[f] * st.sigma;
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            let rc = r.transpose() * c[j];
            lhs[j] += rc * r;
            rhs[j] += rc * (s.w[k] - st.trans[f]);
        }
    }
    for j in 0..np {
        if let Some(x) = lhs[j].cholesky().map(|l| l.solve(&rhs[j])) {
            if x.iter().all(|v| v.is_finite()) {
                st.shape[j] = x;
            }
        }
    }
}

/// Eq. 14 restricted to rigid motions, frame by frame (see the module docs);
/// `closed_form`: also try the scalar-weight Kabsch pose.
fn motion_step(s: &Samples, st: &mut State, c: &[Matrix3<f64>], closed_form: bool) {
    let (shape, sigma) = (&st.shape, st.sigma);
    st.rot
        .par_iter_mut()
        .zip(st.trans.par_iter_mut())
        .enumerate()
        .filter(|(f, _)| s.valid[*f])
        .for_each_init(Vec::new, |pts, (f, (rot, trans))| {
            pts.clear();
            for k in s.range(f) {
                let j = s.marker[k] as usize;
                pts.push((shape[j] * sigma, s.w[k], c[j]));
            }
            if let Some((r, t)) = frame_pose(pts, rot, trans, closed_form) {
                *rot = r;
                *trans = t;
            }
        });
}

/// Weighted cost of one frame's pose over (shape point, sample, weight).
fn frame_cost(
    pts: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> f64 {
    pts.iter()
        .map(|(sp, w, c)| {
            let e = w - r * sp - t;
            e.dot(&(c * e))
        })
        .sum()
}

/// t minimising the frame cost for a given R:
/// t = (Σ C_j)⁻¹ Σ C_j (w_j − R s_j), with (Σ C_j)⁻¹ and Σ C_j w_j fixed for
/// the frame (`TranslationSolver`).
struct TranslationSolver {
    csum_inv: Matrix3<f64>,
    cw: Vector3<f64>,
}

impl TranslationSolver {
    fn new(pts: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)]) -> Option<Self> {
        let mut csum = Matrix3::zeros();
        let mut cw = Vector3::zeros();
        for (_, w, c) in pts {
            csum += c;
            cw += c * w;
        }
        let csum_inv = csum.cholesky()?.inverse();
        Some(TranslationSolver { csum_inv, cw })
    }

    fn solve(
        &self,
        pts: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)],
        r: &Matrix3<f64>,
    ) -> Vector3<f64> {
        let crs: Vector3<f64> = pts.iter().map(|(sp, _, c)| c * (r * sp)).sum();
        self.csum_inv * (self.cw - crs)
    }
}

/// Pose of one frame no worse (in the weighted cost) than (r0, t0).
fn frame_pose(
    pts: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)],
    r0: &Matrix3<f64>,
    t0: &Vector3<f64>,
    closed_form: bool,
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let mut r = *r0;
    let mut t = *t0;
    let mut cost = frame_cost(pts, &r, &t);
    let ts = TranslationSolver::new(pts)?;
    let consider =
        |rc: Matrix3<f64>, r: &mut Matrix3<f64>, t: &mut Vector3<f64>, cost: &mut f64| {
            let tc = ts.solve(pts, &rc);
            let cc = frame_cost(pts, &rc, &tc);
            if cc < *cost {
                (*r, *t, *cost) = (rc, tc, cc);
            }
        };
    // The current rotation with its optimal t, and the scalar-weight Kabsch.
    consider(r, &mut r, &mut t, &mut cost);
    if closed_form {
        if let Some(rk) = weighted_kabsch(pts) {
            consider(rk, &mut r, &mut t, &mut cost);
        }
    }
    // Gauss–Newton on (δ, Δt): e_j(δ) ≈ e_j + [R s_j]× δ − Δt.
    let steps = if closed_form {
        GN_STEPS_FIRST
    } else {
        GN_STEPS
    };
    for _ in 0..steps {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for (sp, w, c) in pts {
            let rs = r * sp;
            let e = w - rs - t;
            let mut jac = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&rs));
            jac.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-Matrix3::identity()));
            let jc = jac.transpose() * c;
            h += jc * jac;
            g += jc * e;
        }
        let Some(step) = h.cholesky().map(|l| -l.solve(&g)) else {
            break;
        };
        let delta = Vector3::new(step[0], step[1], step[2]);
        let size = delta.norm();
        if size.is_nan() || size <= 1e-12 {
            break;
        }
        let mut lambda = 1.0;
        let mut improved = false;
        for _ in 0..8 {
            let rc = exp_so3(&(delta * lambda)) * r;
            let tc = ts.solve(pts, &rc);
            let cc = frame_cost(pts, &rc, &tc);
            if cc < cost {
                (r, t, cost) = (rc, tc, cc);
                improved = true;
                break;
            }
            lambda *= 0.5;
        }
        if !improved {
            break;
        }
    }
    Some((r, t))
}

/// Closed-form weighted Procrustes with the scalar weights tr(C_j)/3.
fn weighted_kabsch(pts: &[(Vector3<f64>, Vector3<f64>, Matrix3<f64>)]) -> Option<Matrix3<f64>> {
    let wsum: f64 = pts.iter().map(|p| p.2.trace()).sum();
    if wsum.is_nan() || wsum <= 0.0 {
        return None;
    }
    let cs = pts.iter().map(|p| p.0 * p.2.trace()).sum::<Vector3<f64>>() / wsum;
    let cw = pts.iter().map(|p| p.1 * p.2.trace()).sum::<Vector3<f64>>() / wsum;
    let mut hm = Matrix3::zeros();
    for (sp, w, c) in pts {
        hm += (w - cw) * (sp - cs).transpose() * c.trace();
    }
    if !hm.iter().all(|v| v.is_finite()) || hm.norm() == 0.0 {
        return None;
    }
    Some(nearest_rotation(&hm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::rigid::fit_rigid;
    use crate::markers::Positions;
    use crate::synth::SplitMix64;

    /// 4-marker cluster, marker 3 deforming by up to `d`, noise `noise`.
    fn cluster(frames: usize, d: f64, noise: f64, seed: u64) -> Positions {
        let mut rng = SplitMix64::new(seed);
        let shape = [
            Vector3::new(60.0, 0.0, 10.0),
            Vector3::new(-40.0, 30.0, 0.0),
            Vector3::new(-10.0, -50.0, 20.0),
            Vector3::new(5.0, 10.0, -45.0),
        ];
        let mut p = Positions::missing(frames, 4);
        for f in 0..frames {
            let u = f as f64 / frames as f64;
            let r = exp_so3(&Vector3::new(
                1.5 * u,
                (5.0 * u).sin(),
                0.3 * (3.0 * u).cos(),
            ));
            let t = Vector3::new(300.0 * u, 20.0 * (4.0 * u).sin(), 900.0);
            for (j, x) in shape.iter().enumerate() {
                let mut y = *x;
                if j == 3 {
                    y += Vector3::new(1.0, 0.5, -0.7) * d * (7.0 * u).sin();
                }
                let n = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise;
                p.set(f, j, Some(r * y + t + n));
            }
        }
        p
    }

    #[test]
    fn objective_is_monotone_and_below_the_rigid_start() {
        for seed in 1..4 {
            let p = cluster(200, 15.0, 0.3, seed);
            let s = Samples::new(&p).unwrap();
            let rigid = fit_rigid(&s);
            let (out, trace) = fit_weighted_traced(&s, &rigid, MAX_ITERATIONS);
            assert!(trace.len() >= 2);
            for w in trace.windows(2) {
                assert!(w[1] <= w[0] + 1e-9 * w[0].abs(), "Φ increased: {trace:?}");
            }
            let eps0 = noise_floor(&s, &rigid);
            let (p_out, _) = objective(&s, &out, eps0);
            assert!(
                p_out <= trace[0],
                "Φ {p_out} above the rigid start {}",
                trace[0]
            );
            assert!(trace[0] - p_out > 1.0, "no progress: {trace:?}");
            for r in &out.rot {
                assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-10);
                assert!((r.determinant() - 1.0).abs() < 1e-10);
            }
        }
    }
}
