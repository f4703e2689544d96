"""The fit operator ``quadrig.fit``: gathering, validation, the core call,
writing, errors, background job, undo, glTF export.

These are unit tests of the bpy layer: the single core call
``fitting._fit(positions, labels, segments, options)`` is replaced by
``_StubCore`` (a synthetic rig dict) so that every path (errors, background
job, Esc, undo/redo, overrides) can be driven deterministically. The real
core, end to end, is tested in ``test_e2e_blender.py``.
"""

import json
import os
import re

import numpy as np
import pytest
from helpers import FakeModalOp, demo_glb


class _StubCore:
    """Stands in for ``fitting._fit``; records its arguments."""

    def __init__(self, qr, rigdata):
        self.qr, self.rigdata = qr, rigdata
        self.calls = []
        self.error = None
        self.gltf_paths = []  # where the stub's glTF writer was asked to write

    def __call__(self, positions, labels, segments, options, progress=None):
        self.calls.append((positions, labels, segments, options))
        self.progress = progress
        if self.error is not None:
            raise self.error
        rig = self.rigdata.rig(frames=positions.shape[0], name=options["name"])
        return self.qr.fitting.CoreResult(rig, self.rigdata.report(rig), self.write_gltf)

    def write_gltf(self, path):
        """The core's writer, on its built-in demo rig (the stub has no body)."""

        self.gltf_paths.append(path)
        demo_glb(path, up_axis="Z", frames=5)


@pytest.fixture
def stub_core(qr, rigdata, monkeypatch):
    stub = _StubCore(qr, rigdata)
    monkeypatch.setattr(qr.fitting, "_fit", stub)  # the bpy layer alone (module docstring)
    return stub


def _marker_scene(qr, scene, frames=5, thigh=("RTHI", "RKNE", "RTH2")):
    import bpy

    walk = bpy.data.collections.new("walk")
    scene.collection.children.link(walk)
    rng = np.random.default_rng(4)
    for seg, labels in (("pelvis", ("LASI", "RASI", "SACR")), ("thigh", thigh)):
        c = bpy.data.collections.new(seg)
        walk.children.link(c)
        pos = rng.normal(size=(frames, len(labels), 3))
        tmp = qr.importer.create_marker_empties(bpy.context, "tmp", list(labels), pos, 50.0, 1)
        for o in list(tmp.objects):
            tmp.objects.unlink(o)
            c.objects.link(o)
        bpy.data.collections.remove(tmp)
    scene.quadrig.source = walk
    return walk


def _snapshot(bpy):
    d = bpy.data
    return (
        sorted(o.name for o in d.objects),
        sorted(c.name for c in d.collections),
        len(d.actions),
        len(d.meshes),
        len(d.armatures),
        {c.name: dict(c.items()) for c in d.collections},
        bpy.context.scene.quadrig.results_json,
    )


def test_fit_writes_rig_and_results(scene, qr, stub_core):
    import bpy

    walk = _marker_scene(qr, scene)
    scene.quadrig.model = "weighted"
    assert bpy.ops.quadrig.fit(bound=0.25) == {"FINISHED"}
    ((positions, labels, segs, opts),) = stub_core.calls
    assert positions.shape == (5, 6, 3) and not np.isnan(positions).any()
    assert segs == {"pelvis": ["LASI", "RASI", "SACR"], "thigh": ["RKNE", "RTH2", "RTHI"]}
    assert labels == ["LASI", "RASI", "SACR", "RKNE", "RTH2", "RTHI"]
    # The positions handed to the core are the markers' keyed world positions.
    objs = {qr.markers.marker_label(o): o for o in walk.all_objects}
    want = qr.markers.sample_markers([objs[lab] for lab in labels], 1, 5)
    np.testing.assert_array_equal(positions, want)
    assert opts["model"] == "weighted" and opts["bound"] == 0.25  # scene prop, override
    assert opts["rate"] == pytest.approx(50.0) and opts["name"] == "walk"
    assert opts["joint_types"] == "auto" and opts["parents"] is None
    # Plug-in Gait labels, but in the user's own collections: Skeleton:
    # Auto fits them as segments (fitting.resolve_method).
    assert scene.quadrig.method == "auto" and opts["method"] == "segments"
    arm = bpy.data.objects["walk_rig"]
    assert arm["quadrig_fit_id"] == walk["quadrig_source_fit_id"]
    res = json.loads(scene.quadrig.results_json)
    assert res["segments"]["pelvis"]["error_percent"] == pytest.approx(1.5)
    assert res["segmentation"] == "COLLECTIONS"
    assert scene.quadrig.last_rig == "walk_rig"
    # A second run replaces the rig.
    n_objects = len(bpy.data.objects)
    assert bpy.ops.quadrig.fit(model="rigid", joint_types="hinge") == {"FINISHED"}
    assert stub_core.calls[-1][3]["model"] == "rigid"
    assert stub_core.calls[-1][3]["joint_types"] == {"pelvis": "hinge", "thigh": "hinge"}
    assert len(bpy.data.objects) == n_objects


def test_invoke_headless_runs_synchronously(scene, qr, stub_core):
    import bpy

    _marker_scene(qr, scene)
    assert bpy.ops.quadrig.fit("INVOKE_DEFAULT") == {"FINISHED"}
    assert "walk_rig" in bpy.data.objects


@pytest.mark.parametrize(
    "case, message",
    [
        ("no_markers", "no animated empties"),
        ("small_segment", "every segment has fewer than 3 markers: pelvis (2), thigh (2)"),
        ("core_error", "segment thigh: too few frames"),
        ("bad_rig", "invalid rig"),
    ],
)
def test_errors_leave_scene_unchanged(scene, qr, stub_core, monkeypatch, case, message):
    import bpy

    if case == "no_markers":
        c = bpy.data.collections.new("empty")
        scene.collection.children.link(c)
        scene.quadrig.source = c
    elif case == "small_segment":
        # Small groups are skipped with a warning (test_addon_marker_armature);
        # with none left there is nothing to fit.
        _marker_scene(qr, scene, thigh=("RTHI", "RKNE"))
        bpy.data.objects.remove(bpy.data.objects["SACR"])
    else:
        _marker_scene(qr, scene)
    if case == "core_error":
        stub_core.error = ValueError("segment thigh: too few frames")
    if case == "bad_rig":
        good = stub_core.__call__

        def bad(*a):
            rig, rep = good(*a)
            rig["bones"][1]["parent"] = 5
            return rig, rep

        monkeypatch.setattr(qr.fitting, "_fit", bad)
    before = _snapshot(bpy)
    with pytest.raises(RuntimeError, match=re.escape(message)):
        bpy.ops.quadrig.fit()
    assert _snapshot(bpy) == before
    if case in ("no_markers", "small_segment"):
        assert stub_core.calls == []  # validated before calling the core


def test_fit_job_in_background_thread(scene, qr, stub_core):
    import threading

    _marker_scene(qr, scene)
    import bpy

    inp = qr.fitting.prepare(bpy.context, qr.fitting.FitSettings())
    gate = threading.Event()

    def slow(i, progress):
        gate.wait(5)
        return qr.fitting.run_core(i, progress)

    job = qr.fitting.FitJob(inp, runner=slow).start()
    assert not job.done()
    gate.set()
    assert job.wait(5) and job.error is None
    rig, report = job.result
    assert rig["frames"] == 5
    # The core call gets the job's progress object.
    import quadrig

    assert isinstance(job.progress, quadrig.FitProgress)
    assert stub_core.progress is job.progress
    # A cancelled job: the result is dropped by the operator, nothing written.
    before = _snapshot(bpy)
    job = qr.fitting.FitJob(inp).start()
    job.cancel()
    job.wait(5)
    assert job.cancelled and job.progress.cancelled and _snapshot(bpy) == before
    # Errors in the thread are kept for the main thread.
    stub_core.error = ValueError("boom")
    job = qr.fitting.FitJob(inp).start()
    job.wait(5)
    assert isinstance(job.error, qr.fitting.FitError) and "boom" in str(job.error)


def test_undo_after_fit_restores_scene(scene, qr, stub_core):
    """Background mode pushes no undo steps and has no undo stack until a push
    makes one (bpy 5.0.1: ``ed.undo`` fails its poll, "Undo disabled at startup
    in background-mode"). So the operator, headless, pushes "Before Fit Rig"
    and "Fit Rig" itself: a plain ``ed.undo()`` after the fit restores the
    scene exactly, with no manual ``ed.undo_push``."""
    import bpy

    _marker_scene(qr, scene)
    before = _snapshot(bpy)
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    assert "walk_rig" in bpy.data.objects
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert "walk_rig" not in bpy.data.objects
    assert _snapshot(bpy) == before  # the source's fit id included
    # Redo brings the rig back, in full.
    assert bpy.ops.ed.redo() == {"FINISHED"}
    arm = bpy.data.objects["walk_rig"]
    assert [b.name for b in arm.data.bones] == ["pelvis", "thigh"]
    assert len(bpy.data.objects["thigh"].data.shape_keys.key_blocks) == 4
    # A change made between two fits survives undoing the second one.
    bpy.data.objects.new("note", None)
    between = _snapshot(bpy)
    assert bpy.ops.quadrig.fit(model="rigid") == {"FINISHED"}
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert _snapshot(bpy) == between
    # A fit that fails changes nothing and pushes nothing: the undone fit
    # can still be redone (a push would have cleared the redo steps).
    stub_core.error = ValueError("segment thigh: too few frames")
    with pytest.raises(RuntimeError, match="too few frames"):
        bpy.ops.quadrig.fit()
    assert _snapshot(bpy) == between
    assert bpy.ops.ed.redo() == {"FINISHED"}


def test_hinge_limits_follow_scene_setting(scene, qr, stub_core):
    import bpy

    _marker_scene(qr, scene)
    bpy.ops.quadrig.fit()
    c = bpy.data.objects["walk_rig"].pose.bones["thigh"].constraints["QuadRig hinge"]
    assert c.mute
    scene.quadrig.enforce_hinge_limits = True
    assert not c.mute
    bpy.ops.quadrig.fit()
    c = bpy.data.objects["walk_rig"].pose.bones["thigh"].constraints["QuadRig hinge"]
    assert not c.mute


def test_hull_skin_option(scene, qr, stub_core):
    """Hull skin on (default): the meshes carry the core's hull faces; off (scene
    setting or operator override): vertices only, same vertices and shape keys."""
    import bpy

    _marker_scene(qr, scene)
    bpy.ops.quadrig.fit()
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    # The stub rig gives the root mesh faces and the other none.
    assert any(len(o.data.polygons) > 0 for o in meshes)
    polys = {o.name: len(o.data.polygons) for o in meshes}
    verts = {o.name: len(o.data.vertices) for o in meshes}
    keys = {o.name: [k.name for k in o.data.shape_keys.key_blocks] for o in meshes}
    bpy.ops.quadrig.fit(hull_skin=False)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert all(len(o.data.polygons) == 0 for o in meshes)
    assert {o.name: len(o.data.vertices) for o in meshes} == verts
    assert {o.name: [k.name for k in o.data.shape_keys.key_blocks] for o in meshes} == keys
    scene.quadrig.hull_skin = False
    bpy.ops.quadrig.fit()
    assert all(len(o.data.polygons) == 0 for o in bpy.data.objects if o.type == "MESH")
    scene.quadrig.hull_skin = True
    bpy.ops.quadrig.fit()
    assert {o.name: len(o.data.polygons) for o in bpy.data.objects if o.type == "MESH"} == polys


def test_fit_exports_gltf_with_the_core_writer(scene, qr, stub_core, tmp_path):
    """The export goes through the core's writer (the CLI's), into a staging
    folder beside the target, then into place; .gltf brings its .bin."""
    import bpy

    _marker_scene(qr, scene)
    path = str(tmp_path / "rig.gltf")
    assert bpy.ops.quadrig.fit(export_gltf=path) == {"FINISHED"}
    (staged,) = stub_core.gltf_paths
    assert os.path.dirname(os.path.dirname(staged)) == str(tmp_path)
    assert os.path.basename(staged) == "rig.gltf" and staged != path
    with open(path) as f:
        gltf = json.load(f)
    assert gltf["asset"]["generator"].startswith("quadrig ")
    assert gltf["buffers"][0]["uri"] == "rig.bin"
    assert sorted(os.listdir(tmp_path)) == ["rig.bin", "rig.gltf"]  # no staging left
    assert "walk_rig" in bpy.data.objects


def test_fit_from_marker_armature(scene, qr, stub_core):
    """A marker armature (one keyed bone per marker) as the source; its bone
    names give the segments by label prefix."""
    import bpy

    names = [f"{s}_{m}" for s in ("pelvis", "thigh") for m in ("A", "B", "C")]
    arm = bpy.data.objects.new("c3d", bpy.data.armatures.new("c3d"))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for n in names:
        eb = arm.data.edit_bones.new(n)
        eb.head, eb.tail = (0, 0, 0), (0, 0, 0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    action = qr.anim.new_action(arm, "c3d")
    rng = np.random.default_rng(2)
    for n in names:
        qr.anim.write_vector(
            action, arm, f'pose.bones["{n}"].location', np.arange(1, 5.0), rng.normal(size=(4, 3))
        )
    scene.frame_start, scene.frame_end = 1, 4
    scene.quadrig.source_kind = "ARMATURE"
    scene.quadrig.source_armature = arm
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    positions, labels, segs, opts = stub_core.calls[-1]
    assert segs == {"pelvis": names[:3], "thigh": names[3:]}
    assert positions.shape == (4, 6, 3) and opts["name"] == "c3d"
    assert "c3d_rig" in bpy.data.objects
    assert json.loads(scene.quadrig.results_json)["segmentation"] == "PREFIX"
    assert arm["quadrig_source_fit_id"] == bpy.data.objects["c3d_rig"]["quadrig_fit_id"]


def test_modal_steps_cancel_and_finish(scene, qr, stub_core):
    """The modal operator's event handling, driven by hand (headless bpy has
    no event loop): Esc or right-click cancels the job and leaves the scene as
    it was; a timer event after the job ended writes the rig."""
    import bpy

    _marker_scene(qr, scene)
    op_cls = bpy.types.QUADRIG_OT_fit
    inp = qr.fitting.prepare(bpy.context, qr.fitting.FitSettings())
    before = _snapshot(bpy)
    for key in ("ESC", "RIGHTMOUSE"):
        op = FakeModalOp(op_cls, qr.fitting.FitJob(inp).start())
        assert op._job.wait(5)
        assert op.modal(bpy.context, key, "RELEASE") == {"PASS_THROUGH"}  # presses only
        assert op.modal(bpy.context, key) == {"CANCELLED"}
        assert op._job.cancelled and op._job.progress.cancelled and _snapshot(bpy) == before
        assert op.reports[-1] == (
            {"WARNING"},
            "Fit cancelled after 0 of 2 segments; the scene is unchanged",
        )

    op = FakeModalOp(op_cls, qr.fitting.FitJob(inp).start())
    op._job.wait(5)
    assert op.modal(bpy.context, "MOUSEMOVE") == {"PASS_THROUGH"}
    assert _snapshot(bpy) == before
    assert op.modal(bpy.context, "TIMER") == {"FINISHED"}
    assert "walk_rig" in bpy.data.objects

    stub_core.error = ValueError("segment thigh: no frames")
    op = FakeModalOp(op_cls, qr.fitting.FitJob(inp).start())
    op._job.wait(5)
    assert op.modal(bpy.context, "TIMER") == {"CANCELLED"}
    assert op.reports[-1] == ({"ERROR"}, "segment thigh: no frames")


def test_fit_needs_a_source(scene, qr):
    import bpy

    assert scene.quadrig.source is None
    assert not bpy.ops.quadrig.fit.poll() and not bpy.ops.quadrig.find_segments.poll()
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.quadrig.fit()


def test_the_cores_warnings_are_reported(scene, qr, stub_core, rigdata, monkeypatch):
    """A warning in the core's report (here a joint-marker drift, as on CMU
    01_01's left knee) reaches the user as a WARNING report of Fit Rig, before
    the closing INFO lines."""
    import bpy

    text = "joint thigh-shank: the fit moved the centre 138 mm from where the rule put it"

    def report(rig):
        r = rigdata.report(rig)
        r["warnings"] = [text]
        return r

    monkeypatch.setattr(stub_core, "rigdata", type("R", (), {"rig": rigdata.rig, "report": report}))
    _marker_scene(qr, scene)
    inp = qr.fitting.prepare(bpy.context, qr.fitting.FitSettings())
    op = FakeModalOp(bpy.types.QUADRIG_OT_fit, qr.fitting.FitJob(inp).start())
    assert op._job.wait(5)
    assert op.modal(bpy.context, "TIMER") == {"FINISHED"}
    assert ({"WARNING"}, text) in op.reports
    assert op.reports[-1][0] == {"INFO"}
