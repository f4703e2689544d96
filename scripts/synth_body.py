"""Synthetic data for scripts/bench.py, generated in numpy with known motion
and coefficients (quadrig's convention, src/fit/mod.rs):

    w_ij = R_i · scale · [Γ_i Ω_i Λ_i] · s̃(s_j / scale) + t_i

- ``segment(frames, markers, deformation, seed)``: one segment with any number
  of markers, points sampled uniformly on the surface of a cube (the paper's
  cube case generalised to P points), smooth random rotation, translation and
  deformation signals like quadrig.synthetic_cube (off-diagonal entries
  ``d·x(t)``, Γ11, Γ22 = exp(a·l(t)) with Γ33 = 1/(Γ11Γ22)).
- ``body(frames, segments, markers, deformation, seed)``: an articulated body
  on a random tree: every segment hangs from a spherical joint on its parent,
  turns by a smooth random rotation relative to it, and carries ~markers/
  segments points on a box around its bone, mildly deformed by the quadratic
  model about its own centroid. Units: mm.
"""

from __future__ import annotations

import numpy as np

# Row and column of each of the 18 coefficients in [Γ Ω Λ] (src/fit/mod.rs).
POSITIONS = [
    (0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2),
    (0, 4), (0, 5), (1, 3), (1, 5), (2, 3), (2, 4),
    (0, 6), (0, 8), (1, 6), (1, 7), (2, 7), (2, 8),
]  # fmt: skip
GAMMA_33 = 5


def basis(s):
    x, y, z = s[..., 0], s[..., 1], s[..., 2]
    return np.stack([x, y, z, x * x, y * y, z * z, x * y, y * z, z * x], axis=-1)


def rodrigues(w):
    """(F, 3) rotation vectors -> (F, 3, 3) rotation matrices."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = np.zeros((len(w), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    small = th < 1e-12
    th_safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0, np.sin(th_safe) / th_safe)
    b = np.where(small, 0.5, (1 - np.cos(th_safe)) / th_safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def signal(rng, n, components=3):
    """A smooth signal of n samples, max |x| = 1 (sum of a few sines)."""
    tau = np.arange(n) / max(n, 1)
    x = np.zeros(n)
    for _ in range(components):
        f = rng.uniform(0.5, 3.0)
        x += rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * f * tau + rng.uniform(0, 2 * np.pi))
    m = np.abs(x).max()
    return x / m if m > 0 else x


def coefficients(rng, n, d):
    """(n, 18) smooth coefficients around the rigid values, deviation <= ~d."""
    c = np.zeros((n, 18))
    for k in range(18):
        if k not in (0, 3, GAMMA_33):
            c[:, k] = d * signal(rng, n)
    a = 0.5 * np.log1p(d)
    c[:, 0] = np.exp(a * signal(rng, n))
    c[:, 3] = np.exp(a * signal(rng, n))
    c[:, GAMMA_33] = 1.0 / (c[:, 0] * c[:, 3])
    return c


def deformation_matrices(c):
    m = np.zeros((len(c), 3, 9))
    for k, (r, col) in enumerate(POSITIONS):
        m[:, r, col] = c[:, k]
    return m


def cube_surface(rng, p, half=1.0):
    """p points uniform on the surface of the cube [-half, half]^3."""
    pts = rng.uniform(-half, half, size=(p, 3))
    face = rng.integers(0, 3, size=p)
    pts[np.arange(p), face] = half * rng.choice([-1.0, 1.0], size=p)
    return pts


def deform(rest, c, scale):
    """(F, P, 3) local positions scale·[Γ Ω Λ]·s̃(s/scale)."""
    m = deformation_matrices(c)
    return np.einsum("frc,pc->fpr", m, basis(rest / scale)) * scale


def segment(frames, markers, deformation=0.3, seed=0):
    """One segment: dict with positions (F, P, 3), rotations, translations,
    coefficients, rest_shape (centred), scale."""
    rng = np.random.default_rng(seed)
    rest = cube_surface(rng, markers)
    rest -= rest.mean(axis=0)
    scale = float(np.sqrt((rest**2).sum(axis=1).mean()))
    om = np.stack([signal(rng, frames) for _ in range(3)], axis=1)
    rot = rodrigues(om)
    rot = rot @ rot[0].T
    trans = 3.0 * np.stack([signal(rng, frames) for _ in range(3)], axis=1)
    c = coefficients(rng, frames, deformation)
    local = deform(rest, c, scale)
    pos = np.einsum("fab,fpb->fpa", rot, local) + trans[:, None, :]
    return dict(
        positions=pos, rotations=rot, translations=trans, coefficients=c, rest_shape=rest,
        scale=scale,
    )  # fmt: skip


def body(frames, segments=20, markers=350, deformation=0.02, seed=0):
    """Articulated body: dict with positions (F, M, 3) in mm, labels, the
    segment map {name: [labels]} and parents {child: parent}."""
    rng = np.random.default_rng(seed)
    parent = [-1] + [int(rng.integers(0, k)) for k in range(1, segments)]
    counts = np.full(segments, markers // segments)
    counts[: markers % segments] += 1
    length = rng.uniform(150.0, 400.0, size=segments)
    rot = [None] * segments
    origin = [None] * segments
    positions, labels, seg_map, parents = [], [], {}, {}
    for k in range(segments):
        # Smooth rotation relative to the parent (about 0.6 rad amplitude).
        rel = rodrigues(0.6 * np.stack([signal(rng, frames) for _ in range(3)], axis=1))
        if parent[k] < 0:
            rot[k] = rel
            origin[k] = 500.0 * np.stack([signal(rng, frames) for _ in range(3)], axis=1)
        else:
            q = parent[k]
            # The joint: a point fixed in the parent, at the far end of its bone.
            joint = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), -length[q]])
            rot[k] = rot[q] @ rel
            origin[k] = origin[q] + np.einsum("fab,b->fa", rot[q], joint)
        # Markers on a box around the bone (0, 0, 0) .. (0, 0, -L).
        half = np.array([40.0, 40.0, length[k] / 2])
        rest = cube_surface(rng, counts[k]) * half + np.array([0.0, 0.0, -length[k] / 2])
        centre = rest.mean(axis=0)
        local0 = rest - centre
        scale = float(np.sqrt((local0**2).sum(axis=1).mean()))
        c = coefficients(rng, frames, deformation)
        local = deform(local0, c, scale) + centre
        positions.append(np.einsum("fab,fpb->fpa", rot[k], local) + origin[k][:, None, :])
        name = f"seg{k:02d}"
        names = [f"{name}_m{j:02d}" for j in range(counts[k])]
        labels += names
        seg_map[name] = names
        if parent[k] >= 0:
            parents[name] = f"seg{parent[k]:02d}"
    return dict(
        positions=np.concatenate(positions, axis=1), labels=labels, segments=seg_map,
        parents=parents,
    )  # fmt: skip
