"""The QuadRig sidebar tab of the 3D viewport."""

import json

import bpy

_parsed = {"text": None, "value": {}}


def parsed_results(text):
    """The stored results JSON, parsed once per change (draw is called often)."""
    if _parsed["text"] != text:
        try:
            value = json.loads(text) if text else {}
        except ValueError:
            value = {}
        _parsed["text"], _parsed["value"] = text, value
    return _parsed["value"]


def _draw_results(layout, props, res):
    box = layout.box()
    box.label(text=f"Rig: {props.last_rig}", icon="OUTLINER_OB_ARMATURE")
    if sk := res.get("skeleton"):
        # Skeleton: Body (or Auto on a full-body set): the connected bones.
        col = box.column(align=True)
        bones = sk.get("bones", [])
        col.label(
            text=f"Skeleton: {len(bones)} bones ({sk.get('source')}), "
            f"{sk.get('iterations')} it ({sk.get('termination')})",
            icon="ARMATURE_DATA",
        )
        # A stored report is drawn as it is (draw never raises): strict=False.
        rows = zip(bones, sk.get("parents", []), sk.get("bone_lengths", []), strict=False)
        for bone, parent, length in rows:
            if parent is not None and length is not None:
                col.label(text=f"{parent} → {bone}: {1000 * length:.1f} mm")
    col = box.column(align=True)
    for name, seg in res.get("segments", {}).items():
        err = seg.get("error_percent")
        err = "–" if err is None else f"{err:.2f}%"
        ok = "" if seg.get("converged", True) else ", not converged"
        unsolved = len(seg.get("unsolved_frames", []))
        extra = f", {unsolved} unsolved frames" if unsolved else ""
        col.label(text=f"{name}: {err}, {seg.get('iterations', '?')} it{ok}{extra}")
    joints = res.get("joints", [])
    if joints:
        col = box.column(align=True)
        for j in joints:
            resid = j.get("residual")
            resid = "–" if resid is None else f"{1000 * resid:.1f} mm"
            flag = " (degenerate)" if j.get("degenerate") else ""
            col.label(text=f"{j.get('parent')} → {j.get('child')}: {j.get('kind')} {resid}{flag}")
    if rw := res.get("reweighting"):
        # Long takes run the rounds on the coarse subsample (the core's rule).
        on = f" on {rw['frames']} frames" if rw.get("frames") else ""
        box.label(text=f"Marker weights: {rw.get('kind')}, {rw.get('rounds')} round(s){on}")
    for w in [*res.get("warnings", []), *res.get("addon_warnings", [])]:
        box.label(text=str(w), icon="ERROR")
    box.operator("quadrig.render_preview", icon="RENDER_STILL")


class QUADRIG_UL_segments(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_prop, index=0):
        row = layout.row(align=True)
        row.label(text=item.name, icon="ERROR" if item.warning else "BONE_DATA")
        row.label(text=f"{item.marker_count} markers")
        row.label(text=f"← {item.parent}" if item.parent else "root")


class QUADRIG_PT_main(bpy.types.Panel):
    bl_label = "QuadRig"
    bl_idname = "QUADRIG_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "QuadRig"

    def draw(self, context):
        layout = self.layout
        props = context.scene.quadrig
        layout.operator("quadrig.import_markers", icon="IMPORT")
        col = layout.column()
        col.prop(props, "source_kind", expand=True)
        if props.source_kind == "ARMATURE":
            col.prop(props, "source_armature")
        else:
            col.prop(props, "source")
        row = layout.row(align=True)
        row.operator("quadrig.check_markers", icon="EMPTY_AXIS")
        if props.marker_count:
            box = layout.box()
            box.label(text=f"{props.marker_count} markers, {props.frame_count} frames")
            box.label(text=f"{props.missing_percent:.1f}% samples missing")

        box = layout.box()
        box.prop(props, "segmentation")
        row = box.row(align=True)
        row.operator("quadrig.find_segments", icon="VIEWZOOM")
        row.operator("quadrig.group_by_map", text="From Map", icon="FILE")
        if props.segments:
            box.label(
                text=f"By {props.segments_method.lower().replace('_', ' ')}, "
                f"{props.segments_unassigned} unassigned"
            )
            box.template_list(
                "QUADRIG_UL_segments", "", props, "segments", props, "segments_index", rows=4
            )
            if 0 <= props.segments_index < len(props.segments):
                item = props.segments[props.segments_index]
                sub = box.column(align=True)
                sub.label(text=item.markers)
                if item.warning:
                    sub.label(text=item.warning, icon="ERROR")

        box = layout.box()
        box.prop(props, "model")
        box.prop(props, "method")
        if props.method in ("auto", "body"):  # Auto: on takes fitted as a body
            box.prop(props, "reweight")
        row = box.row()
        row.prop(props, "volume")
        row.prop(props, "bound")
        box.prop(props, "joint_types")
        box.prop(props, "enforce_hinge_limits")
        box.prop(props, "hull_skin")
        row = box.row()
        row.prop(props, "export_gltf", text="")
        sub = row.row()
        sub.enabled = props.export_gltf
        sub.prop(props, "gltf_path", text="glTF")
        box.operator("quadrig.fit", icon="ARMATURE_DATA")

        res = parsed_results(props.results_json)
        if res:
            _draw_results(layout, props, res)
        _draw_bind(layout, props)


def _draw_bind(layout, props):
    """Bind Character: the user's mesh on the fitted rig (bind_ops)."""
    box = layout.box()
    box.label(text="Character", icon="OUTLINER_OB_MESH")
    row = box.row(align=True)
    row.prop(props, "bind_mesh", text="")
    row.operator("quadrig.make_standin", text="", icon="MESH_CAPSULE")
    box.prop(props, "bind_rig")
    row = box.row()
    row.prop(props, "bind_rest_current")
    sub = row.row()
    sub.enabled = not props.bind_rest_current
    sub.prop(props, "bind_rest_frame", text="")
    box.prop(props, "bind_fit_extent")
    row = box.row()
    row.prop(props, "bind_compress")
    sub = row.row()
    sub.enabled = props.bind_compress
    sub.prop(props, "bind_energy")
    box.prop(props, "bind_attenuate")
    box.operator("quadrig.bind_character", icon="MOD_ARMATURE")
    row = box.row(align=True)
    row.prop(props, "bind_gltf_path", text="")
    op = row.operator("quadrig.export_bound_gltf", text="Export", icon="EXPORT")
    op.filepath = props.bind_gltf_path


_classes = (QUADRIG_UL_segments, QUADRIG_PT_main)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
