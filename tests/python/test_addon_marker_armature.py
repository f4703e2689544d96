"""A marker armature as io_anim_c3d 3.0 writes it (File > Import > C3D with
*Create Armature*: one bone per marker, pose-bone locations keyed, the take
resampled to the scene's 24 fps by its default *Adapt Frame Rate*), built
here with bpy from tests/data/qtm_walking_hybrid_1_1.c3d. Fit Rig fits the
prefix groups of at least 3 markers and reports the small ones it skipped,
like the CLI; a segment map applies to the armature (From Map), and hostile
map files are refused with the file and the problem named, the scene
unchanged."""

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
QTM = DATA / "qtm_walking_hybrid_1_1.c3d"
FPS = 24


def _c3d_armature(bpy, qr, scene):
    """(armature, labels, capture): the io_anim_c3d layout of the QTM take."""
    import quadrig

    cap = quadrig.read(str(QTM)).select_kinds().to_meters()
    labels = list(cap.labels)
    arm = bpy.data.objects.new("qtm", bpy.data.armatures.new("qtm"))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for n in labels:
        eb = arm.data.edit_bones.new(n)
        eb.head, eb.tail = (0.0, 0.0, 0.0), (0.0, 0.0, 0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    # Adapt Frame Rate: sample i of the capture at scene frame 1 + i * 24 / rate.
    n = cap.positions.shape[0]
    frames = 1.0 + np.arange(n) * FPS / cap.rate
    action = qr.anim.new_action(arm, "qtm")
    for p, name in enumerate(labels):
        rest = np.array(arm.data.bones[name].matrix_local.to_3x3())
        # Pose location is in the bone's rest frame: head = rest @ location.
        loc = cap.positions[:, p] @ rest
        qr.anim.write_vector(action, arm, f'pose.bones["{name}"].location', frames, loc)
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.frame_start, scene.frame_end = 1, int(frames[-1])
    p = scene.quadrig
    p.source_kind = "ARMATURE"
    p.source_armature = arm
    return arm, labels, cap


def _prefix_groups(labels):
    """The prefix rule as the README states it, written out independently."""
    groups = {}
    for lab in labels:
        head, sep, tail = lab.rpartition("_")
        if sep and head and tail:
            groups.setdefault(head, []).append(lab)
    return groups


def test_fit_rig_on_an_io_anim_c3d_armature_skips_small_groups(scene, qr):
    import bpy

    arm, labels, cap = _c3d_armature(bpy, qr, scene)
    assert qr.markers.is_marker_armature(arm)
    src = qr.segments.gather(arm, scene.frame_start, scene.frame_end)
    assert src.labels == sorted(labels)
    # The armature gives the capture back at the resampled frames (the last
    # sample keyed nearest each scene frame).
    order = [list(cap.labels).index(lab) for lab in src.labels]
    nearest = np.rint(1 + np.arange(cap.positions.shape[0]) * FPS / cap.rate).astype(int)
    compared = 0
    for f in (2, 10, 30):
        last = np.flatnonzero(nearest == f).max()
        want = cap.positions[last][order]
        ok = np.isfinite(want).all(axis=1)
        np.testing.assert_allclose(src.positions[f - 1][ok], want[ok], atol=1e-5)
        compared += ok.sum()
    assert compared > 40

    groups = _prefix_groups(labels)
    big = {g for g, ls in groups.items() if len(ls) >= 3}
    small = {g for g, ls in groups.items() if len(ls) < 3}
    assert len(big) >= 4 and {"L", "R"} <= small  # the take: L, R, L_MT, R_MT are small

    for method in ("AUTO", "PREFIX"):
        scene.quadrig.segmentation = method
        assert bpy.ops.quadrig.fit(model="rigid") == {"FINISHED"}
        rep = json.loads(scene.quadrig.results_json)
        assert set(rep["segments"]) == big
        assert rep["segmentation"] == "PREFIX"
        (skip,) = [w for w in rep["addon_warnings"] if "with fewer than 3 markers skipped" in w]
        for g in small:
            assert f"{g} ({', '.join(sorted(groups[g]))})" in skip, skip

    # Forced to a marker set the take does not use: said once, plainly.
    with pytest.raises(ValueError) as e:
        qr.segments.find_segments(src, "MARKER_SET")
    assert str(e.value) == (
        "no segments found in 'qtm': the labels follow none of the standard marker sets "
        "(CGM 2, Plug-in Gait)"
    )
    # Find Segments lists the skipped groups too, each with why.
    assert bpy.ops.quadrig.find_segments() == {"FINISHED"}
    items = {i.name: i for i in scene.quadrig.segments}
    assert set(items) == big | small
    assert items["L"].warning == f"L: only {len(groups['L'])} marker(s), 3 needed"


def test_a_segment_map_applies_to_the_marker_armature(scene, qr):
    import bpy

    arm, labels, _ = _c3d_armature(bpy, qr, scene)
    path = QTM.with_suffix(".segments.json")
    want = json.loads(path.read_text())
    assert bpy.ops.quadrig.group_by_map(filepath=str(path)) == {"FINISHED"}
    assert scene.quadrig.segmentation == "MAP" and scene.quadrig.segments_method == "MAP"
    assert [i.name for i in scene.quadrig.segments] == list(want)
    assert arm[qr.segments.MAP_SOURCE_PROP] == str(path)
    assert bpy.ops.quadrig.fit(model="rigid") == {"FINISHED"}
    rep = json.loads(scene.quadrig.results_json)
    assert rep["segmentation"] == "MAP" and set(rep["segments"]) == set(want)
    for s, ls in want.items():
        assert sorted(rep["segments"][s]["markers"]) == sorted(ls)
    # Auto uses the stored map before marker sets and prefixes.
    seg = qr.segments.find_segments(qr.segments.gather(arm, 1, 20), "AUTO")
    assert seg.method == "MAP" and set(seg.mapping()) == set(want)


HOSTILE = [
    (b'{"a": ["X\xff"]}', "not UTF-8 text"),
    (b"[" * 100_000 + b"]" * 100_000, "recursion limit exceeded"),
    (b'{"segments": {"a": ["1"], "b": ["2"]}, "parents": [[["a"], "b"]]}', "must be strings"),
    (b'{"segments": []}', "'segments' is an empty list"),
    (b'{"pelvis": ["NOPE1", "NOPE2", "NOPE3"]}', "none of the segment map's 3 labels"),
]


@pytest.mark.parametrize("content, words", HOSTILE)
def test_group_by_map_refuses_hostile_files(scene, qr, tmp_path, content, words):
    import bpy

    arm, _, _ = _c3d_armature(bpy, qr, scene)
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(RuntimeError, match="bad.json|qtm") as e:
        bpy.ops.quadrig.group_by_map(filepath=str(path))
    assert words in str(e.value) and "Traceback" not in str(e.value)
    assert qr.segments.MAP_PROP not in arm
    # The same files on a collection of empties: refused, nothing moved.
    walk = bpy.data.collections.new("walk")
    scene.collection.children.link(walk)
    pos = np.random.default_rng(0).normal(size=(4, 3, 3))
    tmp = qr.importer.create_marker_empties(
        bpy.context, "tmp", ["LASI", "RASI", "SACR"], pos, 100.0, 1
    )
    for o in list(tmp.objects):
        tmp.objects.unlink(o)
        walk.objects.link(o)
    scene.quadrig.source_kind = "COLLECTION"
    scene.quadrig.source = walk
    with pytest.raises(RuntimeError) as e:
        bpy.ops.quadrig.group_by_map(filepath=str(path))
    assert words in str(e.value)
    assert not walk.children and len(walk.objects) == 3
