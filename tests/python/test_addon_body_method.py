"""Fit Rig with Skeleton: Body in real bpy: a full-body marker set becomes one
connected armature whose evaluated bone heads are the core's joint centres
at every frame, child heads on their parent's tail."""

import numpy as np
import quadrig

FRAMES = 120


def _humanoid_scene(qr, scene):
    import bpy

    h = quadrig.synthetic_humanoid(frames=FRAMES, seed=3)
    pos = h["positions"] * 0.001  # Blender units: metres
    scene.frame_start = 1
    scene.frame_end = FRAMES
    coll = qr.importer.create_marker_empties(bpy.context, "walk", h["labels"], pos, 100.0, 1)
    scene.quadrig.source = coll
    return coll


def _armatures(bpy):
    return [o for o in bpy.data.objects if o.type == "ARMATURE"]


def test_fit_rig_body_writes_a_connected_skeleton(scene, qr):
    import bpy

    coll = _humanoid_scene(qr, scene)
    markers_before = {o.name for o in coll.objects}
    assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
    (arm,) = _armatures(bpy)
    body = qr.fitting.body_of(bpy.context, arm)
    assert body.method == "body"
    anim = body.animation(rate=100.0)
    names = list(anim.names)
    assert len(names) == 15
    assert set(names) == {b.name for b in arm.data.bones}
    for n in ("L_shank", "R_shank", "L_forearm", "R_forearm"):
        assert arm.data.bones[n].use_connect, n
    joints = anim.joint_positions()
    size = float(np.linalg.norm(joints.max(axis=(0, 1)) - joints.min(axis=(0, 1))))
    tol = 1e-4 * size
    mw = np.array(arm.matrix_world)
    for i in range(0, FRAMES, 7):
        scene.frame_set(1 + i)
        for b, n in enumerate(names):
            pb = arm.pose.bones[n]
            head = mw[:3, :3] @ np.array(pb.head) + mw[:3, 3]
            assert np.linalg.norm(head - joints[i, b]) < tol, (n, i)
            if arm.data.bones[n].use_connect:
                assert np.linalg.norm(np.array(pb.head) - np.array(pb.parent.tail)) < tol
    # The user's markers are untouched.
    assert {o.name for o in coll.objects} == markers_before


def test_bind_character_refuses_a_body_rig_with_a_message(scene, qr):
    import bpy

    _humanoid_scene(qr, scene)
    assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
    (arm,) = _armatures(bpy)
    body = qr.fitting.body_of(bpy.context, arm)
    try:
        body.bind(np.zeros((1, 3)), np.zeros((1, len(body.segment_names))), 0)
    except ValueError as e:
        assert "method='body'" in str(e)
    else:
        raise AssertionError("bind accepted a body-method fit")
