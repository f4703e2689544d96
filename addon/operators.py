"""QuadRig operators. Thin: gather bpy data, call the core, write results."""

import bpy

from . import markers


def _core():
    # Imported on first use, not at add-on import time.
    import quadrig

    return quadrig


def _source_collection(context):
    props = context.scene.quadrig
    return props.source or context.collection


class QUADRIG_OT_check_markers(bpy.types.Operator):
    """Read the marker empties of the source collection and check them with the quadrig core"""

    bl_idname = "quadrig.check_markers"
    bl_label = "Check Markers"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        coll = _source_collection(context)
        if coll is None:
            self.report({"ERROR"}, "No marker collection: set one in the QuadRig panel")
            return {"CANCELLED"}
        objs = markers.marker_empties(coll)
        if not objs:
            self.report({"ERROR"}, f"Collection '{coll.name}' has no animated empties")
            return {"CANCELLED"}
        scene = context.scene
        data = markers.sample_markers(objs, scene.frame_start, scene.frame_end)
        try:
            _, missing = _core().check_positions(data)
        except (ValueError, TypeError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        props = scene.quadrig
        props.marker_count = len(objs)
        props.frame_count = data.shape[0]
        props.missing_percent = 100.0 * sum(missing) / len(missing)
        props.core_version = _core().__version__
        self.report(
            {"INFO"},
            f"{len(objs)} markers, {data.shape[0]} frames, "
            f"{props.missing_percent:.1f}% missing (quadrig {props.core_version})",
        )
        return {"FINISHED"}


_classes = (QUADRIG_OT_check_markers,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
