"""The ``quadrig`` command line: fit captures to rigs without opening Blender.

    quadrig info CAPTURE...
    quadrig fit CAPTURE|FOLDER... [--segments auto|prefix|FILE.json] [--model quadratic]
                [--out DIR] [--jobs N]

Exit codes: 0 all good, 1 some take failed (the others' results are kept),
2 bad usage (unknown or malformed option, no such file, an output folder that
cannot be written). Every error is a one-line message, never a traceback:
``_run_take`` is the one error boundary of a take, ``main`` the one of the
command.

Outputs: each take's ``rig.glb`` and ``report.json`` are replaced together or
not at all (``quadrig.outputs``). Takes go to ``OUT/`` (one take) or
``OUT/<stem>/``; takes sharing a stem (``a/walk.c3d``, ``b/walk.c3d``) get
``OUT/walk/``, ``OUT/walk-2/``, ... in command-line order (``_take_dirs``).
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
    if any(not s.strip() for s in paths):  # pathlib.Path("") is "."
        raise UsageError("an empty capture path was given")
    for p in map(pathlib.Path, paths):
        if p.is_dir():
            found = sorted(
                q for q in p.iterdir() if q.suffix.lower() in CAPTURE_SUFFIXES and q.is_file()
            )
            if not found:
                raise UsageError(f"{p}: no .c3d or .trc files in this folder")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        elif p.exists():
            raise UsageError(f"{p}: not a regular file or folder")
        else:
            raise UsageError(f"{p}: no such file or folder")
    # The same file named twice (or in a folder and by name) is one take.
    seen: set[pathlib.Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _error_text(e: BaseException) -> str:
    """One line for an error: the message of the errors meant for users
    (ValueError, OSError and their kind), else the type too (a bug)."""
    msg = str(e).strip() or type(e).__name__
    return msg if isinstance(e, ValueError | OSError) else f"{type(e).__name__}: {msg}"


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
    import quadrig

    status = 0
    for path in _captures(args.captures):
        try:
            _info_one(path, quadrig.read(str(path)))
        except Exception as e:  # the error boundary of one file: report, go on
            msg = _error_text(e)
            print(f"error: {msg if str(path) in msg else f'{path}: {msg}'}", file=sys.stderr)
            status = 1
    return status


def _info_one(path, cap) -> None:
    """The info of one capture (frames, rate, kinds, gaps per marker)."""
    import numpy as np

    f, p = cap.positions.shape[:2]
    duration = f"{f / cap.rate:.2f} s" if cap.rate > 0 else "rate unknown"
    print(
        f"{path}: {p} markers, {f} frames at {cap.rate:g} Hz ({duration}), "
        f"units {cap.units}, first frame {cap.first_frame}"
    )
    counts = cap.kind_counts()
    if set(counts) != {"marker"}:
        print("  points: " + ", ".join(f"{n} {k}" for k, n in counts.items()))
    for w in cap.warnings:
        print(f"  warning: {w}")
    if f == 0:
        print("  no frames: nothing to check")
        return
    missing = np.isnan(cap.positions[:, :, 0])
    width = max((len(label) for label in cap.labels), default=5)
    print(f"  {'marker':<{width}}  kind      missing  gaps  longest gap")
    for j, (label, kind) in enumerate(zip(cap.labels, cap.kinds, strict=True)):
        n, longest = _gaps(missing[:, j])
        print(
            f"  {label:<{width}}  {kind:<8}  {100 * missing[:, j].mean():6.1f}%  "
            f"{n:4d}  {longest:5d}"
        )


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
    except Exception as e:  # any other way a file can be unreadable as a map
        raise UsageError(f"--segments: {path}: not a segment map: {_error_text(e)}") from e
    return m


def _choose_segments(path: pathlib.Path, cap, segments, given: str) -> dict:
    """The core's segmentation policy for one take (``quadrig._core.segment_take``):
    ``segments`` is 'auto', 'prefix' or a SegmentMap named ``given``. Groups
    under 3 markers are skipped with a warning; a map whose labels are not
    all in the take fails it, naming them."""
    import numpy as np

    from quadrig import _core

    present = [bool(x) for x in np.isfinite(cap.positions[..., 0]).any(axis=0)]
    if isinstance(segments, str):
        method, m = segments, None
    else:
        method, m = "map", segments.core_args(given)
    seg = _core.segment_take(str(path), list(cap.labels), method, present, m)
    missing = seg["missing"]
    if missing:
        raise ValueError(
            f"{path}: {len(missing)} label(s) of the segment map are not in the capture: "
            + ", ".join(missing[:10])
            + (" ..." if len(missing) > 10 else "")
        )
    return seg


def _fit_one(path: pathlib.Path, out_dir: pathlib.Path, args, segments) -> dict:
    import quadrig

    t0 = time.perf_counter()
    cap = quadrig.read(str(path))
    # Model outputs stored as points (angles, forces, joint centres) are not
    # markers: segments are found among the markers only.
    markers_only = cap.select_kinds()
    skipped = cap.markers - markers_only.markers
    cap = markers_only
    seg = _choose_segments(path, cap, segments, str(args.segments))
    source = seg["source"]
    body = quadrig.fit_body(
        cap.positions,
        cap.labels,
        segments=dict(seg["segments"]),
        parents=list(seg["parents"]) or None,
        joint_types=args.joint_types,
        model=args.model,
        volume=not args.no_volume,
        bound=args.bound,
        units=cap.units,
    )
    up = args.up_axis if args.up_axis != "auto" else quadrig.default_up_axis(str(path))
    report = body.to_dict()
    report["warnings"] = seg["warnings"] + list(report.get("warnings", []))
    report["capture"] = {
        "file": str(path),
        "frames": int(cap.positions.shape[0]),
        "markers": len(cap.labels),
        "model_outputs_skipped": skipped,
        "segments_from": source,
        "rate": cap.rate,
        "units": cap.units,
    }
    report["seconds"] = time.perf_counter() - t0
    _write_take(out_dir, body, report, name=path.stem, rate=cap.rate, up_axis=up)
    return report


def _write_take(out_dir: pathlib.Path, body, report: dict, **gltf) -> None:
    """``rig.glb`` and ``report.json`` into ``out_dir``, replacing the
    earlier ones together or not at all (``quadrig.outputs``)."""
    from quadrig import outputs

    text = json.dumps(report, indent=2, allow_nan=False)
    with outputs.Staging(out_dir) as stage:
        body.export_gltf(str(stage.path("rig.glb")), **gltf)
        stage.path("report.json").write_text(text)
        stage.commit()


def _summary(report: dict) -> str:
    lines = []
    for name, seg in report["segments"].items():
        lines.append(
            f"    {name:<16} error {seg['error_percent']:6.2f}%  "
            f"{seg['iterations']:3d} it ({seg['termination']})  {len(seg['markers'])} markers"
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


def _take_dirs(paths: list[pathlib.Path], out: pathlib.Path) -> dict[pathlib.Path, pathlib.Path]:
    """The output folder of each take: ``out`` for a single take, else
    ``out/<stem>``; takes sharing a stem (compared without case, for
    case-insensitive file systems) keep it for the first in command-line
    order and get ``<stem>-2``, ``<stem>-3``, ... (a name no other take has)."""
    if len(paths) == 1:
        return {paths[0]: out}
    taken = {p.stem.casefold() for p in paths}
    used: set[str] = set()
    dirs = {}
    for p in paths:
        name, k = p.stem, 1
        while name.casefold() in used or (k > 1 and name.casefold() in taken):
            k += 1
            name = f"{p.stem}-{k}"
        used.add(name.casefold())
        dirs[p] = out / name
    return dirs


def _check_out(out: pathlib.Path) -> None:
    """The output folder exists (made if needed) and takes files: else a
    usage error now, before any take is fitted."""
    from quadrig import outputs

    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    try:
        outputs.Staging(out).discard()
    except OSError as e:
        raise UsageError(f"--out: {_error_text(e)}") from e


def _run_take(path: pathlib.Path, out_dir: pathlib.Path, args, segments) -> dict | Exception:
    """The error boundary of one take: its report, or the exception that
    failed it (any ``Exception``: a broken file, map, fit or output fails
    this take only, and is reported by name)."""
    try:
        return _fit_one(path, out_dir, args, segments)
    except Exception as e:
        return e


def cmd_fit(args) -> int:
    segments = _segments_arg(args.segments)
    paths = _captures(args.captures)
    out = pathlib.Path(args.out)
    _check_out(out)
    dirs = _take_dirs(paths, out)
    progress = _Progress(len(paths))
    ticker = threading.Thread(target=progress.run, daemon=True)
    ticker.start()
    results: dict[pathlib.Path, dict | Exception] = {}
    # The core releases the GIL, so threads fit takes in parallel.
    jobs = min(args.jobs or os.cpu_count() or 1, len(paths))
    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_run_take, p, dirs[p], args, segments): p for p in paths}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                progress.tick()
    finally:
        progress.close()
    failed = 0
    for p in paths:
        r = results[p]
        if isinstance(r, Exception):
            failed += 1
            print(f"FAILED {p}: {_error_text(r)}")
        else:
            seg = r["capture"]["segments_from"]
            print(f"ok     {p} -> {dirs[p]}/rig.glb ({r['seconds']:.2f} s, segments: {seg})")
            print(_summary(r))
    print(f"{len(paths) - failed} of {len(paths)} takes fitted, {failed} failed")
    return 1 if failed else 0


# -- argument types: a bad value is a usage error (exit 2) with its name ------------


def _jobs(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {value!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def _bound(value: str) -> float:
    # A number here; its range is the core's rule (_check_fit_options).
    try:
        return float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None


def _out_dir(value: str) -> str:
    if not value.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    return value


def _check_fit_options(ap: argparse.ArgumentParser, args) -> None:
    """The fit options against the core's one rule (``quadrig.check_fit_options``,
    ``FitOptions::validate``): a bad bound is bad usage (exit 2)."""
    if args.command != "fit":
        return
    import quadrig

    try:
        quadrig.check_fit_options(model=args.model, volume=not args.no_volume, bound=args.bound)
    except ValueError as e:
        msg = str(e)
        if msg.startswith("bound"):
            ap.error(f"argument --bound: {msg.removeprefix('bound').lstrip(': ')}")
        ap.error(msg)


def build_parser() -> argparse.ArgumentParser:
    import quadrig

    defaults = quadrig.fit_defaults()  # the core's, defined once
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
        "(default: auto). Groups of fewer than 3 markers are skipped with a warning",
    )
    fit.add_argument(
        "--model", default=defaults["model"], choices=["quadratic", "weighted", "rigid"]
    )
    fit.add_argument("--joint-types", default="auto", choices=["auto", "hinge", "universal"])
    fit.add_argument(
        "--no-volume", action="store_true", help="drop the volume constraint Γ11Γ22Γ33 = 1"
    )
    fit.add_argument(
        "--bound",
        type=_bound,
        default=defaults["bound"],
        help="bound on the deformation entries around rigid: positive, below 1 with "
        f"the volume constraint (default {defaults['bound']:g})",
    )
    fit.add_argument(
        "--up-axis",
        default="auto",
        choices=["auto", "Z", "Y"],
        help="the capture's up axis (auto: Y for .trc, OpenSim's convention; Z for .c3d; "
        "the add-on importer's Auto is the same rule)",
    )
    fit.add_argument(
        "-o",
        "--out",
        type=_out_dir,
        default="quadrig-out",
        help="output folder (default quadrig-out); several takes: one folder each, "
        "named by the file stem (stem-2, stem-3, ... for takes sharing one)",
    )
    fit.add_argument(
        "--jobs", type=_jobs, default=None, help="takes in parallel, at least 1 (default: cores)"
    )
    fit.set_defaults(func=cmd_fit)
    return ap


def main(argv: list[str] | None = None) -> int:
    """The command's error boundary: usage errors exit 2 with their message,
    anything unexpected exits 1 with a one-line message (no traceback)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    _check_fit_options(ap, args)
    try:
        return args.func(args)
    except UsageError as e:
        print(f"quadrig: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadrig: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        print(f"quadrig: error: {_error_text(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
