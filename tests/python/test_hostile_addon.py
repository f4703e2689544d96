"""Hostile input to the Blender add-on (issues 13 and 18): every operator
reports its errors (a RuntimeError from ``bpy.ops`` carrying the message,
never a Python traceback) and leaves the scene unchanged: object names,
data-block counts, marker keys, scene timing and QuadRig settings. Frames
outside Blender's range are re-based on import, (0, 0, 0) placeholders are
missing, Fit Rig samples the markers' keyed frames, and the glTF export is
the core's writer, staged with the rig.

The fit tests replace the single core call ``fitting._fit`` (as
test_addon_fit.py does) so that every failure can be driven; the last tests
use the real core."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest
import quadrig
from helpers import datablock_counts, demo_glb

# -- the scene, in full -----------------------------------------------------------


def _keys(bpy):
    """{action: {(data_path, index): keyframe coordinates}} of every action."""
    out = {}
    for a in bpy.data.actions:
        curves = {}
        for layer in a.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    for fc in bag.fcurves:
                        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
                        fc.keyframe_points.foreach_get("co", co)
                        curves[(fc.data_path, fc.array_index)] = co.tobytes()
        out[a.name] = curves
    return out


def snapshot(bpy):
    scene = bpy.context.scene
    p = scene.quadrig
    return {
        "objects": sorted(o.name for o in bpy.data.objects),
        "collections": sorted(
            (c.name, sorted(o.name for o in c.objects), dict(c.items()))
            for c in bpy.data.collections
        ),
        "counts": datablock_counts(bpy),
        "keys": _keys(bpy),
        "timing": (
            scene.frame_start,
            scene.frame_end,
            scene.frame_current,
            scene.render.fps,
            scene.render.fps_base,
        ),
        "props": (
            p.source.name if p.source else None,
            p.source_kind,
            p.last_rig,
            p.results_json,
            p.marker_count,
        ),
        "camera": scene.camera.name if scene.camera else None,
        "render": (scene.render.filepath, scene.render.engine, scene.render.resolution_x),
    }


def fails(bpy, op, message, **kw):
    """Run ``op`` expecting a reported error containing ``message``; the
    scene must be unchanged. Returns the error text."""
    before = snapshot(bpy)
    with pytest.raises(RuntimeError) as err:
        op(**kw)
    text = str(err.value)
    assert message in text, text
    assert "Traceback" not in text, text
    assert snapshot(bpy) == before
    return text


# -- a marker scene and a stand-in core -------------------------------------------


class StubCore:
    def __init__(self, qr, rigdata):
        self.qr, self.rigdata = qr, rigdata
        self.calls, self.error, self.gltf_error = [], None, None

    def __call__(self, positions, labels, segments, options, progress=None):
        self.calls.append((positions, labels, segments, options))
        if self.error is not None:
            raise self.error
        rig = self.rigdata.rig(frames=positions.shape[0], name=options["name"])
        return self.qr.fitting.CoreResult(rig, self.rigdata.report(rig), self.write_gltf)

    def write_gltf(self, path):
        if self.gltf_error is not None:
            raise self.gltf_error
        demo_glb(path, up_axis="Z", frames=5)


@pytest.fixture
def stub(qr, rigdata, monkeypatch):
    s = StubCore(qr, rigdata)
    monkeypatch.setattr(qr.fitting, "_fit", s)
    return s


def marker_scene(qr, scene, frames=5, first=1, positions=None):
    """A collection 'walk' with child collections pelvis and thigh of three
    keyed marker empties each."""
    import bpy

    walk = bpy.data.collections.new("walk")
    scene.collection.children.link(walk)
    rng = np.random.default_rng(4)
    labels = {"pelvis": ("LASI", "RASI", "SACR"), "thigh": ("RTHI", "RKNE", "RTH2")}
    for k, (seg, labs) in enumerate(labels.items()):
        c = bpy.data.collections.new(seg)
        walk.children.link(c)
        pos = (
            rng.normal(size=(frames, 3, 3))
            if positions is None
            else positions[:, 3 * k : 3 * k + 3]
        )
        tmp = qr.importer.create_marker_empties(bpy.context, "tmp", list(labs), pos, 50.0, first)
        for o in list(tmp.objects):
            tmp.objects.unlink(o)
            c.objects.link(o)
        bpy.data.collections.remove(tmp)
    scene.quadrig.source = walk
    return walk


# -- Fit Rig: bad sources ---------------------------------------------------------


def test_fit_with_an_empty_collection(scene, qr, stub):
    import bpy

    c = bpy.data.collections.new("empty")
    scene.collection.children.link(c)
    scene.quadrig.source = c
    fails(bpy, bpy.ops.quadrig.fit, "collection 'empty' has no animated empties")
    assert stub.calls == []


def test_fit_with_unanimated_empties(scene, qr, stub):
    import bpy

    c = bpy.data.collections.new("still")
    scene.collection.children.link(c)
    for name in ("A", "B", "C"):
        c.objects.link(bpy.data.objects.new(name, None))
    scene.quadrig.source = c
    fails(bpy, bpy.ops.quadrig.fit, "collection 'still' has no animated empties")


def test_fit_with_an_armature_without_keys(scene, qr, stub):
    import bpy

    arm = bpy.data.objects.new("c3d", bpy.data.armatures.new("c3d"))
    scene.collection.objects.link(arm)
    scene.quadrig.source_kind = "ARMATURE"
    scene.quadrig.source_armature = arm
    fails(bpy, bpy.ops.quadrig.fit, "armature 'c3d' has no bones with keyed locations")


def test_fit_with_no_armature_set_fails_its_poll(scene, qr, stub):
    import bpy

    marker_scene(qr, scene)
    scene.quadrig.source_kind = "ARMATURE"
    fails(bpy, bpy.ops.quadrig.fit, "poll")
    assert not bpy.ops.quadrig.find_segments.poll()


def test_fit_with_too_small_segments(scene, qr, stub):
    import bpy

    walk = marker_scene(qr, scene)
    # Groups under 3 markers are skipped by the core's policy (a warning);
    # with every group too small nothing is left to fit: an error.
    bpy.data.objects.remove(bpy.data.objects["RTH2"])
    bpy.data.objects.remove(bpy.data.objects["SACR"])
    assert walk.name == "walk"
    fails(bpy, bpy.ops.quadrig.fit, "every segment has fewer than 3 markers")


def test_fit_with_a_core_error_of_any_kind(scene, qr, stub):
    """Not only ValueError: an unexpected exception in the core call is
    reported with its type, not raised."""
    import bpy

    marker_scene(qr, scene)
    stub.error = KeyError("thigh")
    fails(bpy, bpy.ops.quadrig.fit, "KeyError: 'thigh'")


# -- Fit Rig: frame ranges ------------------------------------------------------------


def test_fit_samples_the_keyed_frames_not_a_huge_scene_range(scene, qr, stub):
    import bpy

    marker_scene(qr, scene, frames=5, first=3)
    scene.frame_start, scene.frame_end = 0, 1_048_574
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    positions = stub.calls[-1][0]
    assert positions.shape == (5, 6, 3) and not np.isnan(positions).any()
    assert bpy.data.objects["walk_rig"]["quadrig_frame_start"] == 3


def test_fit_samples_the_overlap_of_scene_range_and_keys(scene, qr, stub):
    import bpy

    marker_scene(qr, scene, frames=10, first=1)
    scene.frame_start, scene.frame_end = 4, 100
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    assert stub.calls[-1][0].shape[0] == 7  # frames 4..10
    assert bpy.data.objects["walk_rig"]["quadrig_frame_start"] == 4


def test_fit_with_a_scene_range_beside_the_keys(scene, qr, stub):
    import bpy

    marker_scene(qr, scene, frames=5, first=1)
    scene.frame_start, scene.frame_end = 100, 200
    fails(bpy, bpy.ops.quadrig.fit, "the scene frame range 100..200 holds none of the markers")
    fails(bpy, bpy.ops.quadrig.check_markers, "holds none of the markers' keys (frames 1..5)")
    fails(bpy, bpy.ops.quadrig.find_segments, "holds none of the markers' keys")
    assert stub.calls == []


def test_zero_placeholders_are_missing_with_a_warning(scene, qr, stub, capfd):
    """Location keys at exactly (0, 0, 0) (an exporter's placeholder for a
    gap, here on frames also keyed hidden) are missing, not data."""
    import bpy

    rng = np.random.default_rng(8)
    pos = rng.normal(size=(6, 6, 3))
    walk = marker_scene(qr, scene, frames=6, positions=pos)
    lasi = bpy.data.objects["LASI"]
    bag = qr.markers.channelbag(lasi)
    for k in range(3):
        fc = bag.fcurves.find("location", index=k)
        fc.keyframe_points[2].co = (3.0, 0.0)
        fc.keyframe_points[3].co = (4.0, 0.0)
    qr.anim.write_curve(
        lasi.animation_data.action,
        lasi,
        "hide_viewport",
        0,
        np.array([1.0, 3.0, 5.0]),
        np.array([0.0, 1.0, 0.0]),
        "CONSTANT",
    )
    # A marker near the origin, but not exactly at it, is data.
    rasi = qr.markers.channelbag(bpy.data.objects["RASI"])
    for k in range(3):
        rasi.fcurves.find("location", index=k).keyframe_points[1].co = (2.0, 1e-6 * (k == 0))
    capfd.readouterr()
    assert bpy.ops.quadrig.check_markers() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "2 keyed frames of 1 markers at exactly (0, 0, 0) read as missing" in out
    assert "LASI (2)" in out
    assert scene.quadrig.missing_percent == pytest.approx(100 * 2 / 36)
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    positions, labels = stub.calls[-1][:2]
    col = labels.index("LASI")
    assert np.isnan(positions[2:4, col]).all() and not np.isnan(positions[[0, 1, 4, 5], col]).any()
    report = json.loads(scene.quadrig.results_json)
    assert any("(0, 0, 0) read as missing" in w for w in report["addon_warnings"])
    assert qr.markers.placeholder_counts(walk, 1, 6) == {"LASI": 2}
    assert not np.isnan(positions[1, labels.index("RASI")]).any()


# -- Fit Rig: the glTF export, one transaction with the rig ------------------------


@pytest.mark.parametrize(
    "path, message",
    [
        ("/proc/quadrig/rig.glb", "/proc/quadrig: cannot write here"),
        ("{tmp}/rig.fbx", "glTF output needs a .glb or .gltf extension"),
        ("{tmp}", "is a folder, not a file name"),
        ("{tmp}/", "is a folder, not a file name"),
        ("//rig.glb", "is relative to the .blend file, which is not saved yet"),
        ("{tmp}/a-file/rig.glb", "a-file: cannot write here: {tmp}/a-file is not a folder"),
    ],
)
def test_fit_with_an_unwritable_export_changes_nothing(scene, qr, stub, tmp_path, path, message):
    import bpy

    (tmp_path / "a-file").write_text("x")
    marker_scene(qr, scene)
    listing = sorted(os.listdir(tmp_path))
    fails(
        bpy,
        bpy.ops.quadrig.fit,
        message.format(tmp=tmp_path),
        export_gltf=path.format(tmp=tmp_path),
    )
    assert sorted(os.listdir(tmp_path)) == listing  # no staging folder left
    # A path that cannot be written is refused before the fit runs; the
    # extension is the core writer's rule, checked when it writes.
    assert len(stub.calls) == (1 if path.endswith(".fbx") else 0)


def test_modal_fit_whose_export_fails_reports_and_stops(scene, qr, stub, tmp_path):
    """The modal path: the error in its last step is reported, the timer
    stopped, the scene unchanged."""
    import bpy
    from helpers import FakeModalOp

    marker_scene(qr, scene)
    settings = qr.fitting.FitSettings(export_gltf=str(tmp_path / "rig.glb"))
    inp = qr.fitting.prepare(bpy.context, settings)
    stub.gltf_error = OSError(28, "No space left on device")
    before = snapshot(bpy)
    op = FakeModalOp(bpy.types.QUADRIG_OT_fit, qr.fitting.FitJob(inp).start())
    assert op._job.wait(5)
    assert op.modal(bpy.context, "TIMER") == {"CANCELLED"}
    kind, msg = op.reports[-1]
    assert kind == {"ERROR"} and "No space left on device" in msg
    assert snapshot(bpy) == before and os.listdir(tmp_path) == []


def test_fit_with_a_failing_writer_keeps_the_old_rig_and_file(scene, qr, stub, tmp_path):
    import bpy

    marker_scene(qr, scene)
    glb = tmp_path / "rig.glb"
    assert bpy.ops.quadrig.fit(export_gltf=str(glb)) == {"FINISHED"}
    old = glb.read_bytes()
    stub.gltf_error = OSError(28, "No space left on device")
    text = fails(bpy, bpy.ops.quadrig.fit, "No space left on device", export_gltf=str(glb))
    assert f"glTF export to {glb} failed" in text
    assert glb.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["rig.glb"]


def test_fit_when_the_file_cannot_be_moved_in_keeps_everything(
    scene, qr, stub, tmp_path, monkeypatch
):
    """The rig is written (pending) before the file is moved in; a failed
    move removes the new rig again and restores the old file."""
    import bpy
    from quadrig import outputs

    marker_scene(qr, scene)
    glb = tmp_path / "rig.glb"
    assert bpy.ops.quadrig.fit(export_gltf=str(glb)) == {"FINISHED"}
    old = glb.read_bytes()
    real = os.replace

    def flaky(src, dst):
        if ".quadrig-staging-" in str(src) and not str(src).endswith(".old"):
            raise OSError(5, "Input/output error", str(dst))
        return real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", flaky)
    fails(bpy, bpy.ops.quadrig.fit, "cannot replace: Input/output error", export_gltf=str(glb))
    assert glb.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["rig.glb"]


def test_a_failed_export_pushes_no_undo_step(scene, qr, stub, tmp_path):
    """After a good fit, a fit whose export fails changes nothing and pushes
    nothing: undo still takes the first fit back."""
    import bpy

    marker_scene(qr, scene)
    before = snapshot(bpy)
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    fails(bpy, bpy.ops.quadrig.fit, "cannot write here", export_gltf="/proc/quadrig/rig.glb")
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert snapshot(bpy) == before


def test_a_cancelled_fit_changes_nothing(scene, qr, stub):
    import bpy

    marker_scene(qr, scene)
    before = snapshot(bpy)
    job = qr.fitting.FitJob(qr.fitting.prepare(bpy.context, qr.fitting.FitSettings()))
    job.cancel()
    job.start().wait(5)
    assert job.cancelled and snapshot(bpy) == before


# -- Check Markers, Find Segments ---------------------------------------------------


def test_check_markers_with_no_markers(scene, qr):
    import bpy

    fails(bpy, bpy.ops.quadrig.check_markers, "has no animated empties")


def test_find_segments_with_no_markers(scene, qr):
    import bpy

    c = bpy.data.collections.new("empty")
    scene.collection.children.link(c)
    scene.quadrig.source = c
    fails(bpy, bpy.ops.quadrig.find_segments, "collection 'empty' has no animated empties")


# -- Render Preview ------------------------------------------------------------------


@pytest.fixture
def rig_scene(scene, qr, rigdata):
    import bpy

    src = bpy.data.collections.new("markers")
    scene.collection.children.link(src)
    qr.rigwriter.write_rig(bpy.context, rigdata.rig(), {}, src, "fit-1")
    scene.quadrig.last_rig = "markers_rig"
    return scene


@pytest.mark.parametrize(
    "path, message",
    [
        ("/proc/quadrig/p.png", "/proc/quadrig: cannot write here"),
        ("{tmp}/a-file/p.png", "a-file: cannot write here: {tmp}/a-file is not a folder"),
        ("{tmp}", "is a folder, not a file name"),
        ("", "Render Preview: no file path given"),
        ("//p.png", "is relative to the .blend file, which is not saved yet"),
    ],
)
def test_render_preview_to_a_bad_path(rig_scene, qr, tmp_path, path, message):
    import bpy

    (tmp_path / "a-file").write_text("x")
    fails(
        bpy,
        bpy.ops.quadrig.render_preview,
        message.format(tmp=tmp_path),
        filepath=path.format(tmp=tmp_path),
        resolution=16,
    )


def test_render_preview_replaces_the_old_picture_whole(rig_scene, qr, tmp_path):
    import bpy

    png = tmp_path / "p.png"
    png.write_bytes(b"old picture")
    assert bpy.ops.quadrig.render_preview(filepath=str(png), resolution=16) == {"FINISHED"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(os.listdir(tmp_path)) == ["p.png"]


# -- Import ------------------------------------------------------------------------------


def _trc(path, frames, markers, first_frame):
    rng = np.random.default_rng(1)
    pos = rng.normal(scale=300.0, size=(frames, markers, 3))
    labels = [f"M{k}_x" for k in range(markers)]
    rows = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames",
        f"100\t100\t{frames}\t{markers}\tmm\t100\t{first_frame}\t{frames}",
        "Frame#\tTime\t" + "\t\t\t".join(labels),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(markers)),
    ]
    for f in range(frames):
        vals = "\t".join(f"{v:.4f}" for v in pos[f].ravel())
        rows.append(f"{first_frame + f}\t{f / 100:.4f}\t{vals}")
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("first", [2_000_001, -50, 1_048_570])
def test_import_rebases_frames_outside_blenders_range(scene, qr, tmp_path, capfd, first):
    import bpy

    path = _trc(tmp_path / "take.trc", 12, 4, first)
    cap = quadrig.read(str(path))
    assert cap.first_frame == first
    capfd.readouterr()
    assert bpy.ops.quadrig.import_markers(filepath=str(path), up_axis="Y") == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"file frames {first}..{first + 11} are outside Blender's frame range" in out
    assert "imported at 1..12" in out
    assert (scene.frame_start, scene.frame_end) == (1, 12)
    coll = scene.quadrig.source
    assert coll["quadrig_frame_offset"] == 1 - first
    assert bpy.ops.quadrig.check_markers() == {"FINISHED"}
    assert scene.quadrig.frame_count == 12 and scene.quadrig.missing_percent == 0.0


def test_import_keeps_frames_inside_blenders_range(scene, qr, tmp_path):
    import bpy

    path = _trc(tmp_path / "take.trc", 12, 4, 5)
    assert bpy.ops.quadrig.import_markers(filepath=str(path)) == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == (5, 16)
    assert scene.quadrig.source["quadrig_frame_offset"] == 0


def test_a_take_longer_than_blenders_range_is_refused(qr):
    assert qr.importer.blender_first_frame(0, 1_048_575) == 0
    with pytest.raises(ValueError, match="1048576 frames do not fit Blender's frame range"):
        qr.importer.blender_first_frame(1, 1_048_576)
    assert qr.importer.blender_first_frame(-3, 10) == 1


@pytest.mark.parametrize(
    "content, message",
    [(b"", "empty.c3d"), (b"\x02\x50" + b"\x00" * 600, "empty.c3d"), (b"PathFileType", "")],
    ids=["empty", "c3d-header", "trc-junk"],
)
def test_import_of_a_broken_file(scene, qr, tmp_path, content, message):
    import bpy

    path = tmp_path / ("empty.c3d" if message else "junk.trc")
    path.write_bytes(content)
    fails(bpy, bpy.ops.quadrig.import_markers, message or "junk.trc", filepath=str(path))


def test_import_of_a_missing_file(scene, qr, tmp_path):
    import bpy

    fails(bpy, bpy.ops.quadrig.import_markers, "nope.c3d", filepath=str(tmp_path / "nope.c3d"))


def test_import_failing_half_way_leaves_nothing(scene, qr, tmp_path, monkeypatch):
    import bpy

    path = _trc(tmp_path / "take.trc", 12, 4, 5)
    real = qr.anim.write_vector
    calls = []

    def flaky(*a, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("out of memory")
        return real(*a, **kw)

    monkeypatch.setattr(qr.anim, "write_vector", flaky)
    fails(bpy, bpy.ops.quadrig.import_markers, "RuntimeError: out of memory", filepath=str(path))


@pytest.mark.parametrize(
    "text",
    ["{", "[1, 2]", '{"pelvis": 5}', b"\xff\xfe{", '{"seg": ["NOPE1", "NOPE2", "NOPE3"]}'],
    ids=["truncated", "list", "labels-not-list", "not-utf8", "unknown-labels"],
)
def test_import_with_a_bad_map_beside_it_imports_flat(scene, qr, tmp_path, capfd, text):
    import bpy

    path = _trc(tmp_path / "take.trc", 6, 4, 1)
    sidecar = tmp_path / "take.segments.json"
    sidecar.write_bytes(text if isinstance(text, bytes) else text.encode())
    capfd.readouterr()
    assert bpy.ops.quadrig.import_markers(filepath=str(path)) == {"FINISHED"}
    assert "segment map not applied" in capfd.readouterr().out
    coll = scene.quadrig.source
    assert not coll.children and len(coll.objects) == 4


# -- the real core: the add-on's glTF is the core's writer ------------------------


def test_addon_gltf_is_the_core_writer(qr, scene, tmp_path, capfd):
    import bpy

    c = quadrig.synthetic_chain(kind="leg", frames=60, soft_tissue_mm=8.0, noise=0.3, seed=5)
    pos = (c["positions"] * 1e-3).astype(np.float32).astype(np.float64)
    coll = qr.importer.create_marker_empties(bpy.context, "leg", c["labels"], pos, c["rate"], 1)
    scene.quadrig.source = coll
    glb = tmp_path / "leg.glb"
    capfd.readouterr()
    assert bpy.ops.quadrig.fit(segmentation="PREFIX", export_gltf=str(glb)) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "has no primitives" not in out and "Baking animation" not in out
    data = glb.read_bytes()
    assert data[:4] == b"glTF"
    n = int.from_bytes(data[12:16], "little")
    gltf = json.loads(data[20 : 20 + n])
    assert gltf["asset"]["generator"].startswith("quadrig ")
    report = json.loads(scene.quadrig.results_json)
    names = {m["name"] for m in gltf["meshes"]}
    assert names == set(report["segments"])
    for m in gltf["meshes"]:
        keys = m["extras"]["targetNames"]
        assert len(keys) == 17 and "gamma_33" not in keys
    assert gltf["animations"] and len(gltf["skins"]) == 1
    assert sorted(os.listdir(tmp_path)) == ["leg.glb"]
    issues = khronos_validate(glb)
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]


def khronos_validate(path):
    """The Khronos glTF validator's issues for ``path`` (tests/gltf, as the
    Rust glTF tests run it; ``npm ci`` there once if needed)."""
    folder = pathlib.Path(__file__).resolve().parents[1] / "gltf"
    if not (folder / "node_modules" / "gltf-validator").exists():
        subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=folder, check=True)
    r = subprocess.run(
        ["node", str(folder / "validate.mjs"), str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(r.stdout)["issues"]


@pytest.mark.parametrize(
    "bound, message",
    [
        # 0 cannot be set: the property's hard minimum is positive (the
        # core's range; test_addon_ui checks it).
        (1.0, "bound must be below 1 with the volume constraint"),
    ],
)
def test_a_bound_the_core_refuses_is_reported(qr, scene, bound, message):
    """The bound's rule is the core's (check_options); the add-on reports it."""
    import bpy

    c = quadrig.synthetic_chain(kind="leg", frames=30, soft_tissue_mm=0.0, noise=0.3, seed=2)
    pos = (c["positions"] * 1e-3).astype(np.float32).astype(np.float64)
    coll = qr.importer.create_marker_empties(bpy.context, "leg", c["labels"], pos, c["rate"], 1)
    scene.quadrig.source = coll
    fails(bpy, bpy.ops.quadrig.fit, message, segmentation="PREFIX", bound=bound)
