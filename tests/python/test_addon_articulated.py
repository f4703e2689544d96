"""The connected armature of a quadrig.Animation in real bpy, and its BVH and
glTF re-imported with Blender's own importers: at every frame each joint is
where the core's forward kinematics puts it, within 1e-4 of the body size."""

import numpy as np
import pytest
import quadrig
from helpers import articulated_arrays, articulated_markers, world_vertices

FRAMES = 12


def _anim(rate=24.0):
    return quadrig.Animation(**articulated_arrays(frames=FRAMES), rate=rate, units="m")


def _size(p):
    return float(np.linalg.norm(p.max(axis=(0, 1)) - p.min(axis=(0, 1))))


def _heads(bpy, arm, names):
    """World head of each named pose bone at the current frame (evaluated)."""
    mw = np.array(arm.matrix_world)
    out = []
    for n in names:
        h = np.array(arm.pose.bones[n].head)
        out.append(mw[:3, :3] @ h + mw[:3, 3])
    return np.array(out)


def test_connected_armature_follows_the_joints(scene, qr):
    import bpy

    anim = _anim()
    rig = anim.rig(name="body", markers=articulated_markers())
    src = bpy.data.collections.new("capture")
    scene.collection.children.link(src)
    scene.frame_start = 1
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, src, "fit-a")
    p = anim.joint_positions()
    tol = 1e-4 * _size(p)
    for b in rig["bones"]:
        assert arm.data.bones[b["name"]].use_connect == b["connected"], b["name"]
    # Connected bones carry rotation keys only; the root has location keys.
    paths = {fc.data_path for fc in qr.markers.channelbag(arm).fcurves}
    assert 'pose.bones["pelvis"].location' in paths
    assert 'pose.bones["shank_r"].location' not in paths
    assert 'pose.bones["shank_r"].rotation_quaternion' in paths
    names = anim.names
    worst = 0.0
    for i in range(FRAMES):
        scene.frame_set(1 + i)
        got = _heads(bpy, arm, names)
        worst = max(worst, np.abs(got - p[i]).max())
        assert np.abs(got - p[i]).max() < tol, i
        for b in rig["bones"]:
            if b["connected"]:
                parent = arm.pose.bones[b["name"]].parent
                d = np.array(arm.pose.bones[b["name"]].head) - np.array(parent.tail)
                assert np.linalg.norm(d) < tol, (b["name"], i)
    print(f"worst joint error {worst / _size(p):.2e} of the body size")
    # Marker meshes ride on their bones: vertices at the markers.
    poses = anim.world_poses()
    scene.frame_set(1 + 7)
    for m in rig["meshes"]:
        bone = anim.names.index(m["name"])
        offs = [o for (_, b, o) in articulated_markers() if b == m["name"]]
        want = np.array([poses[7, bone, :3, :3] @ o + poses[7, bone, :3, 3] for o in offs])
        got = world_vertices(bpy, bpy.data.objects[m["name"]])
        assert np.abs(got - want).max() < tol, m["name"]
    assert {o.name for o in arm.children if o.type == "MESH"} == {
        "pelvis",
        "thigh_r",
        "shank_r",
        "thigh_l",
    }


def test_bvh_reimported_by_blender_gives_the_joints(scene, tmp_path):
    import bpy

    anim = _anim()
    path = tmp_path / "walk.bvh"
    anim.write_bvh(path, up_axis="Z", scale=1.0)
    res = bpy.ops.import_anim.bvh(
        filepath=str(path),
        global_scale=1.0,
        frame_start=1,
        use_fps_scale=False,
        rotate_mode="NATIVE",
        axis_forward="-Z",
        axis_up="Y",
    )
    assert res == {"FINISHED"}
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    p = anim.joint_positions()
    tol = 1e-4 * _size(p)
    worst = 0.0
    for i in range(FRAMES):
        scene.frame_set(1 + i)
        worst = max(worst, np.abs(_heads(bpy, arm, anim.names) - p[i]).max())
    print(f"worst joint error {worst / _size(p):.2e} of the body size")
    assert worst < tol, worst


def test_gltf_reimported_by_blender_gives_the_joints(scene, tmp_path):
    import bpy

    anim = _anim(rate=24.0)
    path = tmp_path / "walk.glb"
    anim.export_gltf(path, name="walk", markers=articulated_markers(), up_axis="Z")
    scene.render.fps, scene.render.fps_base = 24, 1.0
    assert bpy.ops.import_scene.gltf(filepath=str(path), disable_bone_shape=True) == {"FINISHED"}
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    p = anim.joint_positions()
    tol = 1e-4 * _size(p)
    worst = 0.0
    for i in range(FRAMES):
        scene.frame_set(i)
        worst = max(worst, np.abs(_heads(bpy, arm, anim.names) - p[i]).max())
    print(f"worst joint error {worst / _size(p):.2e} of the body size")
    assert worst < tol, worst


def test_inconsistent_connection_writes_nothing(scene, qr):
    import bpy

    rig = _anim().rig(name="body")
    src = bpy.data.collections.new("capture")
    scene.collection.children.link(src)
    before = len(bpy.data.objects), len(bpy.data.armatures)
    rig["bones"][1]["connected"] = False  # spine: no location keys, yet free
    with pytest.raises(ValueError, match="'spine'.*basis_location"):
        qr.rigwriter.write_rig(bpy.context, rig, {}, src, "fit-b")
    rig["bones"][1]["connected"] = True
    rig["bones"][0]["connected"] = True
    with pytest.raises(ValueError, match="'pelvis'.*no parent"):
        qr.rigwriter.write_rig(bpy.context, rig, {}, src, "fit-b")
    assert (len(bpy.data.objects), len(bpy.data.armatures)) == before
