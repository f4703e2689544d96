"""The headless render check ``preview.render_preview``."""

import numpy as np
import pytest


def _pixels(bpy, path):
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, 4)


@pytest.mark.parametrize("engine", ["BLENDER_WORKBENCH", "CYCLES"])
def test_render_shows_the_rig(scene, qr, rigdata, tmp_path, engine):
    import bpy

    src = bpy.data.collections.new("markers")
    scene.collection.children.link(src)
    rig = rigdata.rig()
    # A bigger closed surface on the pelvis, so the rig covers a good part of the frame.
    m = rig["meshes"][0]
    m["vertices"] = np.array(
        [[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0], [0, 0, 0.3], [0.2, 0.2, 0.2]], dtype=float
    )
    m["faces"] = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3], [1, 2, 4]])
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, src, "fit-1")
    scene.render.engine = "CYCLES" if engine == "BLENDER_WORKBENCH" else "BLENDER_WORKBENCH"
    if engine == "CYCLES":
        scene.cycles.samples = 4
    n_objects, camera = len(bpy.data.objects), scene.camera
    path = str(tmp_path / "preview.png")
    assert qr.preview.render_preview(bpy.context, path, 64, engine, rig=arm) == path
    px = _pixels(bpy, path)
    assert px.shape == (64, 64, 4)
    background = px[0, 0, :3]
    differs = np.abs(px[..., :3] - background).max(axis=2) > 0.02
    assert 0.02 < differs.mean() < 0.98  # the rig is in the picture, and framed
    # The scene is left as it was.
    assert len(bpy.data.objects) == n_objects and scene.camera == camera
    assert scene.render.engine != engine and not bpy.data.cameras


def test_empty_scene_renders_background_only(scene, qr, tmp_path):
    """The check above can fail: an empty rig (no meshes) has only bones,
    which do not render."""
    import bpy

    src = bpy.data.collections.new("markers")
    scene.collection.children.link(src)
    rig = {
        "name": "m",
        "rate": 10.0,
        "frames": 1,
        "unit_to_metres": 1.0,
        "bones": [
            {
                "name": "b",
                "parent": None,
                "joint": "root",
                "head": np.zeros(3),
                "tail": np.array([0, 0.5, 0]),
                "rest": np.eye(4),
                "pose": np.eye(4)[None],
                "basis_location": np.zeros((1, 3)),
                "basis_rotation": np.array([[1.0, 0, 0, 0]]),
            }
        ],
        "meshes": [],
    }
    arm = qr.rigwriter.write_rig(bpy.context, rig, {}, src, "fit-1")
    path = str(tmp_path / "empty.png")
    qr.preview.render_preview(bpy.context, path, 32, rig=arm)
    px = _pixels(bpy, path)
    assert np.abs(px[..., :3] - px[0, 0, :3]).max() < 0.02


def test_render_preview_operator(scene, qr, rigdata, tmp_path):
    import bpy

    src = bpy.data.collections.new("markers")
    scene.collection.children.link(src)
    qr.rigwriter.write_rig(bpy.context, rigdata.rig(), {}, src, "fit-1")
    assert not bpy.ops.quadrig.render_preview.poll()
    scene.quadrig.last_rig = "markers_rig"
    path = str(tmp_path / "op.png")
    assert bpy.ops.quadrig.render_preview(filepath=path, resolution=32) == {"FINISHED"}
    assert _pixels(bpy, path).shape == (32, 32, 4)
