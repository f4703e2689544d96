"""The fit operator's progress and cancel with the real core, in real bpy:
the headless (EXEC) path polls the job's ``quadrig.FitProgress``; the modal
path's Esc stops the core's thread mid-fit and leaves the scene as it was."""

import json

import numpy as np
import pytest
import quadrig
from helpers import FakeModalOp, datablock_counts


@pytest.fixture(scope="module")
def legs():
    """Two legs (5 segments), long enough that Esc lands mid-fit."""
    c = quadrig.synthetic_chain(kind="legs", frames=800, soft_tissue_mm=12.0, noise=0.3, seed=11)
    c["positions_m"] = c["positions"] * 1e-3
    return c


@pytest.fixture
def legs_scene(qr, scene, legs):
    import bpy

    coll = qr.importer.create_marker_empties(
        bpy.context, "legs", legs["labels"], legs["positions_m"], legs["rate"], 1
    )
    scene.quadrig.source = coll
    scene.quadrig.segmentation = "PREFIX"
    return coll


@pytest.fixture
def jobs(qr, monkeypatch):
    """Every FitJob the operator makes, in order."""
    made = []

    class Recording(qr.fitting.FitJob):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            made.append(self)

    monkeypatch.setattr(qr.fitting, "FitJob", Recording)
    return made


def _markers(qr, coll, scene):
    objs = qr.markers.marker_empties(coll)
    return qr.markers.sample_markers(objs, scene.frame_start, scene.frame_end)


def _state(bpy):
    scene = bpy.context.scene
    return (
        datablock_counts(bpy),
        sorted(o.name for o in bpy.data.objects),
        scene.quadrig.results_json,
        scene.quadrig.last_rig,
        scene.frame_current,
    )


def test_headless_fit_polls_the_job_progress(legs_scene, qr, jobs):
    import bpy

    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    (job,) = jobs
    p = job.progress
    assert p.stage == "done" and p.fraction == 1.0
    assert p.segments_done == p.segments_total == 5
    report = json.loads(bpy.context.scene.quadrig.results_json)
    assert p.iterations == sum(s["iterations"] for s in report["segments"].values())
    assert bpy.context.scene.quadrig.last_rig in bpy.data.objects


def test_modal_cancel_stops_the_core_and_leaves_the_scene(legs_scene, qr, scene):
    import bpy

    op_cls = bpy.types.QUADRIG_OT_fit
    inp = qr.fitting.prepare(bpy.context, qr.fitting.FitSettings(segmentation="PREFIX"))
    before = _state(bpy)
    markers_before = _markers(qr, legs_scene, scene)
    job = qr.fitting.FitJob(inp).start()
    op = FakeModalOp(op_cls, job)
    # Timer ticks update the progress until the LM has begun somewhere.
    while job.progress.iterations == 0 and not job.done():
        assert op.modal(bpy.context, "TIMER") == {"PASS_THROUGH"}
        job.wait(0.005)
    assert not job.done(), "the fit ended before Esc: the capture is too small"
    ret = op.modal(bpy.context, "ESC")
    for _ in range(1000):  # the operator waits on its timer if the core is slow to stop
        if ret != {"RUNNING_MODAL"}:
            break
        job.wait(0.01)
        ret = op.modal(bpy.context, "TIMER")
    assert ret == {"CANCELLED"}
    assert not job._thread.is_alive()
    assert isinstance(job.error, quadrig.Cancelled) and job.result is None
    p = job.progress
    assert p.stage == "cancelled" and p.segments_done < p.segments_total == 5
    kind, msg = op.reports[-1]
    assert kind == {"WARNING"}
    assert msg == f"Fit cancelled after {p.segments_done} of 5 segments; the scene is unchanged"
    assert _state(bpy) == before
    np.testing.assert_array_equal(_markers(qr, legs_scene, scene), markers_before)
    assert not any(o.name.startswith("legs_rig") for o in bpy.data.objects)
