//! Every conversion between Python objects and the core, in one place (the
//! pattern of polars' `conversion` module).
//!
//! * `From<crate::Error> for PyErr`: `?` on a core result raises the
//!   exception a caller expects (ValueError, OSError, `quadrig.Cancelled`).
//! * `Wrap<T>`: `FromPyObject` for the core's named enums (any
//!   `crate::names::Named`: the one spelling of each value; model, frame,
//!   joint kind, units, body method, reweight kind, …) and for the
//!   plain values the API takes (non-negative integers, finite numbers,
//!   strict booleans, label lists, paths, positions arrays, segment
//!   specifications, parent pairs, joint types), `IntoPyObject` for the
//!   enums (their spelling).
//! * `Arg` and `extract`: an argument converted through `Wrap<T>` whose
//!   error names the argument — "model: expected one of 'rigid',
//!   'weighted', 'quadratic', got None". Wrong type → TypeError, wrong value
//!   → ValueError (also for an integer too large, which Python reports as
//!   OverflowError).
//! * numpy arrays of positions both ways; a masked array's masked samples
//!   are missing (NaN); float arrays of a given shape (`float_array`).
//! * `to_python`: any `Serialize` view (`crate::report`) as plain Python
//!   dicts, lists and numbers, the same as its JSON (serde_json, pythonize).

use std::path::PathBuf;

use crate::body::{JointTypes, SegmentSpec};
use crate::joints::JointKind;
use crate::markers::Positions;
use crate::names::Named;
use numpy::{PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOverflowError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

// -- errors -------------------------------------------------------------------

impl From<crate::Error> for PyErr {
    fn from(e: crate::Error) -> PyErr {
        use crate::Error::*;
        match e {
            InvalidInput(_) | Format { .. } | Unsolvable(_) => PyValueError::new_err(e.to_string()),
            Io { .. } => pyo3::exceptions::PyOSError::new_err(e.to_string()),
            Cancelled => super::progress::Cancelled::new_err("the fit was cancelled"),
        }
    }
}

/// A core error as a Python exception; the same as `PyErr::from` (`?`),
/// kept for callers written before that conversion existed.
#[allow(dead_code)]
pub fn to_pyerr(e: crate::Error) -> PyErr {
    e.into()
}

/// `e` with its message prefixed by `name: `. TypeError stays TypeError;
/// every other extraction failure (ValueError, OverflowError) becomes a
/// ValueError.
pub fn named(py: Python<'_>, name: &str, e: PyErr) -> PyErr {
    let msg = e.value(py).str().map(|s| s.to_string()).unwrap_or_default();
    let new = if e.is_instance_of::<PyTypeError>(py) {
        PyTypeError::new_err(format!("{name}: {msg}"))
    } else {
        PyValueError::new_err(format!("{name}: {msg}"))
    };
    new.set_cause(py, Some(e));
    new
}

/// What a message says the caller passed: the repr (shortened), with the
/// type unless it is plain.
pub fn got(obj: &Bound<'_, PyAny>) -> String {
    if obj.is_none() {
        return "None".into();
    }
    let ty = obj
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into());
    let repr = obj.repr().map(|r| r.to_string()).unwrap_or_default();
    let plain = obj.is_exact_instance_of::<PyInt>()
        || obj.is_exact_instance_of::<PyFloat>()
        || obj.is_exact_instance_of::<PyString>()
        || obj.is_exact_instance_of::<PyBool>();
    match (plain, repr.chars().count() <= 60) {
        (true, true) => repr,
        (false, true) => format!("{repr} ({ty})"),
        (_, false) => format!("a {ty}"),
    }
}

fn type_error(expected: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    PyTypeError::new_err(format!("expected {expected}, got {}", got(obj)))
}

fn value_error(expected: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    PyValueError::new_err(format!("expected {expected}, got {}", got(obj)))
}

// -- arguments ----------------------------------------------------------------

/// A Python value converted for the core, or the core value as Python.
pub struct Wrap<T>(pub T);

/// An optional argument as passed: absent (the signature's default is
/// `Arg::Absent`), or the object given — None included, so that
/// `model=None` is an error and not the default.
pub enum Arg<'py> {
    Absent,
    Given(Bound<'py, PyAny>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Arg<'py> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        Ok(Arg::Given(obj.to_owned()))
    }
}

/// Argument `name` converted through `Wrap<T>`; the error names it.
pub fn extract<'py, T>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<T>
where
    Wrap<T>: for<'a> FromPyObject<'a, 'py, Error = PyErr>,
{
    obj.extract::<Wrap<T>>()
        .map(|w| w.0)
        .map_err(|e| named(obj.py(), name, e))
}

impl<'py> Arg<'py> {
    /// The value given, converted, or `default` when absent.
    pub fn or<T>(&self, name: &str, default: T) -> PyResult<T>
    where
        Wrap<T>: for<'a> FromPyObject<'a, 'py, Error = PyErr>,
    {
        match self {
            Arg::Absent => Ok(default),
            Arg::Given(obj) => extract(obj, name),
        }
    }
    /// None when absent or given as None, else the value converted.
    pub fn optional<T>(&self, name: &str) -> PyResult<Option<T>>
    where
        Wrap<T>: for<'a> FromPyObject<'a, 'py, Error = PyErr>,
    {
        match self {
            Arg::Given(obj) if !obj.is_none() => extract(obj, name).map(Some),
            _ => Ok(None),
        }
    }
}

// -- named enums --------------------------------------------------------------

impl<'a, 'py, T: Named> FromPyObject<'a, 'py> for Wrap<T> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let expected = format!("one of {}", T::expected());
        let Ok(s) = obj.cast::<PyString>() else {
            return Err(type_error(&expected, &obj));
        };
        let s = s.to_cow()?;
        T::ALL
            .iter()
            .find(|v| v.name() == s)
            .map(|v| Wrap(*v))
            .ok_or_else(|| value_error(&expected, &obj))
    }
}

impl<'py, T: Named> IntoPyObject<'py> for Wrap<T> {
    type Target = PyString;
    type Output = Bound<'py, PyString>;
    type Error = std::convert::Infallible;
    fn into_pyobject(self, py: Python<'py>) -> Result<Self::Output, Self::Error> {
        Ok(PyString::new(py, self.0.name()))
    }
}

// -- plain values -------------------------------------------------------------

/// Non-negative integers (Python int or anything with `__index__`, not bool).
macro_rules! unsigned {
    ($t:ty) => {
        impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<$t> {
            type Error = PyErr;
            fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
                const EXPECTED: &str = "a non-negative integer";
                if obj.is_instance_of::<PyBool>() {
                    return Err(type_error(EXPECTED, &obj));
                }
                let v: i128 = obj.extract().map_err(|e: PyErr| {
                    if e.is_instance_of::<PyOverflowError>(obj.py()) {
                        value_error(EXPECTED, &obj)
                    } else {
                        type_error(EXPECTED, &obj)
                    }
                })?;
                <$t>::try_from(v)
                    .map(Wrap)
                    .map_err(|_| value_error(EXPECTED, &obj))
            }
        }
    };
}
unsigned!(usize);
unsigned!(u64);

/// A finite real number (int or float; not bool, not NaN or infinite).
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<f64> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str = "a finite number";
        if obj.is_instance_of::<PyBool>() || obj.is_instance_of::<PyString>() {
            return Err(type_error(EXPECTED, &obj));
        }
        let v: f64 = obj.extract().map_err(|_| type_error(EXPECTED, &obj))?;
        if v.is_finite() {
            Ok(Wrap(v))
        } else {
            Err(value_error(EXPECTED, &obj))
        }
    }
}

/// True or False (Python or numpy bool; 0 and 1 are not accepted).
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<bool> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        obj.extract::<bool>()
            .map(Wrap)
            .map_err(|_| type_error("True or False", &obj))
    }
}

/// A string.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<String> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let Ok(s) = obj.cast::<PyString>() else {
            return Err(type_error("a str", &obj));
        };
        Ok(Wrap(s.to_cow()?.into_owned()))
    }
}

/// A list (or any iterable but a str) of strings: marker labels, kinds.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<Vec<String>> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str = "a list of strings";
        if obj.is_instance_of::<PyString>() {
            return Err(PyTypeError::new_err(format!(
                "expected {EXPECTED}, got the single string {}",
                got(&obj)
            )));
        }
        let iter = obj.try_iter().map_err(|_| type_error(EXPECTED, &obj))?;
        let mut out = Vec::new();
        for (i, item) in iter.enumerate() {
            let item = item?;
            let Ok(s) = item.cast::<PyString>() else {
                return Err(PyTypeError::new_err(format!(
                    "expected {EXPECTED}, item {i} is {}",
                    got(&item)
                )));
            };
            out.push(s.to_cow()?.into_owned());
        }
        Ok(Wrap(out))
    }
}

/// A file path: str or os.PathLike.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<PathBuf> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        obj.extract::<PathBuf>()
            .map(Wrap)
            .map_err(|_| type_error("a path (str or os.PathLike)", &obj))
    }
}

// -- positions ----------------------------------------------------------------

/// An (F, P, 3) float64 numpy array, NaN where missing. A masked array
/// (`numpy.ma`) is read with every sample that has a masked coordinate
/// missing. Not an array or not float64 → TypeError; wrong shape or
/// content (a partly-NaN or infinite sample) → ValueError.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<Positions> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        read_positions(&obj).map(Wrap)
    }
}

fn read_positions(obj: &Bound<'_, PyAny>) -> PyResult<Positions> {
    let py = obj.py();
    let ma = py.import("numpy.ma")?;
    let masked = ma.call_method1("isMaskedArray", (obj,))?.is_truthy()?;
    let (data, mask) = if masked {
        let mask = ma.call_method1("getmaskarray", (obj,))?;
        (obj.getattr("data")?, Some(mask))
    } else {
        (obj.clone(), None)
    };
    let Ok(arr) = data.cast::<numpy::PyUntypedArray>() else {
        return Err(PyTypeError::new_err(format!(
            "expected a numpy array of shape (frames, markers, 3) and dtype float64, got {}",
            got(obj)
        )));
    };
    let shape = arr.shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "expected shape (frames, markers, 3), got {shape:?}"
        )));
    }
    if shape[0] == 0 || shape[1] == 0 {
        return Err(PyValueError::new_err(format!(
            "expected at least one frame and one marker, got shape {shape:?}"
        )));
    }
    let Ok(typed) = data.cast::<PyArray3<f64>>() else {
        return Err(PyTypeError::new_err(format!(
            "expected dtype float64, got {}",
            arr.dtype()
        )));
    };
    // as_array handles any strides; copy once into the core's layout.
    let mut values: Vec<f64> = typed.readonly().as_array().iter().copied().collect();
    if let Some(mask) = mask {
        let mask = mask.cast_into::<PyArray3<bool>>().map_err(PyErr::from)?;
        let flags: Vec<bool> = mask.readonly().as_array().iter().copied().collect();
        for (sample, m) in values.chunks_mut(3).zip(flags.chunks(3)) {
            if m.iter().any(|&b| b) {
                sample.fill(f64::NAN);
            }
        }
    }
    Ok(Positions::new(shape[0], shape[1], values)?)
}

/// Read argument `name` as positions (see `Wrap<Positions>`).
pub fn positions_from_py(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Positions> {
    extract(obj, name)
}

pub fn positions_to_py<'py>(py: Python<'py>, p: &Positions) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat = numpy::PyArray1::from_slice(py, p.as_slice());
    flat.reshape([p.frames(), p.markers(), 3])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

// -- float arrays of any shape ------------------------------------------------

/// A float64 array of argument `name` with `shape` (None: any length), as
/// (values in C order, shape). Anything numpy turns into a float array is
/// taken; otherwise TypeError, and a wrong shape ValueError, naming `name`.
pub fn float_array(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shape: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj, "float64")).map_err(|_| {
        PyTypeError::new_err(format!("{name}: expected a float array, got {}", got(obj)))
    })?;
    let arr = arr.cast_into::<PyArrayDyn<f64>>().map_err(PyErr::from)?;
    let dims = arr.shape().to_vec();
    let fits = dims.len() == shape.len()
        && dims
            .iter()
            .zip(shape)
            .all(|(d, s)| s.map_or(true, |s| s == *d));
    if !fits {
        let want: Vec<String> = shape
            .iter()
            .map(|s| s.map_or("n".into(), |v| v.to_string()))
            .collect();
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({}), got {dims:?}",
            want.join(", ")
        )));
    }
    Ok((arr.readonly().as_array().iter().copied().collect(), dims))
}

// -- body specifications ------------------------------------------------------

/// `"prefix"`, or a dict segment name → list of marker labels.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<SegmentSpec> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str = "'prefix' or a dict segment name -> list of marker labels";
        if let Ok(s) = obj.cast::<PyString>() {
            return if s.to_cow()? == "prefix" {
                Ok(Wrap(SegmentSpec::Prefix))
            } else {
                Err(value_error(EXPECTED, &obj))
            };
        }
        let Ok(d) = obj.cast::<PyDict>() else {
            return Err(type_error(EXPECTED, &obj));
        };
        let mut out = Vec::new();
        for (k, v) in d.iter() {
            let name: String = extract(&k, "segment name")?;
            let labels: Vec<String> = extract(&v, &format!("segment {name:?}"))?;
            out.push((name, labels));
        }
        Ok(Wrap(SegmentSpec::Explicit(out)))
    }
}

/// (parent, child) name pairs. Also taken: a dict {child: parent} (each
/// child has one parent, so a dict keyed by child is unambiguous).
pub struct Parents(pub Vec<(String, String)>);

impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<Parents> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str = "a list of (parent, child) pairs of segment names";
        if let Ok(d) = obj.cast::<PyDict>() {
            let mut out = Vec::new();
            for (child, parent) in d.iter() {
                let c: String = extract(&child, "child in {child: parent}")?;
                let p: String = extract(&parent, &format!("parent of {c:?}"))?;
                out.push((p, c));
            }
            return Ok(Wrap(Parents(out)));
        }
        if obj.is_instance_of::<PyString>() {
            return Err(type_error(EXPECTED, &obj));
        }
        let iter = obj.try_iter().map_err(|_| type_error(EXPECTED, &obj))?;
        let mut out = Vec::new();
        for (i, item) in iter.enumerate() {
            let item = item?;
            let pair: Vec<String> = extract(&item, &format!("pair {i}"))?;
            let [p, c] = <[String; 2]>::try_from(pair).map_err(|v| {
                PyValueError::new_err(format!(
                    "expected {EXPECTED}, pair {i} has {} names",
                    v.len()
                ))
            })?;
            out.push((p, c));
        }
        Ok(Wrap(Parents(out)))
    }
}

/// `"auto"`, or a dict joint (child segment or "parent-child") → joint kind.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<JointTypes> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let expected = format!("'auto' or a dict joint -> one of {}", JointKind::expected());
        if let Ok(s) = obj.cast::<PyString>() {
            return if s.to_cow()? == "auto" {
                Ok(Wrap(JointTypes::Auto))
            } else {
                Err(value_error(&expected, &obj))
            };
        }
        let Ok(d) = obj.cast::<PyDict>() else {
            return Err(type_error(&expected, &obj));
        };
        let mut out = Vec::new();
        for (k, v) in d.iter() {
            let key: String = extract(&k, "joint name")?;
            let kind: JointKind = extract(&v, &format!("joint {key:?}"))?;
            out.push((key, kind));
        }
        Ok(Wrap(JointTypes::Forced(out)))
    }
}

/// A dict name → finite number (a subject's measurements, as
/// `Capture.subject` gives them), in the dict's order.
impl<'a, 'py> FromPyObject<'a, 'py> for Wrap<Vec<(String, f64)>> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str = "a dict name -> number";
        let Ok(d) = obj.cast::<PyDict>() else {
            return Err(type_error(EXPECTED, &obj));
        };
        let mut out = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key: String = extract(&k, "measurement name")?;
            let value: f64 = extract(&v, &format!("measurement {key:?}"))?;
            out.push((key, value));
        }
        Ok(Wrap(out))
    }
}

// -- serde views ----------------------------------------------------------------

/// A `Serialize` view as plain Python objects (dict, list, float, int,
/// str, bool, None), exactly as its JSON reads back: through
/// `serde_json::Value`, so tuples and arrays become lists and non-finite
/// numbers None, as in the report files.
pub fn to_python<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let value = serde_json::to_value(v).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    pythonize::pythonize(py, &value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// check_positions(positions: Positions) -> tuple[FloatArray, list[float]]
///
/// Validate a positions array and return a copy of it together with the
/// per-marker missing fraction. The smallest round trip through the core.
#[pyfunction]
#[pyo3(text_signature = "(positions)")]
pub fn check_positions<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Vec<f64>)> {
    let p = positions_from_py(positions, "positions")?;
    let missing = p.missing_fraction();
    Ok((positions_to_py(py, &p)?, missing))
}

// -- 2-D arrays -----------------------------------------------------------------

/// Argument `name` as a 2-D numpy array of float64 (or float32, widened):
/// (rows, columns, row-major values). `columns`: the width required, if
/// any. Not a float array → TypeError; wrong shape or a NaN / infinite
/// value → ValueError naming the row. Errors start with `name`.
pub fn matrix_from_py(
    obj: &Bound<'_, PyAny>,
    name: &str,
    columns: Option<usize>,
) -> PyResult<(usize, usize, Vec<f64>)> {
    let want = columns.map_or("(rows, columns)".to_string(), |c| format!("(rows, {c})"));
    let Ok(arr) = obj.cast::<numpy::PyUntypedArray>() else {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a numpy array of shape {want} and dtype float64, got {}",
            got(obj)
        )));
    };
    let shape = arr.shape().to_vec();
    if shape.len() != 2 || columns.is_some_and(|c| shape[1] != c) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {want}, got {shape:?}"
        )));
    }
    let values: Vec<f64> = if let Ok(a) = obj.cast::<numpy::PyArray2<f64>>() {
        a.readonly().as_array().iter().copied().collect()
    } else if let Ok(a) = obj.cast::<numpy::PyArray2<f32>>() {
        a.readonly().as_array().iter().map(|&v| v as f64).collect()
    } else {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected dtype float64, got {}",
            arr.dtype()
        )));
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: row {} holds {}, expected finite numbers",
            i / shape[1].max(1),
            values[i]
        )));
    }
    Ok((shape[0], shape[1], values))
}

/// Argument `name` as (T, 3) triangle vertex indices: a 2-D numpy array of
/// any integer dtype. Not an integer array → TypeError; wrong shape or a
/// negative / too large index → ValueError naming the row.
pub fn triangles_from_py(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[u32; 3]>> {
    let Ok(arr) = obj.cast::<numpy::PyUntypedArray>() else {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a numpy integer array of shape (triangles, 3), got {}",
            got(obj)
        )));
    };
    let shape = arr.shape().to_vec();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (triangles, 3), got {shape:?}"
        )));
    }
    let kind: String = arr.dtype().getattr("kind")?.extract()?;
    if kind != "i" && kind != "u" {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected an integer dtype, got {}",
            arr.dtype()
        )));
    }
    let wide = obj.call_method1("astype", ("int64",))?;
    let a = wide
        .cast::<numpy::PyArray2<i64>>()
        .map_err(|e| PyTypeError::new_err(format!("{name}: {e}")))?;
    let flat: Vec<i64> = a.readonly().as_array().iter().copied().collect();
    flat.chunks(3)
        .enumerate()
        .map(|(t, c)| {
            let mut f = [0u32; 3];
            for (k, &i) in c.iter().enumerate() {
                f[k] = u32::try_from(i).map_err(|_| {
                    PyValueError::new_err(format!(
                        "{name}: row {t} holds the vertex index {i}, expected 0..2^32"
                    ))
                })?;
            }
            Ok(f)
        })
        .collect()
}
