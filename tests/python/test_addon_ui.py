"""Operator wiring that needs the core's reader (stubbed here) and the panel's
draw code (run against a recording layout that checks every property name)."""

import numpy as np
import pytest


class _FakeCapture:
    """Stands in for ``quadrig.read``'s Capture (contract A). STUB CORE:
    the integrator adds a test with a real file when the reader lands."""

    def __init__(self, positions, units="mm"):
        self.labels = ["LASI", "RASI", "*3"]
        self.positions = positions
        self.rate = 200.0
        self.units = units
        self.first_frame = 10
        self.warnings = ["1 marker without a label"]
        self.source = "trial.c3d"

    def to_meters(self):
        return _FakeCapture(self.positions * 0.001, "m")


def test_import_operator_calls_reader(scene, monkeypatch):
    import bpy
    import quadrig

    pos = np.arange(4 * 3 * 3, dtype=float).reshape(4, 3, 3)
    pos[1, 0] = np.nan
    seen = []

    def read(path):
        seen.append(path)
        return _FakeCapture(pos)

    monkeypatch.setattr(quadrig, "read", read, raising=False)  # STUB CORE
    res = bpy.ops.quadrig.import_markers(filepath="/data/trial.c3d", include_unlabeled=False)
    assert res == {"FINISHED"} and seen == ["/data/trial.c3d"]
    coll = bpy.data.collections["trial"]
    assert scene.quadrig.source == coll
    assert sorted(o.name for o in coll.objects) == ["LASI", "RASI"]
    assert (scene.frame_start, scene.frame_end, scene.render.fps) == (10, 13, 200)
    lasi = bpy.data.objects["LASI"]
    assert lasi.animation_data.action is not None
    scene.frame_set(12)
    assert tuple(lasi.location) == pytest.approx(tuple(pos[2, 0] * 0.001), rel=1e-6)
    # Without scaling the file's millimetres stay as they are.
    bpy.ops.quadrig.import_markers(filepath="/data/trial.c3d", scale_to_metres=False)
    rasi = bpy.data.collections["trial.001"].objects[0]
    scene.frame_set(10)
    assert tuple(rasi.location) == pytest.approx(tuple(pos[0, 0]), rel=1e-6)


def test_import_operator_reports_reader_errors(scene, monkeypatch):
    import bpy
    import quadrig

    def read(path):
        raise ValueError(f"{path}: not a C3D file")

    monkeypatch.setattr(quadrig, "read", read, raising=False)  # STUB CORE
    n = len(bpy.data.collections)
    with pytest.raises(RuntimeError, match="not a C3D file"):
        bpy.ops.quadrig.import_markers(filepath="/x.c3d")
    assert len(bpy.data.collections) == n


class _Layout:
    """Records the UI calls; fails on property names the data does not have."""

    def __init__(self, log):
        self.log = log

    def __getattr__(self, name):
        def call(*args, **kw):
            self.log.append((name, args, kw))
            return self

        return call

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, name
        self.log.append(("prop", name))
        return self

    def operator(self, idname, **kw):
        import bpy

        mod, op = idname.split(".")
        assert hasattr(bpy.types, f"{mod.upper()}_OT_{op}"), idname
        self.log.append(("operator", idname))
        return self

    def template_list(self, ui, list_id, data, prop, active_data, active_prop, **kw):
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("template_list", ui))
        return self

    enabled = True


def test_panel_draws_settings_segments_and_results(scene, qr, rigdata):
    import bpy

    props = scene.quadrig
    item = props.segments.add()
    item.name, item.marker_count, item.warning = "thigh", 2, "thigh: only 2 marker(s)"
    props.results_json = qr.rigwriter.report_json(rigdata.report(rigdata.rig()))
    props.last_rig = "markers_rig"
    log = []

    class Self:
        layout = _Layout(log)

    bpy.types.QUADRIG_PT_main.draw(Self(), bpy.context)
    ops = [e[1] for e in log if e[0] == "operator"]
    assert ops == [
        "quadrig.import_markers",
        "quadrig.check_markers",
        "quadrig.find_segments",
        "quadrig.fit",
        "quadrig.render_preview",
    ]
    labels = [e[2].get("text", "") for e in log if e[0] == "label"]
    assert any(t.startswith("pelvis: 1.50%, 10 it") for t in labels)
    assert any("pelvis → thigh: hinge 2.0 mm" in t for t in labels)
    assert ("template_list", "QUADRIG_UL_segments") in log
