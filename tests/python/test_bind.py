"""Body.bind / Body.deformation_at (#15) through the Python module: a
cylinder mesh on the synthetic leg whose vertices include the markers' rest
positions reproduces the core's marker reconstruction when its basis,
keys and the rig's bones are applied in numpy; compressed keys stay within
their residual; no vertex exceeds the far-field bound; bad input raises a
ValueError naming the argument."""

import numpy as np
import pytest
import quadrig

REST = 23


@pytest.fixture(scope="module")
def leg():
    c = quadrig.synthetic_chain(kind="leg", frames=150, soft_tissue_mm=15.0, noise=0.1, seed=4)
    body = quadrig.fit_body(c["positions"], c["labels"], units="mm")
    pos = c["positions"].reshape(-1, 3)
    pos = pos[~np.isnan(pos).any(axis=1)]
    size = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0)))
    return body, size


def world(fit, frame, local):
    return local @ fit.rotations[frame].T + fit.translations[frame]


def cylinder(body):
    """Per segment a cylinder around its markers (2x the box length, 1.5x
    the markers' radius) plus the rest-shape markers, world at REST, one-hot
    weights. Returns vertices, weights, first marker vertex per segment."""
    names = body.segment_names
    verts, weights, first = [], [], []
    n = 0
    for s, name in enumerate(names):
        fit = body.segments[name]
        rest = fit.rest_shape
        lo, hi = rest.min(axis=0), rest.max(axis=0)
        ax = int(np.argmax(hi - lo))
        u, w = (ax + 1) % 3, (ax + 2) % 3
        c = (lo + hi) / 2
        r = 1.5 * np.max(np.hypot(rest[:, u] - c[u], rest[:, w] - c[w]))
        t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
        rings = []
        for a in np.linspace(-1, 1, 13) * (hi[ax] - lo[ax]):
            p = np.tile(c, (len(t), 1))
            p[:, ax] += a
            p[:, u] += r * np.cos(t)
            p[:, w] += r * np.sin(t)
            rings.append(p)
        local = np.vstack(rings + [rest])
        first.append(n + len(local) - len(rest))
        n += len(local)
        verts.append(world(fit, REST, local))
        wt = np.zeros((len(local), len(names)))
        wt[:, s] = 1.0
        weights.append(wt)
    return np.vstack(verts), np.vstack(weights), first


def skinned(body, bound, frame):
    """basis + values @ offsets, then linear-blend skinning with the rig's
    bone matrices (pose · rest⁻¹) — what Blender's shape keys and armature
    modifier compute."""
    rig = body.rig()
    bones = {b["name"]: b for b in rig["bones"]}
    weights = bound_weights[id(bound)]
    p = bound.basis + np.tensordot(bound.values[frame], bound.offsets.astype(np.float64), 1)
    out = np.zeros_like(p)
    for s, seg in enumerate(bound.segments):
        b = bones[bound.bone_of[seg]]
        a = b["pose"][frame] @ np.linalg.inv(b["rest"])
        out += weights[:, s : s + 1] * (p @ a[:3, :3].T + a[:3, 3])
    return out


bound_weights = {}


def test_exact_keys_reproduce_the_marker_reconstruction(leg):
    body, size = leg
    v, w, first = cylinder(body)
    b = body.bind(v, w, REST, compress=False)
    bound_weights[id(b)] = w
    ns = len(body.segment_names)
    assert b.segments == body.segment_names
    assert len(b.keys) == 18 * ns
    assert b.keys[:2] == [f"{b.segments[0]}:gamma_11", f"{b.segments[0]}:gamma_12"]
    assert f"{b.segments[0]}:gamma_33" in b.keys
    assert b.key_segment == [s for s in range(ns) for _ in range(18)]
    assert b.offsets.shape == (18 * ns, len(v), 3) and b.offsets.dtype == np.float32
    assert b.values.shape == (body.frames, 18 * ns)
    assert set(b.residual.values()) == {0.0}
    assert b.components == {s: 18 for s in b.segments}
    worst = 0.0
    for i in range(0, body.frames, 7):
        got = skinned(body, b, i)
        core = b.evaluate(i)
        assert np.abs(got - core).max() < 1e-4 * size
        for s, name in enumerate(body.segment_names):
            fit = body.segments[name]
            rec = fit.reconstruction[i]
            k = first[s]
            worst = max(worst, np.abs(got[k : k + len(rec)] - rec).max() / size)
    assert worst < 1e-4, worst
    # The soft tissue is really there: the markers leave their rigid positions.
    thigh = body.segments["thigh"]
    k = first[body.segment_names.index("thigh")]
    off = [
        np.abs(b.evaluate(i)[k : k + len(thigh.rest_shape)] - world(thigh, i, thigh.rest_shape))
        for i in range(body.frames)
    ]
    assert np.max(off) > 1.0


def test_compressed_keys_and_far_field(leg):
    body, _ = leg
    v, w, _ = cylinder(body)
    exact = body.bind(v, w, REST, compress=False)
    b = body.bind(v, w, REST, energy=0.99)
    assert all(k.split(":")[1].startswith("pc") for k in b.keys)
    assert sum(b.components.values()) == len(b.keys) < len(exact.keys)
    for s, seg in enumerate(b.segments):
        assert b.residual[seg] <= 0.01 + 1e-12
        ks = [k for k, ks in enumerate(b.key_segment) if ks == s]
        ke = [k for k, ks in enumerate(exact.key_segment) if ks == s]
        xe = np.einsum("fk,kvc->fvc", exact.values[:, ke], exact.offsets[ke].astype(np.float64))
        xc = np.einsum("fk,kvc->fvc", b.values[:, ks], b.offsets[ks].astype(np.float64))
        left = np.sum((xe - xc) ** 2) / np.sum(xe**2)
        assert abs(left - b.residual[seg]) < 1e-4, (seg, left, b.residual[seg])
        assert np.abs(b.values[:, ks]).max() == pytest.approx(1.0)
    limit = np.array([b.limit[s] for s in b.segments])
    bound = (w > 0) @ limit  # one-hot weights: the segment's limit
    m = exact.max_displacement()
    assert np.all(m <= bound * (1 + 1e-9))
    d = np.stack([np.linalg.norm(exact.displacement(i), axis=1) for i in range(body.frames)])
    assert np.allclose(d.max(axis=0), m)
    free = body.bind(v, w, REST, compress=False, attenuate=False)
    assert np.max(free.max_displacement() / bound) > 1.5


def test_deformation_at_is_the_model_displacement(leg):
    body, size = leg
    names = body.segment_names
    fit = body.segments["shank"]
    pts = world(fit, REST, fit.rest_shape)
    w = np.zeros((len(pts), len(names)))
    w[:, names.index("shank")] = 1.0
    frames = [0, 40, 149]
    d = body.deformation_at(pts, w, frames, rest_frame=REST)
    assert d.shape == (3, len(pts), 3)
    for n, i in enumerate(frames):
        want = fit.reconstruction[i] - world(fit, i, fit.rest_shape)
        assert np.abs(d[n] - want).max() < 1e-6 * size
    assert body.deformation_at(pts, w, rest_frame=REST).shape == (body.frames, len(pts), 3)


def test_progress_and_cancel(leg):
    body, _ = leg
    v, w, _ = cylinder(body)
    seen = []
    body.bind(v, w, REST, progress=seen.append)
    assert seen == pytest.approx([1 / 3, 2 / 3, 1.0])
    with pytest.raises(quadrig.Cancelled):
        body.bind(v, w, REST, progress=lambda f: False)
    with pytest.raises(ZeroDivisionError):
        body.bind(v, w, REST, progress=lambda f: 1 / 0)


@pytest.mark.parametrize(
    ("change", "error", "start"),
    [
        (lambda v, w: (v[:, :2], w, REST), ValueError, "vertices: expected shape (rows, 3)"),
        (lambda v, w: (v.tolist(), w, REST), TypeError, "vertices: expected a numpy array"),
        (
            lambda v, w: (np.where(np.arange(len(v))[:, None] == 4, np.nan, v), w, REST),
            ValueError,
            "vertices: row 4",
        ),
        (lambda v, w: (v, w[:, :2], REST), ValueError, "weights: expected shape"),
        (lambda v, w: (v, w * 0.5, REST), ValueError, "weights: row 0 sums to 0.5"),
        (lambda v, w: (v, -w, REST), ValueError, "weights: vertex 0"),
        (lambda v, w: (v, w, 150), ValueError, "rest_frame: 150 is out of range"),
        (lambda v, w: (v, w, -1), ValueError, "rest_frame:"),
        (lambda v, w: (v + 1e6, w, REST), ValueError, "vertices: no vertex lies within reach"),
        (lambda v, w: (v, w * 0.0, REST), ValueError, "weights: every row is 0"),
    ],
)
def test_bad_input_names_the_argument(leg, change, error, start):
    body, _ = leg
    v, w, _ = cylinder(body)
    args = change(v, w)
    with pytest.raises(error) as e:
        body.bind(*args)
    assert str(e.value).startswith(start), str(e.value)


def test_bad_options(leg):
    body, _ = leg
    v, w, _ = cylinder(body)
    with pytest.raises(ValueError, match="^energy:"):
        body.bind(v, w, REST, energy=1.5)
    with pytest.raises(TypeError, match="^compress:"):
        body.bind(v, w, REST, compress=1)
    with pytest.raises(TypeError, match="^progress:"):
        body.bind(v, w, REST, progress=3)
    b = body.bind(v, w, REST)
    with pytest.raises(ValueError, match="^frame: 150 is out of range"):
        b.displacement(150)
    with pytest.raises(ValueError, match="^points:"):
        body.deformation_at(v[:, :2], w)
    with pytest.raises(ValueError, match="^frames\\[1\\]"):
        body.deformation_at(v, w, [0, -2])


def read_glb_full(path):
    """(document, binary chunk) of a .glb."""
    import json
    import struct

    data = path.read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    blen = struct.unpack_from("<I", data, 20 + jlen)[0]
    return doc, data[28 + jlen : 28 + jlen + blen]


_DTYPES = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def accessor(doc, bin_, i):
    """An accessor as a float64 / int array (count, width), sparse included."""
    a = doc["accessors"][i]
    width, n = _WIDTH[a["type"]], a["count"]

    def view(v, dtype, count):
        bv = doc["bufferViews"][v]
        off = bv.get("byteOffset", 0)
        return np.frombuffer(bin_, dtype, count, off)

    dtype = _DTYPES[a["componentType"]]
    if "bufferView" in a:
        out = view(a["bufferView"], dtype, n * width).reshape(n, width).astype(np.float64)
    else:
        out = np.zeros((n, width))
    if "sparse" in a:
        sp = a["sparse"]
        idx = view(
            sp["indices"]["bufferView"], _DTYPES[sp["indices"]["componentType"]], sp["count"]
        )
        out[idx] = view(sp["values"]["bufferView"], dtype, sp["count"] * width).reshape(-1, width)
    return out


def quat(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def gltf_vertices(doc, bin_, key):
    """Skinned + morphed vertices of the one skinned mesh at keyframe `key`."""
    nodes = doc["nodes"]
    trs = [[n.get("translation", [0, 0, 0]), n.get("rotation", [0, 0, 0, 1])] for n in nodes]
    morph = None
    anim = doc["animations"][0]
    for ch in anim["channels"]:
        out = accessor(doc, bin_, anim["samplers"][ch["sampler"]]["output"])
        node, path = ch["target"]["node"], ch["target"]["path"]
        if path == "translation":
            trs[node][0] = out[key]
        elif path == "rotation":
            trs[node][1] = out[key]
        elif path == "weights":
            morph = out[:, 0].reshape(-1, len(doc["meshes"][nodes[node]["mesh"]]["weights"]))[key]
    world = {}

    def walk(i, parent):
        m = np.eye(4)
        m[:3, :3] = quat(trs[i][1])
        m[:3, 3] = trs[i][0]
        world[i] = parent @ m
        for c in nodes[i].get("children", []):
            walk(c, world[i])

    for i in doc["scenes"][0]["nodes"]:
        walk(i, np.eye(4))
    (node,) = [n for n in nodes if "skin" in n]
    skin = doc["skins"][node["skin"]]
    ibm = accessor(doc, bin_, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    jm = np.stack([world[j] @ ibm[k] for k, j in enumerate(skin["joints"])])
    prim = doc["meshes"][node["mesh"]]["primitives"][0]
    p = accessor(doc, bin_, prim["attributes"]["POSITION"])
    for k, t in enumerate(prim.get("targets", [])):
        p = p + morph[k] * accessor(doc, bin_, t["POSITION"])
    blend = np.zeros((len(p), 4, 4))
    s = 0
    while f"JOINTS_{s}" in prim["attributes"]:
        j = accessor(doc, bin_, prim["attributes"][f"JOINTS_{s}"]).astype(int)
        w = accessor(doc, bin_, prim["attributes"][f"WEIGHTS_{s}"])
        for c in range(4):
            blend += w[:, c, None, None] * jm[j[:, c]]
        s += 1
    return np.einsum("vij,vj->vi", blend[:, :3], np.c_[p, np.ones(len(p))])


def test_export_gltf_reproduces_evaluate(leg, tmp_path):
    """The written file, evaluated from its own accessors (skin, sparse
    morph targets, animation), gives Bound.evaluate in metres and Y-up."""
    body, _ = leg
    v, w, _ = cylinder(body)
    w[::4] = 0.0  # not deformed: bound to the static common root
    b = body.bind(v, w, REST)
    faces = np.array([[0, 1, 20], [1, 21, 20]], dtype=np.int32)
    path = tmp_path / "character.glb"
    b.export_gltf(path, faces=faces, name="leg", rate=50.0)
    doc, bin_ = read_glb_full(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["meshes"][0]["extras"]["targetNames"] == b.keys
    assert len(prim["targets"]) == len(b.keys) and prim.get("mode", 4) == 4
    assert accessor(doc, bin_, prim["indices"]).ravel().tolist() == faces.ravel().tolist()
    c = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # Z up -> Y up
    times = accessor(doc, bin_, doc["animations"][0]["samplers"][0]["input"])[:, 0]
    assert times[1] == pytest.approx(1 / 50.0)
    for i in (0, REST, 149):
        got = gltf_vertices(doc, bin_, i)
        want = b.evaluate(i) @ c.T * 0.001
        assert np.abs(got - want).max() < 1e-6, i
    with pytest.raises(ValueError, match="^faces: face 0"):
        b.export_gltf(path, faces=np.array([[0, 1, len(v)]]))
    with pytest.raises(TypeError, match="^faces:"):
        b.export_gltf(path, faces=faces.astype(float))
    with pytest.raises(ValueError, match="^rate:"):
        b.export_gltf(path, rate=0.0)
    with pytest.raises(ValueError, match="glb or .gltf"):
        b.export_gltf(tmp_path / "x.obj")
