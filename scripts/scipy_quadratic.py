"""The paper's quadratic model written the way a user without quadrig would:
SciPy's ``least_squares`` (trust-region reflective, finite-difference
Jacobian with a sparsity pattern). The baseline of scripts/bench; same model,
bounds, parametrisation and initialisation as quadrig's quadratic stage.

Model (paper eqs. 17-25, quadrig's convention in src/fit/mod.rs):
    w_ij = R_i · scale · [Γ_i Ω_i Λ_i] · s̃(ŝ_j) + t_i
Parameters per frame: a rotation vector ω_i (R_i = R0_i · exp([ω_i]×)), t_i,
and the free deformation entries (17 with Γ33 = 1/(Γ11Γ22)); shared: the
normalised rest shape ŝ (3P). Bounds: Γ11, Γ22 in [1-b, 1+b], the other
entries in [-b, b] (Γ33 is derived and, unlike quadrig, not bounded here: a
box-constrained solver cannot bound a product).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix
from synth_body import basis, rodrigues  # the same numpy pieces as the generator

# Row and column of each of the 18 entries in [Γ Ω Λ] (src/fit/mod.rs).
POSITIONS = [
    (0, 0),
    (0, 1),
    (0, 2),
    (1, 1),
    (1, 2),
    (2, 2),
    (0, 4),
    (0, 5),
    (1, 3),
    (1, 5),
    (2, 3),
    (2, 4),
    (0, 6),
    (0, 8),
    (1, 6),
    (1, 7),
    (2, 7),
    (2, 8),
]
GAMMA_33 = 5
DIAGONAL = (0, 3, 5)


class Problem:
    def __init__(self, positions, r0, t0, rest, scale, volume=True, bound=0.5):
        self.w = positions
        self.vis = ~np.isnan(positions[:, :, 0])
        self.r0, self.scale, self.volume = r0, scale, volume
        self.nf, self.np_ = positions.shape[:2]
        self.free = [k for k in range(18) if not (volume and k == GAMMA_33)]
        self.nc = len(self.free)
        self.per_frame = 6 + self.nc
        c0 = np.zeros((self.nf, 18))
        c0[:, list(DIAGONAL)] = 1.0
        self.x0 = np.concatenate(
            [
                np.concatenate([np.zeros((self.nf, 3)), t0, c0[:, self.free]], axis=1).ravel(),
                (rest / scale).ravel(),
            ]
        )
        lo = np.full_like(self.x0, -np.inf)
        hi = np.full_like(self.x0, np.inf)
        for q, k in enumerate(self.free):
            sl = slice(6 + q, self.nf * self.per_frame, self.per_frame)
            lo[sl], hi[sl] = (1 - bound, 1 + bound) if k in DIAGONAL else (-bound, bound)
        self.bounds = (lo, hi)

    def unpack(self, x):
        fr = x[: self.nf * self.per_frame].reshape(self.nf, self.per_frame)
        shape = x[self.nf * self.per_frame :].reshape(self.np_, 3)
        c = np.zeros((self.nf, 18))
        c[:, self.free] = fr[:, 6:]
        if self.volume:
            c[:, GAMMA_33] = 1.0 / (c[:, 0] * c[:, 3])
        m = np.zeros((self.nf, 3, 9))
        for k, (r, col) in enumerate(POSITIONS):
            m[:, r, col] = c[:, k]
        rot = self.r0 @ rodrigues(fr[:, :3])
        return rot, fr[:, 3:6], m, shape

    def model(self, x):
        rot, t, m, shape = self.unpack(x)
        local = np.einsum("frc,pc->fpr", m, basis(shape)) * self.scale
        return np.einsum("fab,fpb->fpa", rot, local) + t[:, None, :]

    def residuals(self, x):
        return (self.model(x) - self.w)[self.vis].ravel()

    def sparsity(self):
        """Jacobian pattern: each visible sample's 3 rows depend on its frame's
        parameters and its marker's 3 rest-shape coordinates (vectorised; the
        same pattern as a row-by-row build, which is slow at 500 x 156)."""
        fi, mj = np.nonzero(self.vis)  # row order of residuals(): frame-major
        rows = np.arange(3 * len(fi)).reshape(-1, 3)
        pf = self.per_frame
        shape0 = self.nf * pf
        frame_cols = fi[:, None] * pf + np.arange(pf)[None, :]
        shape_cols = shape0 + 3 * mj[:, None] + np.arange(3)[None, :]
        cols = np.concatenate([frame_cols, shape_cols], axis=1)  # (n, pf + 3)
        r = np.repeat(rows, cols.shape[1], axis=1).ravel()
        c = np.tile(cols, (1, 3)).ravel()
        data = np.ones(r.size, dtype=np.int8)
        return coo_matrix((data, (r, c)), shape=(rows.size, self.x0.size)).tocsr()

    def solve(self, max_nfev=None, ftol=1e-10):
        res = least_squares(
            self.residuals,
            self.x0,
            jac_sparsity=self.sparsity(),
            bounds=self.bounds,
            method="trf",
            x_scale="jac",
            ftol=ftol,
            xtol=1e-12,
            gtol=1e-10,
            max_nfev=max_nfev,
        )
        return res


def error_percent(positions, recon):
    """100·‖W − Ŵ‖_F / ‖W‖_F on data registered by each frame's visible centroid."""
    vis = ~np.isnan(positions[:, :, 0])
    num = den = 0.0
    for i in range(positions.shape[0]):
        v = vis[i]
        if v.sum() < 3:
            continue
        c = positions[i, v].mean(axis=0)
        num += ((positions[i, v] - recon[i, v]) ** 2).sum()
        den += ((positions[i, v] - c) ** 2).sum()
    return 100.0 * np.sqrt(num / den)
