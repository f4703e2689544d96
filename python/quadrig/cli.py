"""The ``quadrig`` command line: fit captures to rigs without opening Blender.

    quadrig info CAPTURE...
    quadrig fit CAPTURE|FOLDER... [--segments auto|prefix|FILE.json] [--model quadratic]
                [--out DIR] [--jobs N]

Exit codes: 0 all good, 1 some take failed (the others' results are kept),
2 bad usage (unknown option, no such file).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

CAPTURE_SUFFIXES = (".c3d", ".trc")


class UsageError(Exception):
    pass


def _captures(paths: list[str]) -> list[pathlib.Path]:
    """Expand folders into their capture files; every path must exist."""
    out: list[pathlib.Path] = []
    for p in map(pathlib.Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in CAPTURE_SUFFIXES)
            if not found:
                raise UsageError(f"{p}: no .c3d or .trc files in this folder")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise UsageError(f"{p}: no such file or folder")
    return out


def _gaps(column) -> tuple[int, int]:
    """(number of gaps, longest gap in frames) of one marker's missing mask."""
    n = longest = run = 0
    for missing in column:
        if missing:
            run += 1
            if run == 1:
                n += 1
            longest = max(longest, run)
        else:
            run = 0
    return n, longest


def cmd_info(args) -> int:
    import numpy as np

    import quadrig

    status = 0
    for path in _captures(args.captures):
        try:
            cap = quadrig.read(str(path))
        except (ValueError, OSError) as e:
            print(f"error: {e}", file=sys.stderr)
            status = 1
            continue
        f, p = cap.positions.shape[:2]
        print(
            f"{path}: {p} markers, {f} frames at {cap.rate:g} Hz ({f / cap.rate:.2f} s), "
            f"units {cap.units}, first frame {cap.first_frame}"
        )
        counts = cap.kind_counts()
        if set(counts) != {"marker"}:
            print("  points: " + ", ".join(f"{n} {k}" for k, n in counts.items()))
        for w in cap.warnings:
            print(f"  warning: {w}")
        missing = np.isnan(cap.positions[:, :, 0])
        width = max((len(label) for label in cap.labels), default=5)
        print(f"  {'marker':<{width}}  kind      missing  gaps  longest gap")
        for j, (label, kind) in enumerate(zip(cap.labels, cap.kinds, strict=True)):
            n, longest = _gaps(missing[:, j])
            print(
                f"  {label:<{width}}  {kind:<8}  {100 * missing[:, j].mean():6.1f}%  "
                f"{n:4d}  {longest:5d}"
            )
    return status


def _segments_arg(value: str):
    """'auto', 'prefix', or a SegmentMap from a file."""
    from quadrig import segment_map

    if value in ("auto", "prefix"):
        return value
    path = pathlib.Path(value)
    if not path.is_file():
        raise UsageError(f"--segments: {value} is neither 'prefix' nor a JSON file")
    try:
        m = segment_map.load(path)
    except segment_map.SegmentMapError as e:
        raise UsageError(f"--segments: {e}") from e
    return m


def _fit_one(path: pathlib.Path, out_dir: pathlib.Path, args, segments) -> dict:
    import quadrig
    from quadrig import marker_sets, segment_map

    t0 = time.perf_counter()
    source = "prefix" if segments == "prefix" else str(args.segments)
    cap = quadrig.read(str(path))
    # Model outputs stored as points (angles, forces, joint centres) are not
    # markers: segments are found among the markers only.
    markers_only = cap.select_kinds()
    if segments == "auto":
        found = segment_map.find_beside(path)
        match = None if found else marker_sets.match(markers_only.labels)
        if found:
            segments, source = segment_map.load(found), str(found)
        elif match:
            segments, source = match[1], f"marker set {match[0]}"
        else:
            segments, source = "prefix", "prefix"
    skipped = cap.markers - markers_only.markers
    parents = None
    by_prefix = segments == "prefix"
    if by_prefix:
        cap = markers_only
    else:
        missing, present = segments.check_labels(cap.labels)
        if missing:
            raise ValueError(
                f"{path}: {len(missing)} label(s) of the segment map are not in the capture: "
                + ", ".join(missing[:10])
                + (" ..." if len(missing) > 10 else "")
            )
        parents = segments.parents or None
        segments = present
    try:
        body = quadrig.fit_body(
            cap.positions,
            cap.labels,
            segments=segments,
            parents=parents,
            joint_types=args.joint_types,
            model=args.model,
            volume=not args.no_volume,
            bound=args.bound,
            units=cap.units,
        )
    except ValueError as e:
        if args.segments == "auto" and str(e).startswith("no segments"):
            raise ValueError(
                f"{e}. No segment map beside the take ({path.stem}.segments.json or "
                "segments.json) and no standard marker set (CGM 2, Plug-in Gait) matched its "
                "labels: write a map and pass --segments MAP.json"
            ) from e
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    up = args.up_axis if args.up_axis != "auto" else ("Y" if path.suffix.lower() == ".trc" else "Z")
    body.export_gltf(str(out_dir / "rig.glb"), name=path.stem, rate=cap.rate, up_axis=up)
    report = body.to_dict()
    report["capture"] = {
        "file": str(path),
        "frames": int(cap.positions.shape[0]),
        "markers": len(cap.labels),
        "model_outputs_skipped": skipped if by_prefix else 0,
        "segments_from": source,
        "rate": cap.rate,
        "units": cap.units,
    }
    report["seconds"] = time.perf_counter() - t0
    (out_dir / "report.json").write_text(json.dumps(report, indent=2))
    return report


def _summary(report: dict) -> str:
    lines = []
    for name, seg in report["segments"].items():
        lines.append(
            f"    {name:<16} error {seg['error_percent']:6.2f}%  "
            f"{seg['iterations']:3d} it  {len(seg['markers'])} markers"
        )
    for name, seg in report["segments"].items():
        if out := seg.get("outliers"):
            first = ", ".join(f"{o['marker']} frame {o['frame']}" for o in out[:3])
            more = ", ..." if len(out) > 3 else ""
            lines.append(
                f"    warning: {name}: {len(out)} outlier sample(s) excluded ({first}{more})"
            )
    for j in report["joints"]:
        flag = "  (degenerate)" if j.get("degenerate") else ""
        lines.append(
            f"    {j['parent']} -> {j['child']}: {j['kind']}, "
            f"residual {j['residual']:.2f} {report['capture']['units']}{flag}"
        )
    return "\n".join(lines)


class _Progress:
    """One line on stderr: takes done of total, elapsed time."""

    def __init__(self, total: int):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._stop = threading.Event()

    def _line(self) -> str:
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        return (
            f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} takes, "
            f"{time.perf_counter() - self.t0:.1f} s"
        )

    def tick(self):
        self.done += 1
        if self.tty:
            sys.stderr.write(self._line())
            sys.stderr.flush()

    def run(self):
        while self.tty and not self._stop.wait(0.5):
            sys.stderr.write(self._line())
            sys.stderr.flush()

    def close(self):
        self._stop.set()
        if self.tty:
            sys.stderr.write(self._line() + "\n")


def cmd_fit(args) -> int:
    segments = _segments_arg(args.segments)
    paths = _captures(args.captures)
    out = pathlib.Path(args.out)
    dirs = {p: (out if len(paths) == 1 else out / p.stem) for p in paths}
    progress = _Progress(len(paths))
    ticker = threading.Thread(target=progress.run, daemon=True)
    ticker.start()
    results: dict[pathlib.Path, dict | Exception] = {}
    # The core releases the GIL, so threads fit takes in parallel.
    with ThreadPoolExecutor(max_workers=args.jobs or os.cpu_count() or 1) as pool:
        futures = {pool.submit(_fit_one, p, dirs[p], args, segments): p for p in paths}
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                results[p] = fut.result()
            except (ValueError, OSError, RuntimeError) as e:
                results[p] = e
            progress.tick()
    progress.close()
    failed = 0
    for p in paths:
        r = results[p]
        if isinstance(r, Exception):
            failed += 1
            print(f"FAILED {p}: {r}")
        else:
            seg = r["capture"]["segments_from"]
            print(f"ok     {p} -> {dirs[p]}/rig.glb ({r['seconds']:.2f} s, segments: {seg})")
            print(_summary(r))
    print(f"{len(paths) - failed} of {len(paths)} takes fitted, {failed} failed")
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="quadrig",
        description="Soft-tissue-aware rigs from optical motion capture (C3D, TRC).",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="labels, frames, rate, units and gaps of captures")
    info.add_argument("captures", nargs="+", metavar="CAPTURE")
    info.set_defaults(func=cmd_info)
    fit = sub.add_parser(
        "fit",
        help="fit captures: writes rig.glb and report.json per take",
        description="Fit each capture (files, or folders of .c3d/.trc) with the quadratic "
        "model, find joints and the skeleton, write OUT/rig.glb and OUT/report.json "
        "(OUT/<take>/ for several takes). Takes run in parallel.",
    )
    fit.add_argument("captures", nargs="+", metavar="CAPTURE")
    fit.add_argument(
        "--segments",
        default="auto",
        help="'auto': the take's segment map <take>.segments.json or segments.json "
        "beside it, else a standard marker set it uses (CGM 2, Plug-in Gait), else "
        "'prefix'; 'prefix' (R_thigh_M01 -> R_thigh); or a segment map JSON file: "
        '{segment: [marker labels]}, or {"segments": ..., "parents": {child: parent}} '
        "(default: auto)",
    )
    fit.add_argument("--model", default="quadratic", choices=["quadratic", "weighted", "rigid"])
    fit.add_argument("--joint-types", default="auto", choices=["auto", "hinge", "universal"])
    fit.add_argument(
        "--no-volume", action="store_true", help="drop the volume constraint Γ11Γ22Γ33 = 1"
    )
    fit.add_argument(
        "--bound",
        type=float,
        default=0.5,
        help="bound on the deformation entries around rigid (default 0.5)",
    )
    fit.add_argument(
        "--up-axis",
        default="auto",
        choices=["auto", "Z", "Y"],
        help="the capture's up axis (auto: Y for .trc, OpenSim's convention; Z for .c3d)",
    )
    fit.add_argument(
        "-o", "--out", default="quadrig-out", help="output folder (default quadrig-out)"
    )
    fit.add_argument("--jobs", type=int, default=0, help="takes in parallel (default: cores)")
    fit.set_defaults(func=cmd_fit)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UsageError as e:
        print(f"quadrig: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
