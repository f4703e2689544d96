//! Rigid factorization (paper Sec. 2.1) and its gap-tolerant replacement.
//!
//! Complete data: register every frame on its centroid (eq. 2), rank-3
//! truncated SVD W̃ ≈ U₃Σ₃V₃ᵀ (eq. 3), M̂ = U₃Σ₃^½, Ŝ = Σ₃^½V₃ᵀ (eqs. 4–5),
//! metric upgrade M = M̂A, S = A⁻¹Ŝ (eq. 6) with Q = AAᵀ solved linearly from
//! M̂_i Q M̂_iᵀ = I for every frame, A from the eigendecomposition of Q, the
//! reflection fixed (det R_1 = +1), each 3×3 block projected to the nearest
//! rotation.
//!
//! Missing samples: the SVD needs a complete matrix, so instead each frame is
//! aligned by Kabsch on its visible markers to a reference shape that is
//! refined iteratively (starting from the frame with the most markers).
//!
//! Both are then refined by Procrustes alternation (per-frame Kabsch, then
//! each rest point as the mean of its back-projected samples), which
//! converges to the least-squares rigid fit on the visible samples.

use crate::fit::data::{Samples, State};
use crate::fit::linalg::{kabsch_centred, nearest_rotation};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, Matrix6, Vector3, Vector6};

pub fn fit_rigid(s: &Samples) -> State {
    let mut st = if s.complete() {
        svd_factorization(s).unwrap_or_else(|| kabsch_init(s))
    } else {
        kabsch_init(s)
    };
    procrustes_refine(s, &mut st, 30, 1e-12);
    st.normalise_rigid();
    st
}

/// Frames per block of W̃ when accumulating its Gram matrix.
const GRAM_BLOCK: usize = 1024;

/// The registered (centroid-subtracted, eq. 2) 3×P block of frame f.
fn registered_block(s: &Samples, f: usize, out: &mut DMatrixViewMut<f64>) {
    let c = s.frame_centroid(f);
    for k in s.range(f) {
        let d = s.w[k] - c;
        let j = s.marker[k] as usize;
        for a in 0..3 {
            out[(a, j)] = d[a];
        }
    }
}

// Long on purpose: Sec. 2.1 in order (registration, the W̃ᵀW̃ sums over
// frame blocks, rank-3 SVD eqs. 3–5, metric upgrade eq. 6, rotations per
// frame); each step consumes the previous one's matrices.
fn svd_factorization(s: &Samples) -> Option<State> {
    let frames: Vec<usize> = s.valid_frames().collect();
    let (nv, np) = (frames.len(), s.markers);
    // Rank-3 truncated SVD (eqs. 3–5) through the P×P Gram matrix W̃ᵀW̃ =
    // V Σ² Vᵀ (much cheaper than an SVD of the 3F×P matrix): V₃, Σ₃ from its
    // top eigenpairs, U₃Σ₃ = W̃V₃. W̃ is never formed whole: its Gram matrix
    // is summed over blocks of GRAM_BLOCK frames and U₃ is computed frame by
    // frame (a 50,000 × 40 take would need 2 × 48 MB for W̃ and its
    // transpose).
    let mut gram = DMatrix::<f64>::zeros(np, np);
    let mut block = DMatrix::<f64>::zeros(3 * GRAM_BLOCK.min(nv), np);
    for chunk in frames.chunks(GRAM_BLOCK) {
        block.fill(0.0);
        for (row, &f) in chunk.iter().enumerate() {
            registered_block(s, f, &mut block.view_mut((3 * row, 0), (3, np)));
        }
        let rows = 3 * chunk.len();
        let b = block.rows(0, rows);
        gram.gemm_tr(1.0, &b, &b, 1.0);
    }
    let eig = gram.symmetric_eigen();
    let mut order: Vec<usize> = (0..np).collect();
    order.sort_by(|&a, &b| {
        eig.eigenvalues[b]
            .partial_cmp(&eig.eigenvalues[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let ev = |k: usize| eig.eigenvalues[order[k]].max(0.0);
    if np < 3 || ev(2) <= 1e-24 * ev(0) || ev(0) <= 0.0 {
        return None;
    }
    let sv = [ev(0).sqrt(), ev(1).sqrt(), ev(2).sqrt()];
    let vt = DMatrix::from_fn(3, np, |k, j| eig.eigenvectors[(j, order[k])]);
    let sq = Vector3::new(sv[0].sqrt(), sv[1].sqrt(), sv[2].sqrt());
    // M̂_i = U₃,i Σ₃^½ = (W̃_i V₃) Σ₃^-½, once per frame (3×3 each).
    let mut wi = DMatrix::<f64>::zeros(3, np);
    let mhat: Vec<Matrix3<f64>> = frames
        .iter()
        .map(|&f| {
            wi.fill(0.0);
            registered_block(s, f, &mut wi.view_mut((0, 0), (3, np)));
            let wv = &wi * vt.transpose();
            Matrix3::from_fn(|a, b| wv[(a, b)] / sv[b] * sq[b])
        })
        .collect();
    // Metric upgrade: least squares for the 6 entries of Q = AAᵀ.
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    for row in 0..nv {
        let m = mhat[row];
        for a in 0..3 {
            for b in a..3 {
                let (ma, mb) = (m.row(a), m.row(b));
                let coef = Vector6::new(
                    ma[0] * mb[0],
                    ma[0] * mb[1] + ma[1] * mb[0],
                    ma[0] * mb[2] + ma[2] * mb[0],
                    ma[1] * mb[1],
                    ma[1] * mb[2] + ma[2] * mb[1],
                    ma[2] * mb[2],
                );
                let rhs = if a == b { 1.0 } else { 0.0 };
                ata += coef * coef.transpose();
                atb += coef * rhs;
            }
        }
    }
    let q = ata.lu().solve(&atb)?;
    let qm = Matrix3::new(q[0], q[1], q[2], q[1], q[3], q[4], q[2], q[4], q[5]);
    let eig = qm.symmetric_eigen();
    let emax = eig.eigenvalues.max();
    if emax.is_nan() || emax <= 0.0 {
        return None;
    }
    let d = eig.eigenvalues.map(|e| e.max(1e-12 * emax).sqrt());
    let mut a = eig.eigenvectors * Matrix3::from_diagonal(&d);
    if (mhat[0] * a).determinant() < 0.0 {
        a = -a;
    }
    let ainv = a.try_inverse()?;
    let shape: Vec<Vector3<f64>> = (0..np)
        .map(|j| ainv * Vector3::new(sq[0] * vt[(0, j)], sq[1] * vt[(1, j)], sq[2] * vt[(2, j)]))
        .collect();
    let mut st = State::rigid(s.frames, shape);
    for (row, &f) in frames.iter().enumerate() {
        st.rot[f] = nearest_rotation(&(mhat[row] * a));
        st.trans[f] = s.frame_centroid(f);
    }
    Some(st)
}

/// Per-frame Kabsch against an iteratively refined reference shape; used
/// when markers are missing.
fn kabsch_init(s: &Samples) -> State {
    let np = s.markers;
    let f0 = s
        .valid_frames()
        .max_by_key(|&f| (s.range(f).len(), std::cmp::Reverse(f)))
        .unwrap_or(0);
    let mut shape = vec![Vector3::zeros(); np];
    let mut known = vec![false; np];
    for k in s.range(f0) {
        shape[s.marker[k] as usize] = s.w[k];
        known[s.marker[k] as usize] = true;
    }
    let mut st = State::rigid(s.frames, shape);
    for _ in 0..np.max(3) {
        let solved = kabsch_frames(s, &mut st, &known);
        let before = known.iter().filter(|&&k| k).count();
        update_shape(s, &mut st, &solved, &mut known);
        if known.iter().filter(|&&k| k).count() == before && before == np {
            break;
        }
    }
    st
}

/// Kabsch of every valid frame on the markers known in the reference.
/// Returns which frames were solved.
fn kabsch_frames(s: &Samples, st: &mut State, known: &[bool]) -> Vec<bool> {
    let mut solved = vec![false; s.frames];
    let mut a = Vec::new();
    let mut b = Vec::new();
    for f in s.valid_frames() {
        a.clear();
        b.clear();
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            if known[j] {
                a.push(st.shape[j]);
                b.push(s.w[k]);
            }
        }
        if a.len() < 3 {
            continue;
        }
        let n = a.len() as f64;
        let ca = a.iter().sum::<Vector3<f64>>() / n;
        let cb = b.iter().sum::<Vector3<f64>>() / n;
        a.iter_mut().for_each(|v| *v -= ca);
        b.iter_mut().for_each(|v| *v -= cb);
        if let Some(r) = kabsch_centred(&a, &b) {
            st.rot[f] = r;
            st.trans[f] = cb - r * ca;
            solved[f] = true;
        }
    }
    solved
}

/// Rest point j = mean over solved frames of R_iᵀ(w_ij − t_i).
fn update_shape(s: &Samples, st: &mut State, solved: &[bool], known: &mut [bool]) {
    let np = s.markers;
    let mut sum = vec![Vector3::zeros(); np];
    let mut cnt = vec![0usize; np];
    for f in 0..s.frames {
        if !solved[f] {
            continue;
        }
        let rt = st.rot[f].transpose();
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            sum[j] += rt * (s.w[k] - st.trans[f]);
            cnt[j] += 1;
        }
    }
    for j in 0..np {
        if cnt[j] > 0 {
            st.shape[j] = sum[j] / cnt[j] as f64;
            known[j] = true;
        }
    }
}

/// Procrustes alternation to the least-squares rigid fit.
pub fn procrustes_refine(s: &Samples, st: &mut State, iters: usize, tol: f64) {
    let known = vec![true; s.markers];
    let mut last = f64::INFINITY;
    for _ in 0..iters {
        let solved = kabsch_frames(s, st, &known);
        let mut k2 = known.clone();
        update_shape(s, st, &solved, &mut k2);
        let (num, den) = crate::fit::data::residual_norms(s, st);
        let e = num / den.max(f64::MIN_POSITIVE);
        if (last.is_finite() && (last - e).abs() <= tol * last) || e < 1e-28 {
            break;
        }
        last = e;
    }
    // Leave every valid frame's pose consistent with the final shape.
    kabsch_frames(s, st, &known);
}
