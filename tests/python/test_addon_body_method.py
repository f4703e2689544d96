"""Fit Rig with Skeleton: Body in real bpy: a full-body marker set becomes one
connected armature whose evaluated bone heads are the core's joint centres
at every frame, child heads on their parent's tail: on the synthetic
humanoid and on the CMU database's take 01_01 (imported with the add-on,
its first 300 frames of 2751 to keep the test's time down)."""

import json

import numpy as np
import quadrig
from helpers import world_vertices

FRAMES = 120


def _humanoid_scene(qr, scene, seed=3):
    import bpy

    h = quadrig.synthetic_humanoid(frames=FRAMES, seed=seed)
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
    _check_connected(scene, arm, anim, range(0, FRAMES, 7))
    # The user's markers are untouched.
    assert {o.name for o in coll.objects} == markers_before


def test_marker_weights_reach_the_body_fit_and_its_record(scene, qr):
    """Skeleton: Body with Marker Weights: Covariance (the default): the
    core's reweighted rounds are in the stored report, in the kept ``Body``
    and in the fit settings recorded on the armature (the ones a refit
    reads back); None leaves the fit unweighted. Seed 1: its first weighted round is kept
    (on seed 3's 120 frames the first refit raises the objective and is
    not kept)."""
    import bpy

    _humanoid_scene(qr, scene, seed=1)
    props = scene.quadrig
    assert props.reweight == "covariance"  # the core's default
    props.reweight = "NONE"
    assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
    assert json.loads(props.results_json)["reweighting"] is None
    plain = qr.fitting.body_of(bpy.context, bpy.data.objects[props.last_rig])
    # A rig recorded before Marker Weights existed (no "reweight" in its
    # settings) is re-fitted unweighted, as it was fitted, not with today's
    # default weights.
    arm = bpy.data.objects[props.last_rig]
    record = json.loads(arm[qr.fitting.FIT_SETTINGS])
    assert record.pop("reweight") == "NONE"
    arm[qr.fitting.FIT_SETTINGS] = json.dumps(record)
    qr.fitting._BODIES.clear()
    refit = qr.fitting.body_of(bpy.context, arm)
    assert refit.skeleton["reweighting"] is None
    assert refit.skeleton["marker_rms"] == plain.skeleton["marker_rms"]
    props.method, props.reweight = "body", "covariance"
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    arm = bpy.data.objects[props.last_rig]
    rw = json.loads(props.results_json)["reweighting"]
    assert rw["kind"] == "covariance" and rw["rounds"] >= 1
    assert len(rw["objective"]) >= 2, rw  # a weighted round kept
    assert np.all(np.diff(rw["objective"]) <= 0.0), rw
    body = qr.fitting.body_of(bpy.context, arm)
    assert body.skeleton["reweighting"] == rw
    # The weights moved the skeleton: its markers' residuals differ.
    assert body.skeleton["marker_rms"] != plain.skeleton["marker_rms"]
    record = json.loads(arm[qr.fitting.FIT_SETTINGS])
    assert (record["method"], record["reweight"]) == ("body", "covariance")
    # The operator's own setting overrides the scene's.
    assert bpy.ops.quadrig.fit(reweight="huber") == {"FINISHED"}
    rw = json.loads(props.results_json)["reweighting"]
    assert rw["kind"] == "huber"


def test_subject_measurements_on_the_collection_reach_the_body_fit(scene, qr):
    """The subject's measurements the importer stores on a marker collection
    (``markers.SUBJECT_KEY``, from C3D PROCESSING) reach Skeleton: Body: a
    left knee width of 160 mm (the rule's proportion gives ≈ 95 mm here)
    puts the left knee centre ≈ 30 mm farther from LKNE (measured 22 Dec
    2026: 49.6 -> 81.1 mm), the right knee where it was (49.2 -> 49.1)."""
    import bpy

    coll = _humanoid_scene(qr, scene)
    frames = range(0, FRAMES, 10)

    def knee_to_kne(widths):
        assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
        arm = bpy.data.objects[scene.quadrig.last_rig]
        body = qr.fitting.body_of(bpy.context, arm)
        # The widths the rules took are recorded (Height is not one).
        assert body.skeleton["joint_widths"] == widths
        assert json.loads(scene.quadrig.results_json)["joint_widths"] == widths
        joints = body.animation(rate=100.0).joint_positions()
        names = list(body.skeleton["bones"])
        out = {}
        for side in "LR":
            kne = coll.objects[f"{side}KNE"]
            d = []
            for i in frames:
                scene.frame_set(1 + i)
                d.append(
                    np.linalg.norm(
                        np.array(kne.matrix_world.translation)
                        - joints[i, names.index(f"{side}_shank")]
                    )
                )
            out[side] = 1000.0 * float(np.mean(d))  # mm
        return out

    plain = knee_to_kne({})
    coll[qr.markers.SUBJECT_KEY] = {"LKneeWidth": 160.0, "Height": 1750.0}
    assert qr.markers.subject_of(coll) == {"LKneeWidth": 160.0, "Height": 1750.0}
    wide = knee_to_kne({"LKneeWidth": 160.0})
    assert wide["L"] > plain["L"] + 15.0, (plain, wide)
    assert abs(wide["R"] - plain["R"]) < 5.0, (plain, wide)


def test_marker_weights_are_not_sent_with_skeleton_segments(qr):
    """Marker Weights is a Body setting: on a take fitted by segments (the
    method ``resolve_method`` gives) it is not passed to the core (which
    would refuse it)."""
    s = qr.fitting.FitSettings(method="segments", reweight="covariance")
    assert qr.fitting.reweight_arg(s, "segments") is None
    assert qr.fitting.reweight_arg(s, "body") == "covariance"
    s.reweight = "NONE"
    assert qr.fitting.reweight_arg(s, "body") is None


def test_skeleton_auto_fits_a_full_body_set_as_a_body_and_a_cube_by_segments(scene, qr):
    """Skeleton: Auto (the default) is the core's rule: the humanoid's
    Plug-in Gait labels give one connected skeleton, the report says
    "one skeleton"; a collection of cube markers (no full-body set) gives
    the per-segment rig."""
    import bpy

    props = scene.quadrig
    assert props.method == "auto"
    _humanoid_scene(qr, scene)
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    arm = bpy.data.objects[props.last_rig]
    body = qr.fitting.body_of(bpy.context, arm)
    assert body.method == "body" and len(body.skeleton["bones"]) == 15
    assert arm.data.bones["L_shank"].use_connect
    report = json.loads(props.results_json)
    assert report["method"] == "body"
    assert report["skeleton"]["bones"] == body.skeleton["bones"]
    assert report["skeleton"]["bone_lengths"] == body.skeleton["bone_lengths"]
    line = qr.fitting.summary(props.results_json)
    assert line.startswith("one skeleton of 15 bones (marker set Plug-in Gait), "), line
    assert json.loads(arm[qr.fitting.FIT_SETTINGS])["method"] == "auto"

    cube = quadrig.synthetic_cube(frames=40, seed=1)
    labels = [f"cube_M{i:02d}" for i in range(cube["positions"].shape[1])]
    coll = qr.importer.create_marker_empties(
        bpy.context, "cube", labels, cube["positions"] * 0.01, 100.0, 1
    )
    props.source = coll
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    arm = bpy.data.objects[props.last_rig]
    assert qr.fitting.body_of(bpy.context, arm).method == "segments"
    assert json.loads(props.results_json)["method"] == "segments"
    assert qr.fitting.summary(props.results_json).startswith("by segments, 1 segments")


def _check_connected(scene, arm, anim, frames, start=1):
    """At every frame of ``frames`` (0-based, scene frame ``start + i``): each
    evaluated pose bone's head is the core's joint centre, a connected
    bone's head is its parent's tail, and every child's head sits on its
    parent's joint: at a point fixed in the parent bone's frame (the core's
    constant bone offset), within 1e-4 of the skeleton's size."""
    names = list(anim.names)
    joints = anim.joint_positions()
    size = float(np.linalg.norm(joints.max(axis=(0, 1)) - joints.min(axis=(0, 1))))
    tol = 1e-4 * size
    mw = np.array(arm.matrix_world)
    in_parent = {}
    for i in frames:
        scene.frame_set(start + i)
        for b, n in enumerate(names):
            pb = arm.pose.bones[n]
            head = mw[:3, :3] @ np.array(pb.head) + mw[:3, 3]
            assert np.linalg.norm(head - joints[i, b]) < tol, (n, i)
            if arm.data.bones[n].use_connect:
                assert np.linalg.norm(np.array(pb.head) - np.array(pb.parent.tail)) < tol, (n, i)
            if pb.parent is not None:
                m = np.array(pb.parent.matrix)  # parent bone frame -> armature space
                local = m[:3, :3].T @ (np.array(pb.head) - m[:3, 3])
                first = in_parent.setdefault(n, local)
                assert np.linalg.norm(local - first) < tol, (n, i, local, first)
    return names


def test_bind_character_binds_a_body_rig(scene, qr):
    """Skeleton: Body's meshes carry keyed shape keys (the bones with 4
    markers or more), and Bind Character binds a stand-in to the connected
    armature: its vertex groups are the bones, its keys the bones' soft
    tissue, and Blender's evaluated mesh is the core's ``Bound.evaluate``."""
    import bpy

    _humanoid_scene(qr, scene)
    assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
    (arm,) = _armatures(bpy)
    body = qr.fitting.body_of(bpy.context, arm)
    soft = body.skeleton["soft_bones"]
    assert soft
    for name in soft:
        keys = bpy.data.objects[name].data.shape_keys
        assert keys is not None and len(keys.key_blocks) == 18, name
        assert keys.animation_data.action is not None, name
    rest = scene.frame_start + 30
    scene.frame_set(rest)
    assert bpy.ops.quadrig.make_standin() == {"FINISHED"}
    obj = scene.quadrig.bind_mesh
    assert bpy.ops.quadrig.bind_character() == {"FINISHED"}
    rec = json.loads(obj["quadrig_bind"])
    assert set(rec["limit"]) == set(body.bind_names)
    assert {k.split(":")[0][3:] for k in rec["keys"]} <= set(soft)
    settings = qr.binding.BindSettings(rest_frame=rest)
    inp = qr.binding.prepare(bpy.context, obj, arm, body, settings)
    bound = qr.binding.run_core(body, inp, settings)
    size = float(np.linalg.norm(np.ptp(bound.evaluate(0), axis=0)))
    for f in (0, 30, 77, FRAMES - 1):
        scene.frame_set(scene.frame_start + f)
        got = world_vertices(bpy, obj)
        assert np.abs(got - bound.evaluate(f)).max() < 1e-4 * size, f


CMU_FRAMES = 300


def test_fit_rig_body_on_cmu_01_01_is_one_connected_armature(scene, qr, shared):
    """The CMU take imported with the add-on (41 markers at 120 Hz) and fitted
    with Skeleton: Body: the CMU marker set's 15 bones in one connected
    armature, every limb there, child heads on the parent's joint at every
    evaluated frame of the fitted range."""
    import bpy

    path = shared / "data" / "c3d" / "cmu_01_01.c3d"
    assert bpy.ops.quadrig.import_markers(filepath=str(path), segment_map=False) == {"FINISHED"}
    coll = scene.quadrig.source
    markers_before = {o.name for o in coll.all_objects}
    assert (scene.frame_start, scene.frame_end) == (40, 2790)  # the file's frame numbers
    start, end = scene.frame_start, scene.frame_start + CMU_FRAMES - 1
    scene.frame_end = end
    assert bpy.ops.quadrig.fit(method="body") == {"FINISHED"}
    (arm,) = _armatures(bpy)
    body = qr.fitting.body_of(bpy.context, arm)
    assert body.method == "body"
    assert body.skeleton["source"] == "marker set CMU"
    anim = body.animation(rate=scene.render.fps / scene.render.fps_base)
    assert anim.joint_positions().shape[0] == end - start + 1
    names = _check_connected(scene, arm, anim, range(end - start + 1), start=start)
    assert len(names) == 15
    assert set(names) == {b.name for b in arm.data.bones}
    roots = [b.name for b in arm.data.bones if b.parent is None]
    assert roots == ["pelvis"]
    for side in "LR":
        for limb in ("thigh", "shank", "foot", "upper_arm", "forearm", "hand"):
            assert f"{side}_{limb}" in names
        for n in (f"{side}_shank", f"{side}_forearm"):
            assert arm.data.bones[n].use_connect, n
    assert {o.name for o in coll.all_objects} == markers_before
