"""Segment discovery (``segments``) and the marker readers behind it."""

import numpy as np
import pytest


def _empties(qr, bpy, coll, labels, frames=6, missing=()):
    """Keyed empties via the importer's bulk writer, moved into ``coll``."""
    rng = np.random.default_rng(len(labels))
    pos = rng.normal(size=(frames, len(labels), 3))
    for f, p in missing:
        pos[f, p] = np.nan
    tmp = qr.importer.create_marker_empties(bpy.context, "tmp", labels, pos, 100.0, 1)
    for o in list(tmp.objects):
        tmp.objects.unlink(o)
        coll.objects.link(o)
    bpy.data.collections.remove(tmp)
    return pos


def _coll(bpy, name, parent):
    c = bpy.data.collections.new(name)
    parent.children.link(c)
    return c


def test_child_collections_with_nesting(scene, qr):
    import bpy

    walk = _coll(bpy, "walk", scene.collection)
    pelvis = _coll(bpy, "pelvis", walk)
    thigh = _coll(bpy, "thigh", pelvis)
    _empties(qr, bpy, pelvis, ["LASI", "RASI", "SACR"])
    _empties(qr, bpy, thigh, ["RTHI", "RKNE", "RTH2"], missing=[(f, 0) for f in range(4)])
    _empties(qr, bpy, walk, ["HEAD"])
    src = qr.segments.gather(walk, 1, 6)
    seg = qr.segments.find_segments(src)
    assert seg.method == "COLLECTIONS"
    assert seg.mapping() == {"pelvis": ["LASI", "RASI", "SACR"], "thigh": ["RKNE", "RTH2", "RTHI"]}
    assert seg.parents() == {"thigh": "pelvis"}
    assert seg.unassigned == ["HEAD"]
    # RTHI misses 4 of 6 frames: more than half.
    assert seg.problems() == ["thigh: marker RTHI missing in 67% of frames"]


def test_label_prefix(scene, qr):
    import bpy

    walk = _coll(bpy, "walk", scene.collection)
    _empties(qr, bpy, walk, ["R_thigh_M01", "R_thigh_M02", "R_thigh_M03", "pelvis_A", "LASI"])
    seg = qr.segments.find_segments(qr.segments.gather(walk, 1, 6))
    assert seg.method == "PREFIX"
    # The core's policy, as the CLI: a group under 3 markers is skipped with
    # a warning naming it (listed in the panel with why), not fitted.
    assert seg.mapping() == {"R_thigh": ["R_thigh_M01", "R_thigh_M02", "R_thigh_M03"]}
    assert [(s.name, s.markers, s.warnings) for s in seg.skipped] == [
        ("pelvis", ["pelvis_A"], ["pelvis: only 1 marker(s), 3 needed"])
    ]
    assert seg.parents() is None
    assert seg.unassigned == ["LASI"]
    assert seg.problems() == [
        "1 marker(s) without a segment prefix skipped: LASI",
        "1 prefix group(s) with fewer than 3 markers skipped: pelvis (pelvis_A)",
    ]
    with pytest.raises(ValueError, match="no child collection"):
        qr.segments.find_segments(qr.segments.gather(walk, 1, 6), "COLLECTIONS")


def _armature(bpy, scene, bones):
    """An armature with (name, parent, head, tail) bones."""
    arm = bpy.data.objects.new("skel", bpy.data.armatures.new("skel"))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    ebs = {}
    for name, parent, head, tail in bones:
        eb = arm.data.edit_bones.new(name)
        eb.head, eb.tail = head, tail
        if parent:
            eb.parent = ebs[parent]
        ebs[name] = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm


def test_bone_parents_and_world_positions(scene, qr):
    import bpy
    from mathutils import Matrix

    arm = _armature(
        bpy,
        scene,
        [
            ("hips", None, (0, 0, 1), (0, 0, 1.2)),
            ("spine", "hips", (0, 0, 1.2), (0, 0, 1.5)),
            ("shin", "spine", (0.1, 0, 0.5), (0.1, 0, 0.1)),
        ],
    )
    arm.location = (0.5, -0.25, 0.0)
    walk = _coll(bpy, "walk", scene.collection)
    _empties(qr, bpy, walk, ["A1", "A2", "A3", "B1", "B2", "B3", "C"])
    for o in walk.objects:
        bone = {"A": "hips", "B": "shin"}.get(o.name[0])
        if bone:
            o.parent = arm
            o.parent_type = "BONE"
            o.parent_bone = bone
            o.matrix_parent_inverse = Matrix.Rotation(0.3, 4, "X")
    seg = qr.segments.find_segments(qr.segments.gather(walk, 1, 6))
    assert seg.method == "ARMATURE"
    # spine holds no markers: shin's parent is the nearest segment above it.
    assert seg.mapping() == {"hips": ["A1", "A2", "A3"], "shin": ["B1", "B2", "B3"]}
    assert seg.parents() == {"shin": "hips"}
    assert seg.unassigned == ["C"]
    # World positions of bone-parented markers, checked against Blender's own.
    objs = qr.markers.marker_empties(walk)
    got = qr.markers.sample_markers(objs, 1, 6)
    for f in (1, 4):
        scene.frame_set(f)
        want = np.array([tuple(o.matrix_world.translation) for o in objs])
        np.testing.assert_allclose(got[f - 1], want, atol=1e-6)


def test_marker_armature(scene, qr):
    """An armature whose bones are markers (like the io_anim_c3d importer makes):
    bone heads at the origin pointing up, pose bone locations keyed."""
    import bpy

    names = ["LASI", "RASI", "SACR"]
    arm = _armature(bpy, scene, [(n, None, (0, 0, 0), (0, 0, 0.02)) for n in names])
    arm.location = (1.0, 2.0, 0.0)
    arm.rotation_euler = (0.0, 0.0, 0.7)
    rng = np.random.default_rng(0)
    loc = rng.normal(size=(5, 3, 3))
    action = qr.anim.new_action(arm, "c3d")
    frames = np.arange(1, 6, dtype=float)
    for p, n in enumerate(names):
        vals = loc[:, p].copy()
        if n == "RASI":
            vals[2] = np.nan  # not keyed at frame 3
        qr.anim.write_vector(action, arm, f'pose.bones["{n}"].location', frames, vals)
    assert qr.markers.is_marker_armature(arm)
    src = qr.segments.gather(arm, 1, 5)
    assert src.labels == names and src.objects is None
    for f in (1, 2, 4, 5):
        scene.frame_set(f)
        want = np.array([tuple(arm.matrix_world @ arm.pose.bones[n].head) for n in names])
        np.testing.assert_allclose(src.positions[f - 1], want, atol=1e-6)
    assert np.isnan(src.positions[2, 1]).all() and not np.isnan(src.positions[2, 0]).any()
    with pytest.raises(ValueError, match="no segments"):
        qr.segments.find_segments(src)


def test_find_segments_operator(scene, qr):
    import bpy

    walk = _coll(bpy, "walk", scene.collection)
    _empties(qr, bpy, _coll(bpy, "pelvis", walk), ["LASI", "RASI", "SACR"])
    _empties(qr, bpy, _coll(bpy, "thigh", walk), ["RTHI", "RKNE"])
    scene.quadrig.source = walk
    scene.frame_start, scene.frame_end = 1, 6
    assert bpy.ops.quadrig.find_segments() == {"FINISHED"}
    items = scene.quadrig.segments
    assert [(i.name, i.marker_count) for i in items] == [("pelvis", 3), ("thigh", 2)]
    assert items["thigh"].warning == "thigh: only 2 marker(s), 3 needed"
    assert scene.quadrig.segments_method == "COLLECTIONS"
    # Two top-level segment collections: no tree given, the core finds it.
    assert items["thigh"].parent == ""


def _write_map(tmp_path, data):
    import json

    path = tmp_path / "map.json"
    path.write_text(json.dumps(data))
    return path


def test_group_by_map_operator(scene, qr, tmp_path):
    """A segment map file groups the empties into nested child collections;
    re-running replaces its collections; the markers are only moved."""
    import bpy

    walk = _coll(bpy, "walk", scene.collection)
    labels = ["LASI", "RASI", "SACR", "RTHI", "RKNE", "RTH2", "HEAD"]
    _empties(qr, bpy, walk, labels)
    scene.quadrig.source_kind = "COLLECTION"
    scene.quadrig.source = walk
    bpy.data.collections.new("thigh")  # a user's datablock takes the name
    data = {
        "segments": [
            {"name": "pelvis", "markers": ["LASI", "RASI", "SACR"]},
            {"name": "thigh", "markers": ["RTHI", "RKNE", "RTH2", "RTH9"]},
        ],
        "parents": [["pelvis", "thigh"]],
    }
    path = _write_map(tmp_path, data)
    n_objects = len(bpy.data.objects)
    assert bpy.ops.quadrig.group_by_map(filepath=str(path)) == {"FINISHED"}
    assert [c[qr.segments.MAP_TAG] for c in walk.children] == ["pelvis"]
    thigh = walk.children[0].children[0]
    assert thigh.name == "thigh.001" and thigh[qr.segments.MAP_TAG] == "thigh"
    assert sorted(o.name for o in thigh.objects) == ["RKNE", "RTH2", "RTHI"]
    assert [o.name for o in walk.objects] == ["HEAD"]
    seg = qr.segments.find_segments(qr.segments.gather(walk, 1, 6))
    assert seg.method == "COLLECTIONS"
    assert seg.mapping() == {"pelvis": ["LASI", "RASI", "SACR"], "thigh": ["RKNE", "RTH2", "RTHI"]}
    assert seg.parents() == {"thigh": "pelvis"}
    assert [s.name for s in scene.quadrig.segments] == ["pelvis", "thigh"]
    # Again, flat this time: the old collections go, nothing is duplicated.
    data = {"pelvis": ["LASI", "RASI", "SACR"], "thigh": ["RTHI", "RKNE", "RTH2"]}
    n_coll = len(bpy.data.collections)
    assert bpy.ops.quadrig.group_by_map(filepath=str(_write_map(tmp_path, data))) == {"FINISHED"}
    assert len(bpy.data.collections) == n_coll
    assert sorted(c[qr.segments.MAP_TAG] for c in walk.children) == ["pelvis", "thigh"]
    assert len(bpy.data.objects) == n_objects
    assert len(qr.markers.marker_empties(walk)) == len(labels)
    # Ctrl-Z (headless: the operator pushed its own steps) brings the
    # nested layout back; then clearing the map puts every empty back in the
    # source collection.
    assert bpy.ops.ed.undo() == {"FINISHED"}
    walk = bpy.data.collections["walk"]
    assert [c[qr.segments.MAP_TAG] for c in walk.children] == ["pelvis"]
    assert [c[qr.segments.MAP_TAG] for c in walk.children[0].children] == ["thigh"]
    assert qr.segments.clear_map(walk) == 2
    assert sorted(o.name for o in walk.objects) == sorted(labels) and not walk.children


def test_group_by_map_errors_change_nothing(scene, qr, tmp_path):
    import bpy

    walk = _coll(bpy, "walk", scene.collection)
    _empties(qr, bpy, walk, ["LASI", "RASI", "SACR"])
    scene.quadrig.source_kind = "COLLECTION"
    scene.quadrig.source = walk
    n_coll = len(bpy.data.collections)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    other = _write_map(tmp_path, {"arm": ["RSHO", "RELB", "RWRA"]})
    for path in (bad, other, tmp_path / "missing.json"):
        with pytest.raises(RuntimeError, match="not valid JSON|none of|cannot read"):
            bpy.ops.quadrig.group_by_map(filepath=str(path))
        assert len(bpy.data.collections) == n_coll
        assert sorted(o.name for o in walk.objects) == ["LASI", "RASI", "SACR"]


def test_marker_set_found_on_an_imported_cmu_take(scene, qr, shared):
    import bpy

    path = shared / "data" / "c3d" / "cmu_01_01.c3d"
    assert bpy.ops.quadrig.import_markers(filepath=str(path)) == {"FINISHED"}
    coll = scene.quadrig.source
    seg = qr.segments.find_segments(
        qr.segments.gather(coll, scene.frame_start, scene.frame_start + 99)
    )
    assert seg.method == "MARKER_SET"
    assert seg.mapping()["pelvis"] == ["LFWT", "RFWT", "LBWT", "RBWT"]  # the set's order
    assert len(seg.segments) == 7
    assert seg.parents() == {"head": "thorax", "thorax": "pelvis"}  # feet, hands: roots
    # Forced to label prefixes instead, the CMU labels give none.
    with pytest.raises(ValueError, match="'<segment>_<marker>'"):
        qr.segments.find_segments(qr.segments.gather(coll, 1, 10), "PREFIX")
