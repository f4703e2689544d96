"""Hostile arguments to every public function and method: wrong type, out of
range, NaN, negative, wrong shape or dtype, masked or empty arrays, labels
that do not match. Each case asserts the exception type (TypeError for a
wrong type, ValueError for a wrong value) and that the message names the
argument, so a caller sees which one is wrong."""

import re
import threading
import time

import numpy as np
import pytest
import quadrig
from conftest import ROOT

NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def cube():
    return quadrig.synthetic_cube(frames=12, seed=1)["positions"]


@pytest.fixture(scope="module")
def leg():
    return quadrig.synthetic_chain(kind="leg", frames=60, noise=0.2, seed=2)


@pytest.fixture(scope="module")
def body(leg):
    return quadrig.fit_body(leg["positions"], leg["labels"], model="rigid", units="mm")


@pytest.fixture(scope="module")
def capture():
    return quadrig.read(ROOT / "tests" / "data" / "opensim_dataWithNaNsWithSpaces_head.trc")


def _raises(exc, name, call):
    with pytest.raises(exc) as info:
        call()
    msg = str(info.value)
    assert re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", msg), f"{name!r} not in {msg!r}"
    return msg


def _cube_arrays(cube):
    """name -> bad positions array, with the exception it must raise."""
    half = cube.copy()
    half[2, 3, 1] = np.nan
    inf = cube.copy()
    inf[0, 0, 0] = np.inf
    return {
        "none": (None, TypeError),
        "list": (cube.tolist(), TypeError),
        "float32": (cube.astype(np.float32), TypeError),
        "int64": (cube.astype(np.int64), TypeError),
        "2d": (cube[:, :, 0], ValueError),
        "last-axis-2": (cube[:, :, :2], ValueError),
        "4d": (cube[None], ValueError),
        "half-nan-sample": (half, ValueError),
        "infinite": (inf, ValueError),
        "no-frames": (cube[:0], ValueError),
        "no-markers": (cube[:, :0], ValueError),
        "masked-float32": (np.ma.masked_array(cube.astype(np.float32)), TypeError),
    }


BAD_ARRAYS = [
    "none",
    "list",
    "float32",
    "int64",
    "2d",
    "last-axis-2",
    "4d",
    "half-nan-sample",
    "infinite",
    "no-frames",
    "no-markers",
    "masked-float32",
]


@pytest.mark.parametrize("case", BAD_ARRAYS)
def test_fit_segment_bad_positions(cube, case):
    arr, exc = _cube_arrays(cube)[case]
    _raises(exc, "positions", lambda: quadrig.fit_segment(arr))


@pytest.mark.parametrize("case", ["list", "float32", "2d", "half-nan-sample", "no-frames"])
def test_check_positions_bad_positions(cube, case):
    arr, exc = _cube_arrays(cube)[case]
    _raises(exc, "positions", lambda: quadrig.check_positions(arr))


FIT_SEGMENT = [
    ("model", None, TypeError),
    ("model", "cubic", ValueError),
    ("model", 3, TypeError),
    ("frame", "last", ValueError),
    ("frame", ["first"], TypeError),
    ("volume", 1, TypeError),
    ("volume", "yes", TypeError),
    ("bound", NAN, ValueError),
    ("bound", -0.1, ValueError),
    ("bound", "0.5", TypeError),
    ("bound", 1.5, ValueError),  # with the volume constraint
    ("max_iterations", -1, ValueError),
    ("max_iterations", 2.5, TypeError),
    ("max_iterations", 2**70, ValueError),
    ("max_iterations", None, TypeError),
    ("tolerance", NAN, ValueError),
    ("tolerance", -1e-6, ValueError),
    ("regularization", -1.0, ValueError),
    ("regularization", INF, ValueError),
    ("regularization", "auto", TypeError),
    ("weighted_iterations", -3, ValueError),
    ("weighted_iterations", True, TypeError),
]


@pytest.mark.parametrize(("name", "value", "exc"), FIT_SEGMENT)
def test_fit_segment_bad_options(cube, name, value, exc):
    _raises(exc, name, lambda: quadrig.fit_segment(cube, **{name: value}))


def test_model_none_message_lists_the_choices(cube):
    msg = _raises(TypeError, "model", lambda: quadrig.fit_segment(cube, model=None))
    assert msg == "model: expected one of 'rigid', 'weighted', 'quadratic', got None"


FIT_BODY = [
    ("labels", "pelvis_M01", TypeError),
    ("labels", None, TypeError),
    ("labels", [1, 2, 3], TypeError),
    ("segments", 3, TypeError),
    ("segments", "auto", ValueError),
    ("segments", {"a": "pelvis_M01"}, TypeError),
    ("segments", {"a": [1, 2, 3]}, TypeError),
    ("parents", "pelvis", TypeError),
    ("parents", [("pelvis",)], ValueError),
    ("parents", [("pelvis", "thigh", "shank")], ValueError),
    ("parents", [("pelvis", "nope")], ValueError),
    ("parents", {"thigh": 5}, TypeError),
    ("parents", 7, TypeError),
    ("joint_types", "manual", ValueError),
    ("joint_types", {"shank": "ball"}, ValueError),
    ("joint_types", ["hinge"], TypeError),
    ("model", None, TypeError),
    ("volume", None, TypeError),
    ("bound", NAN, ValueError),
    ("bound", 0.0, ValueError),
    ("root", 3, TypeError),
    ("root", "tail", ValueError),
    ("units", "inch", ValueError),
    ("units", 1000, TypeError),
    ("regularization", NAN, ValueError),
    ("progress", object(), TypeError),
    ("progress", "p", TypeError),
]


@pytest.mark.parametrize(("name", "value", "exc"), FIT_BODY)
def test_fit_body_bad_arguments(leg, name, value, exc):
    kw = {"labels": leg["labels"], name: value}
    _raises(exc, name, lambda: quadrig.fit_body(leg["positions"], **kw))


@pytest.mark.parametrize("case", ["float32", "2d", "half-nan-sample", "no-frames"])
def test_fit_body_bad_positions(cube, case):
    arr, exc = _cube_arrays(cube)[case]
    labels = [f"s_M{i}" for i in range(cube.shape[1])]
    _raises(exc, "positions", lambda: quadrig.fit_body(arr, labels))


def test_fit_body_labels_mismatch(leg):
    _raises(ValueError, "labels", lambda: quadrig.fit_body(leg["positions"], leg["labels"][1:]))
    _raises(ValueError, "labels", lambda: quadrig.fit_body(leg["positions"], []))
    ints = np.arange(len(leg["labels"]))
    _raises(TypeError, "labels", lambda: quadrig.fit_body(leg["positions"], ints))


def test_unusual_but_valid_forms_are_taken(leg, cube, tmp_path):
    """numpy scalars, tuples, numpy string arrays and pathlib paths are what
    they look like; the checks above reject only what is wrong."""
    a = quadrig.fit_segment(cube, model="rigid", volume=np.True_, bound=np.float64(0.5))
    b = quadrig.fit_segment(cube, model="rigid", max_iterations=np.int64(100))
    assert a.error_percent == b.error_percent
    labels = np.array(leg["labels"])
    body = quadrig.fit_body(leg["positions"], labels, model="rigid", parents=None)
    again = quadrig.fit_body(leg["positions"], tuple(leg["labels"]), model="rigid")
    assert body.tree == again.tree
    body.export_gltf(tmp_path / "leg.glb", rate=np.float32(100.0), unit_to_metres=np.float64(1e-3))
    assert (tmp_path / "leg.glb").stat().st_size > 0


SYNTHETIC_CUBE = [
    ("frames", 0, ValueError),
    ("frames", -5, ValueError),
    ("deformation", NAN, ValueError),
    ("deformation", 1.0, ValueError),
    ("noise", -1.0, ValueError),
    ("missing", 1.5, ValueError),
    ("gap", "x", TypeError),
    ("seed", -1, ValueError),
]


@pytest.mark.parametrize(("name", "value", "exc"), SYNTHETIC_CUBE)
def test_synthetic_cube_bad_arguments(name, value, exc):
    _raises(exc, name, lambda: quadrig.synthetic_cube(**{name: value}))


SYNTHETIC_CHAIN = [
    ("kind", "tail", ValueError),
    ("kind", None, TypeError),
    ("frames", 1, ValueError),
    ("rate", 0.0, ValueError),
    ("rate", NAN, ValueError),
    ("soft_tissue_mm", -1.0, ValueError),
    ("noise", NAN, ValueError),
    ("markers_per_segment", 2, ValueError),
    ("markers_per_segment", -1, ValueError),
    ("seed", -1, ValueError),
    ("seed", "x", TypeError),
]


@pytest.mark.parametrize(("name", "value", "exc"), SYNTHETIC_CHAIN)
def test_synthetic_chain_bad_arguments(name, value, exc):
    kw = {"frames": 20, name: value}
    _raises(exc, name, lambda: quadrig.synthetic_chain(**kw))


BODY_RIG = [
    ("name", 3, TypeError),
    ("rate", "fast", TypeError),
    ("rate", NAN, ValueError),
    ("rate", -100.0, ValueError),
    ("unit_to_metres", -1.0, ValueError),
    ("unit_to_metres", NAN, ValueError),
]


@pytest.mark.parametrize(("name", "value", "exc"), BODY_RIG)
def test_body_rig_bad_arguments(body, name, value, exc):
    _raises(exc, name, lambda: body.rig(**{name: value}))


def test_body_export_gltf_bad_arguments(body, tmp_path):
    _raises(TypeError, "path", lambda: body.export_gltf(3))
    _raises(ValueError, "up_axis", lambda: body.export_gltf(tmp_path / "r.glb", up_axis="X"))
    _raises(TypeError, "up_axis", lambda: body.export_gltf(tmp_path / "r.glb", up_axis=None))
    assert not (tmp_path / "r.glb").exists()


def test_body_segment_bad_name(body):
    _raises(TypeError, "name", lambda: body.segment(3))
    with pytest.raises(KeyError, match="no segment"):
        body.segment("arm")


def test_readers_bad_path():
    for read in (quadrig.read, quadrig.read_c3d, quadrig.read_trc):
        _raises(TypeError, "path", lambda read=read: read(3))


def test_capture_methods_bad_arguments(capture):
    _raises(TypeError, "kinds", lambda: capture.select_kinds("marker"))
    _raises(ValueError, "kinds", lambda: capture.select_kinds(["marker", "nope"]))
    _raises(TypeError, "label", lambda: capture.index_of(3))


def test_masked_samples_are_missing(cube):
    mask = np.zeros(cube.shape, bool)
    mask[3, 5, 1] = True  # one coordinate masked: the whole sample is missing
    mask[:, 7, :] = True  # a whole marker
    back, missing = quadrig.check_positions(np.ma.masked_array(cube, mask=mask))
    assert np.isnan(back[3, 5]).all() and not np.isnan(back[4, 5]).any()
    assert np.isnan(back[:, 7]).all()
    assert missing[5] == pytest.approx(1 / cube.shape[0]) and missing[7] == 1.0
    # The masked values are not used: the fit equals the fit of the NaN array.
    mask[6:, 7, :] = False  # (a marker never seen has no rest position)
    data = cube.copy()
    data[mask] = 1e6
    nan = cube.copy()
    nan[3, 5] = np.nan
    nan[:6, 7] = np.nan
    a = quadrig.fit_segment(np.ma.masked_array(data, mask=mask), model="rigid")
    b = quadrig.fit_segment(nan, model="rigid")
    assert a.error_percent == b.error_percent
    np.testing.assert_array_equal(a.rotations, b.rotations)


def test_one_progress_is_not_shared_by_two_running_fits():
    legs = quadrig.synthetic_chain(kind="legs", frames=800, soft_tissue_mm=12.0, seed=11)
    p = quadrig.FitProgress()
    done = {}

    def run():
        done["body"] = quadrig.fit_body(legs["positions"], legs["labels"], progress=p)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    while p.stage == "idle" and t.is_alive():
        time.sleep(0.001)
    assert t.is_alive(), "the first fit ended before the second could start"
    _raises(
        ValueError,
        "progress",
        lambda: quadrig.fit_body(legs["positions"], legs["labels"], progress=p),
    )
    t.join(120)
    # The first fit was not disturbed, and its counts are its own.
    assert p.stage == "done" and p.segments_done == p.segments_total == 5
    assert len(done["body"].segment_names) == 5
    # Once it is over the object may start another fit (counters reset).
    quadrig.fit_body(legs["positions"][:100], legs["labels"], progress=p, model="rigid")
    assert p.segments_done == p.segments_total == 5
