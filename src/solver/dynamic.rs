//! Schur elimination with per-frame blocks of any (run-time) size: the
//! dynamic counterpart of `schur`'s const-generic path, for problems whose
//! frame block size is known only when the problem is built (the
//! articulated body of `crate::kinematic`: 6 root dofs plus each joint's).
//!
//! Same equations as `schur` (eliminate → solve reduced → back-substitute):
//! per frame L_i = chol(H_i), Y_i = L_i⁻¹W_i, z_i = L_i⁻¹g_i,
//! S = H_ss − Σ Y_iᵀY_i, b = −g_s + Σ Y_iᵀz_i, δs = S⁻¹b,
//! δ_i = −H_i⁻¹(g_i + W_i δs). Frames are split into `schur::GROUPS`
//! contiguous groups, eliminated in parallel (rayon) and summed in group
//! order, so the result does not depend on the thread count.
//!
//! `eliminate` forms Y_i densely (N×ns, one GEMM for Y_iᵀY_i). Problems
//! whose couplings are block-sparse (the body: a marker touches only its
//! own offset and its bone chain's dofs) do the same sums from the pieces
//! here, `solve_lower_on_rows` (L⁻¹ on a row set closed under the
//! elimination tree) and `symmetrize_from_upper`, writing only the
//! non-zero blocks (`crate::kinematic::problem`).

use crate::solver::schur::FrameGroups;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// One frame's damped block H_i (N×N), coupling W_i (N×ns) and gradient g_i.
pub struct FrameBlock {
    pub h: DMatrix<f64>,
    pub w: DMatrix<f64>,
    pub g: DVector<f64>,
}

/// Σ_i Y_iᵀY_i and Σ_i Y_iᵀz_i over `frames` (blocks from `block(i)`, None
/// for frames without parameters). None when a block is not positive
/// definite.
pub fn eliminate<F>(frames: usize, ns: usize, block: F) -> Option<(DMatrix<f64>, DVector<f64>)>
where
    F: Fn(usize) -> Option<FrameBlock> + Sync,
{
    let groups = FrameGroups::new(frames);
    let parts: Vec<Option<(DMatrix<f64>, DVector<f64>)>> = groups
        .groups
        .par_iter()
        .map(|range| {
            let mut s = DMatrix::<f64>::zeros(ns, ns);
            let mut b = DVector::<f64>::zeros(ns);
            for i in range.clone() {
                let Some(fb) = block(i) else { continue };
                let l = fb.h.cholesky()?.unpack();
                let y = l.solve_lower_triangular(&fb.w)?;
                let z = l.solve_lower_triangular(&fb.g)?;
                // Yᵀ copied so that the product is one (matrixmultiply) GEMM.
                s.gemm(1.0, &y.transpose(), &y, 1.0);
                b.gemv_tr(1.0, &y, &z, 1.0);
            }
            Some((s, b))
        })
        .collect();
    let mut s = DMatrix::<f64>::zeros(ns, ns);
    let mut b = DVector::<f64>::zeros(ns);
    for p in parts {
        let (ps, pb) = p?;
        s += ps;
        b += pb;
    }
    Some((s, b))
}

/// δs from the shared block (damped H_ss, g_s) and the eliminated sums.
pub fn solve_reduced(
    hss: &DMatrix<f64>,
    gs: &DVector<f64>,
    yty: &DMatrix<f64>,
    ytz: &DVector<f64>,
) -> Option<DVector<f64>> {
    let s = hss - yty;
    let b = -gs + ytz;
    Some(s.cholesky()?.solve(&b))
}

/// δ_i = −H_i⁻¹(g_i + W_i δs), with `wds` = W_i δs.
pub fn back_substitute(
    h: DMatrix<f64>,
    g: &DVector<f64>,
    wds: &DVector<f64>,
) -> Option<DVector<f64>> {
    Some(-h.cholesky()?.solve(&(g + wds)))
}

/// Forward substitution L y = w restricted to the rows `rows` (increasing)
/// of a lower-triangular L (its strict upper part is not read), in place
/// on the full-length column `y`: on exit y holds L⁻¹w on those rows, the
/// other rows are not touched. Exact when w and L⁻¹w vanish off `rows`,
/// i.e. when for every r ∈ `rows` each non-zero L_qr (q > r) has
/// q ∈ `rows` (a row set closed under L's elimination tree: a bone's
/// chain in a leaves-first order).
pub fn solve_lower_on_rows(l: &DMatrix<f64>, rows: &[usize], y: &mut [f64]) {
    for (a, &r) in rows.iter().enumerate() {
        let mut s = y[r];
        for &q in &rows[..a] {
            s -= l[(r, q)] * y[q];
        }
        y[r] = s / l[(r, r)];
    }
}

/// Copy the strict upper triangle of a square matrix onto its lower one.
pub fn symmetrize_from_upper(m: &mut DMatrix<f64>) {
    for c in 0..m.ncols() {
        for r in c + 1..m.nrows() {
            m[(r, c)] = m[(c, r)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::SplitMix64;

    fn random(rng: &mut SplitMix64, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| rng.uniform(-1.0, 1.0))
    }

    #[test]
    fn matches_a_dense_solve() {
        let mut rng = SplitMix64::new(7);
        let (frames, n, ns) = (37, 5, 4);
        // Jacobian rows per frame: frame columns and shared columns.
        let jf: Vec<DMatrix<f64>> = (0..frames).map(|_| random(&mut rng, 9, n)).collect();
        let js: Vec<DMatrix<f64>> = (0..frames).map(|_| random(&mut rng, 9, ns)).collect();
        let r: Vec<DVector<f64>> = (0..frames)
            .map(|_| DVector::from_fn(9, |_, _| rng.uniform(-1.0, 1.0)))
            .collect();
        let total = frames * n + ns;
        let mut jd = DMatrix::<f64>::zeros(frames * 9, total);
        let mut rd = DVector::<f64>::zeros(frames * 9);
        for i in 0..frames {
            jd.view_mut((9 * i, n * i), (9, n)).copy_from(&jf[i]);
            jd.view_mut((9 * i, frames * n), (9, ns)).copy_from(&js[i]);
            rd.rows_mut(9 * i, 9).copy_from(&r[i]);
        }
        let dense = (jd.transpose() * &jd)
            .cholesky()
            .unwrap()
            .solve(&(-(jd.transpose() * &rd)));
        let blocks = |i: usize| {
            Some(FrameBlock {
                h: jf[i].transpose() * &jf[i],
                w: jf[i].transpose() * &js[i],
                g: jf[i].transpose() * &r[i],
            })
        };
        let (yty, ytz) = eliminate(frames, ns, blocks).unwrap();
        let mut hss = DMatrix::<f64>::zeros(ns, ns);
        let mut gs = DVector::<f64>::zeros(ns);
        for i in 0..frames {
            hss += js[i].transpose() * &js[i];
            gs += js[i].transpose() * &r[i];
        }
        let ds = solve_reduced(&hss, &gs, &yty, &ytz).unwrap();
        assert!((&ds - dense.rows(frames * n, ns)).amax() < 1e-10);
        for i in 0..frames {
            let b = blocks(i).unwrap();
            let di = back_substitute(b.h, &b.g, &(&b.w * &ds)).unwrap();
            assert!((di - dense.rows(n * i, n)).amax() < 1e-10, "frame {i}");
        }
    }
}
