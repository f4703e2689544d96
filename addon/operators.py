"""QuadRig operators. Thin: gather bpy data, call the core, write results.

Every operator reports its errors (``errors.reports_errors``: one boundary
per method Blender calls) and leaves the scene as it was when it fails.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import errors, fitting, markers, props, segments
from .errors import reports_errors


def _core():
    # Imported on first use, not at add-on import time.
    import quadrig

    return quadrig


# How often the fit's progress is polled; how long Esc waits for the core to
# stop before the operator keeps waiting on its timer instead.
POLL_SECONDS = 0.1
CANCEL_WAIT_SECONDS = 1.0
CANCEL_EVENTS = {"ESC", "RIGHTMOUSE"}


def _undo_push(message):
    """An explicit undo step (headless only: the UI pushes its own)."""
    try:
        bpy.ops.ed.undo_push(message=message)
    except RuntimeError:  # no undo in this context: nothing to restore later
        pass


def _source_collection(context):
    props = context.scene.quadrig
    return props.source or context.collection


class QUADRIG_OT_check_markers(bpy.types.Operator):
    """Read the marker empties of the source collection and check them with the quadrig core"""

    bl_idname = "quadrig.check_markers"
    bl_label = "Check Markers"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        coll = _source_collection(context)
        if coll is None:
            self.report({"ERROR"}, "No marker collection: set one in the QuadRig panel")
            return {"CANCELLED"}
        objs = markers.marker_empties(coll)
        if not objs:
            self.report({"ERROR"}, f"Collection '{coll.name}' has no animated empties")
            return {"CANCELLED"}
        start, end = fitting.fit_range(context, coll)
        data = markers.sample_markers(objs, start, end)
        _, missing = _core().check_positions(data)
        scene = context.scene
        for w in markers.placeholder_warnings(coll, start, end):
            self.report({"WARNING"}, w)
        props = scene.quadrig
        props.marker_count = len(objs)
        props.frame_count = data.shape[0]
        props.missing_percent = 100.0 * sum(missing) / max(len(missing), 1)
        props.core_version = _core().__version__
        self.report(
            {"INFO"},
            f"{len(objs)} markers, {data.shape[0]} frames ({start}..{end}), "
            f"{props.missing_percent:.1f}% missing (quadrig {props.core_version})",
        )
        return {"FINISHED"}


class QUADRIG_OT_find_segments(bpy.types.Operator):
    """Find the body segments of the marker source and list them in the panel"""

    bl_idname = "quadrig.find_segments"
    bl_label = "Find Segments"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        if fitting.source_of(context) is None:
            cls.poll_message_set("Set the markers (a collection or a marker armature) first")
            return False
        return True

    @reports_errors
    def execute(self, context):
        return _list_segments(self, context)


def _list_segments(op, context):
    """Find the segments of the scene's marker source and list them in the
    panel (``QUADRIG_OT_find_segments``), reporting through ``op``."""
    p = context.scene.quadrig
    try:
        src, _, warnings = fitting.gather(context, fitting.source_of(context))
        seg = segments.find_segments(src, p.segmentation)
    except (segments.SourceError, fitting.FitError) as e:
        op.report({"ERROR"}, str(e))
        return {"CANCELLED"}
    for w in warnings:
        op.report({"WARNING"}, w)
    p.segments.clear()
    for s in seg.segments + seg.skipped:
        item = p.segments.add()
        item.name = s.name
        item.parent = s.parent or ""
        item.marker_count = len(s.markers)
        item.markers = ", ".join(s.markers)
        item.warning = "; ".join(s.warnings)
    p.segments_method = seg.method
    p.segments_unassigned = len(seg.unassigned)
    for w in seg.problems():
        op.report({"WARNING"}, w)
    skipped = f", {len(seg.skipped)} too small to fit" if seg.skipped else ""
    op.report(
        {"INFO"},
        f"{len(seg.segments)} segments by {seg.method.lower().replace('_', ' ')}{skipped}, "
        f"{len(seg.unassigned)} markers unassigned",
    )
    return {"FINISHED"}


class QUADRIG_OT_group_by_map(bpy.types.Operator, ImportHelper):
    """Group the markers by a segment map file (JSON: {segment: [marker labels]}, optionally
    with parents): marker empties into one child collection per segment; a marker armature
    keeps the map for Find Segments and Fit Rig"""

    bl_idname = "quadrig.group_by_map"
    bl_label = "Group by Segment Map"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        if fitting.source_of(context) is None:
            cls.poll_message_set("Set the markers (a collection or a marker armature) first")
            return False
        return True

    def execute(self, context):
        from quadrig import segment_map

        p = context.scene.quadrig
        source = fitting.source_of(context)
        on_armature = isinstance(source, bpy.types.Object)
        path = bpy.path.abspath(self.filepath)
        try:
            seg_map = segment_map.load(path)
            if on_armature:
                segments.check_armature_map(source, seg_map)
            else:
                segments.check_map(source, seg_map)
        except (segment_map.SegmentMapError, segments.SourceError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        # Headless: one undo step of our own, as for Fit Rig (background
        # mode pushes none).
        if bpy.app.background:
            _undo_push("Before " + self.bl_label)
        if on_armature:
            missing = segments.store_map(source, seg_map, path)
        else:
            missing = segments.apply_map(source, seg_map)
        if missing:
            shown = ", ".join(missing[:10]) + (" ..." if len(missing) > 10 else "")
            self.report({"WARNING"}, f"{len(missing)} labels of the map not found: {shown}")
        p.segmentation = "MAP" if on_armature else "COLLECTIONS"
        _list_segments(self, context)
        if bpy.app.background:
            _undo_push(self.bl_label)
        return {"FINISHED"}


class QUADRIG_OT_fit(bpy.types.Operator):
    """Fit segments, joints and soft-tissue deformations to the markers and build a rig.
    In the UI the fit runs in the background with a progress bar (Esc or right-click
    cancels it, the scene stays unchanged)"""

    bl_idname = "quadrig.fit"
    bl_label = "Fit Rig"
    bl_options = {"REGISTER", "UNDO"}

    # Overrides of the scene settings for headless use; unset = the scene's.
    model: EnumProperty(name="Model", items=props.MODEL_ITEMS)
    method: EnumProperty(name="Skeleton", items=props.METHOD_ITEMS)
    reweight: EnumProperty(
        name="Marker Weights", items=props.REWEIGHT_ITEMS, default="covariance"
    )  # props.reweight: the core's
    volume: BoolProperty(name="Preserve Volume", default=True)
    bound: FloatProperty(name="Bound", default=0.5, min=0.001)  # props.bound: the core's
    joint_types: EnumProperty(name="Joints", items=props.JOINT_ITEMS)
    segmentation: EnumProperty(name="Segments", items=props.SEGMENTATION_ITEMS)
    enforce_hinge_limits: BoolProperty(name="Enforce Hinge Limits", default=False)
    hull_skin: BoolProperty(name="Hull Skin", default=True)
    export_gltf: StringProperty(
        name="Export glTF",
        description="Also write the rig to this glTF file (empty: none) with the quadrig "
        "core's writer, as the command line does",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )

    _job = None
    _timer = None

    @classmethod
    def poll(cls, context):
        if fitting.source_of(context) is None:
            cls.poll_message_set("Set the markers (a collection or a marker armature) first")
            return False
        return True

    def _settings(self, context):
        p = context.scene.quadrig
        s = fitting.FitSettings()
        for name in (
            "model",
            "method",
            "reweight",
            "volume",
            "bound",
            "joint_types",
            "segmentation",
            "hull_skin",
        ):
            value = (
                getattr(self, name) if self.properties.is_property_set(name) else getattr(p, name)
            )
            setattr(s, name, value)
        if self.properties.is_property_set("enforce_hinge_limits"):
            s.enforce_hinge_limits = self.enforce_hinge_limits
        else:
            s.enforce_hinge_limits = p.enforce_hinge_limits
        if self.properties.is_property_set("export_gltf"):
            s.export_gltf = self.export_gltf
        elif p.export_gltf:
            s.export_gltf = p.gltf_path
        return s

    def _prepare(self, context):
        try:
            return fitting.prepare(context, self._settings(context))
        except fitting.FitError as e:
            self.report({"ERROR"}, str(e))
            return None

    def _finish(self, context, inp, result, undo=False):
        """Stage (files only), then write the scene: the undo step before it
        is pushed only once the staging worked, so a failure pushes none."""
        staged = fitting.stage(inp, result)
        if undo:
            _undo_push("Before Fit Rig")
        arm = fitting.commit(context, inp, staged)
        for w in inp.segmentation.problems() + inp.warnings + fitting.core_warnings(staged):
            self.report({"WARNING"}, w)
        if staged.gltf_path:
            self.report({"INFO"}, f"glTF written to {staged.gltf_path} (the core's writer)")
        self.report({"INFO"}, f"{arm.name}: {fitting.summary(context.scene.quadrig.results_json)}")
        if undo:
            _undo_push(self.bl_label)
        return {"FINISHED"}

    def _cancelled(self, job):
        self.report(
            {"WARNING"},
            f"Fit cancelled after {job.progress.segments_done} of "
            f"{len(job.inp.segments)} segments; the scene is unchanged",
        )
        return {"CANCELLED"}

    def _result(self, context, job, undo=False):
        """The operator's end once the job's thread has ended."""
        if job.cancelled or fitting.is_cancelled_error(job.error):
            return self._cancelled(job)
        if job.error is not None:
            self.report({"ERROR"}, errors.error_text(job.error))
            return {"CANCELLED"}
        return self._finish(context, job.inp, job.result, undo)

    @reports_errors
    def execute(self, context):
        """Headless (and scripts): the same job as the modal path, waited for
        here, its progress shown with the window manager's progress calls.
        Ctrl-C (KeyboardInterrupt) cancels the core before it is raised on."""
        inp = self._prepare(context)
        if inp is None:
            return {"CANCELLED"}
        wm = context.window_manager
        job = fitting.FitJob(inp).start()
        wm.progress_begin(0.0, 1.0)
        try:
            while not job.wait(POLL_SECONDS):
                wm.progress_update(job.progress.fraction)
            wm.progress_update(job.progress.fraction)
        except BaseException:
            job.cancel()
            job.wait()
            raise
        finally:
            wm.progress_end()
        # Background mode pushes no undo steps of its own (and keeps no undo
        # stack until a push makes one): push the scene before the rig is
        # written and after, so that `bpy.ops.ed.undo()` restores it exactly.
        return self._result(context, job, undo=bpy.app.background)

    def _on_error(self, context):
        """Called by the error boundary: stop the job and the timer."""
        if self._job is not None:
            self._job.cancel()
        self._stop(context)

    @reports_errors
    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        inp = self._prepare(context)
        if inp is None:
            return {"CANCELLED"}
        wm = context.window_manager
        self._job = fitting.FitJob(inp).start()
        self._timer = wm.event_timer_add(POLL_SECONDS, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0.0, 1.0)
        self._update(context)
        return {"RUNNING_MODAL"}

    def _update(self, context):
        job = self._job
        context.window_manager.progress_update(job.progress.fraction)
        if context.workspace is not None:
            context.workspace.status_text_set(job.status())

    def _stop(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    @reports_errors
    def modal(self, context, event):
        job = self._job
        if event.type in CANCEL_EVENTS and event.value == "PRESS" and not job.cancelled:
            job.cancel()  # the core stops within one LM iteration
            job.wait(CANCEL_WAIT_SECONDS)
        if job.cancelled:
            if not job.done():  # still finishing its current iteration
                self._update(context)
                return {"RUNNING_MODAL"}
            self._stop(context)
            return self._cancelled(job)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        self._update(context)
        if not job.done():
            return {"PASS_THROUGH"}
        self._stop(context)
        return self._result(context, job)

    def cancel(self, context):
        """Blender ends the operator (file load, window closed): stop the core."""
        if self._job is not None:
            self._job.cancel()
            self._job.wait(CANCEL_WAIT_SECONDS)
        self._stop(context)


class QUADRIG_OT_render_preview(bpy.types.Operator):
    """Render one still of the last rig to a PNG file (temporary camera framing the rig)"""

    bl_idname = "quadrig.render_preview"
    bl_label = "Render Preview"
    bl_options = {"REGISTER"}

    filepath: StringProperty(
        name="File",
        subtype="FILE_PATH",
        default="//quadrig_preview.png",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )
    resolution: bpy.props.IntProperty(name="Resolution", default=256, min=16, max=4096)

    @classmethod
    def poll(cls, context):
        return context.scene.quadrig.last_rig in bpy.data.objects

    @reports_errors
    def execute(self, context):
        from . import preview

        arm = bpy.data.objects[context.scene.quadrig.last_rig]
        path = errors.output_path(self.filepath, "Render Preview")
        path = preview.render_preview(context, path, self.resolution, rig=arm)
        self.report({"INFO"}, f"Preview written to {path}")
        return {"FINISHED"}


_classes = (
    QUADRIG_OT_check_markers,
    QUADRIG_OT_find_segments,
    QUADRIG_OT_group_by_map,
    QUADRIG_OT_fit,
    QUADRIG_OT_render_preview,
)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
