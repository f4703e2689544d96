//! Global search over the orientation of the local axes for
//! `LocalFrame::Optimal` (the gauge G of eq. 1 is not a symmetry of the
//! quadratic model, eqs. 17–22, and the cost is rugged over SO(3)).
//!
//! Symmetries. Conjugating by a sign flip D = diag(±1, ±1, ±1), det D = 1,
//! maps the model onto itself: Γ → DΓD stays upper triangular, Ω's zero
//! diagonal and Λ's pattern (eqs. 20–22) are kept, only signs change. No axis
//! permutation does (Γ upper triangular becomes lower). So orientations only
//! matter modulo the 4 flips (`flips`), and the 24 rotations of the cube
//! group reduce to 6 classes, one per axis permutation (`cube_classes`).
//!
//! Stages:
//! 1. Candidates: the principal axes (identity), the 6 cube classes and
//!    `RANDOM` seeded uniform rotations on SO(3) (deterministic; the seed is
//!    fixed), all relative to the principal axes of the weighted fit.
//! 2. Proxy score per candidate Q (in parallel, rayon): rest shape Qᵀŝ and
//!    R_i Q from the weighted fit, then on at most `PROXY_FRAMES` evenly
//!    strided frames `SWEEPS` alternations of (per frame) the linear least
//!    squares of the coefficients (`coeffs::linear_init`, projected onto the
//!    bounds), a Kabsch update of R_i, t_i and the coefficients again, and
//!    (per rest point) one Gauss–Newton step of ŝ_j; the score is the
//!    residual after the last sweep. O(F·P) per candidate, no LM.
//! 3. The best `STARTS` candidates distinct modulo the flips (≥ `DISTINCT`
//!    apart), plus the principal axes, are each run through the full LM
//!    (free rotation gauge); the lowest final cost wins. Including the
//!    principal start means the result is never worse than the former
//!    `Optimal` (a local optimum from the principal axes).
//!
//! Measured (`examples/frame_search.rs`, cube subsampled to 102 points,
//! 240 frames, capture rotated by a random rotation, noise-free; error %
//! principal / first / this search; the same data unrotated fitted with
//! `first`): d = 0.3: 1.439 / 3.442 / 0.814 (0.510); d = 0.4: 2.355 /
//! 4.147 / 2.337 (0.669). The search lowers the error but its best proxy
//! candidates are not the true axes (84° and 108° away modulo the flips):
//! injecting the true axes as a candidate, the proxy ranks them first
//! before any refinement and the LM from them reaches 0.496 % at 1.25°, so
//! the candidate set is too coarse for the proxy's narrow basins; a pattern
//! search refining the 6 best candidates on the proxy (tried, 4 s) moved
//! the true candidate 10° off and preferred wrong orientations, so the
//! proxy with the weighted fit's pose is biased at d ≥ 0.3. Cost on the
//! paper's case (156 points, 500 frames, d = 0.3): 3.6–5.8 s against
//! 0.94–1.35 s for `principal` (shared 2-core machine), error 0.988 %
//! against 1.37 %.

use crate::fit::coeffs::{linear_init, project};
use crate::fit::data::{Samples, State};
use crate::fit::linalg::kabsch_centred;
use crate::fit::{basis, deformation_matrix};
use crate::synth::SplitMix64;
use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// Random rotations scored besides the cube classes.
pub const RANDOM: usize = 120;
/// Frames (evenly strided) the proxy sees.
pub const PROXY_FRAMES: usize = 40;
/// Linear-fit / Kabsch alternations of the proxy.
pub const SWEEPS: usize = 4;
/// Candidates besides the principal axes run through the full LM.
pub const STARTS: usize = 2;
/// Minimum angle (radians, modulo flips) between two LM starts.
pub const DISTINCT: f64 = 0.35;
const SEED: u64 = 0x6c6f_6361_6c66_7261;

/// The sign flips with det +1: the model's symmetries of the local axes.
pub fn flips() -> [Matrix3<f64>; 4] {
    let d = |a: f64, b: f64, c: f64| Matrix3::from_diagonal(&Vector3::new(a, b, c));
    [
        d(1.0, 1.0, 1.0),
        d(1.0, -1.0, -1.0),
        d(-1.0, 1.0, -1.0),
        d(-1.0, -1.0, 1.0),
    ]
}

/// One rotation per axis permutation: the cube group modulo `flips`.
pub fn cube_classes() -> Vec<Matrix3<f64>> {
    let perms = [
        [0, 1, 2],
        [1, 2, 0],
        [2, 0, 1],
        [1, 0, 2],
        [0, 2, 1],
        [2, 1, 0],
    ];
    perms
        .iter()
        .map(|p| {
            let mut m = Matrix3::zeros();
            for (c, &r) in p.iter().enumerate() {
                m[(r, c)] = 1.0;
            }
            if m.determinant() < 0.0 {
                m.column_mut(2).neg_mut();
            }
            m
        })
        .collect()
}

/// Angle (radians) between two sets of local axes (columns of `a`, `b` in
/// a common frame) modulo the model's symmetries.
pub fn axes_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    flips()
        .iter()
        .map(|d| {
            let r = a.transpose() * b * d;
            ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Candidate orientations (relative to the current axes): identity, the cube
/// classes, then `RANDOM` seeded uniform rotations.
pub fn candidates() -> Vec<Matrix3<f64>> {
    let mut out = cube_classes();
    let mut rng = SplitMix64::new(SEED);
    for _ in 0..RANDOM {
        // Uniform on SO(3): a normalised 4-D Gaussian quaternion.
        let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
        out.push(
            UnitQuaternion::from_quaternion(q)
                .to_rotation_matrix()
                .into_inner(),
        );
    }
    out
}

/// Proxy cost of the axes `q` (see module docs, stage 2).
pub fn proxy_cost(
    s: &Samples,
    st: &State,
    q: &Matrix3<f64>,
    frames: &[usize],
    prior: f64,
    bound: f64,
    volume: bool,
) -> f64 {
    let mut shape: Vec<Vector3<f64>> = st.shape.iter().map(|p| q.transpose() * p).collect();
    let mut rot: Vec<Matrix3<f64>> = frames.iter().map(|&f| st.rot[f] * q).collect();
    let mut trans: Vec<Vector3<f64>> = frames.iter().map(|&f| st.trans[f]).collect();
    let mut coef = vec![crate::fit::RIGID_COEFFICIENTS; frames.len()];
    let sg = st.sigma;
    let mut total = 0.0;
    for sweep in 0..SWEEPS {
        total = 0.0;
        for (a, &f) in frames.iter().enumerate() {
            total += frame_sweep(
                s,
                f,
                &shape,
                sg,
                &mut rot[a],
                &mut trans[a],
                &mut coef[a],
                prior,
                bound,
                volume,
            );
        }
        if sweep + 1 < SWEEPS {
            shape_step(s, frames, &mut shape, sg, &rot, &trans, &coef);
        }
    }
    total
}

/// One frame of the proxy: linear coefficients, then Kabsch on the model
/// points, then the coefficients again; returns the residual.
#[allow(clippy::too_many_arguments)]
fn frame_sweep(
    s: &Samples,
    f: usize,
    shape: &[Vector3<f64>],
    sg: f64,
    r: &mut Matrix3<f64>,
    t: &mut Vector3<f64>,
    c: &mut [f64; 18],
    prior: f64,
    bound: f64,
    volume: bool,
) -> f64 {
    let pts: Vec<Vector3<f64>> = s.range(f).map(|k| shape[s.marker[k] as usize]).collect();
    let mut res = 0.0;
    for pass in 0..2 {
        let rt = r.transpose();
        let tg: Vec<Vector3<f64>> = s.range(f).map(|k| rt * (s.w[k] - *t) / sg).collect();
        let (mut cn, tau) = linear_init(&pts, &tg, prior);
        project(&mut cn, bound, volume);
        *c = cn;
        *t += *r * tau * sg;
        let m = deformation_matrix(c);
        let model: Vec<Vector3<f64>> = pts
            .iter()
            .map(|p| m * SVector::<f64, 9>::from(basis(p)) * sg)
            .collect();
        res = s
            .range(f)
            .zip(&model)
            .map(|(k, p)| (s.w[k] - *r * p - *t).norm_squared())
            .sum();
        if pass == 1 {
            break;
        }
        let n = model.len() as f64;
        let cm = model.iter().sum::<Vector3<f64>>() / n;
        let cw = s.range(f).map(|k| s.w[k]).sum::<Vector3<f64>>() / n;
        let data: Vec<Vector3<f64>> = s.range(f).map(|k| s.w[k] - cw).collect();
        let centred: Vec<Vector3<f64>> = model.iter().map(|p| p - cm).collect();
        if let Some(rn) = kabsch_centred(&centred, &data) {
            *r = rn;
            *t = cw - *r * cm;
        }
    }
    res
}

/// One Gauss–Newton step of every rest point with the frames fixed, then
/// the centroid and RMS radius restored.
fn shape_step(
    s: &Samples,
    frames: &[usize],
    shape: &mut [Vector3<f64>],
    sg: f64,
    rot: &[Matrix3<f64>],
    trans: &[Vector3<f64>],
    coef: &[[f64; 18]],
) {
    let np = shape.len();
    let mut h = vec![Matrix3::<f64>::identity() * 1e-9; np];
    let mut g = vec![Vector3::<f64>::zeros(); np];
    for (a, &f) in frames.iter().enumerate() {
        let m = deformation_matrix(&coef[a]);
        let rt = rot[a].transpose();
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            let p = shape[j];
            let v = rt * (s.w[k] - trans[a]) / sg;
            let e = v - m * SVector::<f64, 9>::from(basis(&p));
            // ∂s̃/∂s (9×3) for s̃ = [x y z x² y² z² xy yz zx].
            let (x, y, z) = (p.x, p.y, p.z);
            let d = nalgebra::SMatrix::<f64, 9, 3>::from_row_slice(&[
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
            ]);
            let jm = m * d;
            h[j] += jm.transpose() * jm;
            g[j] += jm.transpose() * e;
        }
    }
    for j in 0..np {
        if let Some(dx) = h[j].lu().solve(&g[j]) {
            shape[j] += dx;
        }
    }
    let c = shape.iter().sum::<Vector3<f64>>() / np as f64;
    let rms = (shape.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / np as f64).sqrt();
    for p in shape.iter_mut() {
        *p = (*p - c) / rms.max(f64::MIN_POSITIVE);
    }
}

/// Evenly strided valid frames, at most `n`.
fn strided(s: &Samples, n: usize) -> Vec<usize> {
    let valid: Vec<usize> = s.valid_frames().collect();
    if valid.len() <= n {
        return valid;
    }
    (0..n).map(|i| valid[i * valid.len() / n]).collect()
}

/// The LM starts (relative axes, first = identity): the principal axes and
/// the `STARTS` best-scoring candidates distinct modulo the flips.
pub fn starts(s: &Samples, st: &State, prior: f64, bound: f64, volume: bool) -> Vec<Matrix3<f64>> {
    let frames = strided(s, PROXY_FRAMES);
    let cands = candidates();
    let mut scored: Vec<(f64, usize)> = cands
        .par_iter()
        .enumerate()
        .map(|(i, q)| (proxy_cost(s, st, q, &frames, prior, bound, volume), i))
        .collect();
    scored.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let mut out = vec![Matrix3::identity()];
    for &(_, i) in &scored {
        if out.len() > STARTS {
            break;
        }
        if out.iter().all(|o| axes_angle(o, &cands[i]) > DISTINCT) {
            out.push(cands[i]);
        }
    }
    out
}
