"""quadrig benchmarks (not part of the test suite): `scripts/bench` runs this.

Every case runs in its own subprocess under `/usr/bin/time -v` (peak RSS from
the OS), with RAYON_NUM_THREADS=1 and with the default thread count. Input
data are generated first (not timed) and saved as .npy/.npz in out/bench/data,
so a case's memory is: interpreter + modules (the `baseline` case, an empty
run that imports numpy and quadrig) + the loaded input array + the fit.

    python scripts/bench.py                 # everything, tables to stdout
    python scripts/bench.py --quick         # smaller SciPy cap, no 1-thread runs
    python scripts/bench.py --case NAME ... # internal: one case, one JSON line

Timings are wall clock (time.perf_counter), best of `repeat` runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = ROOT / "out" / "bench"
DATA = OUT / "data"
sys.path.insert(0, str(HERE))

# CMU 41-marker set -> segments (every segment needs >= 3 markers and a marker
# belongs to one segment only). The thigh (LTHI, LKNE) and the shank (LSHN,
# LANK) carry only 2 markers each, so each leg is one segment spanning the
# knee; the hand has one marker (LFIN), so it rides with the forearm; the
# shoulder marker (LSHO) goes with the upper arm.
CMU_SEGMENTS = {
    "head": ["LFHD", "RFHD", "LBHD", "RBHD"],
    "torso": ["C7", "T10", "CLAV", "STRN", "RBAC"],
    "pelvis": ["LFWT", "RFWT", "LBWT", "RBWT"],
    "lleg": ["LTHI", "LKNE", "LSHN", "LANK"],
    "rleg": ["RTHI", "RKNE", "RSHN", "RANK"],
    "lfoot": ["LHEE", "LTOE", "LMT5"],
    "rfoot": ["RHEE", "RTOE", "RMT5"],
    "lupperarm": ["LSHO", "LUPA", "LELB"],
    "rupperarm": ["RSHO", "RUPA", "RELB"],
    "lforearm": ["LFRM", "LWRA", "LWRB", "LFIN"],
    "rforearm": ["RFRM", "RWRA", "RWRB", "RFIN"],
}

SEG_FRAMES = (500, 5_000, 50_000)  # frame scaling, 40 markers
SEG_MARKERS = (10, 40, 156, 400)  # marker scaling, 1,000 frames
MARKER_FRAMES = 1_000


def shared() -> Path:
    env = os.environ.get("QUADRIG_SHARED")
    if env:
        return Path(env)
    beside = ROOT.parent / "shared"
    return beside if (beside / "data").is_dir() else Path("/work/shared")


def best(fn, repeat):
    """(best wall time, last result) over `repeat` calls."""
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


# ---------------------------------------------------------------- data


def prepare(log):
    import quadrig
    import synth_body

    DATA.mkdir(parents=True, exist_ok=True)

    def save(name, fn):
        path = DATA / name
        if not path.exists():
            log(f"   generating {name}")
            fn(path)

    for frames in (100, 500):
        save(
            f"cube{frames}.npy",
            lambda p, f=frames: np.save(
                p,
                quadrig.synthetic_cube(frames=f, deformation=0.3, seed=0)["positions"],
            ),
        )
    for frames in SEG_FRAMES:
        save(
            f"seg40x{frames}.npy",
            lambda p, f=frames: np.save(p, synth_body.segment(f, 40, 0.3, seed=1)["positions"]),
        )
    for markers in SEG_MARKERS:
        save(
            f"seg{markers}x{MARKER_FRAMES}.npy",
            lambda p, m=markers: np.save(
                p, synth_body.segment(MARKER_FRAMES, m, 0.3, seed=2)["positions"]
            ),
        )

    def body(p):
        b = synth_body.body(10_000, segments=20, markers=350, deformation=0.02, seed=3)
        np.save(p, b["positions"])
        (DATA / "body350.json").write_text(
            json.dumps({k: b[k] for k in ("labels", "segments", "parents")})
        )

    save("body350.npy", body)


# ---------------------------------------------------------------- cases


# Alternations of the weighted factorization that start quadrig's quadratic
# LM (its default, FitOptions.weighted_iterations = None → 5 for the
# quadratic model). Passed explicitly so that the weighted fit timed as
# "weighted start" and handed to SciPy is exactly the state quadrig's LM
# starts from.
WARM = 5


def case_baseline(args):
    import quadrig  # noqa: F401

    return {}


def case_paper_quadrig(args):
    import quadrig

    pos = np.load(DATA / f"cube{args.frames}.npy")
    rep = args.repeat
    t_rigid, _ = best(lambda: quadrig.fit_segment(pos, model="rigid", frame="first"), rep)
    t_weighted, w = best(
        lambda: quadrig.fit_segment(pos, model="weighted", frame="first", weighted_iterations=WARM),
        rep,
    )
    t_total, q = best(
        # tolerance=1e-10: the SciPy baseline's ftol/gtol (quadrig's default
        # 1e-6 stops one iteration earlier here, at 5e-11 % instead of 1e-13 %).
        lambda: quadrig.fit_segment(
            pos, model="quadratic", frame="first", weighted_iterations=WARM, tolerance=1e-10
        ),
        rep,
    )
    return dict(
        frames=pos.shape[0],
        markers=pos.shape[1],
        rigid_s=t_rigid,
        weighted_s=t_weighted,
        total_s=t_total,
        quadratic_stage_s=t_total - t_weighted,
        iterations=q.iterations,
        converged=q.converged,
        error_percent=q.error_percent,
        weighted_error_percent=w.error_percent,
        input_bytes=pos.nbytes,
    )


def case_paper_scipy(args):
    import quadrig
    import scipy
    import scipy_quadratic

    pos = np.load(DATA / f"cube{args.frames}.npy")
    w = quadrig.fit_segment(pos, model="weighted", frame="first", weighted_iterations=WARM)
    pb = scipy_quadratic.Problem(pos, w.rotations, w.translations, w.rest_shape, w.scale)
    t = time.perf_counter()
    res = pb.solve(max_nfev=args.max_nfev)
    wall = time.perf_counter() - t
    recon = pb.model(res.x)
    return dict(
        frames=pos.shape[0],
        markers=pos.shape[1],
        scipy=scipy.__version__,
        wall_s=wall,
        nfev=int(res.nfev),
        njev=int(res.njev),
        status=int(res.status),
        message=str(res.message),
        capped=res.status == 0,
        max_nfev=args.max_nfev,
        error_percent=float(scipy_quadratic.error_percent(pos, recon)),
        start_error_percent=w.error_percent,
        input_bytes=pos.nbytes,
    )


def case_segment(args):
    import quadrig

    pos = np.load(DATA / args.file)
    # frame="first": the generator's local axes are those of the first frame
    # (R_0 = I). The quadratic model is not invariant to rotating the local
    # axes, so with the default principal axes the truth is not in the model
    # (measured on 40 x 1,000: 1.7 % error, 19 iterations instead of 6).
    t_weighted, _ = best(
        lambda: quadrig.fit_segment(pos, model="weighted", frame="first", weighted_iterations=WARM),
        args.repeat,
    )
    # regularization=0: these segments are noise-free with d = 0.3, the
    # paper's unregularised eq. 25 (the automatic prior toward rigid would
    # act on the 10-marker one: 7.3 % instead of 9e-10 %).
    t, q = best(
        lambda: quadrig.fit_segment(
            pos, frame="first", weighted_iterations=WARM, regularization=0.0
        ),
        args.repeat,
    )
    return dict(
        frames=pos.shape[0],
        markers=pos.shape[1],
        total_s=t,
        weighted_s=t_weighted,
        us_per_frame=1e6 * t / pos.shape[0],
        iterations=q.iterations,
        converged=q.converged,
        error_percent=q.error_percent,
        input_bytes=pos.nbytes,
    )


def body_result(body, t, pos, extra):
    segs = body.segments
    errors = {name: s.error_percent for name, s in segs.items()}
    return dict(
        frames=pos.shape[0],
        markers=pos.shape[1],
        fit_body_s=t,
        segments=len(segs),
        joints=len(body.joints),
        joint_kinds=sorted({j.kind for j in body.joints}),
        max_segment_error_percent=max(errors.values()),
        segment_errors=errors,
        tree=body.tree,
        warnings=body.warnings,
        input_bytes=pos.nbytes,
        **extra,
    )


def case_body_cmu(args):
    import quadrig

    path = shared() / "data" / "c3d" / "cmu_01_01.c3d"
    t_read, cap = best(lambda: quadrig.read(str(path)), args.repeat)
    pos = cap.positions
    labels = [lab.split(":")[-1] for lab in cap.labels]
    t, body = best(
        lambda: quadrig.fit_body(pos, labels, segments=CMU_SEGMENTS, units=cap.units),
        args.repeat,
    )
    return body_result(body, t, pos, dict(read_s=t_read, file=str(path)))


def case_body_synth(args):
    import quadrig

    stem = "body350" if args.frames == 10_000 else f"body350x{args.frames}"
    if not (DATA / f"{stem}.npy").exists():
        import synth_body

        b = synth_body.body(args.frames, segments=20, markers=350, deformation=0.02, seed=3)
        np.save(DATA / f"{stem}.npy", b["positions"])
        (DATA / f"{stem}.json").write_text(
            json.dumps({k: b[k] for k in ("labels", "segments", "parents")})
        )
    pos = np.load(DATA / f"{stem}.npy")
    meta = json.loads((DATA / f"{stem}.json").read_text())
    t, body = best(
        lambda: quadrig.fit_body(pos, meta["labels"], segments=meta["segments"]),
        args.repeat,
    )
    true_edges = {tuple(sorted(e)) for e in meta["parents"].items()}
    found = {tuple(sorted(e)) for e in body.tree}
    return body_result(body, t, pos, dict(tree_edges_correct=len(true_edges & found)))


CASES = {
    "baseline": case_baseline,
    "paper_quadrig": case_paper_quadrig,
    "paper_scipy": case_paper_scipy,
    "segment": case_segment,
    "body_cmu": case_body_cmu,
    "body_synth": case_body_synth,
}


# ---------------------------------------------------------------- driver

RSS = re.compile(r"Maximum resident set size \(kbytes\): (\d+)")


def run_case(name, threads=None, **kw):
    """Run one case in a subprocess under /usr/bin/time -v."""
    cmd = ["/usr/bin/time", "-v", sys.executable, __file__, "--case", name]
    for k, v in kw.items():
        cmd += [f"--{k.replace('_', '-')}", str(v)]
    env = dict(os.environ)
    env.pop("RAYON_NUM_THREADS", None)
    if threads is not None:
        env["RAYON_NUM_THREADS"] = str(threads)
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise RuntimeError(f"case {name} {kw} failed:\n{p.stdout}\n{p.stderr}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["max_rss_mb"] = int(RSS.search(p.stderr).group(1)) / 1024
    out["threads"] = threads or "default"
    return out


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def segment_table(cases, key, extra_header, extra):
    """Table of segment cases (default threads), keyed by frames or markers,
    with one case-specific column `extra(key, result)`."""
    header = [key, "wall s", "µs/frame", extra_header, "LM iterations", "error %"]
    rows = []
    for k, r in cases.items():
        d = r["default"]
        rows.append(
            [
                k,
                f"{d['total_s']:.3f}",
                f"{d['us_per_frame']:.1f}",
                extra(k, d),
                d["iterations"],
                f"{d['error_percent']:.2e}",
            ]
        )
    return table(header, rows)


def mb(b):
    return b / 2**20


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scipy-cap", type=int, default=None, help="max_nfev for 500 frames")
    ap.add_argument("--body-frames", type=int, default=10_000, help="synthetic body frames")
    a = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    md = []
    results = {}

    def log(s):
        print(s, file=sys.stderr, flush=True)

    def emit(s=""):
        print(s, flush=True)
        md.append(s)
        # Keep what is done so far if a later case fails or is stopped.
        (OUT / "tables.md").write_text("\n".join(md) + "\n")
        (OUT / "results.json").write_text(json.dumps(results, indent=1, default=str))

    log("== preparing data")
    prepare(log)
    load0 = os.getloadavg()
    results.update(machine=machine(), load_start=load0)
    threads_1 = not a.quick

    log("== baseline (imports only)")
    base = run_case("baseline")
    results["baseline"] = base
    b_mb = base["max_rss_mb"]

    def both(name, **kw):
        r = {"default": run_case(name, **kw)}
        if threads_1:
            r["1"] = run_case(name, threads=1, **kw)
        return r

    # 1. Paper's case.
    log("== 1. paper's cube case")
    pq = {f: both("paper_quadrig", frames=f, repeat=3) for f in (100, 500)}
    cap = a.scipy_cap or (20 if a.quick else 100)
    log(f"   scipy 100 frames (full), 500 frames (max_nfev={cap})")
    ps = {
        100: run_case("paper_scipy", frames=100, max_nfev=10_000),
        500: run_case("paper_scipy", frames=500, max_nfev=cap),
    }
    results["paper"] = {"quadrig": pq, "scipy": ps}
    emit('## 1. Paper\'s case: cube, 156 points, d = 0.3, noise-free, frame="first"')
    emit()
    rows = []
    for f in (100, 500):
        q, s = pq[f]["default"], ps[f]
        cap_note = f" (capped at max_nfev={s['max_nfev']})" if s["capped"] else ""
        rows.append(
            [
                f,
                "quadrig",
                f"{q['total_s']:.3f}",
                f"{q['quadratic_stage_s']:.3f}",
                f"{q['iterations']} LM",
                f"{q['error_percent']:.2e}",
                "",
            ]
        )
        rows.append(
            [
                f,
                "SciPy trf" + cap_note,
                f"{s['wall_s']:.1f}",
                f"{s['wall_s']:.1f}",
                f"nfev {s['nfev']} / njev {s['njev']}",
                f"{s['error_percent']:.2e}",
                f"{s['wall_s'] / q['total_s']:.0f}× (total), "
                f"{s['wall_s'] / q['quadratic_stage_s']:.0f}× (quadratic stage)",
            ]
        )
    emit(
        table(
            [
                "frames",
                "solver",
                "wall s (total)",
                "wall s (quadratic only)",
                "iterations",
                "error %",
                "SciPy / quadrig",
            ],
            rows,
        )
    )
    emit()
    for f in (100, 500):
        q = pq[f]["default"]
        emit(
            f"- {f} frames, quadrig stages: rigid {q['rigid_s']:.3f} s, weighted start "
            f"({WARM} alternations, incl. rigid) "
            f"{q['weighted_s']:.3f} s (error {q['weighted_error_percent']:.2f} %), "
            f"quadratic total {q['total_s']:.3f} s; SciPy started from the same weighted fit "
            f"(error {ps[f]['start_error_percent']:.2f} %), SciPy status {ps[f]['status']}: "
            f"{ps[f]['message']}"
        )
    emit()

    # 2. Frames.
    log("== 2. frames scaling")
    fr = {
        f: both("segment", file=f"seg40x{f}.npy", repeat=2 if f < 5_000 else 1) for f in SEG_FRAMES
    }
    results["frames"] = fr
    emit('## 2. Scaling in frames: 40-marker segment, d = 0.3, quadratic, frame="first"')
    emit()
    emit(segment_table(fr, "frames", "weighted start s", lambda f, r: f"{r['weighted_s']:.3f}"))
    emit()

    # 3. Markers.
    log("== 3. markers scaling")
    mk = {m: both("segment", file=f"seg{m}x{MARKER_FRAMES}.npy", repeat=2) for m in SEG_MARKERS}
    results["markers"] = mk
    emit(f'## 3. Scaling in markers: {MARKER_FRAMES} frames, d = 0.3, quadratic, frame="first"')
    emit()
    emit(
        segment_table(
            mk, "markers", "µs/(frame·marker)", lambda m, r: f"{r['us_per_frame'] / m:.2f}"
        )
    )
    emit()

    # 4. Bodies.
    log("== 4. bodies")
    bc = both("body_cmu", repeat=2)
    bs = both("body_synth", frames=a.body_frames, repeat=1)
    results["bodies"] = {"cmu": bc, "synth": bs}
    emit("## 4. Full body (quadrig.fit_body: all segments, tree, joints)")
    emit()
    rows = []
    for name, r in (("CMU 01_01 (C3D)", bc), ("synthetic 20-segment body", bs)):
        d = r["default"]
        rows.append(
            [
                name,
                d["frames"],
                d["markers"],
                d["segments"],
                d["joints"],
                f"{d['fit_body_s']:.2f}",
                f"{d['max_segment_error_percent']:.2f}",
            ]
        )
    emit(
        table(
            [
                "data",
                "frames",
                "markers",
                "segments",
                "joints",
                "fit_body s",
                "max segment error %",
            ],
            rows,
        )
    )
    emit()
    emit(f"- CMU read (quadrig.read): {bc['default']['read_s'] * 1e3:.1f} ms")
    emit(f"- CMU tree: {bc['default']['tree']}")
    seg_err = {k: round(v, 2) for k, v in bc["default"]["segment_errors"].items()}
    emit(f"- CMU segment errors %: {seg_err}")
    emit(f"- CMU warnings: {bc['default']['warnings']}")
    emit(
        f"- synthetic body: {bs['default']['tree_edges_correct']} of 19 true tree edges found; "
        f"warnings: {bs['default']['warnings']}"
    )
    emit()

    # 5. Memory.
    emit("## 5. Peak memory (max RSS from /usr/bin/time -v, default threads)")
    emit()
    emit(
        f"Baseline (interpreter + numpy + quadrig, empty run): {b_mb:.0f} MB, subtracted below. "
        "Target: fit memory < 4 × input + 50 MB."
    )
    emit()
    mem_cases = [("paper quadrig 500", pq[500]["default"]), ("paper SciPy 500", ps[500])]
    mem_cases += [(f"segment 40 × {f}", r["default"]) for f, r in fr.items()]
    mem_cases += [(f"segment {m} × {MARKER_FRAMES}", r["default"]) for m, r in mk.items()]
    mem_cases += [
        ("body CMU", bc["default"]),
        (f"body synthetic 350 × {a.body_frames}", bs["default"]),
    ]
    rows = []
    for name, r in mem_cases:
        inp = mb(r["input_bytes"])
        net = r["max_rss_mb"] - b_mb
        target = 4 * inp + 50
        rows.append(
            [
                name,
                f"{inp:.1f}",
                f"{r['max_rss_mb']:.0f}",
                f"{net:.0f}",
                f"{net / inp:.1f}×",
                f"{target:.0f}",
                "yes" if net < target else "no",
            ]
        )
    emit(
        table(
            ["case", "input MB", "max RSS MB", "minus baseline MB", "÷ input", "target MB", "met"],
            rows,
        )
    )
    emit()

    # 6. Threads.
    if threads_1:
        emit("## 6. 1 thread vs all threads (RAYON_NUM_THREADS=1 vs default)")
        emit()
        ncpu = os.cpu_count()
        th_cases = [(f"paper quadrig {f}", pq[f], "total_s") for f in (100, 500)]
        th_cases += [(f"segment 40 × {f}", r, "total_s") for f, r in fr.items()]
        th_cases += [(f"segment {m} × {MARKER_FRAMES}", r, "total_s") for m, r in mk.items()]
        th_cases += [("body CMU", bc, "fit_body_s"), ("body synthetic", bs, "fit_body_s")]
        rows = []
        for name, r, key in th_cases:
            t1, tn = r["1"][key], r["default"][key]
            rows.append(
                [name, f"{t1:.3f}", f"{tn:.3f}", f"{t1 / tn:.2f}", f"{100 * t1 / tn / ncpu:.0f} %"]
            )
        emit(
            table(
                ["case", "1 thread s", f"{ncpu} threads s", "speed-up", "parallel efficiency"],
                rows,
            )
        )
        emit()

    results["load_end"] = os.getloadavg()
    emit(
        f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load0)}, "
        f"at end {tuple(round(x, 2) for x in results['load_end'])}."
    )
    (OUT / "results.json").write_text(json.dumps(results, indent=1, default=str))
    (OUT / "tables.md").write_text("\n".join(md) + "\n")
    log(f"== wrote {OUT / 'results.json'} and {OUT / 'tables.md'}")


def machine():
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return dict(cpu=cpu, cpus=os.cpu_count(), python=platform.python_version())


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--case":
        ap = argparse.ArgumentParser()
        ap.add_argument("--case", choices=sorted(CASES))
        ap.add_argument("--frames", type=int, default=500)
        ap.add_argument("--max-nfev", type=int, default=None)
        ap.add_argument("--file", default="")
        ap.add_argument("--repeat", type=int, default=1)
        args = ap.parse_args()
        print(json.dumps(CASES[args.case](args), default=str))
    else:
        main(sys.argv[1:])
