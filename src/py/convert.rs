//! numpy ↔ core conversions and error mapping, shared by every binding.

use crate::markers::Positions;
use numpy::{PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Map a core error onto the Python exception a caller expects.
pub fn to_pyerr(e: crate::Error) -> PyErr {
    use crate::Error::*;
    match e {
        InvalidInput(_) | Format { .. } | Unsolvable(_) => PyValueError::new_err(e.to_string()),
        Io { .. } => pyo3::exceptions::PyOSError::new_err(e.to_string()),
        Cancelled => super::progress::Cancelled::new_err("the fit was cancelled"),
    }
}

/// Read an (F, P, 3) float64 numpy array into `Positions`. Wrong type or
/// dtype → TypeError, wrong shape or content → ValueError, each naming what
/// was passed.
pub fn positions_from_py(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Positions> {
    let Ok(arr) = obj.cast::<numpy::PyUntypedArray>() else {
        return Err(PyTypeError::new_err(format!(
            "{what} must be a numpy array of shape (frames, markers, 3) and dtype float64, got {}",
            obj.get_type().name()?
        )));
    };
    let shape = arr.shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (frames, markers, 3), got {shape:?}"
        )));
    }
    let Ok(typed) = obj.cast::<PyArray3<f64>>() else {
        return Err(PyTypeError::new_err(format!(
            "{what} must have dtype float64, got {}",
            arr.dtype()
        )));
    };
    let ro = typed.readonly();
    // as_array handles any strides; copy once into the core's layout.
    let data: Vec<f64> = ro.as_array().iter().copied().collect();
    Positions::new(shape[0], shape[1], data)
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

pub fn positions_to_py<'py>(py: Python<'py>, p: &Positions) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat = numpy::PyArray1::from_slice(py, p.as_slice());
    flat.reshape([p.frames(), p.markers(), 3])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Validate a positions array and return a copy of it together with the
/// per-marker missing fraction. The smallest round trip through the core.
#[pyfunction]
pub fn check_positions<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Vec<f64>)> {
    let p = positions_from_py(positions, "positions")?;
    let missing = p.missing_fraction();
    Ok((positions_to_py(py, &p)?, missing))
}
