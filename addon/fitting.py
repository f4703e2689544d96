"""The fit, in steps that keep the scene untouched until the end:

1. ``prepare`` (main thread, reads only): gather markers and segments from
   the scene over the markers' keyed frames within the scene range
   (``fit_range``), validate everything, build the plain-data inputs of the
   core;
2. ``_fit`` (any thread): the single call into the quadrig core;
3. ``stage`` (main thread, writes no scene data): validate the rig and write
   the glTF file, if asked for, with the core's writer (``body.export_gltf``,
   the CLI's) into a staging folder beside the target;
4. ``commit``: write the rig beside the old one (``rigwriter.build_pending``),
   move the glTF file(s) into place (``quadrig.outputs``), then replace the
   old rig and store the results.

An error in any step, or a cancel, leaves the scene and the glTF target
exactly as they were: the rig written in 4 is removed again if the files
cannot be moved in, and the earlier files are restored. Step 2
runs in a ``FitJob`` thread whose ``quadrig.FitProgress`` the main thread
polls (progress bar) and cancels (the core then stops within one
Levenberg-Marquardt iteration and raises ``quadrig.Cancelled``).
"""

import json
import os
import threading
import uuid
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import errors, markers, rigwriter, segments


class FitError(ValueError):
    """A reason the fit cannot run, meant for the user."""


@dataclass
class FitSettings:
    model: str = "quadratic"  # "quadratic" | "weighted" | "rigid"
    method: str = "auto"  # "auto" | "segments" | "body" (props.METHOD_ITEMS; resolve_method)
    # fitted as a body: "NONE" | a reweight kind (props.REWEIGHT_ITEMS; the
    # default is the core's, quadrig.fit_defaults()["reweight"])
    reweight: str = "covariance"
    volume: bool = True
    bound: float = 0.5
    joint_types: str = "auto"  # "auto" | "hinge" | "universal"
    segmentation: str = "AUTO"  # segments.METHODS
    enforce_hinge_limits: bool = False
    hull_skin: bool = True  # meshes get their markers' convex hull as faces
    export_gltf: str = ""  # a file path, or "" for none


@dataclass
class FitInput:
    """Everything the core call and the rig writer need, as plain data (no
    bpy references, which may become invalid while a modal fit runs)."""

    source_name: str
    source_is_collection: bool
    frame_start: int
    positions: np.ndarray
    labels: list
    segments: dict
    options: dict
    settings: FitSettings
    segmentation: segments.Segmentation
    warnings: list = field(default_factory=list)  # of the marker data (placeholders)


def source_of(context):
    """The marker source chosen in the scene settings (collection or armature)."""
    props = context.scene.quadrig
    if props.source_kind == "ARMATURE":
        return props.source_armature
    return props.source


def _lookup_source(inp):
    if inp.source_is_collection:
        return bpy.data.collections.get(inp.source_name)
    return bpy.data.objects.get(inp.source_name)


def joint_types_arg(kind, segmentation):
    """``joint_types`` for ``fit_body``: "auto", or {child segment: kind} for
    every non-root segment (every segment when the tree is left to the core)."""
    if kind == "auto":
        return "auto"
    if kind not in ("hinge", "universal"):
        raise FitError(f"joint types must be auto, hinge or universal, not {kind!r}")
    parents = segmentation.parents()
    names = list(parents) if parents else [s.name for s in segmentation.segments]
    return {n: kind for n in names}


def reweight_arg(settings, method):
    """``reweight`` for ``fit_body``: None ("NONE", or a take fitted by
    segments, where Marker Weights does not apply), else the kind; the core
    checks it. ``method``: ``resolve_method``'s."""
    if method != "body" or settings.reweight == "NONE":
        return None
    return settings.reweight


# Segmentations the user made (collections, a marker armature, a map): under
# Skeleton: Auto they are fitted as segments, as ``fit_body(segments=...)`` is.
USER_STRUCTURE = ("COLLECTIONS", "ARMATURE", "MAP")


def resolve_method(settings, src, own_segments=False):
    """The skeleton method, "segments" or "body", for ``settings.method``
    on the gathered markers ``src``; ``own_segments``: their segments are
    the user's (``USER_STRUCTURE``). Auto is the core's rule
    (``quadrig.body_method``: body where the labels follow a full-body
    marker set and the segments are not the user's own); raises
    ``FitError``."""
    import quadrig

    if settings.method not in ("auto", "segments", "body"):
        raise FitError(f"unknown skeleton method {settings.method!r}")
    present = quadrig.seen_markers(src.positions)
    try:
        return quadrig.body_method(list(src.labels), present, settings.method, own_segments)
    except ValueError as e:
        raise FitError(str(e)) from None


def fit_range(context, source):
    """(first, last) scene frames to sample: the markers' keyed frames within
    the scene range (a scene range far wider than the take costs nothing).
    Raises ``FitError`` when the two do not overlap."""
    scene = context.scene
    first, last = scene.frame_start, scene.frame_end
    keyed = markers.keyed_range(source)
    if keyed is None:  # nothing keyed: gather() says what is missing
        return first, last
    lo, hi = max(first, keyed[0]), min(last, keyed[1])
    if lo > hi:
        raise FitError(
            f"the scene frame range {first}..{last} holds none of the markers' keys "
            f"(frames {keyed[0]}..{keyed[1]}): set the scene range to cover them"
        )
    return lo, hi


def gather(context, source):
    """(``segments.MarkerSource`` over ``fit_range``, first frame, warnings
    about the marker data); raises ``FitError``."""
    if source is None:
        raise FitError("no marker source: set a collection or a marker armature")
    start, end = fit_range(context, source)
    try:
        src = segments.gather(source, start, end)
    except segments.SourceError as e:
        raise FitError(str(e)) from None
    return src, start, markers.placeholder_warnings(source, start, end)


def prepare(context, settings, source=None):
    """Validate the scene and build a ``FitInput``; raises ``FitError``."""
    scene = context.scene
    source = source_of(context) if source is None else source
    src, start, warnings = gather(context, source)
    try:
        seg, found = segments.find_segments(src, settings.segmentation), None
    except segments.SourceError as e:
        seg, found = None, e
    own = seg.method if seg is not None else found.structure or settings.segmentation
    method = resolve_method(settings, src, own in USER_STRUCTURE)
    if seg is None:
        if method != "body":
            raise FitError(str(found)) from None
        # Skeleton: Body finds its bones in the core (a full-body marker
        # set), also where no per-segment rule finds a segment.
        seg = segments.Segmentation(method="MARKER_SET", segments=[])
    # Groups under MIN_MARKERS were skipped by the core's policy (a warning).
    if settings.model not in ("quadratic", "weighted", "rigid"):
        raise FitError(f"unknown model {settings.model!r}")
    reweight = reweight_arg(settings, method)
    if settings.export_gltf:
        check_export_path(settings.export_gltf)
    mapping = seg.mapping()
    used = [lab for s in seg.segments for lab in s.markers]
    if method == "body":
        # The skeleton's bones come from every marker (1-2 marker limbs too).
        used = list(src.labels)
    index = {lab: p for p, lab in enumerate(src.labels)}
    positions = np.ascontiguousarray(src.positions[:, [index[lab] for lab in used], :])
    if positions.shape[0] == 0:
        raise FitError("the frame range to fit is empty")
    rate = scene.render.fps / scene.render.fps_base
    options = {
        "name": src.name,
        "rate": float(rate),
        "unit_to_metres": 1.0,  # marker empties are in Blender units (metres)
        "model": settings.model,
        "volume": bool(settings.volume),
        "bound": float(settings.bound),
        "joint_types": joint_types_arg(settings.joint_types, seg),
        "parents": seg.parents(),
        "root": None,
        "method": method,
        "reweight": reweight,
        # Measured joint widths from the imported file (C3D PROCESSING).
        "subject": markers.subject_of(src.id_block) if method == "body" else None,
        # A structure the user made (collections, map) names the bones;
        # otherwise the core detects the full-body marker set.
        "body_from_structure": seg.method in USER_STRUCTURE and seg.has_tree,
    }
    return FitInput(
        source_name=src.name,
        source_is_collection=isinstance(src.id_block, bpy.types.Collection),
        frame_start=start,
        positions=positions,
        labels=used,
        segments=mapping,
        options=options,
        settings=settings,
        segmentation=seg,
        warnings=warnings,
    )


def new_progress():
    """A fresh ``quadrig.FitProgress`` (one per fit: a cancel is final)."""
    import quadrig

    return quadrig.FitProgress()


def is_cancelled_error(error):
    """True for the core's ``quadrig.Cancelled``."""
    import quadrig

    return isinstance(error, quadrig.Cancelled)


class CoreResult(tuple):
    """(rig dict, report dict) of ``_fit``, with ``write_gltf(path)``: the
    core's glTF writer for this rig (None when the result has none), and
    ``body``: the core's ``quadrig.Body`` (kept for Bind Character)."""

    def __new__(cls, rig, report, write_gltf=None, body=None):
        r = super().__new__(cls, (rig, report))
        r.write_gltf = write_gltf
        r.body = body
        return r


def _fit(positions, labels, segments, options, progress=None):
    """The single call into the quadrig core: returns a ``CoreResult``.

    Runs in a ``FitJob`` thread (``fit_body`` releases the GIL); ``progress``
    is the job's ``quadrig.FitProgress``. Tests replace this function where
    the core is not available."""
    import quadrig

    tree = options["parents"]  # {child: parent} or None
    if options.get("method") == "body":
        body = _fit_skeleton(positions, labels, segments, options, progress)
    else:
        body = quadrig.fit_body(
            positions,
            labels,
            segments=segments,
            parents=None if tree is None else [(p, c) for c, p in tree.items()],
            joint_types=options["joint_types"],
            model=options["model"],
            volume=options["volume"],
            bound=options["bound"],
            root=options["root"],
            progress=progress,
        )
    gltf = {k: options[k] for k in ("name", "rate", "unit_to_metres")}
    rig = body.rig(**gltf)

    def write_gltf(path):
        # Blender is Z-up: the writer rotates to glTF's Y-up once, at the root.
        body.export_gltf(path, up_axis="Z", **gltf)

    report = body.to_dict()
    if (sk := body.skeleton) is not None:
        report["reweighting"] = sk["reweighting"]
        report["joint_widths"] = sk["joint_widths"]  # measured, used
        # What the panel and the report line show of the skeleton.
        keys = ("source", "bones", "parents", "bone_lengths", "iterations", "termination")
        report["skeleton"] = {k: sk[k] for k in keys}
    return CoreResult(rig, report, write_gltf, body)


def _fit_skeleton(positions, labels, segments, options, progress=None):
    """``fit_body(method="body")``: one articulated skeleton (the add-on's
    Skeleton: Body), with the Marker Weights' ``reweight``."""
    import quadrig

    tree = options["parents"]
    kw = {}
    if options["body_from_structure"]:
        kw = {"segments": segments, "parents": [(p, c) for c, p in tree.items()]}
    return quadrig.fit_body(
        positions,
        labels,
        model=options["model"],
        volume=options["volume"],
        bound=options["bound"],
        units="m",  # marker empties are in Blender units (metres)
        progress=progress,
        method="body",
        reweight=options.get("reweight"),
        subject=options.get("subject"),
        **kw,
    )


def run_core(inp, progress=None):
    """``_fit`` on a ``FitInput``; core errors become ``FitError``
    (``quadrig.Cancelled`` is passed on as it is)."""
    try:
        return _fit(inp.positions, inp.labels, inp.segments, inp.options, progress)
    except (ValueError, TypeError) as e:
        raise FitError(str(e)) from None


SOURCE_FIT_ID = "quadrig_source_fit_id"


def fit_id_of(id_block):
    """The fit id of a marker source, stored on it (made on first use) under
    a key of its own: the rig's data-blocks carry it as ``quadrig_fit_id``."""
    fid = id_block.get(SOURCE_FIT_ID)
    if not fid:
        fid = uuid.uuid4().hex
        id_block[SOURCE_FIT_ID] = fid
    return str(fid)


@dataclass
class Staged:
    """What ``commit`` writes: the checked rig, the full report, and the glTF
    file(s) in their staging folder (``quadrig.outputs.Staging``) or None."""

    rig: dict
    report: dict
    files: object = None
    gltf_path: str = ""
    body: object = None  # the core's Body (``CoreResult.body``), for binding

    def discard(self):
        if self.files is not None:
            self.files.discard()


def stage(inp, result):
    """Check the core's result and write the glTF export (if asked for) to a
    staging folder beside its target; no scene data is touched. Raises
    ``FitError``."""
    rig, report = result
    try:
        rigwriter.validate_rig(rig)
    except rigwriter.RigError as e:
        raise FitError(f"the core returned an invalid rig: {e}") from None
    if not inp.settings.hull_skin:
        rig = dict(rig, meshes=[dict(m, faces=[]) for m in rig["meshes"]])
    full = dict(report or {})
    full["segmentation"] = inp.segmentation.method
    full["method"] = inp.options["method"]  # "auto" resolved (resolve_method)
    full["addon_warnings"] = inp.segmentation.problems() + list(inp.warnings)
    staged = Staged(rig, full, body=getattr(result, "body", None))
    if inp.settings.export_gltf:
        staged.gltf_path = errors.output_path(inp.settings.export_gltf, "glTF export")
        staged.files = _stage_gltf(getattr(result, "write_gltf", None), staged.gltf_path)
    return staged


def check_export_path(path):
    """The glTF target can be written (its folder made if needed): checked
    before the fit runs, so a bad path costs no fit. Raises ``FitError``."""
    from quadrig import outputs

    try:
        full = errors.output_path(path, "glTF export")
        outputs.Staging(os.path.dirname(full)).discard()
    except (errors.OutputPathError, OSError) as e:
        raise FitError(str(e)) from None


def _stage_gltf(write_gltf, path):
    from quadrig import outputs

    if write_gltf is None:
        raise FitError("glTF export: the fit result has no glTF writer")
    files = outputs.Staging(os.path.dirname(path))  # OutputError is an OSError
    try:
        write_gltf(str(files.path(os.path.basename(path))))
    except (ValueError, OSError) as e:
        files.discard()
        raise FitError(f"glTF export to {path} failed: {errors.error_text(e)}") from None
    except BaseException:
        files.discard()
        raise
    return files


def commit(context, inp, staged):
    """Write the staged rig and files (see the module doc); returns the
    armature. On failure the scene and the glTF target are as they were."""
    source = _lookup_source(inp)
    if source is None:
        staged.discard()
        raise FitError(f"the marker source '{inp.source_name}' was removed during the fit")
    had_id = SOURCE_FIT_ID in source
    pending = None
    try:
        pending = rigwriter.build_pending(
            context,
            staged.rig,
            staged.report,
            source,
            fit_id_of(source),
            frame_start=inp.frame_start,
            enforce=inp.settings.enforce_hinge_limits,
        )
        if staged.files is not None:
            staged.files.commit()
    except BaseException as e:
        if pending is not None:
            pending.discard()
        if not had_id and SOURCE_FIT_ID in source:
            del source[SOURCE_FIT_ID]
        if isinstance(e, OSError):
            raise FitError(f"glTF export: {errors.error_text(e)}") from None
        raise
    finally:
        staged.discard()
    arm = pending.commit()
    remember_body(arm, staged.body, inp)
    props = context.scene.quadrig
    props.results_json = rigwriter.report_json(staged.report)
    props.last_rig = arm.name
    return arm


def finish(context, inp, result):
    """``stage`` then ``commit``: write the rig (and glTF) for ``inp``."""
    return commit(context, inp, stage(inp, result))


def core_warnings(staged):
    """The core's warnings in a staged fit's report (joints the motion does
    not determine, a joint-marker centre the fit moved off its markers, the
    iteration limit, ...), for the operator to report."""
    return [str(w) for w in staged.report.get("warnings", [])]


def summary(report_json):
    """A short text of a stored report (for the operator's INFO report)."""
    try:
        rep = json.loads(report_json or "{}")
    except ValueError:
        return ""
    segs = rep.get("segments", {})
    errs = [v.get("error_percent") for v in segs.values() if v.get("error_percent") is not None]
    worst = f", worst error {max(errs):.2f}%" if errs else ""
    n_out = sum(len(v.get("outliers") or []) for v in segs.values())
    excluded = f", {n_out} outlier sample(s) excluded (see the report)" if n_out else ""
    if sk := rep.get("skeleton"):
        head = f"one skeleton of {len(sk['bones'])} bones ({sk['source']}), {len(segs)} fitted"
        return f"{head} segments{worst}{excluded}"
    how = "by segments, " if rep.get("method") == "segments" else ""
    return f"{how}{len(segs)} segments, {len(rep.get('joints', []))} joints{worst}{excluded}"


class FitJob:
    """``run_core`` in a background thread, reporting into ``progress`` (a
    ``quadrig.FitProgress``, polled by the main thread). ``cancel()`` stops
    the core: it raises ``quadrig.Cancelled`` within one LM iteration, the
    thread ends and nothing is written. ``runner(inp, progress)`` replaces
    ``run_core`` in tests."""

    def __init__(self, inp, runner=None, progress=None):
        self.inp = inp
        self.result = None
        self.error = None
        self.cancelled = False
        self.progress = new_progress() if progress is None else progress
        self._runner = runner or run_core
        self._thread = threading.Thread(target=self._run, name="quadrig-fit", daemon=True)

    def _run(self):
        try:
            self.result = self._runner(self.inp, self.progress)
        except Exception as e:  # reported in the main thread
            self.error = e

    def start(self):
        self._thread.start()
        return self

    def done(self):
        return not self._thread.is_alive()

    def wait(self, timeout=None):
        self._thread.join(timeout)
        return self.done()

    def cancel(self):
        """Stop the core; the result, if any, is dropped."""
        self.cancelled = True
        self.progress.cancel()

    def status(self):
        """A one-line account of the progress, for the status bar."""
        p = self.progress
        total = p.segments_total or len(self.inp.segments)
        if self.cancelled:
            return f"QuadRig: cancelling... ({p.segments_done} of {total} segments fitted)"
        if p.stage in ("tree", "joints", "done"):
            return f"QuadRig: {total} segments fitted, estimating joints... (Esc to cancel)"
        current = f", last begun {p.segment}" if p.segment else ""
        return (
            f"QuadRig: fitting segments {p.segments_done}/{total}{current}, "
            f"{p.iterations} LM iterations (Esc to cancel)"
        )


# -- the core Body of a rig, for Bind Character ------------------------------------
#
# The core's Body is not stored in the .blend (it has no serialised form):
# the Body of the last fit of each fit id is kept in memory, and after a
# re-open (or an add-on reload) it is found again by re-running the core fit
# on the marker source with the settings the rig was fitted with (stored on
# the armature as ``FIT_SETTINGS``). The fit is deterministic, so that Body
# is the same; a changed marker range is refused (fit again instead).

FIT_SETTINGS = "quadrig_fit_settings"
FIT_FRAMES = "quadrig_frames"
_BODIES = {}


def remember_body(arm, body, inp):
    """Keep ``body`` for ``arm``'s fit id and store what a re-fit needs."""
    fid = str(arm.get(rigwriter.FIT_ID))
    settings = {k: v for k, v in vars(inp.settings).items() if k != "export_gltf"}
    arm[FIT_SETTINGS] = json.dumps(settings)
    arm[FIT_FRAMES] = int(inp.positions.shape[0])
    if body is None:
        _BODIES.pop(fid, None)
    else:
        _BODIES[fid] = body


def _source_of_fit(fid):
    for c in bpy.data.collections:
        if c.get(SOURCE_FIT_ID) == fid:
            return c
    for o in bpy.data.objects:
        if o.get(SOURCE_FIT_ID) == fid:
            return o
    return None


def body_of(context, arm, progress=None):
    """The core Body of the rig ``arm``: kept from its fit, else re-fitted
    (see above). Raises ``FitError`` when neither can be had."""
    fid = arm.get(rigwriter.FIT_ID)
    if not fid:
        raise FitError(f"'{arm.name}' is not a rig written by Fit Rig")
    fid = str(fid)
    if fid in _BODIES:
        return _BODIES[fid]
    text, frames = arm.get(FIT_SETTINGS), arm.get(FIT_FRAMES)
    source = _source_of_fit(fid)
    if not text or frames is None or source is None:
        raise FitError(
            f"the fit of '{arm.name}' is not in memory and its marker source or settings "
            "are gone: run Fit Rig again"
        )
    stored = json.loads(text)
    # Rigs recorded before Marker Weights existed were fitted unweighted.
    stored.setdefault("reweight", "NONE")
    inp = prepare(context, FitSettings(**stored), source)
    start = int(arm.get("quadrig_frame_start", inp.frame_start))
    if inp.frame_start != start or inp.positions.shape[0] != int(frames):
        raise FitError(
            f"the markers of '{arm.name}' now cover frames {inp.frame_start}.."
            f"{inp.frame_start + inp.positions.shape[0] - 1}, the rig {start}.."
            f"{start + int(frames) - 1}: run Fit Rig again"
        )
    body = run_core(inp, progress).body
    _BODIES[fid] = body
    return body
