"""quadrig.fit_body, Body, Body.rig and quadrig.synthetic_chain."""

import json

import numpy as np
import pytest
import quadrig


@pytest.fixture(scope="module")
def leg():
    return quadrig.synthetic_chain(kind="leg", frames=200, soft_tissue_mm=0.0, noise=0.2, seed=3)


@pytest.fixture(scope="module")
def body(leg):
    return quadrig.fit_body(
        leg["positions"], leg["labels"], root="pelvis", units="mm", model="rigid"
    )


def test_synthetic_chain_layout(leg):
    pos = leg["positions"]
    assert pos.shape == (200, len(leg["labels"]), 3)
    assert leg["segments"] == ["pelvis", "thigh", "shank"]
    assert leg["parents"] == [None, "pelvis", "thigh"]
    assert all(lab.startswith(("pelvis_", "thigh_", "shank_")) for lab in leg["labels"])
    kinds = [(j["child"], j["kind"]) for j in leg["joints"]]
    assert kinds == [("thigh", "universal"), ("shank", "hinge")]
    assert leg["joints"][1]["axis_world"].shape == (200, 3)
    again = quadrig.synthetic_chain(kind="leg", frames=200, noise=0.2, seed=3)
    np.testing.assert_array_equal(again["positions"], pos)
    with pytest.raises(ValueError, match="kind"):
        quadrig.synthetic_chain(kind="tail")


def test_fit_body_joints_match_truth(leg, body):
    assert body.root == "pelvis"
    assert body.segment_names == ["pelvis", "thigh", "shank"]
    assert body.tree == [("pelvis", "thigh"), ("thigh", "shank")]
    assert body.units == "mm"
    joints = {j.child: j for j in body.joints}
    hip, knee = joints["thigh"], joints["shank"]
    assert isinstance(hip, quadrig.Joint) and hip.parent == "pelvis" and hip.name == "pelvis-thigh"
    assert hip.kind == "universal" and knee.kind == "hinge"
    assert hip.axis_parent is None and knee.axis_child.shape == (3,)
    assert hip.residual_mm == pytest.approx(hip.residual)
    true_hip = leg["joints"][0]["centre_world"]
    err = np.linalg.norm(hip.centre_world - true_hip, axis=1).mean()
    assert err < 2.0
    # Knee axis in world vs truth.
    rot = body.segment("shank")["rotations"]
    axis = np.einsum("fij,j->fi", rot, knee.axis_child)
    cos = np.sum(axis * leg["joints"][1]["axis_world"], axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() < 2.0


def test_segment_dict(body):
    seg = body.segment("thigh")
    f = body.frames
    p = len(seg["markers"])
    assert seg["rotations"].shape == (f, 3, 3)
    assert seg["translations"].shape == (f, 3)
    assert seg["rest_shape"].shape == (p, 3)
    assert seg["coefficients"].shape == (f, 18)
    assert len(seg["coefficient_names"]) == 18
    assert seg["valid"].dtype == bool
    with pytest.raises(KeyError, match="no segment"):
        body.segment("arm")
    d = body.to_dict()
    assert set(d["segments"]) == {"pelvis", "thigh", "shank"}
    assert d["tree"] == [["pelvis", "thigh"], ["thigh", "shank"]]
    json.dumps(d)  # the report is JSON as it is
    assert len(d["edges"]) == 2


def test_rig_dict_reproduces_markers(body):
    rig = body.rig("leg", 100.0)  # unit_to_metres from units
    assert rig["unit_to_metres"] == pytest.approx(1e-3)
    bones = rig["bones"]
    assert [b["name"] for b in bones] == ["pelvis", "thigh", "shank"]
    assert [b["parent"] for b in bones] == [None, 0, 1]
    assert bones[0]["pose"].shape == (body.frames, 4, 4)
    for mesh in rig["meshes"]:
        seg = body.segment(mesh["name"])
        pose = bones[mesh["bone"]]["pose"]
        v = mesh["vertices"]
        assert mesh["faces"].shape[1] == 3
        assert mesh["key_deltas"].shape[1:] == (len(v), 3)
        assert mesh["weights"].shape == (body.frames, len(mesh["key_names"]))
        for i in (0, 77, body.frames - 1):
            p = v + np.tensordot(mesh["weights"][i], mesh["key_deltas"], axes=1)
            if mesh["stretch"] is not None:
                p[:, 2] *= mesh["stretch"][i]
            h = np.c_[p, np.ones(len(p))]
            world = (pose[i] @ mesh["offset"] @ h.T).T[:, :3]
            model = seg["rest_shape"] @ seg["rotations"][i].T + seg["translations"][i]
            np.testing.assert_allclose(world, model, rtol=0, atol=1e-8)


# Row and column in [Gamma Omega Lambda] of each coefficient (crate::fit docs).
POSITIONS = {
    "gamma_11": (0, 0),
    "gamma_12": (0, 1),
    "gamma_13": (0, 2),
    "gamma_22": (1, 1),
    "gamma_23": (1, 2),
    "gamma_33": (2, 2),
    "omega_12": (0, 4),
    "omega_13": (0, 5),
    "omega_21": (1, 3),
    "omega_23": (1, 5),
    "omega_31": (2, 3),
    "omega_32": (2, 4),
    "lambda_11": (0, 6),
    "lambda_13": (0, 8),
    "lambda_21": (1, 6),
    "lambda_22": (1, 7),
    "lambda_32": (2, 7),
    "lambda_33": (2, 8),
}


def model_positions(seg, i):
    """Eq. 19 with the coefficient convention of quadrig.fit, in numpy."""
    m = np.zeros((3, 9))
    for name, c in zip(seg["coefficient_names"], seg["coefficients"][i], strict=True):
        m[POSITIONS[name]] = c
    s = seg["rest_shape"] / seg["scale"]
    x, y, z = s.T
    basis = np.stack([x, y, z, x * x, y * y, z * z, x * y, y * z, z * x])
    local = (m @ basis).T * seg["scale"]
    return local @ seg["rotations"][i].T + seg["translations"][i]


@pytest.mark.parametrize("volume", [True, False])
def test_rig_of_default_fit_reproduces_model(volume):
    c = quadrig.synthetic_chain(kind="arm", frames=60, soft_tissue_mm=12.0, noise=0.2, seed=2)
    b = quadrig.fit_body(c["positions"], c["labels"], root="thorax", volume=volume, units="mm")
    rig = b.rig("arm")
    for mesh in rig["meshes"]:
        seg = b.segment(mesh["name"])
        pose = rig["bones"][mesh["bone"]]["pose"]
        assert len(mesh["key_names"]) in (0, 17 if volume else 18)
        for i in range(0, 60, 7):
            p = mesh["vertices"] + np.tensordot(mesh["weights"][i], mesh["key_deltas"], axes=1)
            if mesh["stretch"] is not None:
                p[:, 2] *= mesh["stretch"][i]
            world = (pose[i] @ mesh["offset"] @ np.c_[p, np.ones(len(p))].T).T[:, :3]
            np.testing.assert_allclose(world, model_positions(seg, i), rtol=0, atol=1e-8)


def test_explicit_segments_parents_and_types(leg):
    segs = {f"s_{k}": v for k, v in leg["markers"].items()}
    b = quadrig.fit_body(
        leg["positions"],
        leg["labels"],
        segments=segs,
        parents=[("s_pelvis", "s_thigh"), ("s_thigh", "s_shank")],
        joint_types={"s_shank": "universal"},
        model="rigid",
    )
    assert b.root == "s_pelvis"
    knee = [j for j in b.joints if j.child == "s_shank"][0]
    assert knee.kind == "universal" and knee.forced and knee.degenerate
    assert knee.residual_mm is None  # units unknown
    assert any("s_thigh-s_shank" in w for w in b.warnings)
    with pytest.raises(ValueError, match="unit_to_metres"):
        b.rig("x")
    assert len(b.rig("x", 50.0, 1e-3)["meshes"]) == 3


def test_errors(leg):
    pos, labels = leg["positions"], leg["labels"]
    with pytest.raises(ValueError, match="unknown marker label"):
        quadrig.fit_body(pos, labels, segments={"a": ["pelvis_M01", "x", "pelvis_M02"]})
    with pytest.raises(ValueError, match="at least 3"):
        quadrig.fit_body(pos, labels, segments={"a": ["pelvis_M01", "pelvis_M02"]})
    with pytest.raises(ValueError, match="model"):
        quadrig.fit_body(pos, labels, model="cubic")
    with pytest.raises(ValueError, match="hinge"):
        quadrig.fit_body(pos, labels, joint_types={"shank": "ball-and-socket"})
    with pytest.raises(TypeError):
        quadrig.fit_body(pos.astype(np.float32), labels)
    with pytest.raises(ValueError, match="not a joint"):
        quadrig.fit_body(pos, labels, joint_types={"pelvis": "hinge"}, root="pelvis", model="rigid")


def test_two_legs_automatic_tree():
    c = quadrig.synthetic_chain(kind="legs", frames=200, noise=0.2, seed=5)
    b = quadrig.fit_body(c["positions"], c["labels"], model="rigid")
    assert b.root == "pelvis"
    want = {(p, s) for s, p in zip(c["segments"], c["parents"], strict=True) if p}
    assert set(b.tree) == want
