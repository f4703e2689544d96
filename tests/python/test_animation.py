"""quadrig.Animation: construction from numpy arrays, forward kinematics
against an independent numpy implementation, the connected rig dict, BVH
and glTF writing, and clear errors for bad input."""

import json
import struct

import numpy as np
import pytest
import quadrig
from helpers import articulated_arrays, articulated_markers


def _rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _fk(a):
    """World joint positions (F, B, 3) by the contract's formula, in numpy."""
    f, b = a["rotations"].shape[:2]
    out = np.zeros((f, b, 3))
    for i in range(f):
        rs, ts = [], []
        for k in range(b):
            r = _rot(a["rotations"][i, k])
            p = a["parents"][k]
            if p is None:
                rs.append(r)
                ts.append(a["root_translation"][i])
            else:
                ts.append(ts[p] + rs[p] @ a["offsets"][k])
                rs.append(rs[p] @ r)
            out[i, k] = ts[k]
    return out


def test_properties_and_forward_kinematics():
    a = articulated_arrays(frames=9)
    anim = quadrig.Animation(**a, rate=50.0, units="m")
    assert anim.names == a["names"] and anim.parents == a["parents"]
    assert anim.joints == a["joints"] and anim.frames == 9 and anim.rate == 50.0
    assert anim.units == "m" and anim.valid == [True] * 9
    np.testing.assert_array_equal(anim.offsets, a["offsets"])
    np.testing.assert_array_equal(anim.tails, a["tails"])
    np.testing.assert_array_equal(anim.rotations, a["rotations"])
    np.testing.assert_array_equal(anim.root_translation, a["root_translation"])
    np.testing.assert_allclose(anim.axes[[5, 8, 11]], a["axes"][[5, 8, 11]], atol=1e-15)
    np.testing.assert_allclose(anim.joint_positions(), _fk(a), atol=1e-12)
    poses = anim.world_poses()
    assert poses.shape == (9, 12, 4, 4)
    np.testing.assert_allclose(poses[:, :, :3, 3], _fk(a), atol=1e-12)
    np.testing.assert_allclose(poses[3, 4, :3, :3] @ poses[3, 4, :3, :3].T, np.eye(3), atol=1e-12)


def test_rig_dict_is_connected_and_on_the_joints():
    a = articulated_arrays(frames=6)
    anim = quadrig.Animation(**a, units="m")
    rig = anim.rig(name="body", markers=articulated_markers())
    assert rig["name"] == "body" and rig["frames"] == 6 and rig["unit_to_metres"] == 1.0
    bones = rig["bones"]
    connected = [b["name"] for b in bones if b["connected"]]
    assert connected == ["spine", "chest", "head", "forearm_l", "shank_r", "foot_r", "shank_l"]
    p = anim.joint_positions()
    for k, b in enumerate(bones):
        assert (b["basis_location"] is None) == b["connected"]
        np.testing.assert_allclose(b["pose"][:, :3, 3], p[:, k], atol=1e-12)
        if b["parent"] is not None and not b["connected"]:
            np.testing.assert_allclose(b["basis_location"], 0.0, atol=1e-12)
    assert [m["name"] for m in rig["meshes"]] == ["pelvis", "thigh_r", "shank_r", "thigh_l"]
    assert all(not m["key_names"] for m in rig["meshes"])
    # Units: mm without unit_to_metres is fine when units are given.
    assert quadrig.Animation(**a, units="mm").rig()["unit_to_metres"] == 0.001
    with pytest.raises(ValueError, match="unit_to_metres"):
        quadrig.Animation(**a).rig()


def test_write_bvh_and_gltf(tmp_path):
    a = articulated_arrays(frames=5)
    anim = quadrig.Animation(**a, rate=60.0)
    path = tmp_path / "walk.bvh"
    anim.write_bvh(path, up_axis="Z", scale=100.0, order="ZYX")
    text = path.read_text()
    assert text.startswith("HIERARCHY\nROOT pelvis\n")
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" in text
    assert "Frames: 5\nFrame Time: 0.016666666666666666\n" in text
    first = [float(v) for v in text.splitlines()[-5].split()]
    t = a["root_translation"][0] * 100.0
    np.testing.assert_allclose(first[:3], [t[0], t[2], -t[1]], atol=1e-12)
    glb = tmp_path / "walk.glb"
    anim.export_gltf(glb, name="walk", markers=articulated_markers(), unit_to_metres=1.0)
    data = glb.read_bytes()
    (n,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + n])
    nodes = doc["nodes"]
    idx = {}
    for k, nd in enumerate(nodes):  # bone nodes come first (mesh nodes share names)
        idx.setdefault(nd["name"], k)
    assert nodes[idx["shank_r"]]["name"] == "shank_r"
    assert idx["foot_r"] in nodes[idx["shank_r"]]["children"]
    assert idx["spine"] in nodes[idx["pelvis"]]["children"]


def test_bad_input_names_what_is_wrong(tmp_path):
    a = articulated_arrays(frames=4)
    bad = dict(a, rotations=a["rotations"].copy())
    bad["rotations"][2, 8] = np.nan
    with pytest.raises(ValueError, match=r"'shank_r' at frame 2"):
        quadrig.Animation(**bad)
    with pytest.raises(ValueError, match="rotations: expected shape"):
        quadrig.Animation(**dict(a, rotations=a["rotations"][:, :5]))
    with pytest.raises(ValueError, match="root_translation"):
        quadrig.Animation(**dict(a, root_translation=a["root_translation"][:2]))
    with pytest.raises(ValueError, match="axes: bone 5"):
        quadrig.Animation(**dict(a, axes=None))
    with pytest.raises(ValueError, match="joints: bone 3"):
        quadrig.Animation(**dict(a, joints=[*a["joints"][:3], "ball", *a["joints"][4:]]))
    with pytest.raises(ValueError, match="no bones"):
        quadrig.Animation(
            [], [], [], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((2, 0, 4)), np.zeros((2, 3))
        )
    with pytest.raises(ValueError, match="'spine'"):
        quadrig.Animation(**dict(a, parents=[None, 3, *a["parents"][2:]]))
    with pytest.raises(TypeError, match="names"):
        quadrig.Animation(**dict(a, names="pelvis"))
    anim = quadrig.Animation(**a)
    target = tmp_path / "x.bvh"
    target.write_text("earlier")
    with pytest.raises(ValueError, match="scale"):
        anim.write_bvh(target, scale=0.0)
    with pytest.raises(ValueError, match="up_axis"):
        anim.write_bvh(target, up_axis="X")
    with pytest.raises(ValueError, match="order"):
        anim.write_bvh(target, order="zxy")
    assert target.read_text() == "earlier"
    with pytest.raises(ValueError, match='"nowhere"'):
        anim.rig(markers=[("M", "nowhere", np.zeros(3))], unit_to_metres=1.0)
    with pytest.raises(ValueError, match=r"markers\[0\] offset"):
        anim.rig(markers=[("M", "pelvis", np.zeros(2))], unit_to_metres=1.0)


def test_bvh_is_staged_with_the_other_outputs(tmp_path):
    from quadrig import outputs

    anim = quadrig.Animation(**articulated_arrays(frames=3))
    out = tmp_path / "take"
    out.mkdir()
    (out / "rig.bvh").write_text("earlier")
    with outputs.Staging(out) as stage, pytest.raises(ValueError, match="scale"):
        stage.path("report.json").write_text("{}")
        outputs.stage_bvh(stage, anim, scale=-1.0)
        stage.commit()
    assert (out / "rig.bvh").read_text() == "earlier" and not (out / "report.json").exists()
    with outputs.Staging(out) as stage:
        stage.path("report.json").write_text("{}")
        written = outputs.stage_bvh(stage, anim, up_axis="Y")
        assert written.name == "rig.bvh"
        stage.commit()
    assert (out / "rig.bvh").read_text().startswith("HIERARCHY\nROOT pelvis\n")
    assert (out / "report.json").exists()
