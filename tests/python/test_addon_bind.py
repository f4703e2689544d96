"""Bind Character (issue #15) in real bpy.

The writer (``binding.write``) is tested on its own with a core result made
here in numpy (the Blender formula for one-hot weights: world = pose @
rest⁻¹ @ (basis + Σ values·offsets)); everything else runs the real core
(``body.bind``): the synthetic leg with a cylinder holding the markers, the
demo capture and CMU 01_01 with the stand-in character through save,
re-open, glTF export and Blender's importer, and the bad inputs.
"""

import json
import pathlib

import numpy as np
import pytest
from helpers import world_vertices
from test_hostile_addon import khronos_validate

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def _mesh(bpy, name, verts, faces=()):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _coords(obj):
    me = obj.data
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def _state(obj):
    """Everything a bind may touch on a mesh object, as plain data."""
    me = obj.data
    keys = None
    if me.shape_keys is not None:
        keys = []
        for kb in me.shape_keys.key_blocks:
            co = np.empty(3 * len(kb.data), dtype=np.float32)
            kb.data.foreach_get("co", co)
            keys.append((kb.name, kb.value, co.tobytes()))
    groups = [g.name for g in obj.vertex_groups]
    weights = sorted(
        (v.index, obj.vertex_groups[g.group].name, round(g.weight, 6))
        for v in me.vertices
        for g in v.groups
    )
    return {
        "co": _coords(obj).tobytes(),
        "keys": keys,
        "groups": groups,
        "weights": weights,
        "modifiers": [(m.name, m.type) for m in obj.modifiers],
        "attributes": sorted(a.name for a in me.attributes),
        "materials": [m.name if m else None for m in me.materials],
        "matrix": np.array(obj.matrix_world).tobytes(),
        "props": sorted(obj.keys()),
    }


# -- the writer, with a core result made here -----------------------------------


class _FakeBody:
    def __init__(self, names, frames):
        self.segment_names = self.bind_names = names
        self.frames = frames


class _FakeBound:
    def __init__(self, basis, offsets, values, keys):
        self.basis, self.offsets, self.values, self.keys = basis, offsets, values, keys
        self.components = {"pelvis": 2, "thigh": 1}
        self.residual = {"pelvis": 0.001, "thigh": 0.002}
        self.limit = {"pelvis": 0.01, "thigh": 0.02}

    def max_displacement(self):
        d = np.einsum("fk,kvc->fvc", self.values, self.offsets)
        return np.linalg.norm(d, axis=2).max(axis=0)


@pytest.fixture
def fake_core(qr, monkeypatch):
    """``binding.run_core`` replaced: returns the ``_FakeBound`` set on it,
    and records the arguments the add-on passed to the core."""

    class _Core:
        bound = None
        calls = []

    def run(body, inp, settings, progress=None):
        _Core.calls.append((inp, settings))
        return _Core.bound

    monkeypatch.setattr(qr.binding, "run_core", run)
    return _Core


def _fake_rig(bpy, qr, rigdata, scene, frames=6):
    rig = rigdata.rig(frames=frames)
    coll = bpy.data.collections.new("markers")
    scene.collection.children.link(coll)
    scene.frame_start = 1
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, coll, "fit-bind")
    qr.fitting._BODIES["fit-bind"] = _FakeBody(["pelvis", "thigh"], frames)
    scene.quadrig.last_rig = arm.name
    return rig, arm


def test_writer_reproduces_the_core_numbers_and_keeps_user_data(scene, qr, rigdata, fake_core):
    import bpy

    rig, arm = _fake_rig(bpy, qr, rigdata, scene)
    rng = np.random.default_rng(3)
    verts = rng.normal(scale=0.1, size=(8, 3)) + [0.2, 0.0, 0.7]
    obj = _mesh(bpy, "character", verts, [(0, 1, 2), (4, 5, 6)])
    gp, gt = obj.vertex_groups.new(name="pelvis"), obj.vertex_groups.new(name="thigh")
    gp.add([0, 1, 2, 3], 1.0, "REPLACE")
    gt.add([4, 5, 6, 7], 1.0, "REPLACE")
    mask = obj.vertex_groups.new(name="user_mask")
    mask.add([1, 5], 0.5, "REPLACE")
    obj.shape_key_add(name="Basis")
    smile = obj.shape_key_add(name="smile", from_mix=False)
    smile_delta = rng.normal(scale=0.01, size=(8, 3))
    smile.data.foreach_set("co", (verts + smile_delta).astype(np.float32).ravel())
    smile.value = 0.25  # the user's key stays on top of ours
    k, n = 3, rig["frames"]
    basis = rng.normal(scale=0.1, size=(8, 3))
    offsets = rng.normal(scale=0.02, size=(k, 8, 3))
    values = rng.uniform(-14.0, 3.0, size=(n, k))  # beyond ±10: the key is scaled
    fake_core.bound = _FakeBound(basis, offsets, values, ["pelvis_pc1", "pelvis_pc2", "thigh_pc1"])

    scene.frame_set(3)
    assert bpy.ops.quadrig.bind_character(mesh="character", rig=arm.name) == {"FINISHED"}
    inp, settings = fake_core.calls[-1]
    assert settings.rest_frame == 3 and inp.rest_index == 2
    np.testing.assert_allclose(inp.vertices, verts, atol=1e-6)  # identity transforms
    np.testing.assert_array_equal(inp.weights[:4], [[1, 0]] * 4)
    np.testing.assert_array_equal(inp.weights[4:], [[0, 1]] * 4)
    assert inp.weight_source == "vertex groups"
    assert any("user_mask" in w for w in inp.warnings)

    kbs = obj.data.shape_keys.key_blocks
    assert [kb.name for kb in kbs] == [
        "Basis",
        "smile",
        "QR pelvis_pc1",
        "QR pelvis_pc2",
        "QR thigh_pc1",
    ]
    assert obj.modifiers[0].name == "QuadRig Armature" and obj.modifiers[0].object == arm
    # The user's key keeps its delta on the new basis; the user's group stays.
    co = np.empty(24, dtype=np.float32)
    kbs["smile"].data.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(8, 3) - basis, smile_delta, atol=1e-6)
    assert [g.name for g in obj.vertex_groups] == ["pelvis", "thigh", "user_mask"]
    rest = {b["name"]: b["rest"] for b in rig["bones"]}
    for i in range(n):
        scene.frame_set(1 + i)
        got = world_vertices(bpy, obj)
        local = basis + 0.25 * smile_delta + np.einsum("k,kvc->vc", values[i], offsets)
        for b, idx in (("pelvis", slice(0, 4)), ("thigh", slice(4, 8))):
            m = rig["bones"][[x["name"] for x in rig["bones"]].index(b)]["pose"][i]
            m = m @ np.linalg.inv(rest[b])
            want = local[idx] @ m[:3, :3].T + m[:3, 3]
            np.testing.assert_allclose(got[idx], want, atol=1e-5, err_msg=f"{b} frame {i}")
    # The heat map: the core's max displacement, coloured, and the material.
    me = obj.data
    d = np.empty(8, dtype=np.float32)
    me.attributes["quadrig_displacement"].data.foreach_get("value", d)
    np.testing.assert_allclose(d, fake_core.bound.max_displacement(), rtol=1e-6)
    assert me.color_attributes.active_color.name == "quadrig_heat"
    assert [m.name for m in me.materials] == ["QuadRig soft tissue"]
    rec = json.loads(obj["quadrig_bind"])
    assert rec["fit_id"] == "fit-bind" and rec["weights"] == "vertex groups"
    assert rec["groups"] == []  # the user's groups are read, never written


def test_binding_twice_replaces_only_its_own(scene, qr, rigdata, fake_core):
    import bpy

    rig, arm = _fake_rig(bpy, qr, rigdata, scene)
    # A mesh with no bone-named groups: automatic weights, written as ours.
    obj = _standin_like(bpy, qr, arm)
    obj.vertex_groups.new(name="user_mask").add([0, 1], 1.0, "REPLACE")
    obj.shape_key_add(name="Basis")
    obj.shape_key_add(name="user_key", from_mix=False)
    obj.modifiers.new("user_subsurf", "SUBSURF")
    v = len(obj.data.vertices)
    rng = np.random.default_rng(1)
    bounds = []
    for _ in range(2):
        b = _FakeBound(
            _coords(obj) + rng.normal(scale=1e-3, size=(v, 3)),
            rng.normal(scale=0.01, size=(2, v, 3)),
            rng.uniform(-1, 1, size=(rig["frames"], 2)),
            ["pelvis_pc1", "thigh_pc1"],
        )
        bounds.append(b)
    fake_core.bound = bounds[0]
    source = _coords(obj)
    assert bpy.ops.quadrig.bind_character(mesh=obj.name, rig=arm.name) == {"FINISHED"}
    first = _state(obj)
    rec = json.loads(obj["quadrig_bind"])
    assert rec["weights"] == "bone heat" and sorted(rec["groups"]) == ["pelvis", "thigh"]
    fake_core.bound = bounds[1]
    assert bpy.ops.quadrig.bind_character(mesh=obj.name, rig=arm.name) == {"FINISHED"}
    second = _state(obj)
    # The second bind saw the mesh as it was before the first, and its weights.
    inp1, inp2 = fake_core.calls[-2][0], fake_core.calls[-1][0]
    np.testing.assert_allclose(inp2.vertices, source, atol=1e-6)
    np.testing.assert_allclose(inp2.weights, inp1.weights, atol=1e-6)
    for k in ("groups", "modifiers", "attributes", "materials", "weights"):
        assert first[k] == second[k], k
    assert [n for n, _, _ in second["keys"]] == [
        "Basis",
        "user_key",
        "QR pelvis_pc1",
        "QR thigh_pc1",
    ]
    assert [m for m, _ in second["modifiers"]] == ["QuadRig Armature", "user_subsurf"]
    assert "user_mask" in second["groups"]
    np.testing.assert_allclose(_coords(obj), bounds[1].basis, atol=1e-6)


def test_fit_to_skeleton_places_the_mesh_on_the_bones(scene, qr, rigdata, fake_core):
    import bpy

    rig, arm = _fake_rig(bpy, qr, rigdata, scene)
    rng = np.random.default_rng(5)
    verts = rng.uniform(-1.0, 1.0, size=(20, 3)) * [3.0, 1.0, 2.0] + [7.0, -4.0, 2.0]
    obj = _mesh(bpy, "big", verts)
    obj.vertex_groups.new(name="pelvis").add(list(range(20)), 1.0, "REPLACE")
    fake_core.bound = _FakeBound(
        np.zeros((20, 3)), np.zeros((1, 20, 3)), np.zeros((rig["frames"], 1)), ["pelvis_pc1"]
    )
    scene.frame_set(2)
    lo, hi = qr.binding.bone_extent(bpy.context, arm, 2)
    assert bpy.ops.quadrig.bind_character(mesh="big", fit_extent=True) == {"FINISHED"}
    inp = fake_core.calls[-1][0]
    got_lo, got_hi = inp.vertices.min(axis=0), inp.vertices.max(axis=0)
    # Uniform scale: the largest sides agree, and so do the box centres.
    assert (got_hi - got_lo).max() == pytest.approx((hi - lo).max(), rel=1e-6)
    np.testing.assert_allclose((got_lo + got_hi) / 2, (lo + hi) / 2, atol=1e-6)
    aspect = np.ptp(verts, axis=0) / np.ptp(verts, axis=0).max()
    np.testing.assert_allclose((got_hi - got_lo) / (got_hi - got_lo).max(), aspect, rtol=1e-5)
    world = qr.binding._transform(obj.matrix_world, _source_coords(obj))
    np.testing.assert_allclose(world, inp.vertices, atol=1e-5)  # the object moved there


def _source_coords(obj):
    me = obj.data
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.attributes["quadrig_bind_source"].data.foreach_get("vector", co)
    return co.reshape(-1, 3).astype(np.float64)


def test_a_failed_export_or_missing_rig_leaves_the_mesh_alone(scene, qr, rigdata, fake_core):
    import bpy

    rig, arm = _fake_rig(bpy, qr, rigdata, scene)
    obj = _mesh(bpy, "m", [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], [(0, 1, 2)])
    obj.vertex_groups.new(name="thigh").add([0, 1, 2], 1.0, "REPLACE")
    fake_core.bound = _FakeBound(
        np.zeros((3, 3)), np.zeros((1, 3, 3)), np.zeros((rig["frames"], 1)), ["thigh_pc1"]
    )
    bpy.context.view_layer.update()
    before = _state(obj)
    with pytest.raises(RuntimeError, match="relative to the .blend file, which is not saved"):
        bpy.ops.quadrig.bind_character(mesh="m", export_gltf="//character.glb")
    assert _state(obj) == before
    fake_core.bound = _FakeBound(  # the core's result must fit the mesh
        np.zeros((4, 3)), np.zeros((1, 4, 3)), np.zeros((rig["frames"], 1)), ["thigh_pc1"]
    )
    with pytest.raises(RuntimeError, match="invalid basis"):
        bpy.ops.quadrig.bind_character(mesh="m")
    assert _state(obj) == before
    scene.quadrig.last_rig = ""
    with pytest.raises(RuntimeError, match="no fitted rig: run Fit Rig first"):
        bpy.ops.quadrig.bind_character(mesh="m")
    with pytest.raises(RuntimeError, match="is not bound: run Bind Character first"):
        bpy.ops.quadrig.export_bound_gltf(mesh="m", filepath="/tmp/never.glb")
    assert _state(obj) == before


def _standin_like(bpy, qr, arm):
    """A closed mesh around the rig's bones (the stand-in builder)."""
    return qr.standin.build_standin(bpy.context, arm, frame=1)


def test_standin_is_one_watertight_mesh_around_the_bones(scene, qr, rigdata):
    import bpy

    rig, arm = _fake_rig(bpy, qr, rigdata, scene)
    n_before = len(bpy.data.objects)
    obj = qr.standin.build_standin(bpy.context, arm, frame=2)
    assert len(bpy.data.objects) == n_before + 1  # the capsules' helper is gone
    assert obj.type == "MESH" and qr.standin.is_watertight(obj.data)
    assert len(obj.data.vertices) > 200
    # Every bone's midpoint lies inside the mesh's box at that frame.
    co = _coords(obj)
    lo, hi = co.min(axis=0), co.max(axis=0)
    scene.frame_set(2)
    for pb in arm.pose.bones:
        mid = np.array((pb.head + pb.tail) / 2.0)
        assert (mid > lo).all() and (mid < hi).all(), pb.name


# -- the real core: synthetic leg ------------------------------------------------


@pytest.fixture(scope="module")
def leg():
    import quadrig

    c = quadrig.synthetic_chain(kind="leg", frames=60, soft_tissue_mm=12.0, noise=0.3, seed=5)
    c["positions_m"] = (c["positions"] * 1e-3).astype(np.float32).astype(np.float64)
    return c


def _fit_leg(bpy, qr, scene, leg, method="segments"):
    """Fit Rig on the leg: by prefix (``segments``), or Skeleton: Body with
    the tree given by nested child collections pelvis > thigh > shank."""
    coll = qr.importer.create_marker_empties(
        bpy.context, "leg", leg["labels"], leg["positions_m"], leg["rate"], 1
    )
    scene.quadrig.source = coll
    if method == "body":
        made = {}
        for seg, parent in zip(leg["segments"], leg["parents"], strict=True):
            c = bpy.data.collections.new(seg)
            (coll if parent is None else made[parent]).children.link(c)
            made[seg] = c
        for o in list(coll.objects):
            seg = next(s for s, labs in leg["markers"].items() if o.name in labs)
            made[seg].objects.link(o)
            coll.objects.unlink(o)
        fit = bpy.ops.quadrig.fit(model="quadratic", segmentation="COLLECTIONS", method="body")
    else:
        fit = bpy.ops.quadrig.fit(model="quadratic", segmentation="PREFIX")
    assert fit == {"FINISHED"}
    arm = bpy.data.objects[scene.quadrig.last_rig]
    return arm, qr.fitting.body_of(bpy.context, arm)


def _cylinder_with_markers(bpy, body, rest, rings=6, sides=10):
    """Per segment a closed cylinder round its markers at fit frame ``rest``
    (radius 2× their spread from the axis, 1.4× their length: far-field
    vertices too), plus one vertex at each rest-shape marker placed by the
    segment's motion at ``rest`` (M_r s_j), every vertex in a one-hot group
    of its segment. Returns (object, {segment: (cylinder idx, marker idx)})."""
    verts, faces, groups, parts = [], [], {}, {}
    for seg, fit in body.bind_segments.items():
        m = fit.rotations[rest] @ fit.rest_shape.T
        pts = (m.T + fit.translations[rest]) * 1.0
        c = pts.mean(axis=0)
        u, s, vt = np.linalg.svd(pts - c)
        axis = vt[0]
        half = 0.7 * np.ptp((pts - c) @ axis)
        radial = pts - c - np.outer((pts - c) @ axis, axis)
        r = 2.0 * np.linalg.norm(radial, axis=1).max()
        e1 = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        first = len(verts)
        for i in range(rings):
            h = -half + 2.0 * half * i / (rings - 1)
            for j in range(sides):
                a = 2.0 * np.pi * j / sides
                verts.append(c + h * axis + r * (np.cos(a) * e1 + np.sin(a) * e2))
        for i in range(rings - 1):
            for j in range(sides):
                a, b = first + i * sides + j, first + i * sides + (j + 1) % sides
                faces.append((a, b, b + sides, a + sides))
        faces.append(tuple(first + j for j in range(sides)))
        faces.append(tuple(first + (rings - 1) * sides + j for j in reversed(range(sides))))
        cyl = list(range(first, len(verts)))
        mk = list(range(len(verts), len(verts) + len(pts)))
        verts.extend(pts)
        groups[seg] = cyl + mk
        parts[seg] = (cyl, mk)
    obj = _mesh(bpy, "leg_skin", verts, faces)
    for seg, idx in groups.items():
        obj.vertex_groups.new(name=seg).add(idx, 1.0, "REPLACE")
    return obj, parts


def _evaluated(bpy, scene, obj, frames):
    out = []
    for f in frames:
        scene.frame_set(f)
        out.append(world_vertices(bpy, obj))
    return np.array(out)


@pytest.mark.parametrize("method", ["segments", "body"])
def test_synthetic_leg_markers_follow_the_core(scene, qr, leg, method):
    """Exact keys: the marker vertices of the evaluated Blender mesh are the
    core's reconstruction of the markers at every frame (1e-4 of the capture
    size); compressed keys: Blender's mesh within the stated residual
    energy; attenuated: no vertex moves more than its segment's limit. On
    the per-segment rig and on Skeleton: Body's connected armature, whose
    reconstruction is the rigid body plus its soft tissue (the bones'
    ``bind_segments``), and whose marker meshes carry keyed shape keys."""
    import bpy

    arm, body = _fit_leg(bpy, qr, scene, leg, method)
    assert body.method == method
    if method == "body":
        for name in ("thigh", "shank"):
            assert arm.data.bones[name].use_connect, name
        for m in body.rig()["meshes"]:
            mesh = bpy.data.objects[m["name"]]
            names = [kb.name for kb in mesh.data.shape_keys.key_blocks[1:]]
            assert names == list(m["key_names"]) and len(names) == 17, m["name"]
            fcurves = mesh.data.shape_keys.animation_data.action
            assert fcurves is not None, m["name"]
    start, n = scene.frame_start, body.frames
    rest = 20
    obj, parts = _cylinder_with_markers(bpy, body, rest)
    size = np.linalg.norm(
        np.nanmax(leg["positions_m"], axis=(0, 1)) - np.nanmin(leg["positions_m"], axis=(0, 1))
    )
    frames = [start + i for i in range(n)]
    scene.frame_set(start + rest)
    assert bpy.ops.quadrig.bind_character(mesh=obj.name, compress=False) == {"FINISHED"}
    rec = json.loads(obj["quadrig_bind"])
    assert rec["weights"] == "vertex groups" and rec["rest_frame"] == start + rest
    assert len(rec["keys"]) == 18 * len(body.bind_names)
    exact = _evaluated(bpy, scene, obj, frames)
    for seg, fit in body.bind_segments.items():
        _, mk = parts[seg]
        err = np.abs(exact[:, mk] - fit.reconstruction).max()
        assert err < 1e-4 * size, (seg, err, size)
    # The rigid part alone (keys muted): the soft tissue is what the keys add.
    for kb in obj.data.shape_keys.key_blocks[1:]:
        kb.mute = True
    rigid = _evaluated(bpy, scene, obj, frames)
    for kb in obj.data.shape_keys.key_blocks[1:]:
        kb.mute = False
    moved = np.linalg.norm(exact - rigid, axis=2)  # F x V, rotations keep lengths
    # Far field: the limit per segment is the core's (the bind record keeps
    # it); the far cylinder vertices of Blender's mesh stay within it.
    for seg in body.bind_names:
        limit = rec["limit"][seg]
        cyl, mk = parts[seg]
        assert limit > 0.0
        assert moved[:, cyl + mk].max() <= limit * (1 + 1e-4) + 1e-6 * size, seg
        assert moved[:, mk].max() > 0.5 * limit
    # Compressed keys (99 % energy): Blender's mesh is the core's evaluation,
    # and leaves out at most the stated residual energy of the exact motion.
    scene.frame_set(start + rest)
    assert bpy.ops.quadrig.bind_character(mesh=obj.name, compress=True, energy=0.99) == {"FINISHED"}
    rec = json.loads(obj["quadrig_bind"])
    assert len(rec["keys"]) < 18 * len(body.bind_names)
    # Binding twice replaced the exact keys: only the compressed ones are left.
    assert [kb.name for kb in obj.data.shape_keys.key_blocks[1:]] == rec["keys"]
    comp = _evaluated(bpy, scene, obj, frames)
    for seg in body.bind_names:
        cyl, mk = parts[seg]
        idx = cyl + mk
        left = ((comp[:, idx] - exact[:, idx]) ** 2).sum()
        total = ((exact[:, idx] - rigid[:, idx]) ** 2).sum()
        stated = rec["residual"][seg]
        assert 0.0 <= stated <= 0.01 + 1e-9
        assert left / total <= stated * (1 + 1e-3) + 1e-9, (seg, left / total, stated)


# -- bad input ---------------------------------------------------------------------


def test_a_mesh_near_no_segment_is_refused_and_left_alone(scene, qr, leg):
    import bmesh
    import bpy

    _fit_leg(bpy, qr, scene, leg)
    me = bpy.data.meshes.new("far")
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=0.3)
    bm.to_mesh(me)
    bm.free()
    obj = bpy.data.objects.new("far", me)
    scene.collection.objects.link(obj)
    obj.location = (40.0, 40.0, 40.0)
    bpy.context.view_layer.update()
    before = _state(obj)
    with pytest.raises(RuntimeError, match="no vertex lies within reach of any segment"):
        bpy.ops.quadrig.bind_character(mesh="far")
    assert _state(obj) == before
    empty = _mesh(bpy, "empty", [])
    with pytest.raises(RuntimeError, match="has no vertices"):
        bpy.ops.quadrig.bind_character(mesh="empty")
    assert not empty.vertex_groups and empty.data.shape_keys is None


def _open_shells(bpy, arm, seed=1):
    """A non-manifold mesh: 25 small open icospheres (one face removed)
    round each bone. Posed at fit frame 9 of the leg, Blender 5.0.1's bone
    heat leaves two of them unweighted; the test checks that it does before
    it tests the fallback."""
    import bmesh
    from mathutils import Matrix, Vector

    rng = np.random.default_rng(seed)
    bm = bmesh.new()
    for pb in arm.pose.bones:
        for _ in range(25):
            p = pb.head.lerp(pb.tail, rng.uniform()) + Vector(rng.normal(scale=0.03, size=3))
            r = bmesh.ops.create_icosphere(
                bm, subdivisions=1, radius=0.012, matrix=Matrix.Translation(p)
            )
            face = next(iter(r["verts"][0].link_faces))
            bmesh.ops.delete(bm, geom=[face], context="FACES_ONLY")
    me = bpy.data.meshes.new("shells")
    bm.to_mesh(me)
    bm.free()
    obj = bpy.data.objects.new("shells", me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_non_manifold_mesh_falls_back_to_envelopes_and_says_so(scene, qr, leg, capfd):
    import bpy

    arm, body = _fit_leg(bpy, qr, scene, leg)
    scene.frame_set(scene.frame_start + 9)
    obj = _open_shells(bpy, arm)
    assert qr.binding.non_manifold_edges(obj.data) > 0
    heat = qr.binding._auto_weights(bpy.context, obj, arm, "ARMATURE_AUTO")
    unweighted = int((heat.sum(axis=1) <= 0).sum())
    assert unweighted > 0  # what the fallback is for
    capfd.readouterr()
    assert bpy.ops.quadrig.bind_character(mesh="shells") == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"bone heat left {unweighted} of {len(obj.data.vertices)} vertices" in out
    assert "non-manifold edges" in out and "envelope weights for those" in out
    rec = json.loads(obj["quadrig_bind"])
    assert rec["weights"] == "bone heat + envelope"
    w = qr.binding.read_group_weights(obj, list(body.segment_names))
    assert (w.sum(axis=1) > 0).all()  # every vertex follows a bone now


def test_vertex_groups_matching_no_bone_are_reported_and_kept(scene, qr, leg, capfd):
    import bpy

    arm, body = _fit_leg(bpy, qr, scene, leg)
    scene.frame_set(scene.frame_start + 5)
    obj = qr.standin.build_standin(bpy.context, arm)
    hips = obj.vertex_groups.new(name="Hips")
    hips.add(list(range(10)), 0.7, "REPLACE")
    obj.vertex_groups.new(name="LeftUpLeg")
    capfd.readouterr()
    assert bpy.ops.quadrig.bind_character(mesh=obj.name) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "none of the 2 vertex group(s)" in out and "Hips, LeftUpLeg" in out
    assert "automatic weights instead" in out
    rec = json.loads(obj["quadrig_bind"])
    assert rec["weights"] == "bone heat"
    names = [g.name for g in obj.vertex_groups]
    assert names[:2] == ["Hips", "LeftUpLeg"] and sorted(names[2:]) == sorted(rec["groups"])
    assert set(rec["groups"]) <= set(body.segment_names)
    assert qr.binding.read_group_weights(obj, ["Hips"])[:10, 0] == pytest.approx(0.7)
    # With one bone-named group among them, the mesh's own groups are the
    # weights (the others reported as unused).
    obj2 = qr.standin.build_standin(bpy.context, arm, name="own_weights")
    obj2.vertex_groups.new(name="Hips")
    obj2.vertex_groups.new(name="thigh").add(list(range(len(obj2.data.vertices))), 1.0, "REPLACE")
    capfd.readouterr()
    assert bpy.ops.quadrig.bind_character(mesh=obj2.name) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "1 vertex group(s) of 'own_weights' match no bone" in out and "Hips" in out
    assert json.loads(obj2["quadrig_bind"])["weights"] == "vertex groups"


def _normalised(w):
    t = w.sum(axis=1, keepdims=True)
    return np.divide(w, t, out=np.zeros_like(w), where=t > 0)


def test_a_large_mesh_gets_bone_heat_on_a_decimated_copy(scene, qr, leg, monkeypatch, capfd):
    """Above ``HEAT_VERTEX_LIMIT`` vertices, bone heat runs on a copy
    decimated to about ``HEAT_DECIMATED`` vertices and every vertex takes
    the weights interpolated from the copy's nearest face: the stand-in of
    the leg (limits lowered so that it counts as large) gets weights close
    to bone heat on the mesh itself, every vertex weighted, and the report
    says what was done. Measured (Blender 5.0.1, 18 Dec 2026): 5,770 ->
    1,154 vertices, the dominant segment the same on 99.6 % of vertices,
    the share of weight that moved 0.0048 on average, 0.082 at most (CMU
    01_01's 50,510-vertex stand-in at 6,000: 99.0 %, 0.012, 0.108;
    ``scripts/bench_bind_blender.py --compare-heat``)."""
    import bpy

    arm, body = _fit_leg(bpy, qr, scene, leg)
    scene.frame_set(scene.frame_start + 10)
    obj = qr.standin.build_standin(bpy.context, arm, name="large")
    n = len(obj.data.vertices)
    segs = list(body.segment_names)
    bones = [b.name for b in arm.data.bones]
    cols = [bones.index(s) for s in segs]
    full = _normalised(qr.binding._auto_weights(bpy.context, obj, arm, "ARMATURE_AUTO")[:, cols])
    assert (full.sum(axis=1) > 0).all()
    monkeypatch.setattr(qr.binding, "HEAT_VERTEX_LIMIT", n - 1)
    monkeypatch.setattr(qr.binding, "HEAT_DECIMATED", n // 5)
    capfd.readouterr()
    assert bpy.ops.quadrig.bind_character(mesh=obj.name) == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"'large' has {n} vertices (over {n - 1})" in out
    assert f"decimated to about {n // 5} vertices" in out
    rec = json.loads(obj["quadrig_bind"])
    assert rec["weights"] == "bone heat (decimated copy)"
    got = _normalised(qr.binding.read_group_weights(obj, segs))
    assert (got.sum(axis=1) > 0).all()  # every vertex follows a bone
    diff = np.abs(got - full).sum(axis=1) / 2  # share of the weight that moved
    same = (got.argmax(axis=1) == full.argmax(axis=1)).mean()
    print(
        f"decimated bone heat, {n} -> {n // 5} vertices: dominant segment the same on "
        f"{100 * same:.1f} % of vertices, weight moved mean {diff.mean():.4f}, "
        f"95th percentile {np.percentile(diff, 95):.4f}, max {diff.max():.4f}"
    )
    assert same > 0.98 and diff.mean() < 0.02 and diff.max() < 0.25


def test_undo_after_bind_restores_the_mesh_exactly(scene, qr, leg):
    import bpy

    arm, body = _fit_leg(bpy, qr, scene, leg)
    scene.frame_set(scene.frame_start + 10)
    obj = qr.standin.build_standin(bpy.context, arm, name="undo_me")
    obj.shape_key_add(name="Basis")
    kb = obj.shape_key_add(name="user_key", from_mix=False)
    kb.data[0].co.x += 0.01
    obj.vertex_groups.new(name="user_group").add([0, 1, 2], 0.5, "REPLACE")
    bpy.ops.ed.undo_push(message="user edits")
    before = _state(obj)
    assert bpy.ops.quadrig.bind_character(mesh="undo_me") == {"FINISHED"}
    bound = _state(bpy.data.objects["undo_me"])
    assert bound != before and len(bound["keys"]) > 2
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert _state(bpy.data.objects["undo_me"]) == before
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert _state(bpy.data.objects["undo_me"]) == bound


# -- real takes with the stand-in character ----------------------------------------

QTM = DATA / "qtm_walking_hybrid_1_1.c3d"


def _take(shared, name):
    """(capture file, frames to fit: None for all, Fit Rig's skeleton
    method): the demo's capture, and CMU 01_01 cut to its first 150 frames
    (1.25 s) to keep the test short, per segment and as one skeleton."""
    if name == "qtm":
        return QTM, None, "segments"
    cmu = shared / "data" / "c3d" / "cmu_01_01.c3d"
    return cmu, 150, "body" if name == "cmu-body" else "segments"


def _capture_size(qr, scene):
    src = qr.segments.gather(scene.quadrig.source, scene.frame_start, scene.frame_end)
    p = src.positions
    return float(np.linalg.norm(np.nanmax(p, axis=(0, 1)) - np.nanmin(p, axis=(0, 1))))


@pytest.mark.parametrize("take", ["qtm", "cmu", "cmu-body"])
def test_real_take_bound_saved_reopened_exported_reimported(qr, scene, shared, take, tmp_path):
    """The stand-in character on a real take: Blender's evaluated mesh is the
    core's model of it (``Bound.evaluate``) at every checked frame; it
    survives save and re-open (the core Body re-fitted from the markers);
    the glTF export, re-imported with Blender's importer, has the same
    evaluated vertices (1e-4 of the capture size throughout)."""
    import bpy

    path, n_frames, method = _take(shared, take)
    assert bpy.ops.quadrig.import_markers(filepath=str(path)) == {"FINISHED"}
    if n_frames:
        scene.frame_end = scene.frame_start + n_frames - 1
    assert bpy.ops.quadrig.fit(method=method) == {"FINISHED"}
    arm = bpy.data.objects[scene.quadrig.last_rig]
    start, end = scene.frame_start, scene.frame_end
    rate = scene.render.fps / scene.render.fps_base
    size = _capture_size(qr, scene)
    rest = (start + end) // 2
    scene.frame_set(rest)
    assert bpy.ops.quadrig.make_standin() == {"FINISHED"}
    obj = scene.quadrig.bind_mesh
    assert obj is not None and qr.standin.is_watertight(obj.data)
    at_rest = world_vertices(bpy, obj)
    assert bpy.ops.quadrig.bind_character() == {"FINISHED"}
    rec = json.loads(obj["quadrig_bind"])
    # Bone heat on the mesh, or above the limit on a decimated copy (CMU's
    # stand-in: 15,160 vertices): the rest of the test holds for both.
    large = len(obj.data.vertices) > qr.binding.HEAT_VERTEX_LIMIT
    want = qr.binding.HEAT_DECIMATED_SOURCE if large else qr.binding.HEAT_SOURCE
    assert rec["weights"] == want and rec["rest_frame"] == rest
    assert len(rec["keys"]) == sum(int(v) for v in rec["components"].values()) > 0
    assert all(0.0 <= r <= 0.01 + 1e-9 for r in rec["residual"].values())
    frames = sorted({start, rest, end, *np.linspace(start, end, 6).round().astype(int)})
    blender = _evaluated(bpy, scene, obj, frames)
    # At the rest frame the bones put the mesh where the user placed it (the
    # keys add that frame's soft tissue, at most the largest segment limit).
    keys = obj.data.shape_keys.key_blocks[1:]
    for kb in keys:
        kb.mute = True
    rigid = _evaluated(bpy, scene, obj, [rest])[0]
    for kb in keys:
        kb.mute = False
    assert np.abs(rigid - at_rest).max() < 1e-4 * size
    soft = np.linalg.norm(blender[frames.index(rest)] - at_rest, axis=1).max()
    assert soft <= max(rec["limit"].values()) * (1 + 1e-4) + 1e-4 * size
    # Blender's mesh (shape keys, then the armature) is the core's model.
    body = qr.fitting.body_of(bpy.context, arm)
    settings = qr.binding.BindSettings(rest_frame=rest)
    inp = qr.binding.prepare(bpy.context, obj, arm, body, settings)
    bound = qr.binding.run_core(body, inp, settings)
    for k, f in enumerate(frames):
        err = np.abs(blender[k] - bound.evaluate(f - start)).max()
        assert err < 1e-4 * size, (f, err, size)
    moved = np.linalg.norm(blender - blender[frames.index(rest)], axis=2).max()
    assert moved > 0.05 * size  # the take moves: the check is not trivial

    name = obj.name
    blend = tmp_path / f"{take}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    qr.fitting._BODIES.clear()  # as in a new session: the Body is re-fitted
    obj = bpy.data.objects[name]
    scene = bpy.context.scene
    assert json.loads(obj["quadrig_bind"]) == rec
    reopened = _evaluated(bpy, scene, obj, frames)
    assert np.abs(reopened - blender).max() < 1e-6 * size

    glb = tmp_path / f"{take}_character.glb"
    assert bpy.ops.quadrig.export_bound_gltf(mesh=obj.name, filepath=str(glb)) == {"FINISHED"}
    assert glb.is_file()
    issues = khronos_validate(glb)
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = round(rate), round(rate) / rate
    assert bpy.ops.import_scene.gltf(filepath=str(glb), disable_bone_shape=True) == {"FINISHED"}
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys]
    assert len(meshes) == 1
    imported = meshes[0]
    # Blender 5.0's importer sets each slider range from the first weight only
    # (see test_e2e_blender); a user widens them, so does this test.
    for kb in imported.data.shape_keys.key_blocks[1:]:
        kb.slider_min, kb.slider_max = -10.0, 10.0
    assert len(imported.data.shape_keys.key_blocks) == 1 + len(rec["keys"])
    got = _evaluated(bpy, scene, imported, [f - start for f in frames])
    assert got.shape == blender.shape
    assert np.abs(got - blender).max() < 1e-4 * size
