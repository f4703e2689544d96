"""The ``quadrig`` command line: fit captures to rigs without opening Blender.

    quadrig info CAPTURE...
    quadrig fit CAPTURE|FOLDER... [--segments auto|prefix|FILE.json] [--model quadratic]
                [--out DIR] [--jobs N | --cluster local:N|tcp://HOST:PORT [--force]]
                [--summary PATH]

Exit codes: 0 all good, 1 some take failed (the others' results are kept),
2 bad usage (unknown or malformed option, no such file, an output folder that
cannot be written). Every error is a one-line message, never a traceback:
``quadrig.batch.run_take`` is the one error boundary of a take (the same
function in threads here and in Dask tasks), ``main`` the one of the command.

Outputs: each take's ``rig.glb`` and ``report.json`` are replaced together or
not at all (``quadrig.outputs``). Takes go to ``OUT/`` (one take) or
``OUT/<stem>/``; takes sharing a stem (``a/walk.c3d``, ``b/walk.c3d``) get
``OUT/walk/``, ``OUT/walk-2/``, ... in command-line order (``_take_dirs``).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from quadrig import batch
from quadrig.batch import CAPTURE_SUFFIXES, UsageError  # noqa: F401 (the CLI's names)

# The rules of a batch (which files, which output folders) are quadrig.batch's.
_captures = batch.captures
_take_dirs = batch.take_dirs
_error_text = batch.error_text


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


def _summary(report: dict) -> str:
    lines = []
    for name, seg in report["segments"].items():
        lines.append(
            f"    {name:<16} error {seg['error_percent']:6.2f}%  "
            f"{seg['iterations']:3d} it ({seg['termination']})  {len(seg['markers'])} markers"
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
    if sk := report.get("skeleton"):
        units = report["capture"]["units"]
        lines.append(
            f"    skeleton ({sk['source']}): {len(sk['bones'])} bones, "
            f"{sk['iterations']} it ({sk['termination']})"
        )
        if rw := sk.get("reweighting"):
            rejected = ", last one not kept" if rw["rejected"] else ""
            frames = report["capture"]["frames"]
            on = f" on {rw['frames']} of {frames} frames" if rw["frames"] < frames else ""
            lines.append(f"      reweighted ({rw['kind']}): {rw['rounds']} round(s){on}{rejected}")
        for bone, parent, length in zip(
            sk["bones"], sk["parents"], sk["bone_lengths"], strict=True
        ):
            if parent is not None and length is not None:
                lines.append(f"      {parent} -> {bone}: length {length:.1f} {units}")
    return "\n".join(lines)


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


def _fit_options(args) -> dict:
    """The fit options of ``quadrig.batch`` from the command line."""
    return {
        "segments": args.segments,
        "model": args.model,
        "joint_types": args.joint_types,
        "volume": not args.no_volume,
        "bound": args.bound,
        "up_axis": args.up_axis,
        "method": args.method,
        "bvh": args.bvh,
        "reweight": args.reweight,
    }


def _print_take(p, r) -> None:
    if r["status"] == "failed":
        print(f"FAILED {p}: {r['error']}")
    elif r["status"] == "skipped":
        print(f"skip   {p} -> {r['out']}/rig.glb (up to date: same input and options)")
    else:
        seg = r["report"]["capture"]["segments_from"]
        print(f"ok     {p} -> {r['out']}/rig.glb ({r['seconds']:.2f} s, segments: {seg})")
        print(_summary(r["report"]))


def cmd_fit(args) -> int:
    """Without --cluster: every take refitted in threads here (--summary
    writes the table). With --cluster: a resumable batch on Dask (takes with
    an up-to-date report skipped unless --force), summary at OUT/summary.*."""
    _segments_arg(args.segments)  # a bad map is a usage error, before any take
    paths = _captures(args.captures)
    out = pathlib.Path(args.out)
    _check_out(out)
    options = _fit_options(args)
    summary = args.summary
    if summary and pathlib.Path(summary).suffix.lower() == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError(f"--summary {summary}: Parquet needs pyarrow (or a .csv)") from None
    if args.cluster is None:
        rows = batch.run_batch(paths, out, options, jobs=args.jobs, force=True)
    else:
        with batch.connect(args.cluster) as client:
            rows = batch.run_batch(
                paths, out, options, client=client, force=args.force, progress_lines=True
            )
        summary = batch.summary_path(out, summary)
    for p, r in zip(paths, rows, strict=True):
        _print_take(p, r)
    failed = sum(r["status"] == "failed" for r in rows)
    skipped = sum(r["status"] == "skipped" for r in rows)
    print(
        f"{len(paths) - failed} of {len(paths)} takes fitted, {failed} failed"
        + (f", {skipped} skipped as up to date" if skipped else "")
    )
    if summary is not None:
        try:
            print(f"summary: {batch.write_summary(rows, summary)}")
        except (OSError, ImportError) as e:
            print(f"FAILED summary {summary}: {_error_text(e)}")
            return 1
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


def _cluster(value: str) -> str:
    """``local:N`` (N worker processes here) or a scheduler address."""
    if value.startswith("local:"):
        _jobs(value[len("local:") :])
        return value
    if "://" in value and value.split("://", 1)[1]:
        return value
    raise argparse.ArgumentTypeError(
        f"expected local:N or a scheduler address like tcp://HOST:8786, got {value!r}"
    )


def _out_dir(value: str) -> str:
    if not value.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    return value


def _check_fit_options(ap: argparse.ArgumentParser, args) -> None:
    """The fit options against the core's one rule (``quadrig.check_fit_options``,
    ``FitOptions::validate``): a bad bound is bad usage (exit 2); and options
    valid alone but not together."""
    if args.command != "fit":
        return
    if args.cluster and args.jobs:
        ap.error("argument --jobs: not with --cluster (the cluster's workers run the takes)")
    if args.bvh and args.method == "segments":
        ap.error("argument --bvh: not with --method segments (a per-segment rig is not connected)")
    if batch.asks_for_reweight_kind(args.reweight) and args.method == "segments":
        ap.error(
            "argument --reweight: not with --method segments (it weights the skeleton's markers)"
        )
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
        "--method",
        default="auto",
        choices=["auto", "segments", "body"],
        help="'auto' (default): 'body' on takes whose labels follow a full-body marker set "
        "(Plug-in Gait, CMU, CGM 2) and no --segments map is given, else 'segments'; "
        "'segments': every segment on its own, then joints (the paper); "
        "'body': also one articulated skeleton over the take, its bones from the full-body "
        "marker set the take uses or from a --segments map file with parents; the rig is "
        "then a connected armature",
    )
    fit.add_argument(
        "--bvh",
        action="store_true",
        help="on takes fitted as a body (--method body, or auto): also write OUT/rig.bvh "
        "(Y up, capture units)",
    )
    fit.add_argument(
        "--reweight",
        default="auto",
        choices=["auto", "none", "covariance", "scalar", "huber"],
        help="on takes fitted as a body: the skeleton's per-marker weights from its residuals "
        "('covariance': a 3x3 inverse covariance per marker in its bone's frame; 'scalar': "
        "one inverse variance per marker; 'huber': Huber weights per sample; 'none': every "
        "marker the same), by a few more fits of the skeleton; the report's "
        f"skeleton.reweighting records the rounds (default: auto, the core's "
        f"{defaults['reweight'] or 'none'})",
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
    fit.add_argument(
        "--cluster",
        type=_cluster,
        default=None,
        help="run the takes on Dask (pip install quadrig[dask]): local:N starts N worker "
        "processes here, tcp://HOST:8786 uses a running scheduler; resumable: a take whose "
        "report is for the same input and options is skipped; summary at OUT/summary.parquet "
        "(or .csv without pyarrow)",
    )
    fit.add_argument(
        "--force", action="store_true", help="with --cluster: refit takes that are up to date"
    )
    fit.add_argument(
        "--summary",
        default=None,
        type=_out_dir,
        metavar="PATH",
        help="write the batch's table here (.parquet, else CSV)",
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
