//! Schur-complement solve of block-arrow normal equations: many frame
//! blocks H_i (N×N, independent of each other) coupled to one shared block
//! H_ss (ns×ns) by W_i (N×ns), with linear equality constraints A δs = c on
//! the shared part (gauge fixing):
//!
//! ```text
//! [ H_1          W_1 ] [δ_1 ]   [ −g_1 ]
//! [      ⋱       ⋮   ] [ ⋮  ] = [  ⋮   ]      A δs = c
//! [          H_F W_F ] [δ_F ]   [ −g_F ]
//! [ W_1ᵀ … W_Fᵀ  H_ss] [δs  ]   [ −g_s ]
//! ```
//!
//! In the order of Ceres' Schur eliminator:
//! 1. **eliminate**: per frame, L_i = chol(H_i), Y_i = L_i⁻¹W_i, z_i = L_i⁻¹g_i,
//!    S = H_ss − Σ Y_iᵀY_i, b = −g_s + Σ Y_iᵀz_i (`BatchedCoupling` batches
//!    `BATCH` frames into one GEMM; `SharedBasisCoupling` handles couplings
//!    of the form W_i = N_i X with X shared, summing Σ N̄ᵀN̄ in the small
//!    basis and applying X once);
//! 2. **solve reduced**: S δs = b − Aᵀμ, A δs = c (`solve_reduced`);
//! 3. **back-substitute**: δ_i = −H_i⁻¹(g_i + W_i δs) (`BlockSystem::back_substitute`).
//!
//! Frames are split by `FrameGroups` into a fixed number of contiguous
//! groups, eliminated in parallel and summed in group order, so a step does
//! not depend on the thread count or the schedule.

use crate::solver::block::forward_solve_block;
#[cfg(test)]
use crate::solver::block::BlockSystem;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use std::ops::Range;

/// Frames per batched Schur update (one GEMM).
pub const BATCH: usize = 8;
/// Fixed number of frame groups for the deterministic parallel reduction.
pub const GROUPS: usize = 16;

/// The fixed split of `n` frames into at most `GROUPS` contiguous groups.
pub struct FrameGroups {
    pub groups: Vec<Range<usize>>,
    /// Frames per group (the last group may be shorter); the chunk size of
    /// per-frame workspaces that follow the groups.
    pub per: usize,
}

impl FrameGroups {
    pub fn new(n: usize) -> Self {
        let ng = GROUPS.min(n).max(1);
        let per = n.div_ceil(ng);
        let groups = (0..ng)
            .map(|g| (g * per).min(n)..((g + 1) * per).min(n))
            .filter(|r| !r.is_empty())
            .collect();
        FrameGroups {
            groups,
            per: per.max(1),
        }
    }
}

/// The reduced system of a group (or of all frames once summed): S and b
/// without the shared block's own terms (those are the problem's).
pub struct Reduced {
    /// −Σ Y_iᵀY_i; allocated (ns×ns) on first use only.
    pub s: DMatrix<f64>,
    /// Σ Y_iᵀz_i.
    pub rhs: DVector<f64>,
}

impl Reduced {
    pub fn new(ns: usize) -> Self {
        Reduced {
            s: DMatrix::zeros(0, 0),
            rhs: DVector::zeros(ns),
        }
    }

    /// Add another group's sums (group order).
    pub fn add(&mut self, other: Reduced) {
        if other.s.nrows() > 0 {
            if self.s.nrows() == 0 {
                self.s = other.s;
            } else {
                self.s += &other.s;
            }
        }
        self.rhs += &other.rhs;
    }

    /// The matrix part as a dense ns×ns matrix (zero if nothing was added).
    pub fn into_matrix(self, ns: usize) -> (DMatrix<f64>, DVector<f64>) {
        let s = if self.s.nrows() == 0 {
            DMatrix::zeros(ns, ns)
        } else {
            self.s
        };
        (s, self.rhs)
    }
}

/// Coupling rows W_i of up to `BATCH` frames, eliminated into a `Reduced`
/// with one GEMM per batch.
pub struct BatchedCoupling<const N: usize> {
    /// (N·BATCH)×ns, column-major; frame `slot` in rows N·slot..N·slot+N.
    pub y: DMatrix<f64>,
    z: DVector<f64>,
    slot: usize,
}

impl<const N: usize> BatchedCoupling<N> {
    /// `enabled = false` allocates nothing (every frame of the group takes
    /// another path).
    pub fn new(ns: usize, enabled: bool) -> Self {
        let (r, c) = if enabled { (N * BATCH, ns) } else { (0, 0) };
        BatchedCoupling {
            y: DMatrix::zeros(r, c),
            z: DVector::zeros(r),
            slot: 0,
        }
    }

    /// First row of the next frame's W_i in `y`.
    pub fn row0(&self) -> usize {
        N * self.slot
    }

    /// Eliminate the frame whose W_i was written at `row0()`: Y_i = L_i⁻¹W_i
    /// in place, z_i = L_i⁻¹g_i; flush when the batch is full.
    pub fn push(&mut self, l: &SMatrix<f64, N, N>, z: &SVector<f64, N>, out: &mut Reduced) {
        let row0 = self.row0();
        let (ld, ns) = (self.y.nrows(), self.y.ncols());
        forward_solve_block(l, self.y.as_mut_slice(), ld, row0, ns);
        self.z.fixed_rows_mut::<N>(row0).copy_from(z);
        self.slot += 1;
        if self.slot == BATCH {
            self.flush(out);
        }
    }

    /// S −= YᵀY, b += Yᵀz over the frames pushed since the last flush.
    pub fn flush(&mut self, out: &mut Reduced) {
        if self.slot == 0 {
            return;
        }
        let rows = N * self.slot;
        let ns = self.y.ncols();
        let yb = self.y.rows(0, rows);
        if out.s.nrows() == 0 {
            out.s = DMatrix::zeros(ns, ns);
        }
        out.s.gemm_tr(-1.0, &yb, &yb, 1.0);
        out.rhs.gemv_tr(1.0, &yb, &self.z.rows(0, rows), 1.0);
        self.y.fill(0.0);
        self.z.fill(0.0);
        self.slot = 0;
    }
}

/// Couplings of the form W_i = N_i X (N_i: N×K per frame, X: K×ns shared):
/// T = Σ (L_i⁻¹N_i)ᵀ(L_i⁻¹N_i) and v = Σ (L_i⁻¹N_i)ᵀz_i are summed in the
/// K-dimensional basis, and X is applied once: S −= XᵀTX, b += Xᵀv.
pub struct SharedBasisCoupling<const N: usize, const K: usize> {
    pub t: SMatrix<f64, K, K>,
    pub v: SVector<f64, K>,
}

impl<const N: usize, const K: usize> SharedBasisCoupling<N, K> {
    pub fn new() -> Self {
        SharedBasisCoupling {
            t: SMatrix::zeros(),
            v: SVector::zeros(),
        }
    }

    /// Eliminate a frame: N̄ = L⁻¹N in place (false if L is singular).
    pub fn push(
        &mut self,
        l: &SMatrix<f64, N, N>,
        n: &mut SMatrix<f64, N, K>,
        z: &SVector<f64, N>,
    ) -> bool {
        if !l.solve_lower_triangular_mut(n) {
            return false;
        }
        self.t.gemm_tr(1.0, n, n, 1.0);
        self.v.gemv_tr(1.0, n, z, 1.0);
        true
    }

    pub fn add(&mut self, other: &Self) {
        self.t += other.t;
        self.v += other.v;
    }

    /// S −= XᵀTX; returns Xᵀv (the right-hand side's share).
    pub fn reduce(&self, x: &DMatrix<f64>, s: &mut DMatrix<f64>) -> DVector<f64> {
        let tx = DMatrix::from_fn(K, K, |a, b| self.t[(a, b)]) * x;
        s.gemm(-1.0, &x.transpose(), &tx, 1.0);
        let mut out = DVector::zeros(x.ncols());
        out.gemv(
            1.0,
            &x.transpose(),
            &DVector::from_column_slice(self.v.as_slice()),
            0.0,
        );
        out
    }
}

impl<const N: usize, const K: usize> Default for SharedBasisCoupling<N, K> {
    fn default() -> Self {
        Self::new()
    }
}

/// The solution of the reduced system with its constraints.
pub struct ReducedSolution {
    pub ds: DVector<f64>,
    /// Lagrange multipliers of A δs = c.
    pub mu: DVector<f64>,
}

/// Solve S δs = b − Aᵀμ, A δs = c (S positive definite): with
/// y = S⁻¹b and X = S⁻¹Aᵀ, μ = (AX)⁻¹(Ay − c) and δs = y − Xμ. None if S is
/// not positive definite or the constraints are dependent.
pub fn solve_reduced(
    s: DMatrix<f64>,
    b: &DVector<f64>,
    a: &DMatrix<f64>,
    c: &DVector<f64>,
) -> Option<ReducedSolution> {
    let chol = nalgebra::Cholesky::new(s)?;
    let y = chol.solve(b);
    let x = chol.solve(&a.transpose());
    let m = a * &x;
    let mu = m.lu().solve(&(a * &y - c))?;
    let ds = &y - &x * &mu;
    Some(ReducedSolution { ds, mu })
}

/// g with its components along the constraint normals removed,
/// g − Aᵀ(AAᵀ)⁻¹Ag (g itself if AAᵀ is singular).
pub fn project_out(g: &DVector<f64>, a: &DMatrix<f64>) -> DVector<f64> {
    let aat = a * a.transpose();
    match aat.lu().solve(&(a * g)) {
        Some(l) => g - a.transpose() * l,
        None => g.clone(),
    }
}

/// Decrease of the quadratic model, −gᵀδ − ½δᵀHδ, for the solution of
/// (H + λD)δ = −g − Aᵀμ with Aδ = c: −½gᵀδ + ½λδᵀDδ + ½μᵀc, from
/// `gd` = gᵀδ and `dd` = δᵀ(λD)δ summed over all blocks.
pub fn model_decrease(gd: f64, dd: f64, mu: &DVector<f64>, c: &DVector<f64>) -> f64 {
    -0.5 * gd + 0.5 * dd + 0.5 * mu.dot(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 4;
    const NS: usize = 5;
    const F: usize = 11;

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
    }

    struct System {
        h: Vec<SMatrix<f64, N, N>>,
        w: Vec<DMatrix<f64>>,
        g: Vec<SVector<f64, N>>,
        hss: DMatrix<f64>,
        gs: DVector<f64>,
        a: DMatrix<f64>,
        c: DVector<f64>,
    }

    fn system(r: &mut Lcg) -> System {
        let mut h = Vec::new();
        let mut w = Vec::new();
        let mut g = Vec::new();
        for _ in 0..F {
            let m = SMatrix::<f64, N, N>::from_fn(|_, _| r.next());
            h.push(m * m.transpose() + SMatrix::identity() * 2.0);
            w.push(DMatrix::from_fn(N, NS, |_, _| r.next()));
            g.push(SVector::from_fn(|_, _| r.next()));
        }
        let m = DMatrix::from_fn(NS, NS, |_, _| r.next());
        let hss = &m * m.transpose() + DMatrix::identity(NS, NS) * (F as f64);
        let gs = DVector::from_fn(NS, |_, _| r.next());
        let a = DMatrix::from_fn(2, NS, |_, _| r.next());
        let c = DVector::from_fn(2, |_, _| r.next());
        System {
            h,
            w,
            g,
            hss,
            gs,
            a,
            c,
        }
    }

    /// The dense KKT solve of the whole system (the oracle).
    fn dense(s: &System) -> DVector<f64> {
        let n = N * F + NS;
        let k = s.a.nrows();
        let mut kkt = DMatrix::zeros(n + k, n + k);
        let mut rhs = DVector::zeros(n + k);
        for i in 0..F {
            kkt.view_mut((N * i, N * i), (N, N)).copy_from(&s.h[i]);
            kkt.view_mut((N * i, N * F), (N, NS)).copy_from(&s.w[i]);
            kkt.view_mut((N * F, N * i), (NS, N))
                .copy_from(&s.w[i].transpose());
            rhs.rows_mut(N * i, N).copy_from(&(-s.g[i]));
        }
        kkt.view_mut((N * F, N * F), (NS, NS)).copy_from(&s.hss);
        kkt.view_mut((n, N * F), (k, NS)).copy_from(&s.a);
        kkt.view_mut((N * F, n), (NS, k))
            .copy_from(&s.a.transpose());
        rhs.rows_mut(N * F, NS).copy_from(&(-&s.gs));
        rhs.rows_mut(n, k).copy_from(&s.c);
        kkt.lu().solve(&rhs).unwrap().rows(0, n).into_owned()
    }

    fn block(s: &System, i: usize) -> BlockSystem<N> {
        let mut b = BlockSystem::<N>::empty();
        b.chol = s.h[i];
        b.g = s.g[i];
        b.active = [true; N];
        // λ = 0: the block is H_i itself.
        b.damp_and_factor(0.0, 0.0, |_| {}).unwrap();
        b
    }

    /// Eliminate → solve reduced → back-substitute equals the dense solve,
    /// through the batched path (F = 11 frames: one full batch of 8, then a
    /// partial one, over two groups summed in order).
    #[test]
    fn batched_elimination_matches_the_dense_solve() {
        let s = system(&mut Lcg(17));
        let groups = FrameGroups::new(F);
        let mut total = Reduced::new(NS);
        let mut blocks = Vec::new();
        for g in &groups.groups {
            let mut red = Reduced::new(NS);
            let mut bc = BatchedCoupling::<N>::new(NS, true);
            for i in g.clone() {
                let b = block(&s, i);
                let row0 = bc.row0();
                bc.y.view_mut((row0, 0), (N, NS)).copy_from(&s.w[i]);
                let z = b.forward_gradient().unwrap();
                bc.push(&b.chol, &z, &mut red);
                blocks.push(b);
            }
            bc.flush(&mut red);
            total.add(red);
        }
        let (mut sm, rhs) = total.into_matrix(NS);
        sm += &s.hss;
        let b = &rhs - &s.gs;
        let sol = solve_reduced(sm, &b, &s.a, &s.c).unwrap();
        let want = dense(&s);
        let scale = want.amax();
        assert!((&sol.ds - want.rows(N * F, NS)).amax() < 1e-11 * scale);
        for (i, blk) in blocks.iter().enumerate() {
            let wd = SVector::<f64, N>::from_iterator((&s.w[i] * &sol.ds).iter().copied());
            let dx = blk.back_substitute(wd);
            for a in 0..N {
                assert!((dx[a] - want[N * i + a]).abs() < 1e-11 * scale);
            }
        }
        assert!((&s.a * &sol.ds - &s.c).amax() < 1e-12);
    }

    /// The shared-basis path (W_i = N_i X) gives the same reduced system.
    #[test]
    fn shared_basis_elimination_matches_the_dense_solve() {
        const K: usize = 3;
        let mut r = Lcg(29);
        let mut s = system(&mut r);
        let x = DMatrix::from_fn(K, NS, |_, _| r.next());
        let nf: Vec<SMatrix<f64, N, K>> =
            (0..F).map(|_| SMatrix::from_fn(|_, _| r.next())).collect();
        for (w, ni) in s.w.iter_mut().zip(&nf) {
            *w = DMatrix::from_fn(N, K, |a, b| ni[(a, b)]) * &x;
        }
        let mut sb = SharedBasisCoupling::<N, K>::new();
        for (i, ni) in nf.iter().enumerate() {
            let b = block(&s, i);
            let z = b.forward_gradient().unwrap();
            let mut n = *ni;
            assert!(sb.push(&b.chol, &mut n, &z));
        }
        let mut sm = s.hss.clone();
        let xv = sb.reduce(&x, &mut sm);
        let b = &xv - &s.gs;
        let sol = solve_reduced(sm, &b, &s.a, &s.c).unwrap();
        let want = dense(&s);
        assert!((&sol.ds - want.rows(N * F, NS)).amax() < 1e-11 * want.amax());
    }

    #[test]
    fn groups_cover_every_frame_once_in_order() {
        for n in [1usize, 5, 16, 17, 100, 1001] {
            let g = FrameGroups::new(n);
            assert!(g.groups.len() <= GROUPS);
            let all: Vec<usize> = g.groups.iter().flat_map(|r| r.clone()).collect();
            assert_eq!(all, (0..n).collect::<Vec<_>>());
            assert!(g.groups.iter().all(|r| r.len() <= g.per));
        }
    }

    #[test]
    fn projection_removes_the_constraint_normals() {
        let mut r = Lcg(5);
        let a = DMatrix::from_fn(2, NS, |_, _| r.next());
        let g = DVector::from_fn(NS, |_, _| r.next());
        let p = project_out(&g, &a);
        assert!((&a * &p).amax() < 1e-13);
        // g − p lies in the row space of A: projecting p again changes nothing.
        assert!((project_out(&p, &a) - &p).amax() < 1e-13);
    }
}
