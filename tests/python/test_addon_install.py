"""The built extension in real bpy: install, enable, run an operator that
calls the Rust core, uninstall."""

import numpy as np


def _keyed_empty(bpy, name, coll, frames_xyz):
    obj = bpy.data.objects.new(name, None)
    coll.objects.link(obj)
    for f, xyz in frames_xyz:
        obj.location = xyz
        obj.keyframe_insert("location", frame=f)
    return obj


def test_panel_and_operators_registered(addon):
    bpy = addon
    assert hasattr(bpy.types, "QUADRIG_PT_main")
    assert bpy.types.QUADRIG_PT_main.bl_category == "QuadRig"
    assert hasattr(bpy.types.Scene, "quadrig")


def test_check_markers_calls_core(scene):
    import bpy

    coll = bpy.data.collections.new("markers")
    scene.collection.children.link(coll)
    scene.frame_start, scene.frame_end = 1, 10
    _keyed_empty(bpy, "A", coll, [(f, (f, 0, 0)) for f in range(1, 11)])
    # B misses frames 4..5: counted as missing, not read at an interpolated spot.
    _keyed_empty(bpy, "B", coll, [(f, (0, f, 0)) for f in range(1, 11) if f not in (4, 5)])
    scene.quadrig.source = coll
    assert bpy.ops.quadrig.check_markers() == {"FINISHED"}
    props = scene.quadrig
    assert props.marker_count == 2 and props.frame_count == 10
    assert np.isclose(props.missing_percent, 10.0)
    import quadrig

    assert props.core_version == quadrig.__version__


def test_check_markers_without_markers_is_an_error(scene):
    import bpy

    coll = bpy.data.collections.new("nothing")
    scene.collection.children.link(coll)
    scene.quadrig.source = coll
    try:
        bpy.ops.quadrig.check_markers()
    except RuntimeError as e:
        assert "no animated empties" in str(e)
    else:
        raise AssertionError("expected an error report")
