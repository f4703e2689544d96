"""Benchmark of Bind Character (#15), not part of the test suite.

Binds a 50,000-vertex mesh to the full-body fit of CMU 01_01 (2,751 frames,
11 segments; the segment map of scripts/bench.py): per segment a cylinder
around its markers (2x their length, 1.5x their radius, so part of it is in
the far field), every fifth vertex blended 70/30 with the parent segment.
Prints the wall time of `Body.bind` (compressed and exact keys) and of
`Bound.max_displacement`, best of --repeat runs, with the thread count.
Since 18 Dec 2026 `bind` computes the per-vertex maxima itself (the heat
map), so `max_displacement` only copies them out.

    .venv/bin/python scripts/bench_bind.py [--vertices 50000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench import CMU_SEGMENTS, best, shared  # noqa: E402


def mesh(body, total, rest):
    names = body.segment_names
    parent = {c: p for p, c in body.tree}
    per = total // len(names)
    verts, weights = [], []
    rng = np.random.default_rng(1)
    for s, name in enumerate(names):
        fit = body.segments[name]
        r = fit.rest_shape
        lo, hi = r.min(axis=0), r.max(axis=0)
        ax = int(np.argmax(hi - lo))
        u, w = (ax + 1) % 3, (ax + 2) % 3
        c = (lo + hi) / 2
        rad = 1.5 * np.max(np.hypot(r[:, u] - c[u], r[:, w] - c[w]))
        n = per if s < len(names) - 1 else total - per * (len(names) - 1)
        t = rng.uniform(0, 2 * np.pi, n)
        a = rng.uniform(-1, 1, n) * (hi[ax] - lo[ax])
        local = np.tile(c, (n, 1))
        local[:, ax] += a
        local[:, u] += rad * np.cos(t)
        local[:, w] += rad * np.sin(t)
        verts.append(local @ fit.rotations[rest].T + fit.translations[rest])
        wt = np.zeros((n, len(names)))
        wt[:, s] = 1.0
        if name in parent:
            blend = np.arange(n) % 5 == 0
            wt[blend, s] = 0.7
            wt[blend, names.index(parent[name])] = 0.3
        weights.append(wt)
    return np.vstack(verts), np.vstack(weights)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertices", type=int, default=50_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    import quadrig

    cap = quadrig.read(str(shared() / "data" / "c3d" / "cmu_01_01.c3d"))
    labels = [lab.split(":")[-1] for lab in cap.labels]
    t0 = time.perf_counter()
    body = quadrig.fit_body(cap.positions, labels, segments=CMU_SEGMENTS, units=cap.units)
    t_fit = time.perf_counter() - t0
    rest = body.frames // 2
    v, w = mesh(body, args.vertices, rest)
    threads = os.environ.get("RAYON_NUM_THREADS", str(os.cpu_count()))
    print(f"CMU 01_01: {body.frames} frames, {len(body.segment_names)} segments, fit {t_fit:.2f} s")
    print(f"mesh: {len(v)} vertices, threads {threads}")
    t_c, bc = best(lambda: body.bind(v, w, rest), args.repeat)
    print(
        f"bind (compressed, energy 0.99): {t_c:.2f} s, {len(bc.keys)} keys "
        f"(per segment {bc.components}), largest residual {max(bc.residual.values()):.2e}"
    )
    t_e, be = best(lambda: body.bind(v, w, rest, compress=False), args.repeat)
    print(f"bind (exact keys): {t_e:.2f} s, {len(be.keys)} keys")
    t_m, m = best(bc.max_displacement, args.repeat)
    print(f"max_displacement: {t_m:.2f} s (largest {m.max():.2f} {body.units})")
    print("far-field bounds:", {s: round(v, 2) for s, v in bc.limit.items()})
    t_o, _ = best(lambda: bc.offsets, args.repeat)
    print(f"offsets array: {t_o:.2f} s")


if __name__ == "__main__":
    main()
