"""The glTF export binding: quadrig._core._export_demo_gltf writes a valid-looking
file of the demo rig (the Rust tests check it numerically and with the Khronos
validator); bad arguments raise ValueError."""

import json
import struct

import pytest
from quadrig import _core


def read_glb(path):
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON" and jlen % 4 == 0
    doc = json.loads(data[20 : 20 + jlen])
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert btype == b"BIN\0" and blen >= doc["buffers"][0]["byteLength"]
    return doc


def test_demo_glb(tmp_path):
    path = tmp_path / "demo.glb"
    _core._export_demo_gltf(str(path), up_axis="Z", frames=10)
    doc = read_glb(path)
    # 3 bones + 3 leaf joints + 3 mesh nodes; joints are bones and leaves.
    assert len(doc["nodes"]) == 9
    assert doc["skins"][0]["joints"] == list(range(6))
    names = [m["extras"]["targetNames"] for m in doc["meshes"]]
    assert names == [
        ["pelvis_key0", "pelvis_key1"],
        ["thigh_key0", "thigh_key1", "thigh_key2"],
        ["shank_key0"],
    ]
    (anim,) = doc["animations"]
    assert anim["name"] == "demo"
    # 2 channels per bone, 1 stretch, 3 morph-weight channels.
    assert len(anim["channels"]) == 3 * 2 + 1 + 3
    times = doc["accessors"][anim["samplers"][0]["input"]]
    assert times["count"] == 10 and times["max"] == [pytest.approx(0.09)]


def test_demo_gltf_writes_bin(tmp_path):
    path = tmp_path / "demo model.gltf"
    _core._export_demo_gltf(path, up_axis="Y")
    doc = json.loads(path.read_text())
    assert doc["buffers"][0]["uri"] == "demo%20model.bin"
    assert (tmp_path / "demo model.bin").stat().st_size == doc["buffers"][0]["byteLength"]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="^up_axis: expected one of 'Z', 'Y', got 'X'"):
        _core._export_demo_gltf(str(tmp_path / "a.glb"), up_axis="X")
    with pytest.raises(ValueError, match=r"\.glb or \.gltf"):
        _core._export_demo_gltf(str(tmp_path / "a.fbx"))
    with pytest.raises(OSError):
        _core._export_demo_gltf(str(tmp_path / "missing" / "a.glb"))
