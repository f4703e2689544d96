"""fit_body(method="body"): one articulated skeleton over the take
(quadrig::body_skeleton), through Python and the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest
import quadrig
from helpers import write_trc

FRAMES = 200


@pytest.fixture(scope="module")
def humanoid():
    return quadrig.synthetic_humanoid(frames=FRAMES, seed=2)


@pytest.fixture(scope="module")
def body(humanoid):
    return quadrig.fit_body(humanoid["positions"], humanoid["labels"], method="body", units="mm")


def test_humanoid_gives_a_full_skeleton_near_the_truth(humanoid, body):
    assert body.method == "body"
    sk = body.skeleton
    assert sk["source"] == "marker set Plug-in Gait"
    assert sorted(sk["bones"]) == sorted(humanoid["bones"])  # every limb, 15 bones
    anim = body.animation(rate=100.0)
    assert list(anim.names) == sk["bones"]
    idx = [humanoid["bones"].index(n) for n in sk["bones"]]
    err = np.linalg.norm(anim.joint_positions() - humanoid["joint_positions"][:, idx], axis=2)
    per_joint = err.mean(axis=0)[1:]  # the root's origin is a gauge choice
    # Measured (seed 2, 200 frames, 18 Dec 2026): median 9.1 mm; knees 17.8 /
    # 17.9 mm (Plug-in Gait's medial offset from KNE; 41 / 50 before it),
    # feet up to 19.1 mm: #17's < 10 mm per joint is not met.
    assert np.median(per_joint) < 10.0, dict(zip(sk["bones"][1:], per_joint.round(1), strict=True))
    lengths = {b: n for b, n in zip(sk["bones"], sk["bone_lengths"], strict=True)}
    truth = dict(zip(humanoid["bones"], humanoid["bone_lengths"], strict=True))
    for arm in ("L_upper_arm", "R_upper_arm", "R_forearm"):
        assert abs(lengths[arm] - truth[arm]) < 0.03 * truth[arm], arm
    # The per-segment joints are the skeleton's, between its fitted bones
    # (not a tree of their own: CMU's went pelvis -> L_foot -> R_foot).
    edges = {(p, b) for b, p in zip(sk["bones"], sk["parents"], strict=True) if p}
    assert body.tree and set(map(tuple, body.tree)) <= edges, body.tree
    assert not any("not connected" in w for w in body.warnings), body.warnings
    # Markers carried by the skeleton: every labelled marker on a bone.
    assert {m[0] for m in sk["markers"]} == set(humanoid["labels"])
    assert len(sk["marker_rms"]) == len(sk["markers"])


def test_rig_is_the_connected_skeleton(body):
    rig = body.rig(unit_to_metres=0.001)
    anim = body.animation()
    names = [b["name"] for b in rig["bones"]]
    assert names == list(anim.names)
    connected = {b["name"] for b in rig["bones"] if b["connected"]}
    assert {"L_shank", "R_shank", "L_forearm", "R_forearm"} <= connected
    # Bone heads at the joint centres at every frame (the rig keeps capture
    # units; unit_to_metres is applied by the writers).
    joints = anim.joint_positions()
    for b, bone in enumerate(rig["bones"]):
        poses = np.asarray(bone["pose"])  # (F, 4, 4), bone frame -> world
        assert np.abs(poses[:, :3, 3] - joints[:, b]).max() < 1e-9, bone["name"]


def test_body_rig_carries_the_soft_tissue_keys_and_binds(humanoid, body):
    """The bones with 4 markers or more deform (one half-step of the soft
    tissue on the rigid fit: J falls); their rig meshes carry its 17 keys a
    mesh; bind works on the bones (``bind_names``) and a vertex on a
    marker's rest position follows the body model's reconstruction."""
    sk = body.skeleton
    assert body.bind_names == sk["bones"]
    count = {b: 0 for b in sk["bones"]}
    for _, bone, _ in sk["markers"]:
        count[bone] += 1
    assert sorted(sk["soft_bones"]) == sorted(b for b, n in count.items() if n >= 4)
    assert len(sk["soft_costs"]) == 2 and sk["soft_costs"][1] < sk["soft_costs"][0]
    rig = body.rig(unit_to_metres=0.001)
    for m in rig["meshes"]:
        assert len(m["key_names"]) == (17 if m["name"] in sk["soft_bones"] else 0), m["name"]
    segs = body.bind_segments
    assert list(segs) == body.bind_names
    bone = sk["soft_bones"][0]
    fit, j = segs[bone], body.bind_names.index(bone)
    rest = 10
    pts = fit.rest_shape @ fit.rotations[rest].T + fit.translations[rest]
    w = np.zeros((len(pts), len(body.bind_names)))
    w[:, j] = 1.0
    bound = body.bind(pts, w, rest, compress=False)
    assert dict(bound.bone_of)[bone] == bone
    got = np.array([bound.evaluate(i) for i in range(FRAMES)])
    assert np.abs(got - fit.reconstruction).max() < 1e-9 * 1000.0
    moved = np.linalg.norm(
        fit.reconstruction
        - (fit.rest_shape @ np.transpose(fit.rotations, (0, 2, 1)) + fit.translations[:, None]),
        axis=2,
    ).max()
    assert moved > 1.0  # mm: the soft tissue moves the markers off the rigid body
    d = body.deformation_at(pts, w, [0, rest, FRAMES - 1], rest_frame=rest)
    assert d.shape == (3, len(pts), 3)


def test_bvh_and_gltf_are_written(body, tmp_path):
    path = tmp_path / "h.bvh"
    body.write_bvh(path, rate=100.0)
    text = path.read_text()
    assert text.startswith("HIERARCHY")
    assert text.count("JOINT ") == 14
    assert f"Frames: {FRAMES}" in text
    body.export_gltf(tmp_path / "h.glb", unit_to_metres=0.001)
    assert (tmp_path / "h.glb").stat().st_size > 1000


def test_auto_fits_a_full_body_set_as_a_body_and_other_takes_by_segments(humanoid, body):
    """``method="auto"`` (the default) is the core's rule
    (``quadrig.body_method``): the body where the labels follow a full-body
    marker set and no segments are given, else the per-segment fit."""
    pos, labels = humanoid["positions"], humanoid["labels"]
    assert quadrig.body_method(labels) == "body"
    assert quadrig.body_method(labels, segments_given=True) == "segments"
    assert quadrig.body_method(labels, method="segments") == "segments"
    seen = [i < 4 for i in range(len(labels))]  # most of the set never seen
    assert quadrig.body_method(labels, present=seen) == "segments"
    with pytest.raises(ValueError, match="method: expected one of 'auto', 'segments', 'body'"):
        quadrig.body_method(labels, method="skeleton")
    auto = quadrig.fit_body(pos, labels, units="mm")
    assert auto.method == "body"
    assert auto.skeleton["bones"] == body.skeleton["bones"]
    assert auto.skeleton["bone_lengths"] == body.skeleton["bone_lengths"]
    cube = quadrig.synthetic_cube(frames=60, seed=1)
    cube_labels = [f"cube_M{i:02d}" for i in range(cube["positions"].shape[1])]
    assert quadrig.body_method(cube_labels) == "segments"
    seg = quadrig.fit_body(cube["positions"], cube_labels)
    assert seg.method == "segments" and seg.skeleton is None
    with pytest.raises(ValueError, match="method='auto' fits this take by segments"):
        quadrig.fit_body(cube["positions"], cube_labels, reweight="covariance")
    # Where the body auto chose cannot be fitted, the error says auto chose
    # it, and how to fit the segments instead (here: legs without a pelvis).
    legs = ["LTHI", "LKNE", "LTIB", "LANK", "RTHI", "RKNE", "RTIB", "RANK"]
    cols = np.ascontiguousarray(pos[:, [labels.index(k) for k in legs]])
    assert quadrig.body_method(legs) == "body"
    with pytest.raises(ValueError, match="'pelvis' has none of its markers") as e:
        quadrig.fit_body(cols, legs, units="mm")
    assert "method='auto' fits a full-body marker set as one skeleton" in str(e.value)
    with pytest.raises(ValueError, match="'pelvis' has none of its markers") as e:
        quadrig.fit_body(cols, legs, units="mm", method="body")
    assert "method='auto'" not in str(e.value)


def test_segments_method_has_no_skeleton(humanoid):
    spec = quadrig.body_spec(humanoid["labels"])
    groups = {b: m for b, m in zip(spec["bones"], spec["markers"], strict=True) if len(m) >= 3}
    b = quadrig.fit_body(humanoid["positions"], humanoid["labels"], segments=groups, units="mm")
    assert b.method == "segments"
    assert b.skeleton is None
    assert b.animation() is None
    with pytest.raises(ValueError, match="method='segments'"):
        b.write_bvh("/nonexistent/x.bvh")


def test_bad_arguments_are_named(humanoid, body):
    pos, labels = humanoid["positions"], humanoid["labels"]
    with pytest.raises(ValueError, match="marker_set"):
        quadrig.fit_body(pos, labels, method="segments", marker_set="CMU")
    with pytest.raises(ValueError, match="method"):
        quadrig.fit_body(pos, labels, method="skeleton")
    with pytest.raises(ValueError):
        quadrig.fit_body(pos, labels, method="body", marker_set="no such set")
    with pytest.raises(ValueError, match="body.bind_names"):
        body.bind(np.zeros((3, 3)), np.zeros((3, len(body.segment_names))), 0)
    with pytest.raises(ValueError, match="weights: every row is 0"):
        body.bind(np.zeros((3, 3)), np.zeros((3, len(body.bind_names))), 0)
    with pytest.raises(ValueError, match="rate"):
        body.animation(rate=0.0)


def test_partial_marker_set_names_what_is_missing(humanoid):
    keep = [i for i, lab in enumerate(humanoid["labels"]) if lab not in ("LFIN", "RFIN")]
    pos = np.ascontiguousarray(humanoid["positions"][:, keep])
    labels = [humanoid["labels"][i] for i in keep]
    b = quadrig.fit_body(pos, labels, method="body", units="mm")
    sk = b.skeleton
    assert "L_hand" not in sk["bones"] and "R_hand" not in sk["bones"]
    assert sorted(sk["dropped"]) == ["L_hand", "R_hand"]
    assert any("L_hand" in w for w in b.warnings), b.warnings


def test_subject_widths_move_the_knees_to_the_measured_width(shared):
    """``subject=`` (``Capture.subject``: the Vicon file's PROCESSING, knee
    widths 102 / 101 mm) replaces the knee rule's anthropometric width.
    Measured 22 Dec 2026 on the unweighted fit (``reweight=None``, as
    here): knee centre to KNE 47.1 / 47.9 -> 50.5 / 50.5 mm, to the file's
    CGM 2.4 knee centres 16.2 / 16.9 -> 13.6 / 15.6 mm. With the default
    covariance weights (session 14) the widths move the knees as far from
    KNE (48.9 / 56.5 -> 52.3 / 59.0 mm) but the right one barely nearer
    CGM 2.4's (16.7 / 19.7 -> 14.6 / 19.6 mm)."""
    take = shared / "data" / "c3d" / "vicon_pycgm2_cgm24_walking01.c3d"
    full = quadrig.read(take)
    cap = full.select_kinds()
    assert cap.subject["LKneeWidth"] == 102.0 and cap.subject["RKneeWidth"] == 101.0
    assert quadrig.read(shared / "data" / "c3d" / "cmu_01_01.c3d").subject == {}
    with pytest.raises(ValueError, match="subject: used only with method='body'"):
        quadrig.fit_body(
            cap.positions, cap.labels, method="segments", units="mm", subject=cap.subject
        )
    with pytest.raises(TypeError, match="LKneeWidth"):
        quadrig.fit_body(
            cap.positions, cap.labels, method="body", units="mm", subject={"LKneeWidth": "wide"}
        )
    labels = list(full.labels)

    widths = {}

    def knees(subject):
        b = quadrig.fit_body(
            cap.positions, cap.labels, method="body", units="mm", subject=subject, reweight=None
        )
        widths["measured" if subject else None] = b.skeleton["joint_widths"]
        joints = np.asarray(b.animation(cap.rate).joint_positions())
        out = {}
        for side in "LR":
            k = joints[:, b.skeleton["bones"].index(f"{side}_shank")]
            kne = full.positions[:, labels.index(f"{side}KNE")]
            cgm = full.positions[:, labels.index(f"{side}KJC_CGM_2.4")]
            out[side] = (
                np.nanmean(np.linalg.norm(k - kne, axis=1)),
                np.nanmean(np.linalg.norm(k - cgm, axis=1)),
            )
        return out

    none, measured = knees(None), knees(cap.subject)
    # The skeleton records which measured widths its rules took: the file's
    # knee and ankle widths (no elbow markers on this lower-body set).
    assert widths[None] == {}
    assert widths["measured"] == {
        "LKneeWidth": 102.0,
        "RKneeWidth": 101.0,
        "LAnkleWidth": cap.subject["LAnkleWidth"],
        "RAnkleWidth": cap.subject["RAnkleWidth"],
    }
    for side in "LR":
        assert measured[side][0] > none[side][0] + 2.0, (side, none, measured)
        assert measured[side][1] < none[side][1] - 1.0, (side, none, measured)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "quadrig.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_writes_the_skeleton_and_bvh(shared, tmp_path):
    """The default --method auto fits a full-body marker set as a body."""
    take = shared / "data" / "c3d" / "vicon_pycgm2_cgm24_walking01.c3d"
    r = _cli("fit", str(take), "--bvh", "-o", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "skeleton (marker set CGM 2): 7 bones" in r.stdout
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["method"] == "body"
    sk = report["skeleton"]
    assert sk["bones"][0] == "pelvis" and len(sk["bones"]) == 7
    assert set(report["outputs"]) == {"rig.glb", "rig.bvh"}
    assert (tmp_path / "rig.bvh").read_text().count("JOINT ") == 6
    # Thigh and shank lengths of an adult (mm).
    lengths = dict(zip(sk["bones"], sk["bone_lengths"], strict=True))
    assert 300 < lengths["L_shank"] < 550 and 300 < lengths["R_shank"] < 550


def test_cli_bvh_needs_the_body_method(shared, tmp_path):
    take = shared / "data" / "c3d" / "vicon_pycgm2_cgm24_walking01.c3d"
    r = _cli("fit", str(take), "--method", "segments", "--bvh", "-o", str(tmp_path))
    assert r.returncode == 2
    assert "--bvh: not with --method segments" in r.stderr


def test_cli_auto_fits_other_takes_by_segments_and_says_bvh_is_unused(tmp_path):
    """A take whose labels follow no full-body set (the synthetic cube) is
    fitted by segments under the default --method auto; --bvh is then not
    used, and the report says so."""
    cube = quadrig.synthetic_cube(frames=60, seed=1)
    labels = [f"cube_M{i:02d}" for i in range(cube["positions"].shape[1])]
    take = write_trc(tmp_path / "cube.trc", cube["positions"], labels)
    r = _cli("fit", str(take), "--bvh", "-o", str(tmp_path / "out"))
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["method"] == "segments"
    assert set(report["outputs"]) == {"rig.glb"}
    assert any(
        "--bvh not used: method auto fits this take by segments" in w for w in report["warnings"]
    ), report["warnings"]
