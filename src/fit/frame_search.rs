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
//! 1. Candidates: the 6 cube classes (the first is the principal axes) and
//!    `RANDOM` seeded uniform rotations on SO(3) (deterministic; the seed is
//!    fixed), all relative to the principal axes of the weighted fit.
//! 2. Proxy score per candidate Q (in parallel over candidates, rayon): rest
//!    shape Qᵀŝ and R_i Q from the weighted fit, then on a few evenly
//!    strided frames, alternations of (per frame) the linear least squares
//!    of the coefficients (`coeffs::linear_init`, projected onto the
//!    bounds), a Kabsch update of R_i, t_i and the coefficients again, and
//!    (per rest point) one Gauss–Newton step of ŝ_j; the score is the
//!    residual after the last sweep. O(F·P) per candidate, no LM. Every
//!    candidate is screened on `COARSE_FRAMES` frames with `COARSE_SWEEPS`
//!    sweeps, the best `RESCORED` re-scored on `PROXY_FRAMES` with `SWEEPS`.
//!    Injecting the true axes and rotations of them by 5–45° into the
//!    candidates (cube, 102 points, 240 frames, d = 0.3), the proxy ranks
//!    those within 20° of the truth above every random candidate on 2 of 3
//!    seeds; its basin is ~20–30° wide, hence the dense candidate set.
//! 3. LM screen (`search`): the principal axes and the best `SCREENED`
//!    candidates distinct modulo the flips (≥ `DISTINCT` apart) each get
//!    `SCREEN_ITERATIONS` of the full free-gauge LM on a sub-problem of
//!    `SCREEN_FRAMES` evenly strided frames and `SCREEN_MARKERS` evenly
//!    strided markers (in parallel over the starts, rayon; each LM is itself
//!    deterministic), and the lowest final cost wins, its axes corrected by
//!    the common rotation the screen's LM gave them.
//! 4. (`fit::optimal_lm`) The full LM from the winner to convergence, beside
//!    the `Principal` fit converged; the search's fit is kept only when it is
//!    lower in the objective and not higher in the residual, so `optimal` is
//!    never worse than `principal` in either.
//!
//! Measured (`examples/frame_search.rs`, `examples/hidden`: 102 of the
//! cube's points re-centred, 240 frames, capture rotated by a seeded random
//! rotation; error %, angle of the recovered axes to the true ones modulo
//! the flips, mean over frames; "true axes" fits the unrotated data with
//! `first`):
//!
//! | case (seeds 0–3, d = 0.1–0.4) | principal | optimal | true axes | angle |
//! |---|---|---|---|---|
//! | noise-free | 0.168–3.024 | ≤ 1e-9 (16 of 16) | ≤ 3e-10 | 0.00° |
//! | σ = 0.01 | 1.232–3.242 | 1.144–1.227 | 1.14–1.23 | 0.11–0.24° |
//! | 15 % missing | 0.167–3.011 | ≤ 1e-9 (16 of 16) | ≤ 3e-10 | 0.00° |
//!
//! so optimal equals the true-axes fit (within 1.0× the noise floor). On
//! last session's construction (subset not re-centred, where even the true
//! axes leave 0.07–0.92 %: the centroid shift moves quadratic terms into
//! Γ's lower triangle) all 24 noise-free cases (seeds 0–5) now match the
//! true-axes fit to ≤ 0.024 pp, including d = 0.4 seed 1 (0.396 % at 1.49°,
//! was 1.853 % at 80.6° with 8 full-size LM starts: its basin ranked 20th
//! on the proxy, and 24 screened starts reach it).
//!
//! Cost on the paper's case (156 points, 500 frames, d = 0.3, axes not
//! hidden, default options; `cargo bench --bench hot_paths`, group
//! `cube_500x156_frame`): see BENCH.md. Real segments
//! (`examples/evaluate.rs --stride 4`, the 50 shared segments with ≥ 4
//! markers): optimal minus principal −0.205 % on average, lower on 49, equal
//! on one (opensim_walking2 head, where the search's fit was lower in the
//! objective but 0.298 against 0.295 % in error, so principal is kept);
//! none worse. The search costs a fixed ~1 s per small segment on a loaded
//! 2-core machine (75 s against 3.4 s for the 50 segments at load ≈ 10),
//! see README. Bone pins (sta_OTTAWA_walking, all frames, optimal;
//! principal in brackets): relative rotation vs bone, mean, thigh 5.586°
//! (5.494°), shank 3.440° (4.002°); mean translation thigh 13.95 (13.63)
//! mm, shank 5.46 (4.93) mm; knee centre from skin vs from bones 56.62
//! (54.27) mm, ⊥ axis 22.21 (16.47) mm, hinge axis 10.42° (10.77°). Worse
//! for the knee centre and the translations, and over the 26 segments of
//! every bone-pin take (`examples/bonepin_all.rs`, mean relative-motion
//! error against the bone) 5.15° / 11.24 mm against 4.71° / 9.94 mm for
//! principal (worse in rotation on 17, in translation on 14), so
//! `principal` stays the default.

use crate::fit::coeffs::{linear_init, project};
use crate::fit::data::{Samples, State};
use crate::fit::linalg::{kabsch_centred, nearest_rotation, non_collinear};
use crate::fit::quadratic::{structured_path_slower, LmSettings};
use crate::fit::{basis, deformation_matrix};
use crate::synth::SplitMix64;
use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// Random rotations scored besides the cube classes.
pub const RANDOM: usize = 1000;
/// Frames (evenly strided) the proxy sees.
pub const PROXY_FRAMES: usize = 40;
/// Frames and sweeps of the coarse proxy that screens every candidate.
pub const COARSE_FRAMES: usize = 12;
pub const COARSE_SWEEPS: usize = 2;
/// Candidates re-scored by the full proxy.
pub const RESCORED: usize = 40;
/// Linear-fit / Kabsch alternations of the proxy.
pub const SWEEPS: usize = 4;
/// Candidates besides the principal axes run through the LM screen.
pub const SCREENED: usize = 24;
/// Frames and markers (evenly strided) of the screen's sub-problem.
pub const SCREEN_FRAMES: usize = 48;
pub const SCREEN_MARKERS: usize = 48;
/// LM iterations of each start on the sub-problem.
pub const SCREEN_ITERATIONS: usize = 6;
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
// The LM settings it mirrors (prior, bound, volume) are passed as they are.
#[allow(clippy::too_many_arguments)]
pub fn proxy_cost(
    s: &Samples,
    st: &State,
    q: &Matrix3<f64>,
    frames: &[usize],
    sweeps: usize,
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
    for sweep in 0..sweeps {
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
        if sweep + 1 < sweeps {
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
            let d = crate::fit::basis_jacobian(&p);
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
/// the `SCREENED` best-scoring candidates distinct modulo the flips.
pub fn starts(s: &Samples, st: &State, prior: f64, bound: f64, volume: bool) -> Vec<Matrix3<f64>> {
    let coarse = strided(s, COARSE_FRAMES);
    let frames = strided(s, PROXY_FRAMES);
    let cands = candidates();
    let mut scored: Vec<(f64, usize)> = cands
        .par_iter()
        .enumerate()
        .map(|(i, q)| {
            (
                proxy_cost(s, st, q, &coarse, COARSE_SWEEPS, prior, bound, volume),
                i,
            )
        })
        .collect();
    scored.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    scored.truncate(RESCORED);
    let mut scored: Vec<(f64, usize)> = scored
        .par_iter()
        .map(|&(_, i)| {
            (
                proxy_cost(s, st, &cands[i], &frames, SWEEPS, prior, bound, volume),
                i,
            )
        })
        .collect();
    scored.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let mut out = vec![Matrix3::identity()];
    for &(_, i) in &scored {
        if out.len() > SCREENED {
            break;
        }
        if out.iter().all(|o| axes_angle(o, &cands[i]) > DISTINCT) {
            out.push(cands[i]);
        }
    }
    out
}

/// Evenly strided indices of `0..n`, at most `k`.
fn strided_indices(n: usize, k: usize) -> Vec<usize> {
    if n <= k {
        return (0..n).collect();
    }
    (0..k).map(|i| i * n / k).collect()
}

/// The samples and the state restricted to `frames` and `markers`
/// (renumbered), the state renormalised (`State::normalise_rigid`). None
/// when a kept marker is never visible in a solvable kept frame.
fn sub_problem(
    s: &Samples,
    st: &State,
    frames: &[usize],
    markers: &[usize],
) -> Option<(Samples, State)> {
    let mut index = vec![u32::MAX; s.markers];
    for (n, &j) in markers.iter().enumerate() {
        index[j] = n as u32;
    }
    let mut sub = Samples {
        frames: frames.len(),
        markers: markers.len(),
        centre: s.centre,
        scale0: s.scale0,
        start: vec![0],
        marker: Vec::new(),
        w: Vec::new(),
        valid: Vec::with_capacity(frames.len()),
    };
    let mut seen = vec![false; markers.len()];
    for &f in frames {
        let first = sub.w.len();
        for k in s.range(f) {
            let j = index[s.marker[k] as usize];
            if j != u32::MAX {
                sub.marker.push(j);
                sub.w.push(s.w[k]);
            }
        }
        sub.start.push(sub.w.len());
        let pts = &sub.w[first..];
        let c = pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64;
        let scatter = pts
            .iter()
            .map(|p| (p - c) * (p - c).transpose())
            .sum::<Matrix3<f64>>();
        let valid = pts.len() >= 3 && non_collinear(&scatter);
        if valid {
            for &j in &sub.marker[first..] {
                seen[j as usize] = true;
            }
        }
        sub.valid.push(valid);
    }
    if !seen.iter().all(|&v| v) {
        return None;
    }
    let mut sst = State {
        rot: frames.iter().map(|&f| st.rot[f]).collect(),
        trans: frames.iter().map(|&f| st.trans[f]).collect(),
        coef: frames.iter().map(|&f| st.coef[f]).collect(),
        shape: markers.iter().map(|&j| st.shape[j]).collect(),
        sigma: st.sigma,
    };
    sst.normalise_rigid();
    Some((sub, sst))
}

/// Stage 3: the LM screen. Every start of `starts` gets
/// `SCREEN_ITERATIONS` of the free-gauge LM on the sub-problem of
/// `SCREEN_FRAMES` frames and `SCREEN_MARKERS` markers (in parallel over the
/// starts); returns the axes of the lowest final cost (ties: the earlier
/// start), corrected by the common rotation the LM gave the local axes
/// there (the chordal mean of (R_i Q)ᵀ R_i' over the sub-problem's frames).
pub fn search(s: &Samples, st: &State, set: &LmSettings) -> Matrix3<f64> {
    let starts = starts(s, st, set.prior, set.bound, set.volume);
    let valid: Vec<usize> = s.valid_frames().collect();
    let frames: Vec<usize> = strided_indices(valid.len(), SCREEN_FRAMES)
        .into_iter()
        .map(|i| valid[i])
        .collect();
    let markers = strided_indices(s.markers, SCREEN_MARKERS);
    let sub = sub_problem(s, st, &frames, &markers)
        .or_else(|| sub_problem(s, st, &valid, &(0..s.markers).collect::<Vec<_>>()));
    let Some((sub, sst)) = sub else {
        return Matrix3::identity();
    };
    let screen = LmSettings {
        max_iterations: SCREEN_ITERATIONS.min(set.max_iterations),
        fix_rotation: None,
        principal: false,
        dense_schur: structured_path_slower(sub.markers),
        ..set.clone()
    };
    let results: Vec<(f64, Matrix3<f64>)> = starts
        .par_iter()
        .map(|q| {
            let mut trial = sst.clone();
            crate::fit::frame::apply_axes(&mut trial, q);
            let before = trial.rot.clone();
            match super::run_lm(&sub, &mut trial, &screen, &|_, _| true) {
                Ok(r) if r.final_cost.is_finite() => {
                    let mut m = Matrix3::zeros();
                    for f in sub.valid_frames() {
                        m += before[f].transpose() * trial.rot[f];
                    }
                    (r.final_cost, q * nearest_rotation(&m))
                }
                _ => (f64::INFINITY, *q),
            }
        })
        .collect();
    let mut best = (f64::INFINITY, Matrix3::identity());
    for r in results {
        if r.0 < best.0 {
            best = r;
        }
    }
    best.1
}
