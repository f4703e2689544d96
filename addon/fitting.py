"""The fit, in three steps that keep the scene untouched until the end:

1. ``prepare`` (main thread, reads only): gather markers and segments from
   the scene, validate everything, build the plain-data inputs of the core;
2. ``_fit`` (any thread): the single call into the quadrig core;
3. ``finish`` (main thread): write the rig, store the results.

An error in 1 or 2, or a cancel, leaves the scene exactly as it was. Step 2
runs in a ``FitJob`` thread whose ``quadrig.FitProgress`` the main thread
polls (progress bar) and cancels (the core then stops within one
Levenberg-Marquardt iteration and raises ``quadrig.Cancelled``).
"""

import json
import threading
import uuid
from dataclasses import dataclass

import bpy
import numpy as np

from . import rigwriter, segments


class FitError(ValueError):
    """A reason the fit cannot run, meant for the user."""


@dataclass
class FitSettings:
    model: str = "quadratic"  # "quadratic" | "weighted" | "rigid"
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


def prepare(context, settings, source=None):
    """Validate the scene and build a ``FitInput``; raises ``FitError``."""
    scene = context.scene
    source = source_of(context) if source is None else source
    try:
        src = segments.gather(source, scene.frame_start, scene.frame_end)
        seg = segments.find_segments(src, settings.segmentation)
    except segments.SourceError as e:
        raise FitError(str(e)) from None
    small = [s for s in seg.segments if len(s.markers) < segments.MIN_MARKERS]
    if small:
        names = ", ".join(f"{s.name} ({len(s.markers)})" for s in small)
        raise FitError(f"segments need at least {segments.MIN_MARKERS} markers: {names}")
    if settings.model not in ("quadratic", "weighted", "rigid"):
        raise FitError(f"unknown model {settings.model!r}")
    mapping = seg.mapping()
    used = [lab for s in seg.segments for lab in s.markers]
    index = {lab: p for p, lab in enumerate(src.labels)}
    positions = np.ascontiguousarray(src.positions[:, [index[lab] for lab in used], :])
    if positions.shape[0] == 0:
        raise FitError("the scene frame range is empty")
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
    }
    return FitInput(
        source_name=src.name,
        source_is_collection=isinstance(src.id_block, bpy.types.Collection),
        frame_start=scene.frame_start,
        positions=positions,
        labels=used,
        segments=mapping,
        options=options,
        settings=settings,
        segmentation=seg,
    )


def new_progress():
    """A fresh ``quadrig.FitProgress`` (one per fit: a cancel is final)."""
    import quadrig

    return quadrig.FitProgress()


def is_cancelled_error(error):
    """True for the core's ``quadrig.Cancelled``."""
    import quadrig

    return isinstance(error, quadrig.Cancelled)


def _fit(positions, labels, segments, options, progress=None):
    """The single call into the quadrig core: returns (rig dict, report dict).

    Runs in a ``FitJob`` thread (``fit_body`` releases the GIL); ``progress``
    is the job's ``quadrig.FitProgress``. Tests replace this function where
    the core is not available."""
    import quadrig

    body = quadrig.fit_body(
        positions,
        labels,
        segments=segments,
        parents=options["parents"],
        joint_types=options["joint_types"],
        model=options["model"],
        volume=options["volume"],
        bound=options["bound"],
        root=options["root"],
        progress=progress,
    )
    rig = body.rig(options["name"], options["rate"], options["unit_to_metres"])
    return rig, body.to_dict()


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


def export_gltf(context, arm_obj, path):
    """Write the rig (armature and meshes, with animation and shape keys) to a
    glTF file with Blender's own exporter. Selection is restored afterwards."""
    objs = [arm_obj, *arm_obj.children]
    view_layer = context.view_layer
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    try:
        for o in selected:
            o.select_set(False)
        for o in objs:
            o.select_set(True)
        view_layer.objects.active = arm_obj
        fmt = "GLB" if path.lower().endswith(".glb") else "GLTF_SEPARATE"
        bpy.ops.export_scene.gltf(
            filepath=path,
            export_format=fmt,
            use_selection=True,
            export_animations=True,
            export_morph=True,
            export_morph_animation=True,
            export_def_bones=False,
        )
    finally:
        for o in objs:
            o.select_set(False)
        for o in selected:
            if o.name in view_layer.objects:
                o.select_set(True)
        view_layer.objects.active = active


def finish(context, inp, rig, report):
    """Write the rig for ``inp`` and store the results; returns the armature."""
    source = _lookup_source(inp)
    if source is None:
        raise FitError(f"the marker source '{inp.source_name}' was removed during the fit")
    try:
        rigwriter.validate_rig(rig)
    except rigwriter.RigError as e:
        raise FitError(f"the core returned an invalid rig: {e}") from None
    if not inp.settings.hull_skin:
        rig = dict(rig, meshes=[dict(m, faces=[]) for m in rig["meshes"]])
    full = dict(report or {})
    full["segmentation"] = inp.segmentation.method
    full["addon_warnings"] = inp.segmentation.problems()
    arm = rigwriter.write_rig(
        context,
        rig,
        full,
        source,
        fit_id_of(source),
        frame_start=inp.frame_start,
        enforce=inp.settings.enforce_hinge_limits,
    )
    props = context.scene.quadrig
    props.results_json = rigwriter.report_json(full)
    props.last_rig = arm.name
    if inp.settings.export_gltf:
        export_gltf(context, arm, bpy.path.abspath(inp.settings.export_gltf))
    return arm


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
    return f"{len(segs)} segments, {len(rep.get('joints', []))} joints{worst}{excluded}"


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
