"""A stand-in character for a fitted rig: one capsule per bone at a frame
of the take, fused into a single watertight mesh by Blender's voxel remesh
(a Remesh modifier, evaluated and copied into a new mesh). It stands where
the rig stands at that frame, so Bind Character can take it as it is; it is
a placeholder for a user's own body mesh (tests, the demo).

Capsule radius per bone: a little inside its fitted markers (the median
distance of the segment mesh's rest vertices from the bone axis, times
``RADIUS_FACTOR``, within ``RADIUS_RANGE`` of the bone length); bones
without markers get ``DEFAULT_RADIUS`` of their length.
"""

import bmesh
import bpy
import numpy as np
from mathutils import Matrix

RADIUS_FACTOR = 0.9
RADIUS_RANGE = (0.08, 1.0)  # of the bone length
DEFAULT_RADIUS = 0.18
VOXELS_PER_BONE = 20.0
STANDIN_TAG = "quadrig_standin"


def _marker_distances(arm, pb, head, tail):
    """Distances of the bone's segment-mesh vertices (its markers) from the
    bone axis, in world space at the current frame."""
    meshes = [c for c in arm.children if c.type == "MESH" and c.parent_bone == pb.name]
    if not meshes:
        return []
    axis = tail - head
    a = axis.normalized()
    out = []
    deps = bpy.context.evaluated_depsgraph_get()
    for m in meshes:
        ev = m.evaluated_get(deps)
        me = ev.to_mesh()
        for v in me.vertices:
            p = ev.matrix_world @ v.co - head
            out.append((p - a * p.dot(a)).length)
        ev.to_mesh_clear()
    return out


def _capsule(bm, head, tail, radius, segments=16):
    """A capsule (cylinder with two hemispherical caps) from head to tail."""
    axis = tail - head
    rot = axis.to_track_quat("Z", "Y").to_matrix().to_4x4()
    mid = Matrix.Translation((head + tail) / 2.0) @ rot
    bmesh.ops.create_cone(
        bm,
        cap_ends=True,
        segments=segments,
        radius1=radius,
        radius2=radius,
        depth=axis.length,
        matrix=mid,
    )
    for end in (head, tail):
        bmesh.ops.create_uvsphere(
            bm,
            u_segments=segments,
            v_segments=segments // 2,
            radius=radius,
            matrix=Matrix.Translation(end),
        )


def build_standin(context, arm, frame=None, voxel_size=None, name=None):
    """A new mesh object: the capsules of ``arm``'s bones at scene ``frame``
    (default the current one), voxel-remeshed into one watertight mesh
    (``voxel_size`` in Blender units; default the median bone
    length / ``VOXELS_PER_BONE``). Linked to the scene collection; returns it."""
    scene = context.scene
    if arm is None or arm.type != "ARMATURE" or not len(arm.pose.bones):
        raise ValueError("the stand-in needs an armature with bones")
    if frame is not None:
        scene.frame_set(int(frame))
    mw = arm.matrix_world
    bm = bmesh.new()
    lengths = []
    for pb in arm.pose.bones:
        head, tail = mw @ pb.head, mw @ pb.tail
        length = (tail - head).length
        if length < 1e-6:
            continue
        lengths.append(length)
        dist = _marker_distances(arm, pb, head, tail)
        if dist:
            r = RADIUS_FACTOR * float(np.median(dist))
        else:
            r = DEFAULT_RADIUS * length
        r = float(np.clip(r, RADIUS_RANGE[0] * length, RADIUS_RANGE[1] * length))
        _capsule(bm, head, tail, r)
    if not lengths:
        raise ValueError(f"'{arm.name}' has no bone of non-zero length")
    # Voxels of 1/20 of the median bone length (2 cm on the demo's legs): a
    # few thousand vertices, fine enough for the capsules' curvature.
    size = float(voxel_size) if voxel_size else float(np.median(lengths)) / VOXELS_PER_BONE
    name = name or f"{arm.name}_standin"
    raw = bpy.data.meshes.new(name + "_capsules")
    bm.to_mesh(raw)
    bm.free()
    tmp = bpy.data.objects.new(name + "_capsules", raw)
    scene.collection.objects.link(tmp)
    try:
        mod = tmp.modifiers.new("remesh", "REMESH")
        mod.mode = "VOXEL"
        mod.voxel_size = size
        mod.adaptivity = 0.0
        mod.use_smooth_shade = True
        deps = context.evaluated_depsgraph_get()
        me = bpy.data.meshes.new_from_object(tmp.evaluated_get(deps))
    finally:
        bpy.data.objects.remove(tmp)
        bpy.data.meshes.remove(raw)
    if not len(me.vertices):
        bpy.data.meshes.remove(me)
        raise ValueError(f"the voxel remesh of '{arm.name}' came out empty (voxel {size:g})")
    me.name = name
    obj = bpy.data.objects.new(name, me)
    obj[STANDIN_TAG] = arm.name
    scene.collection.objects.link(obj)
    return obj


def is_watertight(me):
    """Every edge has exactly two faces (what bone heat needs)."""
    bm = bmesh.new()
    try:
        bm.from_mesh(me)
        return len(bm.edges) > 0 and all(len(e.link_faces) == 2 for e in bm.edges)
    finally:
        bm.free()
