"""The demo's picture: one frame of a fitted rig as a small scene.

Per segment a translucent skin (the convex hull of a tapered capsule along
its bone, of its child joints and, for a root or leaf segment, of its fitted
markers), in a colour of its own; the
bones as sticks with a ball at every joint; the captured markers as white
dots; a few fainter copies of the skin at earlier frames (the gait); a
checkered floor; a perspective camera from the side of the walking
direction; Workbench with studio light (a few seconds headless; ``engine=
"CYCLES"`` also works, with alpha-blended skins, but takes ~50 s on 2 cores).

With ``character`` (a mesh bound by Bind Character), its evaluated mesh at
the frame stands beside the rig (ahead of it along the walk), its faces
coloured by the largest soft-tissue displacement of their vertices over the
take (the bind's ``quadrig_displacement`` attribute, the core's
``Bound.max_displacement``): blue none, yellow half, red the most (the 99th
percentile, ``binding.heat_scale``) — where the muscles bulge. Workbench
shows material colours, so the heat map is drawn with ``HEAT_BINS``
materials of the add-on's own ramp (``binding.heat_colours``) rather than
the colour attribute.

Everything made here lives in its own collection; ``render_showcase`` is
meant to run after the .blend was saved (the skin is one frame's hull, not
an animated mesh).
"""

import math
import os

import bmesh
import bpy
import numpy as np
from mathutils import Matrix, Vector

# Left side cool, right side warm, trunk neutral; by segment-name hints.
PALETTE = {
    "L": [(0.18, 0.42, 0.85), (0.20, 0.62, 0.80), (0.35, 0.75, 0.65)],
    "R": [(0.90, 0.42, 0.18), (0.88, 0.62, 0.20), (0.85, 0.30, 0.35)],
    "C": [(0.62, 0.58, 0.70), (0.55, 0.66, 0.52), (0.70, 0.55, 0.45)],
}


def _side(name):
    n = name.lower()
    if n.startswith(("l_", "left", "l.")) or n.endswith(("_l", ".l")):
        return "L"
    if n.startswith(("r_", "right", "r.")) or n.endswith(("_r", ".r")):
        return "R"
    return "C"


def segment_colours(names):
    """A colour per segment: by side, then in order of appearance."""
    used = {"L": 0, "R": 0, "C": 0}
    out = {}
    for n in names:
        s = _side(n)
        pal = PALETTE[s]
        out[n] = pal[used[s] % len(pal)]
        used[s] += 1
    return out


def _material(name, colour, alpha=1.0, roughness=0.5, emission=0.0):
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = (*colour, alpha)  # Workbench and the viewport
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Alpha"].default_value = alpha
    if emission > 0.0:
        bsdf.inputs["Emission Color"].default_value = (*colour, 1.0)
        bsdf.inputs["Emission Strength"].default_value = emission
    return mat


def _mesh_object(name, bm, coll, mat, smooth=True):
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    if smooth:
        me.shade_smooth()
    me.materials.append(mat)
    obj = bpy.data.objects.new(name, me)
    coll.objects.link(obj)
    return obj


def _sphere_points(centre, radius, n=60):
    """``n`` points spread evenly on a sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(1.0 - z * z)
    t = math.pi * (1.0 + math.sqrt(5.0)) * k
    pts = np.stack([rho * np.cos(t), rho * np.sin(t), z], axis=1) * radius
    return [centre + Vector(p) for p in pts]


def _hull(points):
    bm = bmesh.new()
    for p in points:
        bm.verts.new(p)
    bmesh.ops.convex_hull(bm, input=list(bm.verts))
    # Drop points that ended up inside the hull.
    loose = [v for v in bm.verts if not v.link_faces]
    bmesh.ops.delete(bm, geom=loose, context="VERTS")
    return bm


def _world_vertices(obj, deps):
    ev = obj.evaluated_get(deps)
    me = ev.to_mesh()
    pts = [ev.matrix_world @ v.co for v in me.vertices]
    ev.to_mesh_clear()
    return pts


def _segment_points(context, arm):
    """{bone name: (head, tail, fitted marker points)} at the current frame."""
    deps = context.evaluated_depsgraph_get()
    meshes = {c.parent_bone: c for c in arm.children if c.type == "MESH" and c.parent_bone}
    out = {}
    for pb in arm.pose.bones:
        head = arm.matrix_world @ pb.head
        tail = arm.matrix_world @ pb.tail
        pts = _world_vertices(meshes[pb.name], deps) if pb.name in meshes else []
        out[pb.name] = (head, tail, pts)
    return out


def _limb_radius(head, tail, pts):
    """Skin radius of a segment: a little inside its markers (they sit on the
    skin or on plates off it), within 3..8 cm."""
    axis = tail - head
    if axis.length < 1e-6 or not pts:
        return 0.04
    a = axis.normalized()
    dist = [((p - head) - a * (p - head).dot(a)).length for p in pts]
    return float(np.clip(0.85 * np.median(dist), 0.035, 0.09))


def _skin_points(arm, name, head, tail, pts, segs):
    """The points a segment's skin wraps: a tapered capsule along its bone
    (spheres at both ends), a sphere at each child joint (the hips of a
    pelvis), and, for a root or a leaf segment (pelvis, feet: markers on
    bony landmarks), its markers."""
    pb = arm.pose.bones[name]
    r = _limb_radius(head, tail, pts)
    points = [*_sphere_points(head, r), *_sphere_points(tail, 0.75 * r)]
    for c in pb.children:
        points.extend(_sphere_points(segs[c.name][0], 0.8 * r))
    if pb.parent is None or not pb.children:
        for p in pts:
            points.extend(_sphere_points(p, 0.35 * r, 20))
    return points


def _skin(context, arm, coll, mats, tag, alpha_scale=1.0):
    segs = _segment_points(context, arm)
    objs = []
    for name, (head, tail, pts) in segs.items():
        points = _skin_points(arm, name, head, tail, pts, segs)
        objs.append(_mesh_object(f"{tag}_{name}", _hull(points), coll, mats[name]))
    return objs, segs


def _sticks(segs, coll, bone_mat, joint_mat):
    """Bones as thin cylinders, joints as balls."""
    objs = []
    for name, (head, tail, _) in segs.items():
        axis = tail - head
        if axis.length < 1e-6:
            continue
        bm = bmesh.new()
        rot = axis.to_track_quat("Z", "Y").to_matrix().to_4x4()
        m = Matrix.Translation((head + tail) / 2.0) @ rot
        bmesh.ops.create_cone(
            bm, segments=12, radius1=0.009, radius2=0.006, depth=axis.length, matrix=m
        )
        objs.append(_mesh_object(f"showcase_bone_{name}", bm, coll, bone_mat))
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(
            bm, u_segments=16, v_segments=8, radius=0.02, matrix=Matrix.Translation(head)
        )
        objs.append(_mesh_object(f"showcase_joint_{name}", bm, coll, joint_mat))
    return objs


def _marker_dots(markers, coll, mat, radius=0.011):
    bm = bmesh.new()
    for p in markers:
        bmesh.ops.create_icosphere(bm, subdivisions=2, radius=radius, matrix=Matrix.Translation(p))
    return _mesh_object("showcase_markers", bm, coll, mat)


def _captured_markers(source, frame):
    """World positions of the marker empties keyed at ``frame`` (the data)."""
    from_keys = []
    for obj in source.all_objects:
        ad = obj.animation_data
        if obj.type != "EMPTY" or ad is None or ad.action is None:
            continue
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
        curves = [bag.fcurves.find("location", index=k) for k in range(3)] if bag else []
        if not all(curves):
            continue
        keyed = all(any(abs(kp.co.x - frame) < 0.5 for kp in fc.keyframe_points) for fc in curves)
        if keyed:
            from_keys.append(obj.matrix_world.translation.copy())
    return from_keys


def _walk_direction(context, arm, frames):
    """Unit horizontal direction of the root bone's travel over ``frames``."""
    scene = context.scene
    root = next(pb for pb in arm.pose.bones if pb.parent is None)
    pos = []
    for f in frames:
        scene.frame_set(f)
        pos.append(arm.matrix_world @ root.head)
    d = pos[-1] - pos[0]
    d.z = 0.0
    return d.normalized() if d.length > 1e-3 else Vector((1.0, 0.0, 0.0))


def _floor(source):
    """Lowest keyed marker height over the whole take (the markers sit on
    the feet, so the floor is a little below)."""
    low = math.inf
    for obj in source.all_objects:
        ad = obj.animation_data
        if obj.type != "EMPTY" or ad is None or ad.action is None:
            continue
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
        fc = bag.fcurves.find("location", index=2) if bag else None
        if fc is None or not len(fc.keyframe_points):
            continue
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        low = min(low, float(co[1::2].min()))
    return (low if math.isfinite(low) else 0.0) - 0.015


HEAT_BINS = 16
CHARACTER_GAP = 0.35  # metres between the rig's extent and the character's


def _addon_binding():
    import importlib

    return importlib.import_module("bl_ext.user_default.quadrig.binding")


def _heat_copy(context, character, coll, walk, extent):
    """The character's evaluated mesh at the current frame, moved beside the
    rig along ``walk`` (past ``extent``, the rig's farthest point that way),
    each face in the heat-map material of its vertices' mean displacement."""
    binding = _addon_binding()
    deps = context.evaluated_depsgraph_get()
    ev = character.evaluated_get(deps)
    me = bpy.data.meshes.new_from_object(ev)
    me.transform(character.matrix_world)
    n = len(me.vertices)
    d = np.zeros(n, dtype=np.float32)
    attr = me.attributes.get(binding.DISPLACEMENT_ATTR)
    if attr is not None:
        attr.data.foreach_get("value", d)
    co = np.empty(3 * n, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(n, 3)
    behind = float((co @ np.array(walk)).min())
    shift = (extent - behind + CHARACTER_GAP) * np.array(walk)
    me.transform(Matrix.Translation(Vector(shift.tolist())))
    top = binding.heat_scale(d)
    levels = (np.arange(HEAT_BINS) + 0.5) / HEAT_BINS * top
    me.materials.clear()
    for k, c in enumerate(binding.heat_colours(levels, top)):
        me.materials.append(_material(f"heat_{k}", tuple(c[:3]), roughness=0.5))
    loops = np.empty(sum(len(p.vertices) for p in me.polygons), dtype=np.int32)
    me.polygons.foreach_get("vertices", loops)
    sizes = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    face_d = np.add.reduceat(d[loops], np.r_[0, np.cumsum(sizes)[:-1]]) / sizes
    bins = np.clip((face_d / top * HEAT_BINS).astype(np.int32), 0, HEAT_BINS - 1)
    me.polygons.foreach_set("material_index", bins)
    me.shade_smooth()
    obj = bpy.data.objects.new("showcase_character", me)
    coll.objects.link(obj)
    character.hide_render = True
    return obj


def render_showcase(
    context,
    arm,
    source,
    filepath,
    frame,
    ghosts=(),
    walk_frames=None,
    size=(960, 600),
    engine="BLENDER_WORKBENCH",
    samples=16,
    character=None,
):
    """Render ``arm`` (the fitted rig) at ``frame`` with the markers of
    ``source`` (the marker collection) to the PNG ``filepath``; ``ghosts``:
    earlier frames drawn as faint skins; ``walk_frames``: frames over which the
    direction of travel is measured (default: ``ghosts`` and ``frame``);
    ``character``: a bound mesh drawn beside the rig as a heat map (module
    doc). Returns the path written."""
    scene = context.scene
    coll = bpy.data.collections.new("quadrig_showcase")
    scene.collection.children.link(coll)
    names = [pb.name for pb in arm.pose.bones]
    colours = segment_colours(names)
    skin_mats = {
        n: _material(f"skin_{n}", c, alpha=0.68, roughness=0.45) for n, c in colours.items()
    }
    ghost_mats = {
        n: _material(f"ghost_{n}", c, alpha=0.09, roughness=0.6) for n, c in colours.items()
    }
    bone_mat = _material("bone", (0.06, 0.06, 0.07), roughness=0.35)
    joint_mat = _material("joint", (0.95, 0.93, 0.88), roughness=0.3)
    marker_mat = _material("marker", (1.0, 1.0, 1.0), roughness=0.2, emission=1.5)
    ground_mat = _material("ground", (0.93, 0.92, 0.90), roughness=0.9)
    for c in arm.children:  # the rig's own marker meshes: the skin replaces them
        c.hide_render = True

    frames = list(ghosts) + [frame]
    walk = _walk_direction(context, arm, list(walk_frames or frames))
    coords = []
    for g in ghosts:
        scene.frame_set(g)
        objs, _ = _skin(context, arm, coll, ghost_mats, f"ghost{g}")
        for o in objs:
            o.visible_shadow = False
            coords.extend(o.data.vertices[i].co for i in range(len(o.data.vertices)))
    scene.frame_set(frame)
    skin, segs = _skin(context, arm, coll, skin_mats, "showcase_skin")
    _sticks(segs, coll, bone_mat, joint_mat)
    _marker_dots(_captured_markers(source, frame), coll, marker_mat)
    for o in skin:
        coords.extend(v.co.copy() for v in o.data.vertices)
    if character is not None:
        ahead = max(c.dot(walk) for c in coords)
        heat = _heat_copy(context, character, coll, walk, ahead)
        verts = heat.data.vertices
        step = max(1, len(verts) // 400)
        coords.extend(verts[k].co.copy() for k in range(0, len(verts), step))

    # Ground: a checkered floor (half-metre squares) under the subject.
    floor = _floor(source)
    centre = sum(coords, Vector()) / len(coords)
    dark = _material("ground_dark", (0.84, 0.84, 0.83), roughness=0.9)
    bm = bmesh.new()
    half, n = 10.0, 40
    cx, cy = round(centre.x / 0.5) * 0.5, round(centre.y / 0.5) * 0.5
    bmesh.ops.create_grid(
        bm,
        x_segments=n,
        y_segments=n,
        size=half,
        matrix=Matrix.Translation((cx, cy, floor)),
    )
    for f in bm.faces:
        c = f.calc_center_median()
        f.material_index = (math.floor(c.x / 0.5) + math.floor(c.y / 0.5)) % 2
    ground = _mesh_object("showcase_ground", bm, coll, ground_mat, smooth=False)
    ground.data.materials.append(dark)
    coords.extend(Vector((c.x, c.y, floor)) for c in coords[:: max(1, len(coords) // 50)])

    # Camera: from the side of the walk, a little to the front and above.
    side = Vector((-walk.y, walk.x, 0.0))
    view = (side * math.cos(math.radians(35.0)) + walk * math.sin(math.radians(35.0))).normalized()
    elevation = math.radians(18.0)
    look = -(view * math.cos(elevation)) + Vector((0.0, 0.0, -math.sin(elevation)))
    cam_data = bpy.data.cameras.new("showcase_camera")
    cam_data.lens = 50.0
    cam = bpy.data.objects.new("showcase_camera", cam_data)
    coll.objects.link(cam)
    cam.rotation_euler = look.to_track_quat("-Z", "Y").to_euler()
    r = scene.render
    r.resolution_x, r.resolution_y = size
    r.resolution_percentage = 100
    context.view_layer.update()
    loc, _ = cam.camera_fit_coords(
        context.evaluated_depsgraph_get(), [x for c in coords for x in c]
    )
    # Back off along the view for a margin round the subject.
    depth = (centre - Vector(loc)).dot(look)
    cam.location = Vector(loc) - look * (0.15 * depth)
    scene.camera = cam

    # Light: a sun from the camera's side and above, soft shadows; a pale sky.
    sun_data = bpy.data.lights.new("showcase_sun", "SUN")
    sun_data.energy = 3.0
    sun_data.angle = math.radians(12.0)
    sun = bpy.data.objects.new("showcase_sun", sun_data)
    coll.objects.link(sun)
    sun_dir = (view * 0.6 - walk * 0.5 + Vector((0.0, 0.0, 1.4))).normalized()
    sun.rotation_euler = (-sun_dir).to_track_quat("-Z", "Y").to_euler()
    world = scene.world or bpy.data.worlds.new("showcase_world")
    scene.world = world
    world.color = (0.80, 0.84, 0.90)  # Workbench's background
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    bg.inputs["Color"].default_value = (0.78, 0.83, 0.90, 1.0)
    bg.inputs["Strength"].default_value = 0.9

    r.engine = engine
    if engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_denoising = True
        scene.cycles.max_bounces = 4
        scene.cycles.transparent_max_bounces = 16
    else:
        sh = scene.display.shading
        sh.light, sh.studio_light = "STUDIO", "paint.sl"
        sh.show_object_outline, sh.object_outline_color = True, (0.15, 0.15, 0.18)
        sh.color_type = "MATERIAL"
        sh.show_shadows, sh.shadow_intensity = not ghosts, 0.3
        sh.show_cavity, sh.cavity_type = True, "WORLD"
        sh.show_specular_highlight = True
        scene.display.light_direction = tuple(sun_dir)
        scene.display.shadow_shift = 0.05
        scene.display.render_aa = "16"
    r.film_transparent = False
    scene.view_settings.view_transform = "AgX"
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.image_settings.compression = 90
    r.filepath = filepath
    os.makedirs(os.path.dirname(os.path.abspath(filepath)), exist_ok=True)
    bpy.ops.render.render(write_still=True)
    if not os.path.isfile(filepath):
        raise RuntimeError(f"the render did not write {filepath}")
    return filepath
