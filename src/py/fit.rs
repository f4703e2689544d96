//! Python bindings of the segment fit (`quadrig.fit_segment`,
//! `quadrig.SegmentFit`) and the synthetic cube (`quadrig.synthetic_cube`).

use super::conversion::{positions_from_py, positions_to_py, to_python, Arg};
use crate::fit::{self, FitOptions, Regularization, SegmentFit, COEFFICIENT_NAMES};
use crate::synth::cube::{try_synthetic_cube as try_make_cube, CubeOptions};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `regularization`: None (or absent) for the automatic rule, a number for
/// a fixed ρ (its range is checked by the core).
pub(crate) fn regularization_arg(arg: &Arg<'_>) -> PyResult<Regularization> {
    Ok(arg
        .optional::<f64>("regularization")?
        .map_or(Regularization::Auto, Regularization::Fixed))
}

fn rotations_py<'py>(py: Python<'py>, r: &[Matrix3<f64>]) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let mut flat = Vec::with_capacity(9 * r.len());
    for m in r {
        for a in 0..3 {
            for b in 0..3 {
                flat.push(m[(a, b)]);
            }
        }
    }
    PyArray1::from_vec(py, flat)
        .reshape([r.len(), 3, 3])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

fn vectors_py<'py>(py: Python<'py>, v: &[Vector3<f64>]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    PyArray1::from_vec(py, flat)
        .reshape([v.len(), 3])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

fn coefficients_py<'py>(py: Python<'py>, c: &[[f64; 18]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = c.iter().flat_map(|x| x.iter().copied()).collect();
    PyArray1::from_vec(py, flat)
        .reshape([c.len(), 18])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Result of `fit_segment`: rigid motion, rest shape, deformation
/// coefficients (convention w = R·scale·[Γ Ω Λ]·s̃(s/scale) + t), error.
#[pyclass(name = "SegmentFit", module = "quadrig", frozen)]
pub struct PySegmentFit {
    inner: SegmentFit,
}

impl PySegmentFit {
    /// Wrap a core fit (used by `Body.segments`).
    pub fn wrap(inner: SegmentFit) -> Self {
        PySegmentFit { inner }
    }

    /// The fit as a dict of its numpy arrays and numbers, through the
    /// getters below (`Body.segment(name)` adds the name and labels).
    pub fn numpy_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("model", self.model())?;
        d.set_item("rotations", self.rotations(py)?)?;
        d.set_item("translations", self.translations(py)?)?;
        d.set_item("valid", self.valid(py))?;
        d.set_item("rest_shape", self.rest_shape(py)?)?;
        d.set_item("scale", self.scale())?;
        d.set_item("coefficients", self.coefficients(py)?)?;
        d.set_item("coefficient_names", self.coefficient_names())?;
        d.set_item("error_percent", self.error_percent())?;
        d.set_item("iterations", self.iterations())?;
        d.set_item("converged", self.converged())?;
        d.set_item("unsolved_frames", self.unsolved_frames())?;
        Ok(d)
    }
}

#[pymethods]
impl PySegmentFit {
    /// (F, 3, 3) rotation of each frame (local → capture).
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        rotations_py(py, &self.inner.motion.rotations)
    }
    /// (F, 3) translation of each frame, capture units.
    #[getter]
    fn translations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vectors_py(py, &self.inner.motion.translations)
    }
    /// (F,) False for unsolved frames (motion interpolated).
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.inner.motion.valid)
    }
    /// (P, 3) rest shape in the local frame, centred, capture units.
    #[getter]
    fn rest_shape<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vectors_py(py, &self.inner.rest_shape)
    }
    /// RMS radius of the rest shape (capture units).
    #[getter]
    fn scale(&self) -> f64 {
        self.inner.scale
    }
    /// (F, 18) coefficients in `coefficient_names` order.
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        coefficients_py(py, &self.inner.coefficients)
    }
    #[getter]
    fn coefficient_names(&self) -> Vec<&'static str> {
        COEFFICIENT_NAMES.to_vec()
    }
    /// (F, P, 3) model positions of every marker, also where it was missing.
    #[getter]
    fn reconstruction<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        positions_to_py(py, &self.inner.reconstruction())
    }
    #[getter]
    fn error_percent(&self) -> f64 {
        self.inner.error_percent
    }
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.iterations
    }
    #[getter]
    fn converged(&self) -> bool {
        self.inner.converged
    }
    #[getter]
    fn unsolved_frames(&self) -> Vec<usize> {
        self.inner.unsolved_frames.clone()
    }
    /// Samples excluded by the outlier screen: list of (marker, frame,
    /// residual in capture units, reason "distances" / "swap" / "residual").
    #[getter]
    fn outliers(&self) -> Vec<(usize, usize, f64, &'static str)> {
        self.inner
            .outliers
            .iter()
            .map(|o| (o.marker, o.frame, o.residual, o.reason.as_str()))
            .collect()
    }
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.model.as_str()
    }
    #[getter]
    fn frame(&self) -> &'static str {
        self.inner.options.frame.as_str()
    }
    /// Why and how the LM stopped (Ceres' `Solver::Summary`): a dict with
    /// termination ("function_tolerance", "parameter_tolerance",
    /// "gradient_tolerance", "cost_floor", "max_iterations",
    /// "damping_exploded"; "not_run" for rigid and weighted), message,
    /// initial_cost, final_cost (normalised units) and iterations (one dict
    /// per LM iteration: iteration, cost, step_norm, damping,
    /// bounds_active, accepted).
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.summary)
    }
    /// Why the LM stopped: `summary["termination"]`.
    #[getter]
    fn termination(&self) -> &'static str {
        self.inner.summary.termination.as_str()
    }
    /// Everything as plain Python lists and numbers (JSON-serialisable):
    /// options, per-frame arrays, error and the LM summary
    /// (`quadrig::report::FitExport`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &crate::report::FitExport::new(&self.inner))
    }
    fn __repr__(&self) -> String {
        format!(
            "SegmentFit(model={:?}, frames={}, markers={}, error_percent={:.4}, converged={})",
            self.inner.model.as_str(),
            self.inner.coefficients.len(),
            self.inner.rest_shape.len(),
            self.inner.error_percent,
            self.inner.converged
        )
    }
}

/// fit_segment(positions: Positions, model: Model = 'quadratic', frame: LocalFrame = 'principal',
///     volume: bool = True, bound: float = 0.5, max_iterations: int = 100,
///     tolerance: float = 1e-06, regularization: float | None = None,
///     weighted_iterations: int | None = None) -> SegmentFit
///
/// Fit one body segment: positions (frames, markers, 3) float64, NaN where
/// missing. `regularization`: None for the automatic prior toward rigid
/// (strong below ~8 markers, off from 20), or a fixed relative weight ρ ≥ 0
/// (0: unregularised). `weighted_iterations`: alternations of the weighted
/// factorization (None: 50 for model="weighted", 5 as the quadratic
/// model's start; with model="weighted" and 5 it returns exactly the state
/// the quadratic LM starts from). The fit runs without the GIL.
#[pyfunction]
#[pyo3(
    signature = (positions, model=Arg::Absent, frame=Arg::Absent, volume=Arg::Absent,
                 bound=Arg::Absent, max_iterations=Arg::Absent, tolerance=Arg::Absent,
                 regularization=Arg::Absent, weighted_iterations=Arg::Absent),
    text_signature = "(positions, model='quadratic', frame='principal', volume=True, bound=0.5, \
                      max_iterations=100, tolerance=1e-06, regularization=None, \
                      weighted_iterations=None)"
)]
#[allow(clippy::too_many_arguments)]
fn fit_segment(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    model: Arg<'_>,
    frame: Arg<'_>,
    volume: Arg<'_>,
    bound: Arg<'_>,
    max_iterations: Arg<'_>,
    tolerance: Arg<'_>,
    regularization: Arg<'_>,
    weighted_iterations: Arg<'_>,
) -> PyResult<PySegmentFit> {
    let p = positions_from_py(positions, "positions")?;
    let opts = fit_options(
        &model,
        &frame,
        &volume,
        &bound,
        &max_iterations,
        &tolerance,
        &regularization,
        &weighted_iterations,
    )?;
    let inner = py.detach(|| fit::fit_segment(&p, &opts))?;
    Ok(PySegmentFit { inner })
}

/// The fit options from keyword arguments, each extracted with its name;
/// absent ones take the core's defaults (`FitOptions::default`).
#[allow(clippy::too_many_arguments)]
fn fit_options(
    model: &Arg<'_>,
    frame: &Arg<'_>,
    volume: &Arg<'_>,
    bound: &Arg<'_>,
    max_iterations: &Arg<'_>,
    tolerance: &Arg<'_>,
    regularization: &Arg<'_>,
    weighted_iterations: &Arg<'_>,
) -> PyResult<FitOptions> {
    let d = FitOptions::default();
    Ok(FitOptions {
        model: model.or("model", d.model)?,
        frame: frame.or("frame", d.frame)?,
        volume: volume.or("volume", d.volume)?,
        bound: bound.or("bound", d.bound)?,
        max_iterations: max_iterations.or("max_iterations", d.max_iterations)?,
        tolerance: tolerance.or("tolerance", d.tolerance)?,
        regularization: regularization_arg(regularization)?,
        weighted_iterations: weighted_iterations.optional("weighted_iterations")?,
        outliers: d.outliers,
    })
}

/// check_fit_options(model: Model = 'quadratic', frame: LocalFrame = 'principal',
///     volume: bool = True, bound: float = 0.5, max_iterations: int = 100,
///     tolerance: float = 1e-06, regularization: float | None = None,
///     weighted_iterations: int | None = None) -> None
///
/// The core's one check of the fit options (`FitOptions::validate`), for
/// callers that validate before fitting (the command line, the add-on):
/// returns None, or raises ValueError with the core's message.
#[pyfunction]
#[pyo3(
    signature = (model=Arg::Absent, frame=Arg::Absent, volume=Arg::Absent,
                 bound=Arg::Absent, max_iterations=Arg::Absent, tolerance=Arg::Absent,
                 regularization=Arg::Absent, weighted_iterations=Arg::Absent),
    text_signature = "(model='quadratic', frame='principal', volume=True, bound=0.5, \
                      max_iterations=100, tolerance=1e-06, regularization=None, \
                      weighted_iterations=None)"
)]
#[allow(clippy::too_many_arguments)]
fn check_fit_options(
    model: Arg<'_>,
    frame: Arg<'_>,
    volume: Arg<'_>,
    bound: Arg<'_>,
    max_iterations: Arg<'_>,
    tolerance: Arg<'_>,
    regularization: Arg<'_>,
    weighted_iterations: Arg<'_>,
) -> PyResult<()> {
    let opts = fit_options(
        &model,
        &frame,
        &volume,
        &bound,
        &max_iterations,
        &tolerance,
        &regularization,
        &weighted_iterations,
    )?;
    Ok(opts.validate()?)
}

/// The core's default fit options (`FitOptions::default`: model, frame,
/// volume, bound, max_iterations, tolerance, regularization (None: the
/// automatic prior), weighted_iterations), `bound_max`: the exclusive
/// upper limit of `bound` under the volume constraint, and `reweight`: the
/// body fit's default weights (`ArticulatedOptions::default`, the kind or
/// None).
#[pyfunction]
fn fit_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let o = FitOptions::default();
    let d = PyDict::new(py);
    d.set_item("model", o.model.as_str())?;
    d.set_item("frame", o.frame.as_str())?;
    d.set_item("volume", o.volume)?;
    d.set_item("bound", o.bound)?;
    d.set_item("max_iterations", o.max_iterations)?;
    d.set_item("tolerance", o.tolerance)?;
    d.set_item("regularization", py.None())?;
    d.set_item("weighted_iterations", o.weighted_iterations)?;
    d.set_item("bound_max", o.bound_range().1)?;
    // The body fit's default weights (`fit_body(reweight="auto")`).
    let reweight = crate::kinematic::fit::ArticulatedOptions::default().reweight;
    d.set_item("reweight", reweight.map(|r| r.kind.as_str()))?;
    Ok(d)
}

/// synthetic_cube(frames: int = 500, deformation: float = 0.3, noise: float = 0.0,
///     missing: float = 0.0, gap: int = 0, seed: int = 0) -> dict[str, Any]
///
/// The paper's synthetic cube (156 points) with ground truth, as a dict of
/// numpy arrays: positions (noisy, NaN where missing), clean, rotations,
/// translations, coefficients, rest_shape, and scale.
#[pyfunction]
#[pyo3(
    signature = (frames=Arg::Absent, deformation=Arg::Absent, noise=Arg::Absent,
                 missing=Arg::Absent, gap=Arg::Absent, seed=Arg::Absent),
    text_signature = "(frames=500, deformation=0.3, noise=0.0, missing=0.0, gap=0, seed=0)"
)]
fn synthetic_cube<'py>(
    py: Python<'py>,
    frames: Arg<'py>,
    deformation: Arg<'py>,
    noise: Arg<'py>,
    missing: Arg<'py>,
    gap: Arg<'py>,
    seed: Arg<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = CubeOptions::default();
    // Each value extracted with its name; the core validates the ranges
    // and the size (`CubeOptions::validate`), so a bad request raises.
    let options = CubeOptions {
        frames: frames.or("frames", d.frames)?,
        deformation: deformation.or("deformation", d.deformation)?,
        noise: noise.or("noise", d.noise)?,
        missing: missing.or("missing", d.missing)?,
        gap: gap.or("gap", d.gap)?,
        seed: seed.or("seed", d.seed)?,
    };
    let c = py.detach(|| try_make_cube(&options))?;
    let d = PyDict::new(py);
    d.set_item("positions", positions_to_py(py, &c.positions)?)?;
    d.set_item("clean", positions_to_py(py, &c.clean)?)?;
    d.set_item("rotations", rotations_py(py, &c.rotations)?)?;
    d.set_item("translations", vectors_py(py, &c.translations)?)?;
    d.set_item("coefficients", coefficients_py(py, &c.coefficients)?)?;
    d.set_item("rest_shape", vectors_py(py, &c.rest_shape)?)?;
    d.set_item("scale", c.scale)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySegmentFit>()?;
    m.add_function(wrap_pyfunction!(fit_segment, m)?)?;
    m.add_function(wrap_pyfunction!(check_fit_options, m)?)?;
    m.add_function(wrap_pyfunction!(fit_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_cube, m)?)?;
    m.add("COEFFICIENT_NAMES", COEFFICIENT_NAMES.to_vec())?;
    Ok(())
}
