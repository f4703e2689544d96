"""End to end in real bpy with the real core: capture -> marker empties ->
``quadrig.fit`` -> rig; a real file through the importer; glTF through
Blender's own importer; save and re-open; a rendered frame."""

import json
import pathlib

import numpy as np
import pytest
import quadrig
from helpers import world_vertices

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
QTM = DATA / "qtm_walking_hybrid_1_1.c3d"


def error_percent(positions, recon):
    """The paper's metric, 100·‖W − Ŵ‖_F / ‖W‖_F on data registered by each
    frame's visible centroid, visible samples only."""
    num = den = 0.0
    for i in range(positions.shape[0]):
        v = ~np.isnan(positions[i, :, 0])
        if v.sum() < 3:
            continue
        num += ((positions[i, v] - recon[i, v]) ** 2).sum()
        den += ((positions[i, v] - positions[i, v].mean(axis=0)) ** 2).sum()
    return 100.0 * np.sqrt(num / den)


@pytest.fixture(scope="module")
def leg():
    c = quadrig.synthetic_chain(kind="leg", frames=120, soft_tissue_mm=12.0, noise=0.3, seed=5)
    # Blender works in metres and keys in float32: the core gets exactly these.
    c["positions_m"] = (c["positions"] * 1e-3).astype(np.float32).astype(np.float64)
    return c


@pytest.fixture(scope="module")
def bony_leg():
    """No soft tissue: the joints are exactly known, up to 0.3 mm of noise."""
    c = quadrig.synthetic_chain(kind="leg", frames=120, soft_tissue_mm=0.0, noise=0.3, seed=6)
    c["positions_m"] = (c["positions"] * 1e-3).astype(np.float32).astype(np.float64)
    return c


def _leg_scene(qr, scene, leg):
    import bpy

    coll = qr.importer.create_marker_empties(
        bpy.context, "leg", leg["labels"], leg["positions_m"], leg["rate"], 1
    )
    scene.quadrig.source = coll
    return coll


def test_synthetic_leg_fit_reproduces_the_core(qr, scene, leg):
    import bpy

    _leg_scene(qr, scene, leg)
    assert bpy.ops.quadrig.fit(model="quadratic", segmentation="PREFIX") == {"FINISHED"}
    report = json.loads(scene.quadrig.results_json)
    # The same fit in the core, on the same numbers.
    body = quadrig.fit_body(leg["positions_m"], leg["labels"], segments="prefix")
    core = body.to_dict()
    arm = bpy.data.objects[scene.quadrig.last_rig]
    meshes = {o.name.split(".")[0]: o for o in arm.children if o.type == "MESH"}
    size = np.linalg.norm(
        np.nanmax(leg["positions_m"], axis=(0, 1)) - np.nanmin(leg["positions_m"], axis=(0, 1))
    )
    for seg, fit in body.segments.items():
        assert report["segments"][seg]["error_percent"] == pytest.approx(
            core["segments"][seg]["error_percent"], rel=1e-9
        )
        obj = next(o for n, o in meshes.items() if n.endswith(seg) or n == seg)
        keys = [k.name for k in obj.data.shape_keys.key_blocks]
        assert keys[0] == "Basis" and len(keys) == 1 + 17
        expected = [n for n in fit.coefficient_names if n != "gamma_33"]
        assert keys[1:] == expected
        recon = fit.reconstruction
        idx = [leg["labels"].index(m) for m in core["segments"][seg]["markers"]]
        evaluated = np.empty_like(recon)
        for f in range(recon.shape[0]):
            scene.frame_set(scene.frame_start + f)
            evaluated[f] = world_vertices(bpy, obj)[: len(idx)]
        # The Blender rig is the fit: to 1e-4 of the capture's size, every frame.
        assert np.abs(evaluated - recon).max() < 1e-4 * size
        # ...and so it has the core's error, measured on the Blender meshes
        # (Blender evaluates in float32: ~1e-7 relative, 1e-3 points is ample).
        assert error_percent(leg["positions_m"][:, idx], evaluated) == pytest.approx(
            fit.error_percent, rel=1e-3, abs=1e-3
        )


@pytest.mark.parametrize("model", ["rigid", "quadratic"])
def test_synthetic_leg_bones_sit_on_the_true_joints(qr, scene, bony_leg, model):
    import bpy

    leg = bony_leg
    _leg_scene(qr, scene, leg)
    assert bpy.ops.quadrig.fit(model=model, segmentation="PREFIX") == {"FINISHED"}
    arm = bpy.data.objects[scene.quadrig.last_rig]
    # A bone's head is its joint with its parent bone; the fitted tree may be
    # rooted elsewhere than the generator's, so match joints by segment pair.
    truth = {frozenset((j["parent"], j["child"])): j for j in leg["joints"]}
    fitted = json.loads(scene.quadrig.results_json)["joints"]
    checked = 0
    for f in (0, 40, 80, 119):
        scene.frame_set(scene.frame_start + f)
        for fj in fitted:
            j = truth[frozenset((fj["parent"], fj["child"]))]
            pb = arm.pose.bones[fj["child"]]
            mo = leg["motions"][j["parent"]]
            centre = (mo["rotations"][f] @ j["centre_parent"] + mo["translations"][f]) * 1e-3
            head = np.array(arm.matrix_world @ pb.head)
            if j["kind"] == "hinge":
                # Along a hinge axis the centre is not observable: measure the
                # distance from the true centre to the bone's axis line.
                axis = np.array((arm.matrix_world.to_3x3() @ pb.matrix.to_3x3()).col[0])
                axis /= np.linalg.norm(axis)
                d = centre - head
                dist = np.linalg.norm(d - axis * (d @ axis))
            else:
                dist = np.linalg.norm(head - centre)
            assert dist < 2e-3, (fj["child"], f, dist)
            checked += 1
    assert checked >= 8


def _organise_by_segments(bpy, coll, mapping):
    """What a user does in the outliner: one child collection per segment."""
    for seg, labels in mapping.items():
        child = bpy.data.collections.new(seg)
        coll.children.link(child)
        for lab in labels:
            obj = next(o for o in coll.objects if o.name.split(".")[0] == lab)
            coll.objects.unlink(obj)
            child.objects.link(obj)


def test_real_file_import_fit_save_reopen(qr, scene, tmp_path):
    import bpy

    # Grouped by hand below: the importer's own use of the map beside the
    # file is tested in test_import_applies_the_segment_map_beside_the_file.
    assert bpy.ops.quadrig.import_markers(filepath=str(QTM), segment_map=False) == {"FINISHED"}
    coll = scene.quadrig.source
    assert coll is not None and len(coll.objects) == 25
    mapping = json.loads(QTM.with_suffix(".segments.json").read_text())
    _organise_by_segments(bpy, coll, mapping)
    n_objects = len(bpy.data.objects)
    assert bpy.ops.quadrig.fit(model="quadratic") == {"FINISHED"}
    report = json.loads(scene.quadrig.results_json)
    assert set(report["segments"]) == set(mapping)
    for seg in ("R_thigh", "L_thigh", "R_shank", "L_shank"):
        assert report["segments"][seg]["error_percent"] < 10.0
    # Re-running replaces the rig and leaves the markers alone.
    after_first = len(bpy.data.objects)
    assert bpy.ops.quadrig.fit(model="quadratic") == {"FINISHED"}
    assert len(bpy.data.objects) == after_first
    assert all(o.name in bpy.data.objects for o in coll.all_objects)
    assert after_first == n_objects + 1 + len(mapping)  # armature + one mesh per segment
    arm_name = scene.quadrig.last_rig
    path = tmp_path / "qtm.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    arm = bpy.data.objects[arm_name]
    assert {b.name for b in arm.data.bones} == set(mapping)
    assert arm.animation_data and arm.animation_data.action
    meshes = [o for o in arm.children if o.type == "MESH"]
    assert len(meshes) == len(mapping)
    for m in meshes:
        assert m.data.shape_keys is not None and len(m.data.shape_keys.key_blocks) == 18


def test_gltf_from_the_core_imports_and_reproduces(bpy_module, addon, leg, tmp_path):
    bpy = addon
    bpy.ops.wm.read_homefile(use_empty=True)
    body = quadrig.fit_body(leg["positions"], leg["labels"], segments="prefix", units="mm")
    path = tmp_path / "leg.glb"
    body.export_gltf(str(path), name="leg", rate=leg["rate"], up_axis="Z")
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = int(leg["rate"]), 1.0
    assert bpy.ops.import_scene.gltf(filepath=str(path), disable_bone_shape=True) == {"FINISHED"}
    size = (
        np.linalg.norm(
            np.nanmax(leg["positions"], axis=(0, 1)) - np.nanmin(leg["positions"], axis=(0, 1))
        )
        * 1e-3
    )
    meshes = {o.data.name: o for o in bpy.data.objects if o.type == "MESH"}
    assert len(meshes) == len(body.segment_names)
    # Blender 5.0's glTF importer widens each shape key's slider range from the
    # first animated weight only (io_scene_gltf2/blender/imp/animation_weight.py:
    # `min(coords[1:2])`, meant to be `coords[1::2]`), so negative weights later
    # in the take are clamped. A user widens the range; so does this test.
    for o in meshes.values():
        for kb in o.data.shape_keys.key_blocks[1:]:
            kb.slider_min, kb.slider_max = -10.0, 10.0
    for seg, fit in body.segments.items():
        obj = next(o for n, o in meshes.items() if seg in n)
        names = [k.name for k in obj.data.shape_keys.key_blocks][1:]
        assert names == [n for n in fit.coefficient_names if n != "gamma_33"]
        recon = fit.reconstruction * 1e-3
        for f in (0, 30, 77, 119):
            scene.frame_set(f)
            got = world_vertices(bpy, obj)[: recon.shape[1]]
            assert np.abs(got - recon[f]).max() < 1e-4 * size, (seg, f)


def test_render_a_fitted_rig(qr, scene, leg, tmp_path):
    import bpy

    _leg_scene(qr, scene, leg)
    assert bpy.ops.quadrig.fit(segmentation="PREFIX") == {"FINISHED"}
    png = tmp_path / "leg.png"
    assert bpy.ops.quadrig.render_preview(filepath=str(png), resolution=128) == {"FINISHED"}
    img = bpy.data.images.load(str(png))
    px = np.empty(img.size[0] * img.size[1] * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    rgb = px.reshape(-1, 4)[:, :3]
    background = np.median(rgb, axis=0)
    differs = np.abs(rgb - background).max(axis=1) > 0.05
    assert 0.001 < differs.mean() < 0.9  # the rig shows, and is not the whole frame


def test_import_applies_the_segment_map_beside_the_file(qr, scene, tmp_path):
    """File > Import with a <take>.segments.json beside the take: the
    markers arrive grouped, and Fit Rig runs on them directly."""
    import shutil

    import bpy

    take = tmp_path / "walk.c3d"
    shutil.copy(QTM, take)
    mapping = json.loads(QTM.with_suffix(".segments.json").read_text())
    (tmp_path / "walk.segments.json").write_text(json.dumps(mapping))
    assert bpy.ops.quadrig.import_markers(filepath=str(take)) == {"FINISHED"}
    coll = scene.quadrig.source
    assert sorted(c[qr.segments.MAP_TAG] for c in coll.children) == sorted(mapping)
    assert len(coll.all_objects) == 25
    seg = qr.segments.find_segments(qr.segments.gather(coll, scene.frame_start, scene.frame_end))
    assert seg.method == "COLLECTIONS"
    assert seg.mapping() == {k: sorted(v) for k, v in mapping.items()}
    assert bpy.ops.quadrig.fit(model="rigid") == {"FINISHED"}
    assert set(json.loads(scene.quadrig.results_json)["segments"]) == set(mapping)
    # A broken map beside the file: imported flat, with a warning, no error.
    (tmp_path / "walk.segments.json").write_text("{")
    assert bpy.ops.quadrig.import_markers(filepath=str(take)) == {"FINISHED"}
    coll = scene.quadrig.source
    assert not coll.children and len(coll.objects) == 25
