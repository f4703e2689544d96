//! Python bindings for the capture readers: `read`, `read_c3d`, `read_trc`
//! and the `Capture` class.

use super::conversion::{extract, positions_to_py, Arg};
use crate::capture::{Capture, PointKind};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A motion capture take: labels, positions (F, P, 3) in `units`, NaN
/// where missing, frame rate, first frame number, reader warnings.
#[pyclass(name = "Capture", module = "quadrig._core", frozen)]
pub struct PyCapture {
    pub inner: Capture,
}

impl PyCapture {
    fn frame_marker_array<'py, T: numpy::Element + Copy>(
        &self,
        py: Python<'py>,
        v: &[T],
    ) -> PyResult<Bound<'py, PyArray2<T>>> {
        PyArray1::from_slice(py, v)
            .reshape([self.inner.frames(), self.inner.markers()])
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }
}

#[pymethods]
impl PyCapture {
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.inner.labels.clone()
    }
    /// (frames, markers, 3) float64, NaN where missing, in `units`.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray3<f64>>> {
        positions_to_py(py, &self.inner.positions)
    }
    #[getter]
    fn rate(&self) -> f64 {
        self.inner.rate
    }
    #[getter]
    fn units(&self) -> &'static str {
        self.inner.units.as_str()
    }
    #[getter]
    fn first_frame(&self) -> i64 {
        self.inner.first_frame
    }
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }
    /// (frames, markers) float32 residuals (NaN where missing), or None
    /// when the format has none (TRC).
    #[getter]
    fn residuals<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        self.inner
            .residuals
            .as_deref()
            .map(|r| self.frame_marker_array(py, r))
            .transpose()
    }
    /// (frames, markers) uint8 camera masks (C3D), or None.
    #[getter]
    fn camera_masks<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
        self.inner
            .camera_masks
            .as_deref()
            .map(|r| self.frame_marker_array(py, r))
            .transpose()
    }
    /// Events as a list of dicts with `label`, `context`, `time` (s).
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .events
            .iter()
            .map(|e| {
                let d = PyDict::new(py);
                d.set_item("label", &e.label)?;
                d.set_item("context", &e.context)?;
                d.set_item("time", e.time)?;
                Ok(d)
            })
            .collect()
    }
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }
    #[getter]
    fn markers(&self) -> usize {
        self.inner.markers()
    }
    #[getter]
    fn source(&self) -> String {
        self.inner.source.clone()
    }
    /// The subject's measurements the file stores (C3D PROCESSING: Vicon
    /// Nexus' Plug-in Gait / CGM subject parameters such as
    /// `LKneeWidth`, in millimetres), name → value in file order; empty
    /// for TRC. `fit_body(..., subject=cap.subject)` takes the joint
    /// widths from it.
    #[getter]
    fn subject<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.inner.subject {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
    /// What each column holds: "marker", or a model output stored as a
    /// point ("modeled" positions such as joint centres; "angle", "force",
    /// "moment", "power", "scalar", "reaction"), from the C3D POINT
    /// parameters (TYPE_GROUPS). All "marker" for TRC.
    #[getter]
    fn kinds(&self) -> Vec<&'static str> {
        self.inner.kinds.iter().map(|k| k.as_str()).collect()
    }
    /// Number of columns of each kind present, e.g. {"marker": 100, "angle": 24}.
    fn kind_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, n) in self.inner.kind_counts() {
            d.set_item(k.as_str(), n)?;
        }
        Ok(d)
    }
    /// select_kinds(kinds: Sequence[PointKind] | None = None) -> Capture
    ///
    /// A new Capture with only the given kinds of columns (default: the
    /// measured markers), in file order. Raises ValueError on an unknown kind.
    #[pyo3(signature = (kinds=Arg::Absent), text_signature = "($self, kinds=None)")]
    fn select_kinds(&self, kinds: Arg<'_>) -> PyResult<PyCapture> {
        let wanted = match kinds.optional::<Vec<String>>("kinds")? {
            None => vec![PointKind::Marker],
            Some(v) => v
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    s.parse::<PointKind>()
                        .map_err(|e| PyValueError::new_err(format!("kinds[{i}]: {e}")))
                })
                .collect::<PyResult<_>>()?,
        };
        Ok(PyCapture {
            inner: self.inner.select(&self.inner.columns_of(&wanted)),
        })
    }
    /// A new Capture with coordinates (and residuals) in metres.
    fn to_meters(&self) -> PyCapture {
        PyCapture {
            inner: self.inner.to_metres(),
        }
    }
    /// Fraction of frames in which each marker is missing, (markers,) float64.
    fn missing_fraction<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.positions.missing_fraction())
    }
    /// index_of(label: str) -> int | None
    ///
    /// Index of a marker by exact label, or None.
    #[pyo3(text_signature = "($self, label)")]
    fn index_of(&self, label: &Bound<'_, PyAny>) -> PyResult<Option<usize>> {
        let label: String = extract(label, "label")?;
        Ok(self.inner.index_of(&label))
    }
    fn __len__(&self) -> usize {
        self.inner.frames()
    }
    fn __repr__(&self) -> String {
        format!(
            "Capture(source={:?}, frames={}, markers={}, rate={}, units={:?}, first_frame={}, warnings={})",
            self.inner.source,
            self.inner.frames(),
            self.inner.markers(),
            self.inner.rate,
            self.inner.units.as_str(),
            self.inner.first_frame,
            self.inner.warnings.len()
        )
    }
}

fn run(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    f: fn(&std::path::Path) -> crate::Result<Capture>,
) -> PyResult<PyCapture> {
    let path: PathBuf = extract(path, "path")?;
    let cap = py.detach(move || f(&path))?;
    Ok(PyCapture { inner: cap })
}

/// read(path: StrPath) -> Capture
///
/// Read a C3D or TRC file (by extension).
#[pyfunction]
#[pyo3(text_signature = "(path)")]
fn read(py: Python<'_>, path: &Bound<'_, PyAny>) -> PyResult<PyCapture> {
    run(py, path, |p| crate::io::read(p))
}

/// read_c3d(path: StrPath) -> Capture
///
/// Read a C3D file.
#[pyfunction]
#[pyo3(text_signature = "(path)")]
fn read_c3d(py: Python<'_>, path: &Bound<'_, PyAny>) -> PyResult<PyCapture> {
    run(py, path, |p| crate::io::c3d::read(p))
}

/// read_trc(path: StrPath) -> Capture
///
/// Read an OpenSim TRC file.
#[pyfunction]
#[pyo3(text_signature = "(path)")]
fn read_trc(py: Python<'_>, path: &Bound<'_, PyAny>) -> PyResult<PyCapture> {
    run(py, path, |p| crate::io::trc::read(p))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCapture>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(read_c3d, m)?)?;
    m.add_function(wrap_pyfunction!(read_trc, m)?)?;
    Ok(())
}
