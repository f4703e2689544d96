"""The rig writer in real bpy: a synthetic rig dict (contract B, built in
numpy) written by ``rigwriter.write_rig``, then read back from Blender's own
evaluation (frame_set + evaluated mesh)."""

import json

import numpy as np
import pytest
from helpers import world_vertices

TOL = 1e-6


def _source(bpy, scene, name="markers"):
    coll = bpy.data.collections.new(name)
    scene.collection.children.link(coll)
    return coll


def _counts(bpy):
    d = bpy.data
    return {
        k: len(getattr(d, k))
        for k in ("objects", "meshes", "armatures", "actions", "collections", "shape_keys")
    }


def _check_motion(bpy, scene, rig, rigdata, start):
    for i in range(rig["frames"]):
        scene.frame_set(start + i)
        arm = bpy.data.objects[f"{rig['name']}_rig"]
        for b in rig["bones"]:
            got = np.array(arm.pose.bones[b["name"]].matrix)
            np.testing.assert_allclose(got, b["pose"][i], atol=TOL, err_msg=b["name"])
        for m in rig["meshes"]:
            got = world_vertices(bpy, bpy.data.objects[m["name"]])
            np.testing.assert_allclose(
                got, rigdata.world(rig, m, i), atol=TOL, err_msg=f"{m['name']} frame {i}"
            )


def test_rig_matches_contract_formula(scene, qr, rigdata):
    import bpy

    rig = rigdata.rig()
    src = _source(bpy, scene)
    scene.frame_start = 11
    arm = qr.rigwriter.write_rig(bpy.context, rig, rigdata.report(rig), src, "fit-1")
    assert arm.name == "markers_rig" and arm.type == "ARMATURE"
    assert "markers_rig" in bpy.data.collections
    assert arm["quadrig_fit_id"] == "fit-1"
    assert json.loads(arm["quadrig_report"])["root"] == "pelvis"
    # Bones: rest matrices, lengths, parents, no connection.
    for b in rig["bones"]:
        bone = arm.data.bones[b["name"]]
        np.testing.assert_allclose(np.array(bone.matrix_local), b["rest"], atol=TOL)
        assert bone.length == pytest.approx(np.linalg.norm(b["tail"] - b["head"]), abs=TOL)
        assert not bone.use_connect
        assert arm.pose.bones[b["name"]].rotation_mode == "QUATERNION"
    assert arm.data.bones["thigh"].parent.name == "pelvis"
    assert arm.data.bones["pelvis"].parent is None
    # Hinge: a Limit Rotation locking local Y and Z, muted by default.
    c = arm.pose.bones["thigh"].constraints["QuadRig hinge"]
    assert c.type == "LIMIT_ROTATION" and c.owner_space == "LOCAL"
    assert c.use_limit_y and c.use_limit_z and not c.use_limit_x and c.mute
    assert not arm.pose.bones["pelvis"].constraints
    # Meshes: parenting, shape keys with sliders, error property.
    for m in rig["meshes"]:
        obj = bpy.data.objects[m["name"]]
        assert obj.parent == arm and obj.parent_type == "BONE"
        assert obj.parent_bone == rig["bones"][m["bone"]]["name"]
        assert len(obj.data.vertices) == len(m["vertices"])
        assert len(obj.data.polygons) == len(m["faces"])
        kbs = obj.data.shape_keys.key_blocks
        assert [k.name for k in kbs] == ["Basis", *m["key_names"]]
        for k, name in enumerate(m["key_names"]):
            assert kbs[name].slider_min == pytest.approx(m["key_min"][k], abs=1e-6)
            assert kbs[name].slider_max == pytest.approx(m["key_max"][k], abs=1e-6)
        assert obj["quadrig_error_percent"] == pytest.approx(
            rigdata.report(rig)["segments"][m["name"]]["error_percent"]
        )
    _check_motion(bpy, scene, rig, rigdata, 11)


def test_rig_fcurves_are_linear_and_cover_every_frame(scene, qr, rigdata):
    import bpy

    rig = rigdata.rig(frames=7)
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, _source(bpy, scene), "fit-1")
    bag = qr.markers.channelbag(arm)
    curves = list(bag.fcurves)
    assert len(curves) == 2 * (3 + 4)
    for fc in curves:
        assert len(fc.keyframe_points) == 7
        assert {k.interpolation for k in fc.keyframe_points} == {"LINEAR"}
    key = bpy.data.objects["thigh"].data.shape_keys
    assert len(qr.markers.channelbag(key).fcurves) == 3


def test_rerun_replaces_rig_and_leaves_user_data(scene, qr, rigdata):
    import bpy

    src = _source(bpy, scene)
    marker = bpy.data.objects.new("pelvis_M0", None)
    src.objects.link(marker)
    marker.location = (1, 2, 3)
    cube_me = bpy.data.meshes.new("user_mesh")
    cube_me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    cube = bpy.data.objects.new("user_obj", cube_me)
    scene.collection.objects.link(cube)
    cube.shape_key_add(name="Basis")
    before = _counts(bpy)

    rig = rigdata.rig()
    qr.rigwriter.write_rig(bpy.context, rig, rigdata.report(rig), src, "fit-1")
    after_first = _counts(bpy)
    assert after_first["objects"] == before["objects"] + 3
    assert after_first["armatures"] == before["armatures"] + 1
    assert after_first["shape_keys"] == before["shape_keys"] + 2
    # A different rig for the same source (other seed, more frames) replaces it.
    rig2 = rigdata.rig(frames=6, seed=3)
    qr.rigwriter.write_rig(bpy.context, rig2, rigdata.report(rig2), src, "fit-1")
    assert _counts(bpy) == after_first
    assert bpy.data.objects["markers_rig"].name == "markers_rig"
    assert "markers_rig.001" not in bpy.data.objects and "pelvis.001" not in bpy.data.objects
    _check_motion(bpy, scene, rig2, rigdata, scene.frame_start)
    # User data untouched.
    assert tuple(marker.location) == (1, 2, 3) and marker.name in src.objects
    assert cube.name == "user_obj" and cube.data.shape_keys is not None
    # Another source (other fit id) gets its own rig; removing one leaves the other.
    src2 = _source(bpy, scene, "other")
    qr.rigwriter.write_rig(bpy.context, rigdata.rig(name="other"), {}, src2, "fit-2")
    assert "other_rig" in bpy.data.objects and "markers_rig" in bpy.data.objects
    assert qr.rigwriter.remove_rig("fit-1") == 3
    assert qr.rigwriter.remove_rig("fit-2") == 3
    assert _counts(bpy) == {**before, "collections": before["collections"] + 1}


def test_large_weights_are_rescaled_into_slider_range(scene, qr, rigdata):
    import bpy

    rig = rigdata.rig()
    m = rig["meshes"][1]
    m["weights"][:, 2] *= 12.0  # beyond Blender's [-10, 10] slider range
    m["key_min"][2], m["key_max"][2] = -40.0, 40.0
    qr.rigwriter.write_rig(bpy.context, rig, {}, _source(bpy, scene), "fit-1")
    kb = bpy.data.objects["thigh"].data.shape_keys.key_blocks["gamma_13"]
    assert kb.slider_min == pytest.approx(-10.0) and kb.slider_max == pytest.approx(10.0)
    _check_motion(bpy, scene, rig, rigdata, scene.frame_start)


def test_bad_rig_dict_writes_nothing(scene, qr, rigdata):
    import bpy

    rig = rigdata.rig()
    rig["meshes"][0]["weights"] = rig["meshes"][0]["weights"][:, :2]
    before = _counts(bpy)
    with pytest.raises(ValueError, match="weights"):
        qr.rigwriter.write_rig(bpy.context, rig, {}, _source(bpy, scene), "fit-1")
    assert _counts(bpy)["objects"] == before["objects"]
    assert _counts(bpy)["armatures"] == before["armatures"]


def test_enforce_hinge_limits_toggle(scene, qr, rigdata):
    import bpy

    arm = qr.rigwriter.write_rig(bpy.context, rigdata.rig(), {}, _source(bpy, scene), "f")
    qr.rigwriter.set_hinge_limits(arm, True)
    assert not arm.pose.bones["thigh"].constraints["QuadRig hinge"].mute
    qr.rigwriter.set_hinge_limits(arm, False)
    assert arm.pose.bones["thigh"].constraints["QuadRig hinge"].mute


def test_save_and_reopen_keeps_rig(scene, qr, rigdata, tmp_path):
    import bpy

    rig = rigdata.rig()
    scene.frame_start = 3
    qr.rigwriter.write_rig(bpy.context, rig, rigdata.report(rig), _source(bpy, scene), "fit-1")
    path = str(tmp_path / "rig.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert "markers_rig" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    arm = bpy.data.objects["markers_rig"]
    assert [b.name for b in arm.data.bones] == ["pelvis", "thigh"]
    kbs = bpy.data.objects["pelvis"].data.shape_keys.key_blocks
    assert [k.name for k in kbs] == ["Basis", "gamma_11", "gamma_12", "gamma_13"]
    _check_motion(bpy, bpy.context.scene, rig, rigdata, 3)


@pytest.mark.parametrize("axis", ["+Y", "-Y", "+Z", "-Z", "+X"])
def test_rest_matrix_round_trips_along_axes(scene, qr, rigdata, axis):
    """Bones along the axes (where Blender's head/tail/roll has special cases)
    keep their rest matrix exactly, including the twist about the bone."""
    import bpy
    from mathutils import Matrix, Vector

    y = Vector(
        {"+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1), "+X": (1, 0, 0)}[
            axis
        ]
    )
    twist = Matrix.Rotation(0.7, 4, "Y")
    align = Vector((0, 1, 0)).rotation_difference(y).to_matrix().to_4x4()
    if axis == "-Y":
        align = Matrix.Rotation(np.pi, 4, "X")
    rest = np.array(Matrix.Translation((0.2, 0.1, 0.3)) @ align @ twist)
    rig = rigdata.rig(frames=2)
    rig["bones"][0]["rest"] = rest
    rig["bones"][0]["head"] = rest[:3, 3]
    rig["bones"][0]["tail"] = rest[:3, 3] + 0.35 * rest[:3, 1]
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, _source(bpy, scene), "f")
    np.testing.assert_allclose(np.array(arm.data.bones["pelvis"].matrix_local), rest, atol=TOL)


def test_failure_half_way_keeps_the_old_rig(scene, qr, rigdata, monkeypatch):
    import bpy

    src = _source(bpy, scene)
    rig = rigdata.rig()
    qr.rigwriter.write_rig(bpy.context, rig, rigdata.report(rig), src, "fit-1")
    names = {k: sorted(x.name for x in getattr(bpy.data, k)) for k in _counts(bpy)}
    real = qr.rigwriter._write_mesh

    def fail_on_second(*a):
        if a[2]["name"] == "thigh":
            raise RuntimeError("disk full")
        return real(*a)

    monkeypatch.setattr(qr.rigwriter, "_write_mesh", fail_on_second)
    with pytest.raises(RuntimeError, match="disk full"):
        qr.rigwriter.write_rig(bpy.context, rigdata.rig(seed=5), {}, src, "fit-1")
    assert {k: sorted(x.name for x in getattr(bpy.data, k)) for k in _counts(bpy)} == names
    _check_motion(bpy, scene, rig, rigdata, scene.frame_start)
