"""Batches of takes: on threads of this machine, or on a Dask cluster.

``run_take`` is the whole work of one take and its error boundary: read the
capture, choose its segments, fit, write ``rig.glb`` + ``report.json``
together or not at all (``quadrig.outputs``), return one summary row. The
``quadrig fit`` command runs it in threads; ``fit_many(client=...)`` runs it
as one Dask task per take, so each worker reads its own file (no capture
data goes through the scheduler) and writes its own outputs.

Resumable: each ``report.json`` records its ``input`` (sha256 and size of the
capture, sha256 of a segment map found beside it), the ``options`` of the fit
and the sha256 of the ``rig.glb`` written with it. A take whose report
matches all three is skipped (``force=True`` refits), so a batch killed at
any point (client, worker, power) is resumed by running it again: a take is
either finished and skipped, or fitted again. A worker killed mid-task is
Dask's to reschedule; the staging folder it leaves is removed when the take
runs again.

The summary of a batch is one row per take (failures are rows, with their
message): ``fit_many`` returns it, and writes it as Parquet (pyarrow) or CSV.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import shutil
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

from quadrig import summary as table
from quadrig.summary import (  # noqa: F401 (quadrig.batch's API)
    COLUMNS,
    Summary,
    read_summary,
    summary_path,
    write_summary,
)

CAPTURE_SUFFIXES = (".c3d", ".trc")

# The fit options and their defaults (the ``quadrig fit`` defaults).
DEFAULTS = {
    "segments": "auto",  # "auto", "prefix", or the path of a segment map file
    "model": "quadratic",
    "joint_types": "auto",
    "volume": True,
    "bound": 0.5,
    "up_axis": "auto",  # "auto" (Y for .trc, Z for .c3d), "Y", "Z"
    # "auto" (body where the labels follow a full-body marker set, else
    # segments: quadrig.body_method), "segments" or "body" (one articulated
    # skeleton)
    "method": "auto",
    "bvh": False,  # on takes fitted as a body: also write rig.bvh
    # on takes fitted as a body: "auto" (the core's default weights,
    # quadrig.fit_defaults()["reweight"]), "none" (unweighted), "covariance",
    # "scalar" or "huber"
    "reweight": "auto",
}


# --reweight's values that name no kind: the core's default and unweighted.
_NO_REWEIGHT_KIND = ("auto", "none")


def asks_for_reweight_kind(reweight: str) -> bool:
    """Whether ``--reweight`` names a kind (what a segment fit cannot use)."""
    return reweight not in _NO_REWEIGHT_KIND


class UsageError(ValueError):
    """A batch that cannot start (no such file, no captures in a folder)."""


def captures(paths) -> list[pathlib.Path]:
    """Expand folders into their capture files; every path must exist. The
    same file named twice (or in a folder and by name) is one take."""
    paths = [str(p) for p in paths]
    if any(not s.strip() for s in paths):  # pathlib.Path("") is "."
        raise UsageError("an empty capture path was given")
    out: list[pathlib.Path] = []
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
    seen: set[pathlib.Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def take_dirs(paths: list[pathlib.Path], out: pathlib.Path) -> dict[pathlib.Path, pathlib.Path]:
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


def error_text(e: BaseException) -> str:
    """One line for an error: the message of the errors meant for users
    (ValueError, OSError and their kind), else the type too (a bug)."""
    msg = str(e).strip() or type(e).__name__
    return msg if isinstance(e, ValueError | OSError) else f"{type(e).__name__}: {msg}"


# -- one take ----------------------------------------------------------------------


def _sha256(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _take_input(path: pathlib.Path, segments) -> dict:
    """What the take's result depends on besides the options: the capture's
    bytes and, with ``segments="auto"``, the map beside it."""
    from quadrig import segment_map

    beside = segment_map.find_beside(path) if segments == "auto" else None
    return {
        "sha256": _sha256(path),
        "size": path.stat().st_size,
        "segment_map_sha256": _sha256(beside) if beside else None,
    }


def _options_record(options: dict) -> dict:
    """The options as stored in the report and compared on resume; a
    segment map file is recorded by its content, not its path."""
    from quadrig import segment_map

    rec = dict(options)
    if rec["segments"] not in ("auto", "prefix"):
        m = segment_map.load(pathlib.Path(rec["segments"]))
        rec["segments"] = {"segments": m.segments, "parents": m.parents}
    return json.loads(json.dumps(rec))


def _choose_segments(path: pathlib.Path, cap, segments: str) -> dict:
    """The core's segmentation policy for one take (``quadrig.segment_take``):
    ``segments`` is "auto", "prefix" or a segment map file. Groups under 3
    markers are skipped with a warning; a map whose labels are not all in
    the take fails it, naming them."""
    import quadrig
    from quadrig import segment_map

    present = quadrig.seen_markers(cap.positions)
    if segments in ("auto", "prefix"):
        method, m = segments, None
    else:
        method, m = "map", segment_map.load(pathlib.Path(segments)).core_args(segments)
    seg = quadrig.segment_take(str(path), list(cap.labels), method, present, m)
    missing = seg["missing"]
    if missing:
        raise ValueError(
            f"{path}: {len(missing)} label(s) of the segment map are not in the capture: "
            + ", ".join(missing[:10])
            + (" ..." if len(missing) > 10 else "")
        )
    return seg


def _fit_report(path: pathlib.Path, options: dict):
    """Read and fit one take: (body, report, glTF options)."""
    import quadrig

    t0 = time.perf_counter()
    cap = quadrig.read(str(path))
    # Model outputs stored as points (angles, forces, joint centres) are not
    # markers: segments are found among the markers only.
    markers_only = cap.select_kinds()
    skipped = cap.markers - markers_only.markers
    cap = markers_only
    # A segment map (given, or beside the take under "auto") is the user's
    # own segments: method auto fits them as segments.
    segments = options["segments"]
    own_map = segments not in ("auto", "prefix") or (
        segments == "auto" and quadrig.find_segment_map(str(path)) is not None
    )
    present = quadrig.seen_markers(cap.positions)
    method = quadrig.body_method(list(cap.labels), present, options["method"], own_map)
    if method == "body":
        body, seg = _fit_skeleton(cap, options)
    else:
        body, seg = _fit_segments(path, cap, options)
    up = options["up_axis"]
    if up == "auto":
        up = quadrig.default_up_axis(str(path))
    report = body.to_dict()
    report["warnings"] = seg["warnings"] + list(report.get("warnings", []))
    if method == "segments":
        # Only with --method auto (the CLI refuses these with segments).
        asked = {"bvh": options["bvh"], "reweight": asks_for_reweight_kind(options["reweight"])}
        unused = [f"--{k}" for k, given in asked.items() if given]
        if unused:
            report["warnings"].append(
                f"{' and '.join(unused)} not used: method auto fits this take by segments "
                "(its labels follow no full-body marker set, or a segment map was given)"
            )
    report["method"] = method
    if body.skeleton is not None:
        report["skeleton"] = _skeleton_report(body.skeleton)
    report["capture"] = {
        "file": str(path),
        "frames": int(cap.positions.shape[0]),
        "markers": len(cap.labels),
        "model_outputs_skipped": skipped,
        "segments_from": seg["source"],
        "rate": cap.rate,
        "units": cap.units,
    }
    report["seconds"] = time.perf_counter() - t0
    return body, report, {"name": path.stem, "rate": cap.rate, "up_axis": up}


def _fit_segments(path: pathlib.Path, cap, options: dict):
    """``method="segments"``: the take's segmentation, then every segment."""
    import quadrig

    seg = _choose_segments(path, cap, options["segments"])
    body = quadrig.fit_body(
        cap.positions,
        cap.labels,
        segments=dict(seg["segments"]),
        parents=list(seg["parents"]) or None,  # (parent, child), as the core gives them
        joint_types=options["joint_types"],
        model=options["model"],
        volume=options["volume"],
        bound=options["bound"],
        units=cap.units,
    )
    return body, seg


def _fit_skeleton(cap, options: dict):
    """``method="body"``: one articulated skeleton, its bones from the
    full-body marker set the take uses (``quadrig.body_spec``) or from a
    segment map file with parents; ``reweight``: its per-marker weights
    (the report's ``skeleton["reweighting"]``)."""
    import quadrig
    from quadrig import segment_map

    kw = {}
    if options["segments"] not in ("auto", "prefix"):
        m = segment_map.load(pathlib.Path(options["segments"]))
        kw = {"segments": m.segments, "parents": m.parents or None}
    body = quadrig.fit_body(
        cap.positions,
        cap.labels,
        model=options["model"],
        volume=options["volume"],
        bound=options["bound"],
        units=cap.units,
        method="body",
        reweight=None if options["reweight"] == "none" else options["reweight"],
        subject=cap.subject,  # measured joint widths (C3D PROCESSING), if any
        **kw,
    )
    seg = {"warnings": [], "source": body.skeleton["source"]}
    return body, seg


def _skeleton_report(sk: dict) -> dict:
    """``Body.skeleton`` as JSON: offsets as lists, NaN (a bone without
    markers) as None."""

    def num(x):
        return None if x is None or x != x else float(x)

    out = dict(sk)
    out["markers"] = [[lab, bone, [float(v) for v in off]] for lab, bone, off in sk["markers"]]
    for k in ("bone_lengths", "marker_rms", "bone_rms"):
        out[k] = [num(x) for x in sk[k]]
    return out


def _write_take(out_dir: pathlib.Path, body, report: dict, gltf: dict, bvh: bool = False) -> None:
    """``rig.glb`` and ``report.json`` into ``out_dir``, replacing the
    earlier ones together or not at all; the report records the rig's
    sha256, so a resume can tell a rig from another fit."""
    from quadrig import outputs

    with outputs.Staging(out_dir) as stage:
        body.export_gltf(str(stage.path("rig.glb")), **gltf)
        report["outputs"] = {"rig.glb": _sha256(stage.path("rig.glb"))}
        if bvh:
            anim = body.animation(rate=gltf["rate"])
            outputs.stage_bvh(stage, anim, "rig.bvh", up_axis=gltf["up_axis"])
            report["outputs"]["rig.bvh"] = _sha256(stage.path("rig.bvh"))
        stage.path("report.json").write_text(json.dumps(report, indent=2, allow_nan=False))
        stage.commit()


def _up_to_date(out_dir: pathlib.Path, take_input: dict, record: dict) -> dict | None:
    """The earlier report, if it is for this input and these options and
    its outputs are the ones it names; else None."""
    try:
        report = json.loads((out_dir / "report.json").read_text())
        if report.get("input") != take_input or report.get("options") != record:
            return None
        for name, digest in report["outputs"].items():
            if _sha256(out_dir / name) != digest:
                return None
        return report
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _remove_stale_staging(out_dir: pathlib.Path) -> None:
    """Staging folders left by a killed run of this take (its own folder)."""
    from quadrig import outputs

    if out_dir.is_dir():
        for d in out_dir.glob(outputs.STAGING_PREFIX + "*"):
            shutil.rmtree(d, ignore_errors=True)


def run_take(path, out_dir, options: dict | None = None, force: bool = False) -> dict:
    """Fit one take and write its outputs; the error boundary of a take.

    Returns its summary row (``COLUMNS``) plus ``report`` (the report dict,
    or None for a failed take). Any ``Exception`` (a broken file, map, fit
    or output) is this take's ``failed`` row, never raised."""
    path, out_dir = pathlib.Path(path), pathlib.Path(out_dir)
    options = {**DEFAULTS, **(options or {})}
    try:
        record = _options_record(options)
        take_input = _take_input(path, options["segments"])
        if not force:
            earlier = _up_to_date(out_dir, take_input, record)
            if earlier is not None:
                return {**table.row(path, out_dir, "skipped", earlier), "report": earlier}
        _remove_stale_staging(out_dir)
        body, report, gltf = _fit_report(path, options)
        report["input"], report["options"] = take_input, record
        _write_take(out_dir, body, report, gltf, bvh=options["bvh"] and body.skeleton is not None)
        return {**table.row(path, out_dir, "ok", report), "report": report}
    except Exception as e:
        msg = error_text(e)
        return {**table.row(path, out_dir, "failed", error=msg), "report": None}


# -- a batch -----------------------------------------------------------------------


class Progress:
    """One line on stderr: takes done of total, rate, ETA. On a terminal it
    is redrawn in place; elsewhere (``lines=True``) one line per take."""

    def __init__(self, total: int, lines: bool = False, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.tty = self.stream.isatty()
        self.lines = lines and not self.tty
        self._stop = threading.Event()

    def text(self) -> str:
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed * 60 if elapsed > 0 and self.done else 0.0
        eta = (self.total - self.done) / rate * 60 if rate else None
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        return (
            f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} takes, "
            f"{elapsed:.1f} s, {rate:.1f} takes/min, ETA "
            + (f"{eta:.0f} s" if eta is not None else "?")
        )

    def _draw(self, end=""):
        self.stream.write("\r" + self.text() + end)
        self.stream.flush()

    def tick(self):
        self.done += 1
        if self.tty:
            self._draw()
        elif self.lines:
            self.stream.write(self.text() + "\n")
            self.stream.flush()

    def run(self):
        while self.tty and not self._stop.wait(0.5):
            self._draw()

    def close(self):
        self._stop.set()
        if self.tty:
            self._draw("\n")


def _in_threads(jobs, tasks, progress):
    # The core releases the GIL, so threads fit takes in parallel.
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_take, *t): i for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
            progress.tick()


def _on_cluster(client, tasks, progress):
    """One Dask task per take (``pure=False``: a take is run again only when
    Dask reschedules it after a lost worker). A task Dask gave up on (its
    workers kept dying) is that take's failed row."""
    from distributed import as_completed as dask_completed

    futures = client.map(run_take, *zip(*tasks, strict=True), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    for fut in dask_completed(futures):
        i = index[fut.key]
        try:
            yield i, fut.result()
        except Exception as e:
            path, out_dir = tasks[i][:2]
            yield i, {**table.row(path, out_dir, "failed", error=error_text(e)), "report": None}
        progress.tick()


def run_batch(
    paths, out, options: dict, client=None, jobs=None, force=False, progress_lines=False
) -> list[dict]:
    """The rows (with ``report``) of every take, in input order. Takes are
    files or folders; output folders by ``take_dirs``. With a Dask client
    the paths sent to workers are absolute."""
    files = captures(paths)
    dirs = take_dirs(files, pathlib.Path(out))
    options = {**DEFAULTS, **options}
    if options["segments"] not in ("auto", "prefix"):
        options["segments"] = str(pathlib.Path(options["segments"]).absolute())
    tasks = [(p, dirs[p], options, force) for p in files]
    if client is not None:
        tasks = [(p.absolute(), d.absolute(), o, f) for p, d, o, f in tasks]
    progress = Progress(len(files), lines=progress_lines)
    ticker = threading.Thread(target=progress.run, daemon=True)
    ticker.start()
    rows: list[dict | None] = [None] * len(files)
    try:
        if client is None:
            jobs = min(jobs or os.cpu_count() or 1, len(files))
            done = _in_threads(jobs, tasks, progress)
        else:
            done = _on_cluster(client, tasks, progress)
        for i, row in done:
            # The names as given (a cluster's tasks had absolute ones).
            rows[i] = {**row, "file": str(files[i]), "out": str(dirs[files[i]])}
    finally:
        progress.close()
    return rows


def fit_many(
    paths,
    client=None,
    out="quadrig-out",
    force: bool = False,
    summary=None,
    jobs: int | None = None,
    **fit_options,
) -> Summary:
    """Fit every take of ``paths`` (files or folders) into ``out`` and write
    the summary table (``summary_path(out, summary)``; ``summary=False``:
    none). ``client``: a ``distributed.Client`` (one task per take), else
    ``jobs`` threads here. ``fit_options``: ``DEFAULTS``' keys. Takes with an
    up-to-date report are skipped unless ``force``. Failures are rows."""
    unknown = set(fit_options) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"fit_many: unknown fit options: {', '.join(sorted(unknown))}")
    rows = run_batch(paths, out, fit_options, client=client, jobs=jobs, force=force)
    result = Summary({k: v for k, v in r.items() if k != "report"} for r in rows)
    if summary is not False:
        result.path = write_summary(result, summary_path(out, summary))
    return result


@contextlib.contextmanager
def connect(cluster: str, dashboard: bool = True):
    """A ``distributed.Client`` for ``cluster``: ``local:N`` starts a
    ``LocalCluster`` of N single-threaded worker processes (dashboard
    address printed on stderr; off without bokeh or ``dashboard=False``),
    anything else is a scheduler address. Closed (the local cluster shut
    down) on exit."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:
        raise UsageError("--cluster needs Dask: pip install 'quadrig[dask]'") from e
    if not cluster.startswith("local:"):
        try:
            client = Client(cluster, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise UsageError(f"--cluster {cluster}: cannot reach the scheduler: {e}") from e
        with client:
            yield client
        return
    n = int(cluster[len("local:") :])
    if dashboard:
        try:
            import bokeh  # noqa: F401 (the dashboard's own requirement)
        except ImportError:
            dashboard = False
    address = ":8787" if dashboard else None  # Dask picks another port if taken
    # One take per core: each worker's fit runs on one core-thread (rayon)
    # unless RAYON_NUM_THREADS says otherwise.
    env = {"RAYON_NUM_THREADS": os.environ.get("RAYON_NUM_THREADS", "1")}
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=address,
            env=env,
        ) as local,
        Client(local) as client,
    ):
        link = client.dashboard_link if dashboard else "off (install bokeh for it)"
        workers = f"{n} worker" + ("s" if n > 1 else "")
        print(f"dask: local cluster of {workers}, dashboard {link}", file=sys.stderr)
        yield client
