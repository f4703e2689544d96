"""Scene-level settings and last results of QuadRig."""

import bpy
from bpy.props import FloatProperty, IntProperty, PointerProperty, StringProperty


class QuadrigSceneProps(bpy.types.PropertyGroup):
    source: PointerProperty(
        name="Markers",
        description="Collection whose empties are the markers",
        type=bpy.types.Collection,
    )
    # Results of the last marker check, shown in the panel.
    marker_count: IntProperty(name="Markers", default=0)
    frame_count: IntProperty(name="Frames", default=0)
    missing_percent: FloatProperty(name="Missing", subtype="PERCENTAGE", default=0.0)
    core_version: StringProperty(name="Core version", default="")


_classes = (QuadrigSceneProps,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.quadrig = PointerProperty(type=QuadrigSceneProps)


def unregister():
    del bpy.types.Scene.quadrig
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
