"""Operator wiring with the core's reader (real files) and the panel's
draw code (run against a recording layout that checks every property name)."""

import json
import pathlib

import numpy as np
import pytest

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
EB015 = DATA / "c3dorg_eb015pi_intel_int.c3d"


def _marker(coll, label):
    return next(o for o in coll.objects if o.get("quadrig_label", o.name) == label)


def test_import_operator_reads_a_real_file(scene):
    import bpy
    import quadrig

    cap = quadrig.read(str(EB015))
    res = bpy.ops.quadrig.import_markers(filepath=str(EB015), include_unlabeled=True)
    assert res == {"FINISHED"}
    coll = bpy.data.collections[EB015.stem]
    assert scene.quadrig.source == coll
    assert len(coll.objects) == len(cap.labels)
    assert scene.frame_start == cap.first_frame
    assert scene.frame_end == cap.first_frame + cap.frames - 1
    assert scene.render.fps / scene.render.fps_base == pytest.approx(cap.rate)
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[cap.units]
    obj = _marker(coll, cap.labels[0])
    seen = [f for f in range(cap.frames) if not np.isnan(cap.positions[f, 0, 0])]
    for f in seen[:: max(1, len(seen) // 7)]:
        scene.frame_set(cap.first_frame + f)
        assert tuple(obj.location) == pytest.approx(tuple(cap.positions[f, 0] * scale), abs=1e-6)
    # Without scaling the file's units stay as they are.
    bpy.ops.quadrig.import_markers(filepath=str(EB015), scale_to_metres=False)
    obj2 = _marker(bpy.data.collections[EB015.stem + ".001"], cap.labels[0])
    scene.frame_set(cap.first_frame + seen[0])
    assert tuple(obj2.location) == pytest.approx(tuple(cap.positions[seen[0], 0]), rel=1e-6)


def test_import_operator_reports_reader_errors(scene, tmp_path):
    import bpy

    bad = tmp_path / "broken.c3d"
    bad.write_bytes(b"\x02\x00not a c3d file at all" * 3)
    n = len(bpy.data.collections)
    with pytest.raises(RuntimeError, match="broken.c3d"):
        bpy.ops.quadrig.import_markers(filepath=str(bad))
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
        "quadrig.group_by_map",
        "quadrig.fit",
        "quadrig.render_preview",
        "quadrig.make_standin",
        "quadrig.bind_character",
        "quadrig.export_bound_gltf",
    ]
    labels = [e[2].get("text", "") for e in log if e[0] == "label"]
    assert any(t.startswith("pelvis: 1.50%, 10 it") for t in labels)
    assert any("pelvis → thigh: hinge 2.0 mm" in t for t in labels)
    assert ("template_list", "QUADRIG_UL_segments") in log


def test_marker_weights_are_drawn_under_skeleton_body(scene, qr):
    """Marker Weights shows under Skeleton only when Skeleton is Body or
    Auto (the default; a full-body set is fitted as a body), and the
    results say which weights the fit used."""
    import bpy

    props = scene.quadrig
    items = type(props).bl_rna.properties["reweight"].enum_items
    assert [i.identifier for i in items] == ["NONE", "covariance", "scalar", "huber"]
    assert all(i.description for i in items)
    assert props.reweight == "covariance"

    def drawn():
        log = []

        class Self:
            layout = _Layout(log)

        bpy.types.QUADRIG_PT_main.draw(Self(), bpy.context)
        return log

    methods = type(props).bl_rna.properties["method"].enum_items
    assert [i.identifier for i in methods] == ["auto", "segments", "body"]
    assert props.method == "auto"
    props.method = "segments"
    assert ("prop", "reweight") not in drawn()
    for method in ("auto", "body"):
        props.method = method
        log = drawn()
        props_drawn = [e[1] for e in log if e[0] == "prop"]
        assert props_drawn.index("reweight") == props_drawn.index("method") + 1
    rw = {"kind": "scalar", "rounds": 2, "objective": [3.0, 2.0, 1.5], "rejected": False}
    props.results_json = json.dumps({"segments": {}, "joints": [], "reweighting": rw})
    props.last_rig = "markers_rig"
    labels = [e[2].get("text", "") for e in drawn() if e[0] == "label"]
    assert "Marker weights: scalar, 2 round(s)" in labels
    rw["frames"] = 212
    props.results_json = json.dumps({"segments": {}, "joints": [], "reweighting": rw})
    labels = [e[2].get("text", "") for e in drawn() if e[0] == "label"]
    assert "Marker weights: scalar, 2 round(s) on 212 frames" in labels
    # A body fit's results show its skeleton: bones, source, lengths in mm.
    sk = {
        "source": "marker set CMU",
        "bones": ["pelvis", "L_thigh"],
        "parents": [None, "pelvis"],
        "bone_lengths": [None, 0.1292],
        "iterations": 7,
        "termination": "function_tolerance",
    }
    props.results_json = json.dumps({"segments": {}, "joints": [], "skeleton": sk})
    labels = [e[2].get("text", "") for e in drawn() if e[0] == "label"]
    assert "Skeleton: 2 bones (marker set CMU), 7 it (function_tolerance)" in labels
    assert "pelvis → L_thigh: 129.2 mm" in labels


def test_marker_weights_default_is_the_cores(scene, qr):
    """The panel, the operator and the add-on's settings start from the
    core's default weights of the body fit (fit_body(reweight="auto"))."""
    import bpy
    import quadrig

    kind = quadrig.fit_defaults()["reweight"]
    assert kind == "covariance"
    assert scene.quadrig.reweight == kind
    assert bpy.ops.quadrig.fit.get_rna_type().properties["reweight"].default == kind
    assert qr.fitting.FitSettings().reweight == kind


def test_bound_default_and_range_are_the_cores(scene):
    """The panel and the operator start from the core's default bound, and
    refuse 0, which the core rejects (FitOptions::validate)."""
    import bpy
    import quadrig

    d = quadrig.fit_defaults()
    assert scene.quadrig.bound == pytest.approx(d["bound"])
    prop = bpy.ops.quadrig.fit.get_rna_type().properties["bound"]
    assert prop.default == pytest.approx(d["bound"])
    for rna in (type(scene.quadrig).bl_rna.properties["bound"], prop):
        assert rna.hard_min > 0.0
    with pytest.raises(ValueError, match="^bound must be a positive finite number"):
        quadrig.check_fit_options(bound=0.0)
    with pytest.raises(ValueError, match="below 1 with the volume constraint"):
        quadrig.check_fit_options(bound=d["bound_max"])
    quadrig.check_fit_options(bound=d["bound_max"], volume=False)
