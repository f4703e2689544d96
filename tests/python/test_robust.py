"""Outlier screen (issue 13) through Python: ``SegmentFit.outliers``, the
body report's per-segment ``outliers`` and the CLI's warning line."""

import numpy as np
import pytest
import quadrig
from quadrig import cli


def rigid_cluster(markers=4, frames=200, noise=0.5, seed=0):
    """A rigid cluster (mm) turning and walking, with Gaussian noise."""
    rng = np.random.default_rng(seed)
    shape = rng.uniform([-80, -50, -30], [80, 50, 30], size=(markers, 3))
    t = np.linspace(0, 2 * np.pi, frames, endpoint=False)
    out = np.empty((frames, markers, 3))
    for i, a in enumerate(t):
        c, s = np.cos(a), np.sin(a)
        r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out[i] = shape @ r.T + [500 * c, 300 * np.sin(a / 2), 900.0]
    return out + rng.normal(0.0, noise, out.shape)


def test_clean_segment_has_no_outliers():
    fit = quadrig.fit_segment(rigid_cluster())
    assert fit.outliers == []


@pytest.mark.parametrize("size", [1e3, 1e7])
def test_spike_is_reported(size):
    pos = rigid_cluster()
    pos[100, 1] += [size, 0.0, 0.0]
    fit = quadrig.fit_segment(pos)
    assert len(fit.outliers) == 1
    marker, frame, residual, reason = fit.outliers[0]
    assert (marker, frame, reason) == (1, 100, "distances")
    assert residual == pytest.approx(size, rel=0.01)


def test_body_report_and_cli_line():
    leg = quadrig.synthetic_chain(kind="leg", frames=200, noise=0.5, seed=3)
    pos = leg["positions"].copy()
    label = next(lab for lab in leg["labels"] if lab.startswith("thigh_"))
    pos[50, leg["labels"].index(label)] += [0.0, 0.0, 1e4]
    body = quadrig.fit_body(pos, leg["labels"], units="mm", model="rigid")
    assert [(label, 50)] == [(m, f) for m, f, *_ in _named(body, "thigh")]
    report = body.to_dict()
    (o,) = report["segments"]["thigh"]["outliers"]
    assert (o["marker"], o["frame"], o["reason"]) == (label, 50, "distances")
    assert o["residual_mm"] == pytest.approx(1e4, rel=0.01)
    assert all(not s["outliers"] for n, s in report["segments"].items() if n != "thigh")
    assert any("outlier" in w and label in w for w in report["warnings"])
    report["capture"] = {"units": "mm"}
    assert f"thigh: 1 outlier sample(s) excluded ({label} frame 50)" in cli._summary(report)


def _named(body, segment):
    """(label, frame, residual, reason) of a body segment's outliers."""
    labels = body.to_dict()["segments"][segment]["markers"]
    return [(labels[m], f, r, why) for m, f, r, why in body.segments[segment].outliers]


def test_addon_summary_counts_outliers(qr):
    import json

    rep = {
        "segments": {
            "thigh": {"error_percent": 1.0, "outliers": [{"marker": "a", "frame": 3}] * 2},
            "shank": {"error_percent": 2.0, "outliers": []},
        },
        "joints": [{}],
    }
    text = qr.fitting.summary(json.dumps(rep))
    assert text == (
        "2 segments, 1 joints, worst error 2.00%, 2 outlier sample(s) excluded (see the report)"
    )
    rep["segments"]["thigh"]["outliers"] = []
    assert "outlier" not in qr.fitting.summary(json.dumps(rep))
