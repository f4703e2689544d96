"""quadrig.fit_segment and quadrig.synthetic_cube from Python."""

import json

import numpy as np
import pytest
import quadrig


@pytest.fixture(scope="module")
def cube():
    return quadrig.synthetic_cube(frames=60, deformation=0.2, seed=3)


def test_synthetic_cube_arrays(cube):
    assert cube["positions"].shape == (60, 156, 3)
    assert cube["clean"].shape == (60, 156, 3)
    assert cube["rotations"].shape == (60, 3, 3)
    assert cube["translations"].shape == (60, 3)
    assert cube["coefficients"].shape == (60, 18)
    assert cube["rest_shape"].shape == (156, 3)
    np.testing.assert_allclose(cube["rotations"][0], np.eye(3), atol=1e-12)
    c = cube["coefficients"]
    np.testing.assert_allclose(c[:, 0] * c[:, 3] * c[:, 5], 1.0, atol=1e-12)
    again = quadrig.synthetic_cube(frames=60, deformation=0.2, seed=3)
    np.testing.assert_array_equal(again["positions"], cube["positions"])
    holes = quadrig.synthetic_cube(frames=50, missing=0.2, gap=10, seed=1)
    assert np.isnan(holes["positions"]).any() and not np.isnan(holes["clean"]).any()


def test_fit_models(cube):
    errors = {}
    for model in ("rigid", "weighted", "quadratic"):
        fit = quadrig.fit_segment(cube["positions"], model=model, frame="first")
        assert fit.model == model
        assert fit.rotations.shape == (60, 3, 3)
        assert fit.translations.shape == (60, 3)
        assert fit.rest_shape.shape == (156, 3)
        assert fit.coefficients.shape == (60, 18)
        assert fit.reconstruction.shape == (60, 156, 3)
        assert fit.coefficient_names == list(quadrig.COEFFICIENT_NAMES)
        assert fit.unsolved_frames == []
        errors[model] = fit.error_percent
    assert errors["quadratic"] < 1.0 < errors["rigid"]
    assert errors["quadratic"] < errors["weighted"]


def test_reconstruction_follows_convention(cube):
    fit = quadrig.fit_segment(cube["positions"], frame="first")
    assert fit.converged and fit.iterations > 0
    summary = fit.summary
    assert {"iteration", "cost", "step_norm", "damping", "bounds_active", "accepted"} <= set(
        summary["iterations"][0]
    )
    assert len(summary["iterations"]) == fit.iterations
    assert summary["termination"] == fit.termination
    assert fit.termination in (
        "function_tolerance",
        "parameter_tolerance",
        "gradient_tolerance",
        "cost_floor",
    )
    assert summary["message"] and summary["final_cost"] < summary["initial_cost"]
    s = fit.rest_shape / fit.scale
    x, y, z = s.T
    basis = np.stack([x, y, z, x * x, y * y, z * z, x * y, y * z, z * x], axis=1)
    rows = [0, 0, 0, 1, 1, 2, 0, 0, 1, 1, 2, 2, 0, 0, 1, 1, 2, 2]
    cols = [0, 1, 2, 1, 2, 2, 4, 5, 3, 5, 3, 4, 6, 8, 6, 7, 7, 8]
    i = 7
    m = np.zeros((3, 9))
    m[rows, cols] = fit.coefficients[i]
    w = (fit.rotations[i] @ (fit.scale * m @ basis.T)).T + fit.translations[i]
    np.testing.assert_allclose(w, fit.reconstruction[i], atol=1e-10)
    np.testing.assert_allclose(w, cube["positions"][i], atol=1e-6)


def test_to_dict_is_json(cube):
    fit = quadrig.fit_segment(cube["positions"], model="rigid")
    d = fit.to_dict()
    text = json.dumps(d)
    assert "coefficients" in json.loads(text)
    assert d["model"] == "rigid"


def test_options_and_missing_data():
    c = quadrig.synthetic_cube(frames=40, deformation=0.3, missing=0.1, gap=5, seed=2)
    fit = quadrig.fit_segment(
        c["positions"], frame="optimal", volume=False, bound=0.4, max_iterations=20
    )
    assert np.abs(fit.coefficients[:, [1, 2, 4] + list(range(6, 18))]).max() <= 0.4
    assert not np.isnan(fit.reconstruction).any()


def test_bad_input():
    good = quadrig.synthetic_cube(frames=5, seed=0)["positions"]
    with pytest.raises(TypeError, match="dtype"):
        quadrig.fit_segment(good.astype(np.float32))
    with pytest.raises(TypeError):
        quadrig.fit_segment([[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="shape"):
        quadrig.fit_segment(np.zeros((5, 4, 2)))
    with pytest.raises(ValueError, match="at least 3 markers"):
        quadrig.fit_segment(good[:, :2])
    with pytest.raises(ValueError, match="empty"):
        quadrig.fit_segment(np.full((4, 5, 3), np.nan))
    with pytest.raises(ValueError, match="model"):
        quadrig.fit_segment(good, model="cubic")
    with pytest.raises(ValueError, match="frame"):
        quadrig.fit_segment(good, frame="last")
    with pytest.raises(ValueError, match="bound"):
        quadrig.fit_segment(good, bound=-1.0)
    with pytest.raises(ValueError, match="deformation"):
        quadrig.synthetic_cube(deformation=2.0)


def test_weighted_iterations():
    """weighted_iterations=0 leaves the rigid fit; the quadratic model's
    default start is 5 alternations (the state the SciPy benchmark is handed)."""
    pos = quadrig.synthetic_cube(frames=60, deformation=0.2, noise=0.01, seed=4)["positions"]
    rigid = quadrig.fit_segment(pos, model="rigid", frame="first")
    w0 = quadrig.fit_segment(pos, model="weighted", frame="first", weighted_iterations=0)
    np.testing.assert_allclose(w0.rotations, rigid.rotations, atol=1e-12)
    np.testing.assert_allclose(w0.rest_shape, rigid.rest_shape, atol=1e-9)
    w5 = quadrig.fit_segment(pos, model="weighted", frame="first", weighted_iterations=5)
    assert np.abs(w5.rotations - rigid.rotations).max() > 1e-6
    q = quadrig.fit_segment(pos, frame="first")
    q5 = quadrig.fit_segment(pos, frame="first", weighted_iterations=5)
    q50 = quadrig.fit_segment(pos, frame="first", weighted_iterations=50)
    np.testing.assert_array_equal(q.coefficients, q5.coefficients)
    assert not np.array_equal(q.coefficients, q50.coefficients)
    with pytest.raises(ValueError, match="^weighted_iterations: expected a non-negative integer"):
        quadrig.fit_segment(pos, weighted_iterations=-1)


def test_termination_says_why_the_lm_stopped(cube):
    """A result says why it stopped: the iteration limit is not convergence,
    the closed-form models did not run the LM."""
    capped = quadrig.fit_segment(cube["positions"], frame="first", max_iterations=1)
    assert capped.termination == "max_iterations" and not capped.converged
    assert capped.summary["message"].startswith("Maximum number of iterations reached")
    assert capped.iterations == 1
    rigid = quadrig.fit_segment(cube["positions"], model="rigid")
    assert rigid.termination == "not_run" and rigid.converged and rigid.iterations == 0
    assert "Sec. 2.1" in rigid.summary["message"]
