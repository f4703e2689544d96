"""A one-frame headless render of a rig, to check it by eye or in tests.

A temporary orthographic camera is framed on the rig with Blender's own
``Object.camera_fit_coords``; render settings, the scene camera and the
selection are restored, and the temporary data removed afterwards. The
picture is rendered into a staging folder beside the target and moved into
place only once written (``quadrig.outputs``): an unwritable folder fails
before anything is rendered, and a failed render leaves the old file.
"""

import math
import os

import bpy


def rig_objects(arm_obj):
    """The armature and the meshes parented to it."""
    return [arm_obj, *[c for c in arm_obj.children if c.type == "MESH"]]


def _coords(context, objs):
    """Flat world coordinates of the evaluated mesh vertices and bone ends."""
    deps = context.evaluated_depsgraph_get()
    out = []
    for obj in objs:
        ev = obj.evaluated_get(deps)
        m = ev.matrix_world
        if obj.type == "MESH":
            me = ev.to_mesh()
            for v in me.vertices:
                out.extend(m @ v.co)
            ev.to_mesh_clear()
        elif obj.type == "ARMATURE":
            for pb in ev.pose.bones:
                out.extend(m @ pb.head)
                out.extend(m @ pb.tail)
    return out


def render_preview(context, filepath, resolution=256, engine="BLENDER_WORKBENCH", rig=None):
    """Render the current frame of ``rig`` (an armature object; default the
    last fitted rig) to the PNG ``filepath`` (Blender adds ``.png`` when the
    name has no extension). Returns the path written."""
    from quadrig import outputs

    scene = context.scene
    if rig is None:
        rig = bpy.data.objects.get(scene.quadrig.last_rig)
    if rig is None:
        raise ValueError("no rig to render: fit one first")
    objs = rig_objects(rig)
    # Frame the segment meshes (what renders); the bones only if there are none.
    coords = _coords(context, objs[1:]) or _coords(context, objs[:1])
    if not coords:
        raise ValueError(f"'{rig.name}' has nothing to frame")
    with outputs.Staging(os.path.dirname(os.path.abspath(filepath))) as stage:
        _render(context, coords, str(stage.path(os.path.basename(filepath))), resolution, engine)
        if not stage.names():
            raise RuntimeError(f"the render did not write {filepath}")
        (written,) = stage.commit()
    return str(written)


# Saves and restores every setting it changes; one block for the reader.
def _render(context, coords, filepath, resolution, engine):
    scene = context.scene

    r = scene.render
    saved = {
        "engine": r.engine,
        "resolution_x": r.resolution_x,
        "resolution_y": r.resolution_y,
        "resolution_percentage": r.resolution_percentage,
        "filepath": r.filepath,
        "film_transparent": r.film_transparent,
    }
    saved_format = r.image_settings.file_format
    shading = scene.display.shading
    saved_shading = (shading.light, shading.color_type, shading.show_object_outline)
    saved_camera = scene.camera
    cam_data = bpy.data.cameras.new("quadrig_preview_camera")
    cam_data.type = "ORTHO"
    cam = bpy.data.objects.new("quadrig_preview_camera", cam_data)
    scene.collection.objects.link(cam)
    # Looking at the rig from the front-right, a little from above.
    cam.rotation_euler = (math.radians(75.0), 0.0, math.radians(30.0))
    light = light_obj = None
    if engine != "BLENDER_WORKBENCH":
        light = bpy.data.lights.new("quadrig_preview_light", "SUN")
        light_obj = bpy.data.objects.new("quadrig_preview_light", light)
        light_obj.rotation_euler = cam.rotation_euler
        scene.collection.objects.link(light_obj)
    try:
        context.view_layer.update()
        co, scale = cam.camera_fit_coords(context.evaluated_depsgraph_get(), coords)
        cam.location = co
        cam_data.ortho_scale = max(scale * 1.15, 1e-3)
        # Move back along the view so nothing is clipped by the near plane.
        back = cam.matrix_world.to_3x3().col[2] * (cam_data.ortho_scale * 2.0)
        cam.location = co + back
        cam_data.clip_end = cam_data.ortho_scale * 10.0 + 100.0
        scene.camera = cam
        r.engine = engine
        r.resolution_x = r.resolution_y = int(resolution)
        r.resolution_percentage = 100
        r.film_transparent = False
        r.image_settings.file_format = "PNG"
        # One colour per segment, studio light, outlines: readable at a glance.
        shading.light, shading.color_type, shading.show_object_outline = "STUDIO", "RANDOM", True
        r.filepath = filepath
        bpy.ops.render.render(write_still=True)
    finally:
        scene.camera = saved_camera
        for k, v in saved.items():
            setattr(r, k, v)
        r.image_settings.file_format = saved_format
        shading.light, shading.color_type, shading.show_object_outline = saved_shading
        bpy.data.objects.remove(cam)
        bpy.data.cameras.remove(cam_data)
        if light_obj is not None:
            bpy.data.objects.remove(light_obj)
            bpy.data.lights.remove(light)
