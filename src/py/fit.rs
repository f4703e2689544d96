//! Python bindings of the segment fit (`quadrig.fit_segment`,
//! `quadrig.SegmentFit`) and the synthetic cube (`quadrig.synthetic_cube`).

use crate::fit::{
    self, FitOptions, LocalFrame, Model, Regularization, SegmentFit, COEFFICIENT_NAMES,
};
use crate::py::convert::{positions_from_py, positions_to_py, to_pyerr};
use crate::synth::cube::{synthetic_cube as make_cube, CubeOptions};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

pub(crate) fn parse_model(s: &str) -> PyResult<Model> {
    match s {
        "quadratic" => Ok(Model::Quadratic),
        "weighted" => Ok(Model::Weighted),
        "rigid" => Ok(Model::Rigid),
        _ => Err(PyValueError::new_err(format!(
            "model must be 'quadratic', 'weighted' or 'rigid', got {s:?}"
        ))),
    }
}

/// `regularization=None` is the automatic rule; a number is a fixed ρ ≥ 0.
pub(crate) fn parse_regularization(v: Option<f64>) -> PyResult<Regularization> {
    match v {
        None => Ok(Regularization::Auto),
        Some(x) if x.is_finite() && x >= 0.0 => Ok(Regularization::Fixed(x)),
        Some(x) => Err(PyValueError::new_err(format!(
            "regularization must be None (automatic) or a non-negative number, got {x}"
        ))),
    }
}

fn parse_frame(s: &str) -> PyResult<LocalFrame> {
    match s {
        "principal" => Ok(LocalFrame::Principal),
        "first" => Ok(LocalFrame::First),
        "optimal" => Ok(LocalFrame::Optimal),
        _ => Err(PyValueError::new_err(format!(
            "frame must be 'principal', 'first' or 'optimal', got {s:?}"
        ))),
    }
}

fn frame_name(f: LocalFrame) -> &'static str {
    match f {
        LocalFrame::Principal => "principal",
        LocalFrame::First => "first",
        LocalFrame::Optimal => "optimal",
    }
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
        frame_name(self.inner.options.frame)
    }
    /// Per-iteration LM summary: list of dicts (iteration, cost, step_norm,
    /// damping, bounds_active, accepted).
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for s in &self.inner.summary {
            let d = PyDict::new(py);
            d.set_item("iteration", s.iteration)?;
            d.set_item("cost", s.cost)?;
            d.set_item("step_norm", s.step_norm)?;
            d.set_item("damping", s.damping)?;
            d.set_item("bounds_active", s.bounds_active)?;
            d.set_item("accepted", s.accepted)?;
            list.append(d)?;
        }
        Ok(list)
    }
    /// Everything as plain Python lists and numbers (JSON-serialisable).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let f = &self.inner;
        let d = PyDict::new(py);
        let rot: Vec<Vec<Vec<f64>>> = f
            .motion
            .rotations
            .iter()
            .map(|m| {
                (0..3)
                    .map(|a| (0..3).map(|b| m[(a, b)]).collect())
                    .collect()
            })
            .collect();
        let vec3 =
            |v: &[Vector3<f64>]| -> Vec<[f64; 3]> { v.iter().map(|x| [x.x, x.y, x.z]).collect() };
        d.set_item("model", f.model.as_str())?;
        d.set_item("frame", frame_name(f.options.frame))?;
        d.set_item("volume", f.options.volume)?;
        d.set_item("bound", f.options.bound)?;
        match f.options.regularization {
            Regularization::Auto => d.set_item("regularization", "auto")?,
            Regularization::Fixed(v) => d.set_item("regularization", v)?,
        }
        d.set_item("rotations", rot)?;
        d.set_item("translations", vec3(&f.motion.translations))?;
        d.set_item("valid", f.motion.valid.clone())?;
        d.set_item("rest_shape", vec3(&f.rest_shape))?;
        d.set_item("scale", f.scale)?;
        d.set_item(
            "coefficients",
            f.coefficients
                .iter()
                .map(|c| c.to_vec())
                .collect::<Vec<_>>(),
        )?;
        d.set_item("coefficient_names", COEFFICIENT_NAMES.to_vec())?;
        d.set_item("error_percent", f.error_percent)?;
        d.set_item("iterations", f.iterations)?;
        d.set_item("converged", f.converged)?;
        d.set_item("unsolved_frames", f.unsolved_frames.clone())?;
        d.set_item("summary", self.summary(py)?)?;
        Ok(d)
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

/// Fit one body segment: positions (frames, markers, 3) float64, NaN where
/// missing. `regularization`: None for the automatic prior toward rigid
/// (strong below ~8 markers, off from 20), or a fixed relative weight ρ ≥ 0
/// (0: unregularised). `weighted_iterations`: alternations of the weighted
/// factorization (None: 50 for model="weighted", 5 as the quadratic
/// model's start; with model="weighted" and 5 it returns exactly the state
/// the quadratic LM starts from). The fit runs without the GIL.
#[pyfunction]
#[pyo3(signature = (positions, model="quadratic", frame="principal", volume=true, bound=0.5, max_iterations=100, tolerance=1e-6, regularization=None, weighted_iterations=None))]
#[allow(clippy::too_many_arguments)]
fn fit_segment(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    model: &str,
    frame: &str,
    volume: bool,
    bound: f64,
    max_iterations: usize,
    tolerance: f64,
    regularization: Option<f64>,
    weighted_iterations: Option<usize>,
) -> PyResult<PySegmentFit> {
    let p = positions_from_py(positions, "positions")?;
    let opts = FitOptions {
        model: parse_model(model)?,
        frame: parse_frame(frame)?,
        volume,
        bound,
        max_iterations,
        tolerance,
        regularization: parse_regularization(regularization)?,
        weighted_iterations,
        ..FitOptions::default()
    };
    let inner = py
        .detach(|| fit::fit_segment(&p, &opts))
        .map_err(to_pyerr)?;
    Ok(PySegmentFit { inner })
}

/// The paper's synthetic cube (156 points) with ground truth, as a dict of
/// numpy arrays: positions (noisy, NaN where missing), clean, rotations,
/// translations, coefficients, rest_shape, and scale.
#[pyfunction]
#[pyo3(signature = (frames=500, deformation=0.3, noise=0.0, missing=0.0, gap=0, seed=0))]
fn synthetic_cube<'py>(
    py: Python<'py>,
    frames: usize,
    deformation: f64,
    noise: f64,
    missing: f64,
    gap: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    if frames == 0 {
        return Err(PyValueError::new_err("frames must be at least 1"));
    }
    if !(0.0..1.0).contains(&deformation) {
        return Err(PyValueError::new_err(format!(
            "deformation must be in [0, 1), got {deformation}"
        )));
    }
    if !(noise.is_finite() && noise >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "noise must be >= 0, got {noise}"
        )));
    }
    if !(0.0..1.0).contains(&missing) {
        return Err(PyValueError::new_err(format!(
            "missing must be in [0, 1), got {missing}"
        )));
    }
    let c = py.detach(|| {
        make_cube(&CubeOptions {
            frames,
            deformation,
            noise,
            missing,
            gap,
            seed,
        })
    });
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
    m.add_function(wrap_pyfunction!(synthetic_cube, m)?)?;
    m.add("COEFFICIENT_NAMES", COEFFICIENT_NAMES.to_vec())?;
    Ok(())
}
