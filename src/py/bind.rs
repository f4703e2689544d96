//! Python face of `crate::bind`: `Body.bind(...)` → `quadrig.Bound`, and
//! `Body.deformation_at(...)`. The Body methods in `body.rs` call the two
//! functions here; all math is in the core.

use std::sync::Mutex;

use super::conversion::{extract, got, matrix_from_py, triangles_from_py, Arg};
use crate::bind::{
    bind as core_bind, deformation_at as core_deformation, BindOptions, Bound as CoreBound,
};
use crate::body::Body;
use crate::capture::Units;
use crate::export::gltf::GltfOptions;
use crate::export::gltf_bound::{write_bound, BoundGltfOptions};
use crate::rig::Rig;
use crate::rig_build::reference_frame;
use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: Vec<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}

fn vecs<'py>(py: Python<'py>, v: &[Vector3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let flat = v.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    array(py, flat, vec![v.len(), 3])
}

/// (V,3) points and (V,S) weights, checked against each other.
fn mesh_args(
    body: &Body,
    points: &Bound<'_, PyAny>,
    points_name: &str,
    weights: &Bound<'_, PyAny>,
    weights_name: &str,
) -> PyResult<(Vec<Vector3<f64>>, Vec<f64>)> {
    let (nv, _, p) = matrix_from_py(points, points_name, Some(3))?;
    let ns = body.segments.len();
    let (nw, sw, w) = matrix_from_py(weights, weights_name, None)?;
    if nw != nv || sw != ns {
        return Err(PyValueError::new_err(format!(
            "{weights_name}: expected shape ({nv}, {ns}) (one row per vertex of {points_name}, \
             one column per segment of body.bind_names), got ({nw}, {sw})"
        )));
    }
    let pts = p
        .chunks(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    Ok((pts, w))
}

/// `progress=`: None, or a callable taking the fraction done (0..1); a
/// return value of False cancels (`quadrig.Cancelled`), an exception it
/// raises is raised by `bind`.
fn progress_callable(arg: &Arg<'_>) -> PyResult<Option<Py<PyAny>>> {
    match arg {
        Arg::Given(obj) if !obj.is_none() => {
            if obj.is_callable() {
                Ok(Some(obj.clone().unbind()))
            } else {
                Err(PyTypeError::new_err(format!(
                    "progress: expected a callable taking the fraction done, or None, got {}",
                    got(obj)
                )))
            }
        }
        _ => Ok(None),
    }
}

/// `Body.bind` (see the method's docs in `body.rs`).
#[allow(clippy::too_many_arguments)]
pub fn bind<'py>(
    py: Python<'py>,
    body: &Body,
    rig: Rig,
    units: Option<Units>,
    vertices: &Bound<'py, PyAny>,
    weights: &Bound<'py, PyAny>,
    rest_frame: &Bound<'py, PyAny>,
    compress: Arg<'py>,
    energy: Arg<'py>,
    attenuate: Arg<'py>,
    progress: Arg<'py>,
) -> PyResult<PyBound> {
    let (pts, w) = mesh_args(body, vertices, "vertices", weights, "weights")?;
    let rest_frame: usize = extract(rest_frame, "rest_frame")?;
    let d = BindOptions::default();
    let options = BindOptions {
        compress: compress.or("compress", d.compress)?,
        energy: energy.or("energy", d.energy)?,
        attenuate: attenuate.or("attenuate", d.attenuate)?,
    };
    let callback = progress_callable(&progress)?;
    let raised: Mutex<Option<PyErr>> = Mutex::new(None);
    let report = |f: f64| -> bool {
        let Some(cb) = &callback else { return true };
        Python::attach(|py| match cb.call1(py, (f,)) {
            Ok(r) => !r.bind(py).is(pyo3::types::PyBool::new(py, false)),
            Err(e) => {
                *raised.lock().unwrap() = Some(e);
                false
            }
        })
    };
    let out = py.detach(|| core_bind(body, &rig, &pts, &w, rest_frame, &options, &report));
    if let Some(e) = raised.into_inner().unwrap() {
        return Err(e);
    }
    Ok(PyBound { inner: out?, units })
}

/// `Body.deformation_at` (see the method's docs in `body.rs`).
#[allow(clippy::too_many_arguments)]
pub fn deformation_at<'py>(
    py: Python<'py>,
    body: &Body,
    rig: Rig,
    points: &Bound<'py, PyAny>,
    segment_weights: &Bound<'py, PyAny>,
    frames: Arg<'py>,
    rest_frame: Arg<'py>,
    attenuate: Arg<'py>,
) -> PyResult<Bound<'py, PyAny>> {
    let (pts, w) = mesh_args(body, points, "points", segment_weights, "segment_weights")?;
    let nf = body.frames();
    let frames: Vec<usize> = match &frames {
        Arg::Given(obj) if !obj.is_none() => {
            let iter = obj.try_iter().map_err(|_| {
                PyTypeError::new_err(format!(
                    "frames: expected a sequence of frame indices, got {}",
                    got(obj)
                ))
            })?;
            iter.enumerate()
                .map(|(i, item)| extract::<usize>(&item?, &format!("frames[{i}]")))
                .collect::<PyResult<_>>()?
        }
        _ => (0..nf).collect(),
    };
    let rest = rest_frame
        .optional::<usize>("rest_frame")?
        .unwrap_or_else(|| reference_frame(body));
    let attenuate: bool = attenuate.or("attenuate", true)?;
    let np = pts.len();
    let d = py.detach(|| core_deformation(body, &rig, &pts, &w, rest, &frames, attenuate))?;
    let flat = d.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    array(py, flat, vec![frames.len(), np, 3])
}

/// A character mesh bound to a fitted body (`Body.bind`): rest-space
/// basis, shape keys (offsets, per-frame values) and what the far-field
/// rule and the compression did, per segment. Lengths in capture units
/// and axes.
#[pyclass(name = "Bound", module = "quadrig", frozen)]
pub struct PyBound {
    inner: CoreBound,
    units: Option<Units>,
}

impl PyBound {
    fn frame_arg(&self, frame: &Bound<'_, PyAny>) -> PyResult<usize> {
        let f: usize = extract(frame, "frame")?;
        if f >= self.inner.frames {
            return Err(PyValueError::new_err(format!(
                "frame: {f} is out of range (the take has {} frames)",
                self.inner.frames
            )));
        }
        Ok(f)
    }

    fn per_segment<'py, T: IntoPyObject<'py> + Copy>(
        &self,
        py: Python<'py>,
        f: impl Fn(&crate::bind::SegmentBinding) -> T,
    ) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in &self.inner.segments {
            d.set_item(&s.name, f(s))?;
        }
        Ok(d)
    }
}

#[pymethods]
impl PyBound {
    /// Segment of each column of the weights (the body's segments).
    #[getter]
    fn segments(&self) -> Vec<String> {
        self.inner.segments.iter().map(|s| s.name.clone()).collect()
    }
    /// Shape-key names: "<segment>:<coefficient>" (exact) or "<segment>:pcNN".
    #[getter]
    fn keys(&self) -> Vec<String> {
        self.inner.key_names()
    }
    /// Index into `segments` of each key.
    #[getter]
    fn key_segment(&self) -> Vec<usize> {
        self.inner.key_segments()
    }
    /// Bones of the rig, in the rig's order (`Body.rig()["bones"]`): the
    /// bone of each segment is `bone_of[segment]`.
    #[getter]
    fn bone_of<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in &self.inner.segments {
            d.set_item(&s.name, &self.inner.rig.bones[s.bone].name)?;
        }
        Ok(d)
    }
    #[getter]
    fn rest_frame(&self) -> usize {
        self.inner.rest_frame
    }
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames
    }
    /// (V, 3) rest-space vertices: skinning them with the rig's bones at
    /// `rest_frame` gives the vertices passed to `bind`.
    #[getter]
    fn basis<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vecs(py, &self.inner.basis)
    }
    /// (K, V, 3) float32: each key's displacement at value 1, rest space
    /// (weights and attenuation included). A new array on every access.
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let nk = self.inner.key_count();
        let nv = self.inner.vertices();
        let o = py.detach(|| self.inner.offsets_f32());
        array(py, o, vec![nk, nv, 3])
    }
    /// (F, K) key values per frame.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array(
            py,
            self.inner.values(),
            vec![self.inner.frames, self.inner.key_count()],
        )
    }
    /// Segment → relative residual energy of the compression (0 for exact keys).
    #[getter]
    fn residual<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.per_segment(py, |s| s.residual)
    }
    /// Segment → number of keys kept.
    #[getter]
    fn components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.per_segment(py, |s| s.key_names.len())
    }
    /// Segment → far-field bound: its largest marker displacement over the take.
    #[getter]
    fn limit<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.per_segment(py, |s| s.limit)
    }
    /// max_displacement() -> FloatArray
    ///
    /// (V,) largest soft-tissue displacement of each vertex over the take.
    fn max_displacement<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = py.detach(|| self.inner.max_displacement());
        let n = m.len();
        array(py, m, vec![n])
    }
    /// displacement(frame: int) -> FloatArray
    ///
    /// (V, 3) Σ_k values[frame, k] · offsets[k], rest space.
    #[pyo3(text_signature = "($self, frame)")]
    fn displacement<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let f = self.frame_arg(frame)?;
        vecs(py, &self.inner.displacement(f))
    }
    /// evaluate(frame: int) -> FloatArray
    ///
    /// (V, 3) world positions at `frame`: shape keys, then linear-blend
    /// skinning with the rig's bones (what Blender's shape keys + armature
    /// modifier give).
    #[pyo3(text_signature = "($self, frame)")]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let f = self.frame_arg(frame)?;
        vecs(py, &self.inner.evaluate(f))
    }
    /// export_gltf(path: StrPath, faces: IntArray | None = None, name: str = 'quadrig',
    ///     rate: float = 100.0, unit_to_metres: float | None = None, up_axis: UpAxis = 'Z')
    ///     -> None
    ///
    /// Write the bound character as glTF 2.0 (`.glb`, or `.gltf` + `.bin`):
    /// the rig's bones as the skin's joints, the mesh (triangles `faces`, or
    /// points) skinned with its segment weights, one morph target per key,
    /// bones and key values animated at `rate`. Metres, Y-up;
    /// `unit_to_metres` defaults to the body's units. The GIL is released
    /// while writing.
    #[pyo3(
        signature = (path, faces=Arg::Absent, name=Arg::Absent, rate=Arg::Absent,
                     unit_to_metres=Arg::Absent, up_axis=Arg::Absent),
        text_signature = "($self, path, faces=None, name='quadrig', rate=100.0, \
                          unit_to_metres=None, up_axis='Z')"
    )]
    #[allow(clippy::too_many_arguments)]
    fn export_gltf<'py>(
        &self,
        py: Python<'py>,
        path: &Bound<'py, PyAny>,
        faces: Arg<'py>,
        name: Arg<'py>,
        rate: Arg<'py>,
        unit_to_metres: Arg<'py>,
        up_axis: Arg<'py>,
    ) -> PyResult<()> {
        let path: PathBuf = extract(path, "path")?;
        let faces = match &faces {
            Arg::Given(obj) if !obj.is_none() => triangles_from_py(obj, "faces")?,
            _ => Vec::new(),
        };
        let name: String = name.or("name", "quadrig".into())?;
        let rate: f64 = rate.or("rate", 100.0)?;
        if rate <= 0.0 {
            return Err(PyValueError::new_err(format!(
                "rate: expected a positive frame rate, got {rate}"
            )));
        }
        let unit = match (
            unit_to_metres.optional::<f64>("unit_to_metres")?,
            self.units,
        ) {
            (Some(u), _) => u,
            (None, Some(units)) => units.to_metres(),
            (None, None) => {
                return Err(PyValueError::new_err(
                    "unit_to_metres: required when the body's units are unknown \
                     (pass units= to fit_body, or unit_to_metres= here)",
                ))
            }
        };
        if unit <= 0.0 {
            return Err(PyValueError::new_err(format!(
                "unit_to_metres: expected a positive length, got {unit}"
            )));
        }
        let options = BoundGltfOptions {
            gltf: GltfOptions {
                up_axis: super::export::up_axis_arg(&up_axis)?,
            },
            name: Some(name),
            rate: Some(rate),
            unit_to_metres: Some(unit),
            faces,
        };
        Ok(py.detach(|| write_bound(&self.inner, &path, &options))?)
    }
    fn __repr__(&self) -> String {
        format!(
            "Bound(vertices={}, keys={}, frames={}, rest_frame={})",
            self.inner.vertices(),
            self.inner.key_count(),
            self.inner.frames,
            self.inner.rest_frame
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBound>()
}
