"""Operators of Bind Character (issue #15): bind a mesh to the fitted rig,
build a stand-in character from the rig, export the bound character to
glTF with the core's writer. Thin: ``binding`` reads and writes, the core
computes (``body.bind``).

The core Body of the rig comes from ``fitting.body_of``: kept in memory from
Fit Rig, else re-fitted from the marker source with the stored settings
(after a re-open), never computed here.
"""

import os
import threading

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from . import binding, errors, fitting, standin
from .errors import reports_errors

POLL_SECONDS = 0.1


def _undo_push(message):
    try:
        bpy.ops.ed.undo_push(message=message)
    except RuntimeError:
        pass


def settings_of(op, context):
    """``binding.BindSettings`` from the scene, with the operator's own
    properties overriding where set (headless use)."""
    p = context.scene.quadrig
    s = binding.BindSettings(
        rest_frame=context.scene.frame_current if p.bind_rest_current else p.bind_rest_frame,
        compress=p.bind_compress,
        energy=p.bind_energy,
        attenuate=p.bind_attenuate,
        fit_extent=p.bind_fit_extent,
    )
    for name in ("rest_frame", "compress", "energy", "attenuate", "fit_extent"):
        if op.properties.is_property_set(name):
            setattr(s, name, getattr(op, name))
    return s


def _core_with_progress(context, body, inp, settings):
    """``binding.run_core`` in a thread, the window manager's progress bar
    fed meanwhile from the core's ``progress(fraction)`` calls (which may
    come from any thread, so they only store the number); Ctrl-C makes the
    callback return False, which stops the core (``quadrig.Cancelled``)."""
    state = {"fraction": 0.0, "stop": False}

    def progress(fraction):
        state["fraction"] = float(fraction)
        return not state["stop"]

    out = {}

    def run():
        try:
            out["bound"] = binding.run_core(body, inp, settings, progress)
        except Exception as e:  # reported in the main thread
            out["error"] = e

    wm = context.window_manager
    t = threading.Thread(target=run, name="quadrig-bind", daemon=True)
    wm.progress_begin(0.0, 1.0)
    try:
        t.start()
        while t.is_alive():
            t.join(POLL_SECONDS)
            wm.progress_update(state["fraction"])
    except BaseException:
        state["stop"] = True
        t.join()
        raise
    finally:
        wm.progress_end()
    if "error" in out:
        raise out["error"]
    return out["bound"]


def triangles(obj):
    """(T, 3) vertex indices of the mesh's triangles (Blender's own
    triangulation of its faces, ``Mesh.loop_triangles``)."""
    me = obj.data
    me.calc_loop_triangles()
    tris = np.empty(3 * len(me.loop_triangles), dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(-1, 3)


def _stage_export(bound, path, obj, rate):
    """The core's glTF writer (``Bound.export_gltf``: the rig's skin, the
    mesh's triangles, one morph target per key) into a staging folder beside
    ``path`` (``quadrig.outputs.Staging``, the Fit Rig export's order): the
    caller commits it once the scene is written, or discards it."""
    from quadrig import outputs

    faces = triangles(obj)
    files = outputs.Staging(os.path.dirname(path))
    try:
        target = str(files.path(os.path.basename(path)))
        # Blender units are metres and Z is up: the writer turns to glTF's Y-up.
        bound.export_gltf(
            target,
            faces=faces if len(faces) else None,
            name=obj.name,
            rate=rate,
            unit_to_metres=1.0,
            up_axis="Z",
        )
    except ValueError as e:
        files.discard()
        raise binding.BindError(f"glTF export to {path} failed: {errors.error_text(e)}") from None
    except BaseException:
        files.discard()
        raise
    return files


def _rate(context):
    r = context.scene.render
    return r.fps / r.fps_base


def bind(op, context, obj, arm, settings, export_path="", undo=False):
    """The whole bind (shared by the operator and scripts): read, call the
    core, stage the glTF (if asked for), and only then write the scene
    (``undo``: push an undo step before and after, for headless use).
    Returns the record written; reports warnings through ``op``."""
    matrix = obj.matrix_world.copy() if obj is not None else None
    if settings.fit_extent and obj is not None:
        lo, hi = binding.bone_extent(context, arm, settings.rest_frame)
        world = binding._transform(matrix, binding.source_coordinates(obj))
        matrix = binding.extent_fit_matrix(world, lo, hi) @ matrix
    body = fitting.body_of(context, arm)
    inp = binding.prepare(context, obj, arm, body, settings, matrix)
    bound = _core_with_progress(context, body, inp, settings)
    binding.check_bound(bound, len(inp.vertices), body.frames)
    path = errors.output_path(export_path, "glTF export") if export_path else ""
    files = _stage_export(bound, path, obj, _rate(context)) if path else None
    try:
        if undo:
            _undo_push("Before Bind Character")
        start = int(arm.get("quadrig_frame_start", context.scene.frame_start))
        fit_id = str(arm[fitting.rigwriter.FIT_ID])
        rec = binding.write(
            context, obj, arm, inp, bound, settings, fit_id, body.frames, start, matrix
        )
        if files is not None:
            files.commit()
    finally:
        if files is not None:
            files.discard()
    for w in inp.warnings:
        op.report({"WARNING"}, w)
    for n in inp.notes:
        op.report({"INFO"}, n)
    if path:
        op.report({"INFO"}, f"glTF written to {path} (the core's writer)")
    if undo:
        _undo_push("Bind Character")
    return rec


def summary(rec):
    comp = rec.get("components") or {}
    res = rec.get("residual") or {}
    worst = max(res.values(), default=None)
    extra = f", worst residual {worst:.3g}" if worst is not None else ""
    n_keys = len(rec["keys"])
    top_mm = 1000.0 * rec["max_displacement"]
    return (
        f"{n_keys} shape keys over {len(comp) or '?'} segments{extra}, weights from "
        f"{rec['weights']}, largest soft-tissue displacement {top_mm:.1f} mm"
    )


class QUADRIG_OT_bind_character(bpy.types.Operator):
    """Bind a character mesh to the fitted rig: skin weights, an Armature modifier for the
    bones and shape keys keyed per frame for the soft tissue (computed by the quadrig core).
    Binding again replaces QuadRig's own keys, groups and modifier only"""

    bl_idname = "quadrig.bind_character"
    bl_label = "Bind Character"
    bl_options = {"REGISTER", "UNDO"}

    mesh: StringProperty(name="Mesh", description="Mesh object to bind (default: the panel's)")
    rig: StringProperty(name="Rig", description="Armature to bind to (default: the last rig)")
    rest_frame: IntProperty(name="Rest Frame")
    compress: BoolProperty(name="Compress", default=True)
    energy: FloatProperty(name="Energy", default=0.99, min=0.5, max=1.0)
    attenuate: BoolProperty(name="Attenuate Far Field", default=True)
    fit_extent: BoolProperty(name="Fit to Skeleton", default=False)
    export_gltf: StringProperty(
        name="Export glTF",
        description="Also write the bound character to this glTF file (the core's writer)",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )

    def _targets(self, context):
        p = context.scene.quadrig
        obj = bpy.data.objects.get(self.mesh) if self.mesh else (p.bind_mesh or context.object)
        arm = bpy.data.objects.get(self.rig) if self.rig else p.bind_rig
        return obj, binding.rig_of(context, arm)

    @reports_errors
    def execute(self, context):
        try:
            obj, arm = self._targets(context)
            settings = settings_of(self, context)
            if obj is None:
                raise binding.BindError(f"no mesh object named '{self.mesh}'")
            if context.view_layer.objects.active is not None and context.object.mode != "OBJECT":
                bpy.ops.object.mode_set(mode="OBJECT")
            # Background mode pushes no undo steps of its own (Fit Rig's rule).
            rec = bind(self, context, obj, arm, settings, self.export_gltf, bpy.app.background)
        except (binding.BindError, fitting.FitError, errors.OutputPathError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{obj.name} bound to {arm.name}: {summary(rec)}")
        return {"FINISHED"}


class QUADRIG_OT_make_standin(bpy.types.Operator):
    """Build a stand-in character from the fitted rig at the current frame: a capsule per
    bone, fused into one watertight mesh by a voxel remesh"""

    bl_idname = "quadrig.make_standin"
    bl_label = "Stand-in Character"
    bl_options = {"REGISTER", "UNDO"}

    rig: StringProperty(name="Rig", description="Armature (default: the last rig)")
    voxel_size: FloatProperty(name="Voxel Size", default=0.0, min=0.0, subtype="DISTANCE")

    @reports_errors
    def execute(self, context):
        p = context.scene.quadrig
        try:
            arm = binding.rig_of(
                context, bpy.data.objects.get(self.rig) if self.rig else p.bind_rig
            )
        except binding.BindError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        obj = standin.build_standin(context, arm, voxel_size=self.voxel_size or None)
        p.bind_mesh = obj
        self.report({"INFO"}, f"{obj.name}: {len(obj.data.vertices)} vertices")
        return {"FINISHED"}


class QUADRIG_OT_export_bound_gltf(bpy.types.Operator):
    """Write a bound character (skin and soft-tissue morph targets) to glTF with the quadrig
    core's writer; the bind is recomputed from its stored record (nothing in the scene
    changes)"""

    bl_idname = "quadrig.export_bound_gltf"
    bl_label = "Export Bound Character"
    bl_options = {"REGISTER"}

    mesh: StringProperty(name="Mesh")
    filepath: StringProperty(
        name="File",
        subtype="FILE_PATH",
        default="//quadrig_character.glb",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )

    @reports_errors
    def execute(self, context):
        p = context.scene.quadrig
        obj = bpy.data.objects.get(self.mesh) if self.mesh else (p.bind_mesh or context.object)
        try:
            path = export_bound(context, obj, self.filepath)
        except (binding.BindError, fitting.FitError, errors.OutputPathError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"glTF written to {path} (the core's writer)")
        return {"FINISHED"}


def export_bound(context, obj, filepath):
    """Re-bind ``obj`` from its record (same vertices, weights, options) and
    write the core's glTF of it to ``filepath``; returns the path."""
    rec = binding.bind_record(obj) if obj is not None else None
    if rec is None:
        raise binding.BindError("the mesh is not bound: run Bind Character first")
    arm = bpy.data.objects.get(rec["rig"])
    if arm is None or str(arm.get(fitting.rigwriter.FIT_ID)) != rec["fit_id"]:
        raise binding.BindError(f"the rig '{rec['rig']}' of '{obj.name}' is gone: bind again")
    path = errors.output_path(filepath, "glTF export")
    settings = binding.BindSettings(
        rest_frame=rec["rest_frame"],
        compress=rec["compress"],
        energy=rec["energy"],
        attenuate=rec["attenuate"],
    )
    body = fitting.body_of(context, arm)
    inp = binding.prepare(context, obj, arm, body, settings)
    bound = _core_with_progress(context, body, inp, settings)
    files = _stage_export(bound, path, obj, _rate(context))
    try:
        files.commit()
    finally:
        files.discard()
    return path


_classes = (QUADRIG_OT_bind_character, QUADRIG_OT_make_standin, QUADRIG_OT_export_bound_gltf)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
