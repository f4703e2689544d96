"""The regularization= option of quadrig.fit_segment and quadrig.fit_body."""

import numpy as np
import pytest
import quadrig


@pytest.fixture(scope="module")
def leg():
    return quadrig.synthetic_chain(kind="leg", frames=120, soft_tissue_mm=12.0, noise=0.3, seed=5)


def _centre_errors(leg, body):
    joints = {j.child: j for j in body.joints}
    hip = np.linalg.norm(joints["thigh"].centre_world - leg["joints"][0]["centre_world"], axis=1)
    return hip.mean(), joints["shank"].kind


def test_sparse_segments_are_regularised(leg):
    shank = [j for j, lab in enumerate(leg["labels"]) if lab.startswith("shank_")]
    pos = leg["positions"][:, shank, :]
    free = quadrig.fit_segment(pos, regularization=0.0)
    auto = quadrig.fit_segment(pos)
    # Unregularised, a few markers are interpolated exactly; the prior keeps
    # a residual (noise and soft tissue are not all absorbed).
    assert free.error_percent < 1e-3
    assert auto.error_percent > 1e-2
    assert auto.to_dict()["regularization"] == "auto"
    assert free.to_dict()["regularization"] == 0.0
    with pytest.raises(ValueError, match="regularization"):
        quadrig.fit_segment(pos, regularization=-1.0)


def test_fit_body_quadratic_hip_beats_rigid(leg):
    kw = dict(root="pelvis", units="mm")
    rigid = quadrig.fit_body(leg["positions"], leg["labels"], model="rigid", **kw)
    auto = quadrig.fit_body(leg["positions"], leg["labels"], **kw)
    free = quadrig.fit_body(leg["positions"], leg["labels"], regularization=0.0, **kw)
    hr, kr = _centre_errors(leg, rigid)
    ha, ka = _centre_errors(leg, auto)
    hf, _ = _centre_errors(leg, free)
    print(f"hip centre error: rigid {hr:.2f} mm, auto {ha:.2f} mm, unregularised {hf:.2f} mm")
    assert kr == "hinge" and ka == "hinge"
    # Measured: rigid 1.35 mm, auto 0.65 mm, unregularised 11.71 mm.
    assert ha < hr < hf
    with pytest.raises(ValueError, match="regularization"):
        quadrig.fit_body(leg["positions"], leg["labels"], regularization=float("nan"), **kw)
