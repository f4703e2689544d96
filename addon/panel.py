"""The QuadRig sidebar tab of the 3D viewport."""

import bpy


class QUADRIG_PT_main(bpy.types.Panel):
    bl_label = "QuadRig"
    bl_idname = "QUADRIG_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "QuadRig"

    def draw(self, context):
        layout = self.layout
        props = context.scene.quadrig
        layout.prop(props, "source")
        layout.operator("quadrig.check_markers", icon="EMPTY_AXIS")
        if props.marker_count:
            box = layout.box()
            box.label(text=f"{props.marker_count} markers, {props.frame_count} frames")
            box.label(text=f"{props.missing_percent:.1f}% samples missing")


_classes = (QUADRIG_PT_main,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
