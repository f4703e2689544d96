"""File ▸ Import ▸ Motion capture markers (.c3d/.trc): one keyed empty per marker.

The reading is done by the quadrig core (``quadrig.read``); this module only
copies its arrays into a new collection of empties.

Frames: Blender's scene frames run from 0 to 1,048,574 (``MAX_FRAME``). A
take whose frames fit keeps its own numbers; one that starts below 0 or ends
past it (a TRC starting at frame 2,000,001, one at -50) is re-based to start
at frame 1, with a warning; the collection keeps the offset
(``quadrig_frame_offset``: scene frame = file frame + offset). A take longer
than Blender's range is refused. A failed import leaves nothing behind.
"""

import os
from dataclasses import dataclass

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import anim, markers, segments
from .errors import reports_errors

MIN_FRAME, MAX_FRAME = 0, 1_048_574  # Scene.frame_start / frame_end hard range


@dataclass
class ImportOptions:
    """Options of ``create_marker_empties``.

    scale: factor applied to the coordinates (units to metres).
    up_axis: "Z" (as stored) or "Y" (a Y-up file: rotated to Blender's Z-up,
        (x, y, z) -> (x, -z, y)).
    include_unlabeled: keep markers whose label names no marker ("*12", "M017", "").
    interpolation: "CONSTANT", "LINEAR" or "BEZIER" between keys.
    empty_size: display size of the empties, in metres.
    hide_gaps: key the empties hidden (viewport and render) where the marker is missing.
    set_scene: set the scene frame range and frame rate from the file.
    modeled: also import modeled markers (computed positions the file stores
        as points, e.g. joint centres) as plain-axes empties tagged
        ``quadrig_kind = "modeled"``, which are never used as markers. Other
        model outputs (angles, forces, moments, powers) are never imported.
    """

    scale: float = 1.0
    up_axis: str = "Z"
    include_unlabeled: bool = False
    interpolation: str = "LINEAR"
    empty_size: float = 0.02
    hide_gaps: bool = True
    set_scene: bool = True
    modeled: bool = False


def _axis(positions, up_axis):
    if up_axis == "Z":
        return positions
    if up_axis == "Y":
        x, y, z = positions[..., 0], positions[..., 1], positions[..., 2]
        return np.stack([x, -z, y], axis=-1)
    raise ValueError(f"up axis must be 'Z' or 'Y', not {up_axis!r}")


def blender_first_frame(first_frame, n_frames):
    """The scene frame of the take's first frame: its own when the take fits
    Blender's range, else 1. ``ValueError`` for a take longer than the range."""
    if n_frames > MAX_FRAME - MIN_FRAME + 1:
        raise ValueError(
            f"{n_frames} frames do not fit Blender's frame range "
            f"({MIN_FRAME}..{MAX_FRAME}): trim the take first"
        )
    last = first_frame + max(n_frames, 1) - 1
    if MIN_FRAME <= first_frame and last <= MAX_FRAME:
        return int(first_frame)
    return 1


def set_scene_timing(scene, rate, first_frame, n_frames):
    """Scene frame range [first_frame, first_frame + n_frames - 1] and frame
    rate ``rate`` as fps / fps_base (fps the nearest integer)."""
    fps = max(1, int(round(rate)))
    scene.render.fps = fps
    scene.render.fps_base = fps / rate
    scene.frame_start = first_frame
    scene.frame_end = first_frame + max(n_frames, 1) - 1
    scene.frame_set(first_frame)


def _key_gaps(action, obj, frames, valid):
    """Key hide_viewport/hide_render (CONSTANT) at each change of visibility."""
    hidden = (~valid).astype(np.float64)
    change = np.ones(len(hidden), dtype=bool)
    change[1:] = hidden[1:] != hidden[:-1]
    if not hidden.any():
        return
    for path in ("hide_viewport", "hide_render"):
        anim.write_curve(action, obj, path, 0, frames[change], hidden[change], "CONSTANT")


def create_marker_empties(
    context, name, labels, positions, rate, first_frame, options=None, kinds=None
):
    """A new collection ``name`` (``name.001`` if taken) with one empty per
    marker, its location keyed at every frame where the marker is present.

    labels: P strings; positions: (F, P, 3) float, NaN where missing; frame i
    is scene frame ``first_frame + i``. Missing samples stay unkeyed (read
    back as missing by ``markers.sample_markers``). kinds: P point kinds
    (``Capture.kinds``; None: all markers); only "marker" columns (and
    "modeled" ones with ``options.modeled``) are imported. Returns the
    collection.
    """
    opts = options or ImportOptions()
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[1] != len(labels):
        raise ValueError(
            f"positions must be (frames, {len(labels)}, 3), not {tuple(positions.shape)}"
        )
    if opts.interpolation not in anim.INTERPOLATION:
        raise ValueError(f"unknown interpolation {opts.interpolation!r}")
    if opts.set_scene and not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"frame rate must be a positive number, got {rate}")
    kinds = list(kinds) if kinds is not None else ["marker"] * len(labels)
    if len(kinds) != len(labels):
        raise ValueError(f"{len(kinds)} kinds for {len(labels)} labels")
    xyz = _axis(positions, opts.up_axis) * opts.scale
    n_frames = xyz.shape[0]
    start = blender_first_frame(int(first_frame), n_frames)
    frames = start + np.arange(n_frames, dtype=np.float64)

    scene = context.scene
    timing = _timing(scene)
    coll = bpy.data.collections.new(name)
    try:
        scene.collection.children.link(coll)
        coll["quadrig_source"] = name
        coll["quadrig_frame_offset"] = start - int(first_frame)
        _add_empties(coll, labels, kinds, xyz, frames, opts)
        if opts.set_scene:
            set_scene_timing(scene, rate, start, n_frames)
    except BaseException:
        undo_import(scene, coll, timing)
        raise
    return coll


_TIMING = ("frame_start", "frame_end", "frame_current")


def _timing(scene):
    """The scene settings an import changes, to restore on failure."""
    return (
        {k: getattr(scene, k) for k in _TIMING},
        (scene.render.fps, scene.render.fps_base),
        (scene.quadrig.source_kind, scene.quadrig.source),
    )


def undo_import(scene, coll, timing):
    """Remove a collection made by ``create_marker_empties`` (with its child
    collections, empties and their actions) and restore the scene settings
    of ``timing``: a failed import leaves nothing behind."""
    frames, (fps, fps_base), (kind, source) = timing
    for obj in list(coll.all_objects):
        ad = obj.animation_data
        action = ad.action if ad is not None else None
        bpy.data.objects.remove(obj)
        if action is not None and action.users == 0:
            bpy.data.actions.remove(action)
    for child in list(coll.children_recursive):
        bpy.data.collections.remove(child)
    bpy.data.collections.remove(coll)
    scene.render.fps, scene.render.fps_base = fps, fps_base
    scene.frame_start, scene.frame_end = frames["frame_start"], frames["frame_end"]
    scene.frame_set(frames["frame_current"])
    scene.quadrig.source_kind, scene.quadrig.source = kind, source


def _add_empties(coll, labels, kinds, xyz, frames, opts):
    n_frames = xyz.shape[0]
    for p, label in enumerate(labels):
        kind = kinds[p]
        if kind != "marker" and not (kind == "modeled" and opts.modeled):
            continue
        if not opts.include_unlabeled and markers.is_unlabeled(label):
            continue
        obj = bpy.data.objects.new(label or f"unlabeled_{p}", None)
        obj.empty_display_type = "SPHERE" if kind == "marker" else "PLAIN_AXES"
        obj.empty_display_size = opts.empty_size
        obj["quadrig_label"] = label
        if kind != "marker":
            obj["quadrig_kind"] = kind
        coll.objects.link(obj)
        track = xyz[:, p, :]
        valid = ~np.isnan(track).any(axis=1)
        obj["quadrig_missing_percent"] = float(100.0 * (1.0 - valid.mean())) if n_frames else 0.0
        if not valid.any():
            continue
        first = int(np.argmax(valid))
        obj.location = track[first]
        action = anim.new_action(obj, f"{obj.name}_markers")
        track = np.where(valid[:, None], track, np.nan)
        anim.write_vector(action, obj, "location", frames, track, opts.interpolation)
        if opts.hide_gaps:
            _key_gaps(action, obj, frames, valid)


class QUADRIG_OT_import_markers(bpy.types.Operator, ImportHelper):
    """Import optical motion capture markers (C3D or TRC) as animated empties"""

    bl_idname = "quadrig.import_markers"
    bl_label = "Import Markers"
    bl_options = {"REGISTER", "UNDO", "PRESET"}

    filename_ext = ".c3d"
    filter_glob: StringProperty(default="*.c3d;*.trc", options={"HIDDEN"})

    scale_to_metres: BoolProperty(
        name="Scale to Metres",
        description="Convert the file's length unit (mm, cm) to metres",
        default=True,
    )
    up_axis: EnumProperty(
        name="Up Axis",
        description="Up axis of the file; Y-up files are rotated to Blender's Z-up",
        items=[
            ("AUTO", "Auto", "Y up for .trc (OpenSim's convention), Z up for .c3d, as the CLI"),
            ("Z", "Z Up", "As stored"),
            ("Y", "Y Up", "Rotate Y-up to Z-up"),
        ],
        default="AUTO",
    )
    include_unlabeled: BoolProperty(
        name="Unlabeled Markers",
        description='Also import markers without a real label ("*12", "M017", empty)',
        default=False,
    )
    interpolation: EnumProperty(
        name="Interpolation",
        items=[
            ("CONSTANT", "Constant", ""),
            ("LINEAR", "Linear", ""),
            ("BEZIER", "Bezier", ""),
        ],
        default="LINEAR",
    )
    empty_size: FloatProperty(
        name="Empty Size", default=0.02, min=0.0001, soft_max=0.2, subtype="DISTANCE"
    )
    hide_gaps: BoolProperty(
        name="Hide in Gaps",
        description="Key the empties hidden where the marker is missing",
        default=True,
    )
    segment_map: BoolProperty(
        name="Segment Map",
        description="Group the markers into one child collection per segment when a segment "
        "map is found beside the file (<take>.segments.json, else segments.json)",
        default=True,
    )
    modeled: BoolProperty(
        name="Modeled Markers",
        description="Also import computed positions stored in the file (joint centres, "
        "virtual markers) as plain-axes empties; they are never fitted as markers. "
        "Angles, forces, moments and powers are never imported",
        default=False,
    )

    @reports_errors
    def execute(self, context):
        import quadrig

        cap = quadrig.read(self.filepath)
        if self.scale_to_metres:
            cap = cap.to_meters()
        up = self.up_axis
        opts = ImportOptions(
            up_axis=quadrig.default_up_axis(self.filepath) if up == "AUTO" else up,
            include_unlabeled=self.include_unlabeled,
            interpolation=self.interpolation,
            empty_size=self.empty_size,
            hide_gaps=self.hide_gaps,
            modeled=self.modeled,
        )
        name = os.path.splitext(os.path.basename(self.filepath))[0]
        timing = _timing(context.scene)
        coll = create_marker_empties(
            context,
            name,
            list(cap.labels),
            cap.positions,
            cap.rate,
            cap.first_frame,
            opts,
            kinds=list(cap.kinds),
        )
        try:
            self._finish(context, cap, coll)
        except BaseException:
            undo_import(context.scene, coll, timing)
            raise
        return {"FINISHED"}

    def _finish(self, context, cap, coll):
        if cap.subject:
            # The subject's measurements (C3D PROCESSING): Fit Rig's body
            # skeleton takes the measured joint widths from them.
            coll[markers.SUBJECT_KEY] = dict(cap.subject)
        for w in cap.warnings:
            self.report({"WARNING"}, w)
        offset = coll["quadrig_frame_offset"]
        if offset:
            n = cap.positions.shape[0]
            self.report(
                {"WARNING"},
                f"file frames {cap.first_frame}..{cap.first_frame + n - 1} are outside "
                f"Blender's frame range ({MIN_FRAME}..{MAX_FRAME}): imported at "
                f"{cap.first_frame + offset}..{cap.first_frame + offset + n - 1} "
                f"(scene frame = file frame {offset:+d})",
            )
        context.scene.quadrig.source_kind = "COLLECTION"
        context.scene.quadrig.source = coll
        if self.segment_map:
            self._apply_segment_map(coll)
        n_markers = sum(1 for o in coll.all_objects if "quadrig_kind" not in o)
        extra = ""
        if self.modeled and n_markers < len(coll.all_objects):
            extra += f", {len(coll.all_objects) - n_markers} modeled markers"
        outputs = {k: n for k, n in cap.kind_counts().items() if k != "marker"}
        if self.modeled:
            outputs.pop("modeled", None)
        if outputs:
            extra += " (model outputs not imported: "
            extra += ", ".join(f"{n} {k}" for k, n in outputs.items()) + ")"
        self.report(
            {"INFO"},
            f"{n_markers} markers{extra}, {cap.positions.shape[0]} frames at {cap.rate:g} fps",
        )

    def _apply_segment_map(self, coll):
        """Group by the map beside the file, if any; a bad map is reported
        and the markers stay ungrouped."""
        from quadrig import segment_map

        path = segment_map.find_beside(self.filepath)
        if path is None:
            return
        try:
            seg_map = segment_map.load(path)
            segments.check_map(coll, seg_map)
        except Exception as e:  # a bad map never fails the import
            self.report({"WARNING"}, f"segment map not applied: {e}")
            return
        missing = segments.apply_map(coll, seg_map)
        n = len(segments.map_collections(coll))
        msg = f"grouped into {n} segments by {os.path.basename(path)}"
        if missing:
            msg += f" ({len(missing)} of its labels not in the file: {', '.join(missing[:5])})"
        self.report({"INFO"}, msg)


def _menu_import(self, context):
    self.layout.operator(
        QUADRIG_OT_import_markers.bl_idname, text="Motion capture markers (.c3d/.trc)"
    )


_classes = (QUADRIG_OT_import_markers,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
