"""The glTF export binding: Body.export_gltf writes a valid-looking file of a
fitted rig (the Rust tests check the writer numerically and with the Khronos
validator); bad arguments raise ValueError."""

import json
import struct

import pytest
import quadrig
from helpers import demo_glb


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


def test_body_glb(tmp_path):
    """A fitted body's rig: one bone and one leaf joint per segment, one mesh
    node each; 17 morph targets per quadratic mesh (the free coefficients
    under the volume constraint), keyed at the capture's rate."""
    path = tmp_path / "leg.glb"
    body = demo_glb(path, up_axis="Z", frames=10, name="leg")
    doc = read_glb(path)
    n = len(body.segments)
    assert n == 3
    assert len(doc["nodes"]) == 3 * n
    assert doc["skins"][0]["joints"] == list(range(2 * n))
    names = [m["extras"]["targetNames"] for m in doc["meshes"]]
    free = [c for c in quadrig.COEFFICIENT_NAMES if c != "gamma_33"]
    assert names == [free] * n
    (anim,) = doc["animations"]
    assert anim["name"] == "leg"
    times = doc["accessors"][anim["samplers"][0]["input"]]
    assert times["count"] == 10 and times["max"] == [pytest.approx(9 / 100)]


def test_gltf_writes_bin(tmp_path):
    path = tmp_path / "demo model.gltf"
    demo_glb(path, up_axis="Y", frames=6)
    doc = json.loads(path.read_text())
    assert doc["buffers"][0]["uri"] == "demo%20model.bin"
    assert (tmp_path / "demo model.bin").stat().st_size == doc["buffers"][0]["byteLength"]


def test_bad_arguments(tmp_path):
    body = demo_glb(tmp_path / "ok.glb", frames=6)
    with pytest.raises(ValueError, match="^up_axis: expected one of 'Z', 'Y', got 'X'"):
        body.export_gltf(str(tmp_path / "a.glb"), up_axis="X")
    with pytest.raises(ValueError, match=r"\.glb or \.gltf"):
        body.export_gltf(str(tmp_path / "a.fbx"))
    with pytest.raises(OSError):
        body.export_gltf(str(tmp_path / "missing" / "a.glb"))
