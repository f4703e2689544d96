//! Python face of `crate::body`, `crate::rig_build` and
//! `crate::synth::chain`: `fit_body` → `Body`, `Body.rig(...)` → a plain
//! dict the Blender add-on writes, and `synthetic_chain(...)`.

use super::convert::{positions_from_py, positions_to_py, to_pyerr};
use crate::body::{fit_body_observed, Body as CoreBody, BodyOptions, JointTypes, SegmentSpec};
use crate::capture::Units;
use crate::fit::{FitOptions, SegmentFit, COEFFICIENT_NAMES};
use crate::joints::{Joint, JointKind};
use crate::progress::FitProgress;
use crate::rig::Rig;
use crate::rig_build::build_rig;
use crate::synth::chain::{synthetic_chain as make_chain, ChainKind, ChainOptions};
use nalgebra::{Isometry3, Matrix3, Vector3};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use super::fit::{parse_model, parse_regularization};
use pyo3::types::{PyDict, PyList};

fn array<'py>(py: Python<'py>, data: Vec<f64>, shape: Vec<usize>) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}

fn vecs<'py>(py: Python<'py>, v: &[Vector3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let flat = v.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    array(py, flat, vec![v.len(), 3])
}

fn vec3<'py>(py: Python<'py>, v: &Vector3<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, vec![v.x, v.y, v.z], vec![3])
}

fn mats<'py>(py: Python<'py>, m: &[Matrix3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let flat = m
        .iter()
        .flat_map(|r| (0..3).flat_map(move |i| (0..3).map(move |j| r[(i, j)])))
        .collect();
    array(py, flat, vec![m.len(), 3, 3])
}

fn homogeneous(iso: &Isometry3<f64>) -> Vec<f64> {
    let h = iso.to_homogeneous();
    (0..4)
        .flat_map(|i| (0..4).map(move |j| h[(i, j)]))
        .collect()
}

fn isos<'py>(py: Python<'py>, v: &[Isometry3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let flat = v.iter().flat_map(homogeneous).collect();
    array(py, flat, vec![v.len(), 4, 4])
}

fn segment_dict<'py>(
    py: Python<'py>,
    name: &str,
    fit: &SegmentFit,
    markers: &[String],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", name)?;
    d.set_item("model", fit.model.as_str())?;
    d.set_item("markers", markers.to_vec())?;
    d.set_item("rotations", mats(py, &fit.motion.rotations)?)?;
    d.set_item("translations", vecs(py, &fit.motion.translations)?)?;
    d.set_item(
        "valid",
        PyArray1::from_vec(py, fit.motion.valid.clone()).into_any(),
    )?;
    d.set_item("rest_shape", vecs(py, &fit.rest_shape)?)?;
    d.set_item("scale", fit.scale)?;
    let coef: Vec<f64> = fit.coefficients.iter().flat_map(|c| c.to_vec()).collect();
    d.set_item(
        "coefficients",
        array(py, coef, vec![fit.coefficients.len(), 18])?,
    )?;
    d.set_item("coefficient_names", COEFFICIENT_NAMES.to_vec())?;
    d.set_item("error_percent", fit.error_percent)?;
    d.set_item("iterations", fit.iterations)?;
    d.set_item("converged", fit.converged)?;
    d.set_item("unsolved_frames", fit.unsolved_frames.clone())?;
    Ok(d)
}

fn joint_dict<'py>(
    py: Python<'py>,
    j: &Joint,
    units: Option<Units>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("parent", &j.parent)?;
    d.set_item("child", &j.child)?;
    d.set_item("name", j.name())?;
    d.set_item("kind", j.kind.as_str())?;
    d.set_item("forced", j.forced)?;
    d.set_item("centre_parent", vec3(py, &j.centre_parent)?)?;
    d.set_item("centre_child", vec3(py, &j.centre_child)?)?;
    d.set_item(
        "axis_parent",
        j.axis_parent.map(|a| vec3(py, &a)).transpose()?,
    )?;
    d.set_item(
        "axis_child",
        j.axis_child.map(|a| vec3(py, &a)).transpose()?,
    )?;
    d.set_item("centre_world", vecs(py, &j.centre_world)?)?;
    d.set_item("residual", j.residual)?;
    d.set_item(
        "residual_mm",
        units.map(|u| j.residual * u.to_metres() * 1000.0),
    )?;
    d.set_item("off_axis_deg", j.off_axis_deg)?;
    d.set_item("rotation_deg", j.rotation_deg)?;
    d.set_item("conditioning", j.conditioning)?;
    d.set_item("frames_used", j.frames_used)?;
    d.set_item("degenerate", j.degenerate)?;
    d.set_item("warnings", j.warnings.clone())?;
    Ok(d)
}

fn rig_dict<'py>(py: Python<'py>, rig: &Rig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &rig.name)?;
    d.set_item("rate", rig.rate)?;
    d.set_item("frames", rig.frames)?;
    d.set_item("unit_to_metres", rig.unit_to_metres)?;
    let bones = PyList::empty(py);
    for (bi, b) in rig.bones.iter().enumerate() {
        let bd = PyDict::new(py);
        bd.set_item("name", &b.name)?;
        bd.set_item("parent", b.parent)?;
        bd.set_item("joint", &b.joint)?;
        bd.set_item("head", vec3(py, &b.head)?)?;
        bd.set_item("tail", vec3(py, &b.tail)?)?;
        bd.set_item("rest", array(py, homogeneous(&b.rest), vec![4, 4])?)?;
        bd.set_item("pose", isos(py, &b.pose)?)?;
        // Blender's pose-bone channels, computed here so that the add-on
        // only copies numbers (see `Rig::blender_basis`).
        let (loc, rot) = rig.blender_basis_series(bi);
        bd.set_item(
            "basis_location",
            array(py, loc.concat(), vec![rig.frames, 3])?,
        )?;
        bd.set_item(
            "basis_rotation",
            array(py, rot.concat(), vec![rig.frames, 4])?,
        )?;
        bones.append(bd)?;
    }
    d.set_item("bones", bones)?;
    let meshes = PyList::empty(py);
    for m in &rig.meshes {
        let md = PyDict::new(py);
        md.set_item("name", &m.name)?;
        md.set_item("bone", m.bone)?;
        md.set_item("offset", array(py, homogeneous(&m.offset), vec![4, 4])?)?;
        md.set_item("vertices", vecs(py, &m.vertices)?)?;
        md.set_item("marker_labels", m.marker_labels.clone())?;
        let faces: Vec<i64> = m.faces.iter().flatten().map(|&v| v as i64).collect();
        md.set_item(
            "faces",
            PyArray1::from_vec(py, faces).reshape(vec![m.faces.len(), 3])?,
        )?;
        let nk = m.keys.len();
        let nv = m.vertices.len();
        md.set_item(
            "key_names",
            m.keys.iter().map(|k| k.name.clone()).collect::<Vec<_>>(),
        )?;
        let deltas = m
            .keys
            .iter()
            .flat_map(|k| k.deltas.iter().flat_map(|v| [v.x, v.y, v.z]))
            .collect();
        md.set_item("key_deltas", array(py, deltas, vec![nk, nv, 3])?)?;
        md.set_item(
            "key_min",
            array(py, m.keys.iter().map(|k| k.min).collect(), vec![nk])?,
        )?;
        md.set_item(
            "key_max",
            array(py, m.keys.iter().map(|k| k.max).collect(), vec![nk])?,
        )?;
        md.set_item(
            "weights",
            array(py, m.weights.clone(), vec![rig.frames, nk])?,
        )?;
        md.set_item(
            "stretch",
            m.stretch
                .as_ref()
                .map(|s| array(py, s.clone(), vec![s.len()]))
                .transpose()?,
        )?;
        meshes.append(md)?;
    }
    d.set_item("meshes", meshes)?;
    Ok(d)
}

impl PyBody {
    fn build_rig(
        &self,
        py: Python<'_>,
        name: &str,
        rate: f64,
        unit_to_metres: Option<f64>,
    ) -> PyResult<Rig> {
        let u = match (unit_to_metres, self.units) {
            (Some(u), _) => u,
            (None, Some(units)) => units.to_metres(),
            (None, None) => {
                return Err(PyValueError::new_err(
                    "unit_to_metres is required when the body's units are unknown",
                ))
            }
        };
        let inner = &self.inner;
        py.detach(|| build_rig(inner, name, rate, u))
            .map_err(to_pyerr)
    }
}

/// A fitted body: segments, joints, tree.
#[pyclass(name = "Body", module = "quadrig", frozen)]
pub struct PyBody {
    inner: CoreBody,
    units: Option<Units>,
}

#[pymethods]
impl PyBody {
    #[getter]
    fn segment_names(&self) -> Vec<String> {
        self.inner.segments.iter().map(|s| s.0.clone()).collect()
    }

    /// Segment fit as a dict of numpy arrays.
    fn segment<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
        let i = self.inner.segment_index(name).ok_or_else(|| {
            PyKeyError::new_err(format!(
                "no segment {name:?} (segments: {})",
                self.segment_names().join(", ")
            ))
        })?;
        let (n, fit) = &self.inner.segments[i];
        segment_dict(py, n, fit, &self.inner.markers[i])
    }

    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .joints
            .iter()
            .map(|j| joint_dict(py, j, self.units))
            .collect()
    }

    #[getter]
    fn root(&self) -> String {
        self.inner.root.clone()
    }

    /// (parent, child) pairs, parents first.
    #[getter]
    fn tree(&self) -> Vec<(String, String)> {
        self.inner.tree()
    }

    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }

    /// Capture units ("mm", "cm", "m") when given to fit_body, else None.
    #[getter]
    fn units(&self) -> Option<&'static str> {
        self.units.map(|u| u.as_str())
    }

    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }

    /// JSON-serialisable report (`quadrig::report::body_report`): per
    /// segment error %, iterations, coefficient ranges; joints with
    /// residuals; tree; warnings.
    /// Every segment's fit, by name, as `SegmentFit` objects (rotations,
    /// translations, rest shape, coefficients, reconstruction, error).
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, fit) in &self.inner.segments {
            d.set_item(name, super::fit::PySegmentFit::wrap(fit.clone()))?;
        }
        Ok(d)
    }

    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = crate::report::body_report(&self.inner, self.units).to_string();
        py.import("json")?.call_method1("loads", (text,))
    }

    /// The rig as plain lists / numpy arrays (see `quadrig::rig`).
    /// `unit_to_metres` defaults to the body's units when known.
    #[pyo3(signature = (name="quadrig", rate=100.0, unit_to_metres=None))]
    fn rig<'py>(
        &self,
        py: Python<'py>,
        name: &str,
        rate: f64,
        unit_to_metres: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rig = self.build_rig(py, name, rate, unit_to_metres)?;
        rig_dict(py, &rig)
    }

    /// Write the rig as glTF 2.0: `.glb`, or `.gltf` + `.bin`, by the
    /// extension of `path`. Metres, Y-up; `up_axis` is the capture's up axis
    /// ("Z" or "Y"). The GIL is released while writing.
    #[pyo3(signature = (path, name="quadrig", rate=100.0, unit_to_metres=None, up_axis="Z"))]
    fn export_gltf(
        &self,
        py: Python<'_>,
        path: std::path::PathBuf,
        name: &str,
        rate: f64,
        unit_to_metres: Option<f64>,
        up_axis: &str,
    ) -> PyResult<()> {
        let rig = self.build_rig(py, name, rate, unit_to_metres)?;
        super::export::export_rig(py, &rig, path, up_axis)
    }

    fn __repr__(&self) -> String {
        format!(
            "Body(segments={:?}, root={:?}, joints={}, warnings={})",
            self.segment_names(),
            self.inner.root,
            self.inner.joints.len(),
            self.inner.warnings.len()
        )
    }
}

fn parse_segments(obj: &Bound<'_, PyAny>) -> PyResult<SegmentSpec> {
    if let Ok(s) = obj.extract::<String>() {
        return if s == "prefix" {
            Ok(SegmentSpec::Prefix)
        } else {
            Err(PyValueError::new_err(format!(
                "segments must be \"prefix\" or a dict name -> list of labels, got {s:?}"
            )))
        };
    }
    let Ok(d) = obj.cast::<PyDict>() else {
        return Err(PyTypeError::new_err(
            "segments must be \"prefix\" or a dict name -> list of labels",
        ));
    };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let name: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("segment names must be strings"))?;
        let labels: Vec<String> = v.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "segment {name:?}: expected a list of label strings"
            ))
        })?;
        out.push((name, labels));
    }
    Ok(SegmentSpec::Explicit(out))
}

fn parse_joint_types(obj: &Bound<'_, PyAny>) -> PyResult<JointTypes> {
    if let Ok(s) = obj.extract::<String>() {
        return if s == "auto" {
            Ok(JointTypes::Auto)
        } else {
            Err(PyValueError::new_err(format!(
                "joint_types must be \"auto\" or a dict joint -> \"hinge\"|\"universal\", got {s:?}"
            )))
        };
    }
    let Ok(d) = obj.cast::<PyDict>() else {
        return Err(PyTypeError::new_err(
            "joint_types must be \"auto\" or a dict joint -> \"hinge\"|\"universal\"",
        ));
    };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("joint_types keys must be strings"))?;
        let kind: String = v
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("joint_types[{key:?}] must be a string")))?;
        let kind = JointKind::parse(&kind).ok_or_else(|| {
            PyValueError::new_err(format!(
                "joint_types[{key:?}] = {kind:?}: expected \"hinge\" or \"universal\""
            ))
        })?;
        out.push((key, kind));
    }
    Ok(JointTypes::Forced(out))
}

/// Fit every segment, the skeleton tree and its joints. `regularization`: as
/// in `fit_segment` (None: automatic prior toward rigid for sparse segments).
/// `progress`: a `FitProgress` to poll from another thread and to cancel
/// with (the GIL is released during the fit); a cancelled fit raises
/// `quadrig.Cancelled`.
#[pyfunction]
#[pyo3(signature = (positions, labels, segments=None, parents=None, joint_types=None,
                    model="quadratic", volume=true, bound=0.5, root=None, units=None,
                    regularization=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn fit_body(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    labels: Vec<String>,
    segments: Option<&Bound<'_, PyAny>>,
    parents: Option<&Bound<'_, PyDict>>,
    joint_types: Option<&Bound<'_, PyAny>>,
    model: &str,
    volume: bool,
    bound: f64,
    root: Option<String>,
    units: Option<&str>,
    regularization: Option<f64>,
    progress: Option<&Bound<'_, super::progress::PyFitProgress>>,
) -> PyResult<PyBody> {
    let pos = positions_from_py(positions, "positions")?;
    let spec = segments.map_or(Ok(SegmentSpec::Prefix), parse_segments)?;
    let jt = joint_types.map_or(Ok(JointTypes::Auto), parse_joint_types)?;
    let parents: Option<Vec<(String, String)>> = parents
        .map(|d| {
            d.iter()
                .map(|(k, v)| Ok((k.extract::<String>()?, v.extract::<String>()?)))
                .collect::<PyResult<Vec<_>>>()
        })
        .transpose()
        .map_err(|_| PyTypeError::new_err("parents must be a dict child -> parent of strings"))?;
    let units = units
        .map(|u| {
            Units::parse(u).ok_or_else(|| {
                PyValueError::new_err(format!("units must be \"mm\", \"cm\" or \"m\", got {u:?}"))
            })
        })
        .transpose()?;
    if !(bound > 0.0 && bound.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "bound must be positive, got {bound}"
        )));
    }
    let options = BodyOptions {
        fit: FitOptions {
            model: parse_model(model)?,
            volume,
            bound,
            regularization: parse_regularization(regularization)?,
            ..Default::default()
        },
        root,
        ..Default::default()
    };
    let progress = progress.map_or_else(
        || std::sync::Arc::new(FitProgress::new()),
        |p| p.get().inner.clone(),
    );
    let body = py
        .detach(|| {
            fit_body_observed(
                &pos,
                &labels,
                spec,
                parents.as_deref(),
                jt,
                &options,
                &progress,
            )
        })
        .map_err(to_pyerr)?;
    Ok(PyBody { inner: body, units })
}

/// Synthetic chain with known joints ("leg", "arm" or "legs"), in mm.
#[pyfunction]
#[pyo3(signature = (kind="leg", frames=400, soft_tissue_mm=0.0, noise=0.0, seed=1,
                    rate=100.0, markers_per_segment=None))]
#[allow(clippy::too_many_arguments)]
fn synthetic_chain<'py>(
    py: Python<'py>,
    kind: &str,
    frames: usize,
    soft_tissue_mm: f64,
    noise: f64,
    seed: u64,
    rate: f64,
    markers_per_segment: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = ChainOptions {
        kind: ChainKind::parse(kind).map_err(to_pyerr)?,
        frames,
        rate,
        soft_tissue_mm,
        noise_mm: noise,
        seed,
        markers_per_segment,
    };
    let c = make_chain(&opts).map_err(to_pyerr)?;
    let d = PyDict::new(py);
    d.set_item("positions", positions_to_py(py, &c.positions)?)?;
    d.set_item("labels", c.labels.clone())?;
    d.set_item("segments", c.segments.clone())?;
    d.set_item(
        "parents",
        c.parents
            .iter()
            .map(|p| p.map(|i| c.segments[i].clone()))
            .collect::<Vec<_>>(),
    )?;
    let markers = PyDict::new(py);
    for (s, m) in c.segments.iter().zip(&c.markers) {
        markers.set_item(s, m.clone())?;
    }
    d.set_item("markers", markers)?;
    d.set_item("rate", rate)?;
    d.set_item("units", "mm")?;
    let motions = PyDict::new(py);
    for (s, m) in c.segments.iter().zip(&c.motions) {
        let md = PyDict::new(py);
        md.set_item("rotations", mats(py, &m.rotations)?)?;
        md.set_item("translations", vecs(py, &m.translations)?)?;
        motions.set_item(s, md)?;
    }
    d.set_item("motions", motions)?;
    let joints = PyList::empty(py);
    for j in &c.joints {
        let jd = PyDict::new(py);
        jd.set_item("parent", &j.parent)?;
        jd.set_item("child", &j.child)?;
        jd.set_item("kind", j.kind.as_str())?;
        jd.set_item("centre_parent", vec3(py, &j.centre_parent)?)?;
        jd.set_item("centre_child", vec3(py, &j.centre_child)?)?;
        jd.set_item(
            "axis_parent",
            j.axis_parent.map(|a| vec3(py, &a)).transpose()?,
        )?;
        jd.set_item(
            "axis_child",
            j.axis_child.map(|a| vec3(py, &a)).transpose()?,
        )?;
        jd.set_item("centre_world", vecs(py, &j.centre_world)?)?;
        jd.set_item(
            "axis_world",
            j.axis_world.as_ref().map(|a| vecs(py, a)).transpose()?,
        )?;
        joints.append(jd)?;
    }
    d.set_item("joints", joints)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBody>()?;
    m.add_function(wrap_pyfunction!(fit_body, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_chain, m)?)?;
    Ok(())
}
