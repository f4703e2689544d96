//! Python face of `crate::body`, `crate::rig_build` and
//! `crate::synth::chain`: `fit_body` → `Body` (with `Joint` objects),
//! `Body.rig(...)` → a plain dict the Blender add-on writes, and
//! `synthetic_chain(...)`.

use super::conversion::{
    extract, got, positions_from_py, positions_to_py, to_python, Arg, Parents, Wrap,
};
use super::fit::{regularization_arg, PySegmentFit};
use super::progress::PyFitProgress;
use crate::body::{fit_body_observed, Body as CoreBody, BodyOptions, JointTypes, SegmentSpec};
use crate::body_skeleton::{fit_body_skeleton, BodyMethod, SkeletonBody};
use crate::capture::Units;
use crate::error::Error;
use crate::fit::FitOptions;
use crate::joints::Joint;
use crate::kinematic::fit::ArticulatedFit;
use crate::kinematic::fit::ArticulatedOptions;
use crate::kinematic::{
    JointWidths, ReweightKind, ReweightOptions, Reweighting, SoftTissueOptions,
};
use crate::names::Named;
use crate::progress::FitProgress;
use crate::report::{body_report, JointReport};
use crate::rig::Rig;
use crate::rig_build::body_soft::bone_body;
use crate::rig_build::build_body_rig;
use crate::rig_build::build_rig;
use crate::segments::skeletons::{BodyResolution, BodySource};
use crate::segments::SegmentMap;
use crate::synth::chain::{synthetic_chain as make_chain, ChainOptions};
use nalgebra::{Isometry3, Matrix3, Vector3};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::borrow::Cow;
use std::path::PathBuf;
use std::sync::Arc;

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

pub(super) fn rig_dict<'py>(py: Python<'py>, rig: &Rig) -> PyResult<Bound<'py, PyDict>> {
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
        // A connected bone's head is its parent's tail: no location channel.
        bd.set_item("connected", b.connected)?;
        let loc = if b.connected {
            None
        } else {
            Some(array(py, loc.concat(), vec![rig.frames, 3])?)
        };
        bd.set_item("basis_location", loc)?;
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
    /// The rig of this body; `unit_to_metres` defaults to the body's units.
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
                    "unit_to_metres: required when the body's units are unknown \
                     (pass units= to fit_body, or unit_to_metres= here)",
                ))
            }
        };
        let inner = &self.inner;
        match &self.skeleton {
            Some(sk) => Ok(py.detach(|| build_body_rig(&sk.fit, name, rate, u))?),
            None => Ok(py.detach(|| build_rig(inner, name, rate, u))?),
        }
    }

    /// What `bind` and `deformation_at` bind to: the segments and the rig
    /// whose bones carry them (rate and units do not change the bones). A
    /// `method="body"` fit binds to its bones (`rig_build::body_soft`).
    fn bind_target(&self, py: Python<'_>) -> PyResult<(Cow<'_, CoreBody>, Rig)> {
        match &self.skeleton {
            Some(sk) => py.detach(|| {
                let rig = build_body_rig(&sk.fit, "quadrig", 100.0, 1.0)?;
                Ok((Cow::Owned(bone_body(&sk.fit)), rig))
            }),
            None => {
                let rig = py.detach(|| build_rig(&self.inner, "quadrig", 100.0, 1.0))?;
                Ok((Cow::Borrowed(&self.inner), rig))
            }
        }
    }

    /// The arguments `rig` and `export_gltf` share, converted.
    fn rig_args(
        &self,
        py: Python<'_>,
        name: &Arg<'_>,
        rate: &Arg<'_>,
        unit_to_metres: &Arg<'_>,
    ) -> PyResult<Rig> {
        let name: String = name.or("name", "quadrig".into())?;
        let rate: f64 = rate.or("rate", 100.0)?;
        let unit_to_metres = unit_to_metres.optional("unit_to_metres")?;
        self.build_rig(py, &name, rate, unit_to_metres)
    }
}

/// A joint between a parent and a child segment of a fitted body
/// (`Body.joints`): centre and hinge axis in each segment's local frame,
/// centre in the world per frame, residuals and warnings. Lengths are in
/// capture units (`residual_mm` in mm when the units are known).
#[pyclass(name = "Joint", module = "quadrig", frozen)]
pub struct PyJoint {
    inner: Joint,
    units: Option<Units>,
}

#[pymethods]
impl PyJoint {
    #[getter]
    fn parent(&self) -> &str {
        &self.inner.parent
    }
    #[getter]
    fn child(&self) -> &str {
        &self.inner.child
    }
    /// "parent-child".
    #[getter]
    fn name(&self) -> String {
        self.inner.name()
    }
    /// "universal" or "hinge".
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind.as_str()
    }
    /// True when the kind was forced by `joint_types`.
    #[getter]
    fn forced(&self) -> bool {
        self.inner.forced
    }
    /// (3,) centre in the parent's local frame.
    #[getter]
    fn centre_parent<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vec3(py, &self.inner.centre_parent)
    }
    /// (3,) centre in the child's local frame.
    #[getter]
    fn centre_child<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vec3(py, &self.inner.centre_child)
    }
    /// (3,) unit hinge axis in the parent's local frame; None for a
    /// universal joint.
    #[getter]
    fn axis_parent<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.axis_parent.map(|a| vec3(py, &a)).transpose()
    }
    /// (3,) unit hinge axis in the child's local frame; None for a
    /// universal joint.
    #[getter]
    fn axis_child<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.axis_child.map(|a| vec3(py, &a)).transpose()
    }
    /// (F, 3) centre in the world per frame, NaN where neither segment is
    /// valid.
    #[getter]
    fn centre_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vecs(py, &self.inner.centre_world)
    }
    /// RMS mismatch of the two segments' predictions of the centre.
    #[getter]
    fn residual(&self) -> f64 {
        self.inner.residual
    }
    /// `residual` in mm, or None when the body's units are unknown.
    #[getter]
    fn residual_mm(&self) -> Option<f64> {
        self.units
            .map(|u| self.inner.residual * u.to_metres() * 1000.0)
    }
    /// RMS angle (degrees) of the relative rotation off the best hinge axis.
    #[getter]
    fn off_axis_deg(&self) -> f64 {
        self.inner.off_axis_deg
    }
    /// RMS relative rotation about its mean (degrees).
    #[getter]
    fn rotation_deg(&self) -> f64 {
        self.inner.rotation_deg
    }
    /// Smallest / largest singular value of the centre's linear system.
    #[getter]
    fn conditioning(&self) -> f64 {
        self.inner.conditioning
    }
    /// Frames valid in both segments.
    #[getter]
    fn frames_used(&self) -> usize {
        self.inner.frames_used
    }
    /// Part of the estimate is not constrained by the motion.
    #[getter]
    fn degenerate(&self) -> bool {
        self.inner.degenerate
    }
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }
    /// The joint as plain lists and numbers (JSON-serialisable): the entry
    /// of `Body.to_dict()["joints"]` plus `centre_world` (null where unknown).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(
            py,
            &JointReport::new(&self.inner, self.units).with_centres(&self.inner),
        )
    }
    fn __repr__(&self) -> String {
        format!(
            "Joint(parent={:?}, child={:?}, kind={:?}, residual={:.4}, degenerate={})",
            self.inner.parent,
            self.inner.child,
            self.inner.kind.as_str(),
            self.inner.residual,
            if self.inner.degenerate {
                "True"
            } else {
                "False"
            }
        )
    }
}

/// A fitted body: segments, joints, tree.
#[pyclass(name = "Body", module = "quadrig", frozen)]
pub struct PyBody {
    inner: CoreBody,
    units: Option<Units>,
    /// The articulated skeleton of a `method="body"` fit.
    skeleton: Option<Arc<Skeleton>>,
}

/// The articulated part of a `method="body"` fit: its `SkeletonBody`
/// without the per-segment `Body`, which `PyBody::inner` holds (one copy,
/// not two).
struct Skeleton {
    fit: ArticulatedFit,
    resolution: BodyResolution,
}

#[pymethods]
impl PyBody {
    /// Segment names, in the order of the specification.
    #[getter]
    fn segment_names(&self) -> Vec<String> {
        self.inner.segments.iter().map(|s| s.0.clone()).collect()
    }

    /// The columns of `bind`'s weights and `deformation_at`'s
    /// segment_weights: `segment_names` for `method="segments"`, the
    /// skeleton's bones (`skeleton["bones"]`, the rig's bones) for
    /// `method="body"`.
    #[getter]
    fn bind_names(&self) -> Vec<String> {
        match &self.skeleton {
            Some(sk) => sk
                .fit
                .animation
                .skeleton
                .bones
                .iter()
                .map(|b| b.name.clone())
                .collect(),
            None => self.segment_names(),
        }
    }

    /// segment(name: str) -> dict[str, Any]
    ///
    /// One segment's fit as a dict of numpy arrays: `name`, `markers` (its
    /// labels, in rest-shape order) and the arrays of `SegmentFit`.
    #[pyo3(text_signature = "($self, name)")]
    fn segment<'py>(
        &self,
        py: Python<'py>,
        name: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let name: String = extract(name, "name")?;
        let i = self.inner.segment_index(&name).ok_or_else(|| {
            PyKeyError::new_err(format!(
                "no segment {name:?} (segments: {})",
                self.segment_names().join(", ")
            ))
        })?;
        let (n, fit) = &self.inner.segments[i];
        let d = PySegmentFit::wrap(fit.clone()).numpy_dict(py)?;
        d.set_item("name", n)?;
        d.set_item("markers", self.inner.markers[i].clone())?;
        Ok(d)
    }

    /// The joints, one per tree edge, parents first.
    #[getter]
    fn joints(&self) -> Vec<PyJoint> {
        self.inner
            .joints
            .iter()
            .map(|j| PyJoint {
                inner: j.clone(),
                units: self.units,
            })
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

    /// "segments" or "body": how `fit_body` fitted this take.
    #[getter]
    fn method(&self) -> &'static str {
        match self.skeleton {
            Some(_) => BodyMethod::Body.as_str(),
            None => BodyMethod::Segments.as_str(),
        }
    }

    /// animation(rate: float = 100.0) -> Animation | None
    ///
    /// The articulated skeleton's motion of a `method="body"` fit (None
    /// for `method="segments"`): per-frame local rotations, root
    /// translation, constant bone offsets; `rate` in Hz for BVH and glTF.
    #[pyo3(signature = (rate=Arg::Absent), text_signature = "($self, rate=100.0)")]
    fn animation(&self, rate: Arg<'_>) -> PyResult<Option<super::animation::PyAnimation>> {
        let rate: f64 = rate.or("rate", 100.0)?;
        crate::capture::check_rate(rate)
            .map_err(|e| PyValueError::new_err(format!("rate: {e}")))?;
        Ok(self.skeleton.as_ref().map(|sk| {
            super::animation::PyAnimation::wrap(sk.fit.animation.clone(), rate, self.units)
        }))
    }

    /// The articulated skeleton of a `method="body"` fit as plain data
    /// (None for `method="segments"`): `source` (marker set or map),
    /// `bones`, `parents`, `joint_models`, `bone_lengths` (capture units,
    /// None for the root), `markers` (label, bone, offset in the bone's
    /// frame), `marker_rms` and `bone_rms` (capture units; of the model
    /// with its soft tissue), `termination`, `message`, `iterations`,
    /// `centre_source`, `dropped` bones, `warnings`, and the soft tissue of
    /// the rig's shape keys: `soft_bones` (the bones that deform) and
    /// `soft_costs` (the joint cost J before and after it), `reweighting`,
    /// and `joint_widths`: the measured widths (`subject`) the joint-marker
    /// rules took in place of the anthropometric proportions, by Plug-in
    /// Gait name in mm (empty: none given, or no lateral marker for them).
    #[getter]
    fn skeleton<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(sk) = &self.skeleton else {
            return Ok(None);
        };
        let bones = &sk.fit.animation.skeleton.bones;
        let d = PyDict::new(py);
        d.set_item("source", &sk.resolution.source)?;
        d.set_item(
            "bones",
            bones.iter().map(|b| b.name.clone()).collect::<Vec<_>>(),
        )?;
        d.set_item(
            "parents",
            bones
                .iter()
                .map(|b| b.parent.map(|p| bones[p].name.clone()))
                .collect::<Vec<_>>(),
        )?;
        d.set_item(
            "joint_models",
            bones
                .iter()
                .map(|b| b.dof.model().as_str())
                .collect::<Vec<_>>(),
        )?;
        d.set_item("bone_lengths", sk.fit.animation.skeleton.segment_lengths())?;
        let markers = PyList::empty(py);
        for m in &sk.fit.markers {
            markers.append((
                m.label.clone(),
                bones[m.bone].name.clone(),
                vec3(py, &m.offset)?,
            ))?;
        }
        d.set_item("markers", markers)?;
        d.set_item("marker_rms", sk.fit.marker_rms.clone())?;
        d.set_item("bone_rms", sk.fit.bone_rms.clone())?;
        d.set_item("termination", sk.fit.summary.termination.as_str())?;
        d.set_item("message", &sk.fit.summary.message)?;
        d.set_item("iterations", sk.fit.summary.iterations.len())?;
        d.set_item("centre_source", sk.fit.centre_source.clone())?;
        d.set_item("dropped", sk.resolution.dropped.clone())?;
        d.set_item("warnings", sk.fit.warnings.clone())?;
        // The soft tissue of the rig's shape keys (`kinematic::soft`).
        let soft = sk.fit.soft_tissue.as_ref();
        d.set_item(
            "soft_bones",
            soft.map_or_else(Vec::new, |s| {
                s.bones.iter().map(|b| bones[b.bone].name.clone()).collect()
            }),
        )?;
        d.set_item(
            "soft_costs",
            soft.map_or_else(Vec::new, |s| s.costs.clone()),
        )?;
        let widths = PyDict::new(py);
        for (name, mm) in &sk.fit.joint_widths {
            widths.set_item(name, mm)?;
        }
        d.set_item("joint_widths", widths)?;
        let rw = sk.fit.reweighting.as_ref();
        d.set_item(
            "reweighting",
            rw.map(|r| reweighting_dict(py, r)).transpose()?,
        )?;
        Ok(Some(d))
    }

    /// write_bvh(path: StrPath, rate: float = 100.0, up_axis: UpAxis = 'Z',
    ///     scale: float = 1.0) -> None
    ///
    /// Write the articulated skeleton of a `method="body"` fit as BVH
    /// (`Animation.write_bvh`); a `method="segments"` fit has no connected
    /// skeleton and raises ValueError.
    #[pyo3(signature = (path, rate=Arg::Absent, up_axis=Arg::Absent, scale=Arg::Absent),
           text_signature = "($self, path, rate=100.0, up_axis='Z', scale=1.0)")]
    fn write_bvh(
        &self,
        py: Python<'_>,
        path: &Bound<'_, PyAny>,
        rate: Arg<'_>,
        up_axis: Arg<'_>,
        scale: Arg<'_>,
    ) -> PyResult<()> {
        let Some(sk) = &self.skeleton else {
            return Err(PyValueError::new_err(
                "write_bvh: this body was fitted with method='segments', whose bones are not \
                 connected; fit with method='body' for a BVH skeleton",
            ));
        };
        let path: PathBuf = extract(path, "path")?;
        let d = crate::export::bvh::BvhOptions::default();
        let rate: f64 = rate.or("rate", 100.0)?;
        crate::capture::check_rate(rate)
            .map_err(|e| PyValueError::new_err(format!("rate: {e}")))?;
        let options = crate::export::bvh::BvhOptions {
            up_axis: super::export::up_axis_arg(&up_axis)?,
            scale: scale.or("scale", d.scale)?,
            rate,
            ..d
        };
        let anim = &sk.fit.animation;
        Ok(py.detach(|| crate::export::bvh::write(anim, &path, &options))?)
    }

    /// Every segment's fit, by name, as `SegmentFit` objects (rotations,
    /// translations, rest shape, coefficients, reconstruction, error).
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, fit) in &self.inner.segments {
            d.set_item(name, PySegmentFit::wrap(fit.clone()))?;
        }
        Ok(d)
    }

    /// The segment fits `bind` binds to, by `bind_names`: `segments` for
    /// `method="segments"`; for `method="body"` each bone's
    /// (`rig_build::body_soft`: the rigid motion of its local marker frame,
    /// its markers' rest shape there and the soft tissue's coefficients,
    /// so `reconstruction` is the body model's, rigid body plus soft
    /// tissue; rigid, in the bone's frame, for a bone without soft tissue).
    #[getter]
    fn bind_segments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Some(sk) = &self.skeleton else {
            return self.segments(py);
        };
        let d = PyDict::new(py);
        for (name, fit) in crate::rig_build::body_soft::bone_fits(&sk.fit) {
            d.set_item(name, PySegmentFit::wrap(fit))?;
        }
        Ok(d)
    }

    /// The report as plain dicts, lists and numbers (JSON-serialisable;
    /// `quadrig::report::BodyReport`, what the command line writes as
    /// report.json): per segment error %, iterations, coefficient ranges;
    /// joints with residuals; tree; edges; warnings; units.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &body_report(&self.inner, self.units))
    }

    /// rig(name: str = 'quadrig', rate: float = 100.0, unit_to_metres: float | None = None)
    ///     -> dict[str, Any]
    ///
    /// The rig as plain lists / numpy arrays (see `quadrig::rig`).
    /// `unit_to_metres` defaults to the body's units when known.
    #[pyo3(
        signature = (name=Arg::Absent, rate=Arg::Absent, unit_to_metres=Arg::Absent),
        text_signature = "($self, name='quadrig', rate=100.0, unit_to_metres=None)"
    )]
    fn rig<'py>(
        &self,
        py: Python<'py>,
        name: Arg<'py>,
        rate: Arg<'py>,
        unit_to_metres: Arg<'py>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rig = self.rig_args(py, &name, &rate, &unit_to_metres)?;
        rig_dict(py, &rig)
    }

    /// export_gltf(path: StrPath, name: str = 'quadrig', rate: float = 100.0,
    ///     unit_to_metres: float | None = None, up_axis: UpAxis = 'Z') -> None
    ///
    /// Write the rig as glTF 2.0: `.glb`, or `.gltf` + `.bin`, by the
    /// extension of `path`. Metres, Y-up; `up_axis` is the capture's up axis
    /// ("Z" or "Y"). The GIL is released while writing.
    #[pyo3(
        signature = (path, name=Arg::Absent, rate=Arg::Absent, unit_to_metres=Arg::Absent,
                     up_axis=Arg::Absent),
        text_signature = "($self, path, name='quadrig', rate=100.0, unit_to_metres=None, up_axis='Z')"
    )]
    fn export_gltf<'py>(
        &self,
        py: Python<'py>,
        path: &Bound<'py, PyAny>,
        name: Arg<'py>,
        rate: Arg<'py>,
        unit_to_metres: Arg<'py>,
        up_axis: Arg<'py>,
    ) -> PyResult<()> {
        let path: PathBuf = extract(path, "path")?;
        let up = super::export::up_axis_arg(&up_axis)?;
        let rig = self.rig_args(py, &name, &rate, &unit_to_metres)?;
        super::export::export_rig(py, &rig, path, up)
    }

    /// bind(vertices: FloatArray, weights: FloatArray, rest_frame: int, *,
    ///     compress: bool = True, energy: float = 0.99, attenuate: bool = True,
    ///     progress: Callable[[float], bool | None] | None = None) -> Bound
    ///
    /// Bind a character mesh to this body (`quadrig::bind`). `vertices`:
    /// (V, 3) world coordinates (capture units and axes) of the mesh placed
    /// over the rig at frame `rest_frame`; `weights`: (V, S) per-vertex
    /// segment weights, columns in `bind_names` order (a `method="body"`
    /// fit binds to its bones: those with soft tissue carry keys, the
    /// others move rigidly), rows summing to 1 (or all 0: not deformed).
    /// `compress`: per segment the principal components keeping `energy`
    /// of the displacement, else the 18 exact keys. `attenuate`: the far-field rule. `progress(fraction)` is
    /// called after each segment; returning False raises
    /// `quadrig.Cancelled`. The GIL is released while binding.
    #[pyo3(
        signature = (vertices, weights, rest_frame, *, compress=Arg::Absent, energy=Arg::Absent,
                     attenuate=Arg::Absent, progress=Arg::Absent),
        text_signature = "($self, vertices, weights, rest_frame, *, compress=True, energy=0.99, \
                          attenuate=True, progress=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn bind<'py>(
        &self,
        py: Python<'py>,
        vertices: &Bound<'py, PyAny>,
        weights: &Bound<'py, PyAny>,
        rest_frame: &Bound<'py, PyAny>,
        compress: Arg<'py>,
        energy: Arg<'py>,
        attenuate: Arg<'py>,
        progress: Arg<'py>,
    ) -> PyResult<super::bind::PyBound> {
        let (body, rig) = self.bind_target(py)?;
        super::bind::bind(
            py, &body, rig, self.units, vertices, weights, rest_frame, compress, energy, attenuate,
            progress,
        )
    }

    /// deformation_at(points: FloatArray, segment_weights: FloatArray,
    ///     frames: Sequence[int] | None = None, *, rest_frame: int | None = None,
    ///     attenuate: bool = True) -> FloatArray
    ///
    /// (F, P, 3) soft-tissue displacement, world axes, of points given in
    /// world coordinates at `rest_frame` (default: the rig's rest frame)
    /// with (P, S) segment weights, at each of `frames` (default: all):
    /// the field `bind` carries onto a mesh (exact keys).
    #[pyo3(
        signature = (points, segment_weights, frames=Arg::Absent, *, rest_frame=Arg::Absent,
                     attenuate=Arg::Absent),
        text_signature = "($self, points, segment_weights, frames=None, *, rest_frame=None, \
                          attenuate=True)"
    )]
    fn deformation_at<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        segment_weights: &Bound<'py, PyAny>,
        frames: Arg<'py>,
        rest_frame: Arg<'py>,
        attenuate: Arg<'py>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (body, rig) = self.bind_target(py)?;
        super::bind::deformation_at(
            py,
            &body,
            rig,
            points,
            segment_weights,
            frames,
            rest_frame,
            attenuate,
        )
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

/// `Body.skeleton["reweighting"]`: what the reweighted rounds did
/// (`kinematic::reweight::Reweighting`).
fn reweighting_dict<'py>(py: Python<'py>, r: &Reweighting) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kind", r.kind.as_str())?;
    d.set_item("rounds", r.rounds)?;
    d.set_item("objective", r.objective.clone())?;
    d.set_item("rejected", r.rejected)?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("frames", r.frames)?;
    Ok(d)
}

/// `reweight=`: "auto" (or absent) the core's default weights
/// (`ArticulatedOptions::default().reweight`: covariance) where the take
/// is fitted as a body and none where it is fitted by segments; None the
/// unweighted body fit; else the kind with the core's default rounds,
/// floor and tolerance, only where the take is fitted as a body
/// (`method`, "auto" resolved).
fn reweight_arg(
    arg: &Arg<'_>,
    asked: BodyMethod,
    method: BodyMethod,
) -> PyResult<Option<ReweightOptions>> {
    let auto = match arg {
        Arg::Absent => true,
        Arg::Given(obj) => obj.extract::<String>().is_ok_and(|s| s == "auto"),
    };
    if auto {
        return Ok(match method {
            BodyMethod::Body => ArticulatedOptions::default().reweight,
            _ => None,
        });
    }
    let kind = match arg {
        Arg::Given(obj) if !obj.is_none() => Some(
            obj.extract::<Wrap<ReweightKind>>()
                .map(|w| w.0)
                .map_err(|e| {
                    let msg = format!(
                        "reweight: expected 'auto', None or one of {}, got {}",
                        <ReweightKind as Named>::expected(),
                        got(obj)
                    );
                    if e.is_instance_of::<PyTypeError>(obj.py()) {
                        PyTypeError::new_err(msg)
                    } else {
                        PyValueError::new_err(msg)
                    }
                })?,
        ),
        _ => None,
    };
    if method == BodyMethod::Segments && kind.is_some() {
        let why = if asked == BodyMethod::Auto {
            "; method='auto' fits this take by segments (its labels follow no \
             full-body marker set, or segments were given)"
        } else {
            ""
        };
        return Err(PyValueError::new_err(format!(
            "reweight: used only with method='body'{why}"
        )));
    }
    Ok(kind.map(|kind| ReweightOptions {
        kind,
        ..ReweightOptions::default()
    }))
}

/// `progress=`: a `FitProgress`, or None / absent for a private one.
fn progress_arg<'py>(arg: &Arg<'py>) -> PyResult<Option<Bound<'py, PyFitProgress>>> {
    match arg {
        Arg::Given(obj) if !obj.is_none() => obj
            .cast::<PyFitProgress>()
            .map(|p| Some(p.clone()))
            .map_err(|_| {
                PyTypeError::new_err(format!(
                    "progress: expected a quadrig.FitProgress or None, got {}",
                    super::conversion::got(obj)
                ))
            }),
        _ => Ok(None),
    }
}

/// fit_body(positions: Positions, labels: Sequence[str],
///     segments: Literal['prefix'] | Mapping[str, Sequence[str]] | None = 'prefix',
///     parents: Iterable[tuple[str, str]] | Mapping[str, str] | None = None,
///     joint_types: Literal['auto'] | Mapping[str, JointKind] | None = 'auto',
///     model: Model = 'quadratic', volume: bool = True, bound: float = 0.5,
///     root: str | None = None, units: Units | None = None, regularization: float | None = None,
///     progress: FitProgress | None = None, method: BodyMethod = 'auto',
///     marker_set: str = 'auto', reweight: ReweightKind | Literal['auto'] | None = 'auto',
///     subject: Mapping[str, float] | None = None) -> Body
///
/// Fit every segment, the skeleton tree and its joints.
///
/// `method="auto"` (the default) is "body" where the labels follow a
/// full-body marker set (Plug-in Gait, CMU, CGM 2; `body_method`) and no
/// `segments` are given, else "segments"; `Body.method` says which ran.
/// `method="body"` also fits one articulated skeleton over the whole take
/// (`quadrig::body_skeleton`): its bones from a full-body marker set
/// (`marker_set`: "auto" detects it, or a name of `BODY_MARKER_SET_NAMES`)
/// or from `segments` given as a dict with `parents`; every bone with 3
/// markers or more is also fitted as a segment. `Body.animation()`,
/// `Body.skeleton` and `Body.write_bvh` then give the skeleton, and
/// `Body.rig` / `export_gltf` write it as a connected armature.
/// `reweight`: the skeleton's per-marker weights from its residuals, by
/// reweighted rounds (`kinematic::reweight`, the core's default rounds: a
/// few more LM runs): "auto" (the default) the core's default,
/// "covariance", where the take is fitted as a body; None unweighted;
/// "covariance", "scalar" or "huber" asks for that kind (body fits only).
/// `Body.skeleton["reweighting"]` records the rounds. `subject` (not with
/// `method="segments"`; unused where "auto" fits segments): the subject's
/// measurements, as `Capture.subject` gives them; the joint-marker rules take the knee, ankle and elbow widths from it
/// (`LKneeWidth`, `RAnkleWidth`, ... in mm; Plug-in Gait's names) instead
/// of the anthropometric proportions.
///
/// `segments`: "prefix" (label `R_thigh_M01` → segment `R_thigh`) or a
/// dict segment → marker labels. `parents`: (parent, child) pairs, or a
/// dict {child: parent}; None builds the tree from the motion. `joint_types`:
/// "auto" or a dict joint (child segment or "parent-child") → "hinge" or
/// "universal". `regularization`: as in `fit_segment` (None: automatic
/// prior toward rigid for sparse segments). `units`: "mm", "cm" or "m",
/// for residuals in mm and the rig's scale. `progress`: a `FitProgress` to
/// poll from another thread and to cancel with (the GIL is released during
/// the fit); one per fit at a time. A cancelled fit raises
/// `quadrig.Cancelled`.
#[pyfunction]
#[pyo3(
    signature = (positions, labels, segments=Arg::Absent, parents=Arg::Absent,
                 joint_types=Arg::Absent, model=Arg::Absent, volume=Arg::Absent,
                 bound=Arg::Absent, root=Arg::Absent, units=Arg::Absent,
                 regularization=Arg::Absent, progress=Arg::Absent, method=Arg::Absent,
                 marker_set=Arg::Absent, reweight=Arg::Absent, subject=Arg::Absent),
    text_signature = "(positions, labels, segments='prefix', parents=None, joint_types='auto', \
                      model='quadratic', volume=True, bound=0.5, root=None, units=None, \
                      regularization=None, progress=None, method='auto', marker_set='auto', \
                      reweight='auto', subject=None)"
)]
#[allow(clippy::too_many_arguments)]
fn fit_body<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    segments: Arg<'py>,
    parents: Arg<'py>,
    joint_types: Arg<'py>,
    model: Arg<'py>,
    volume: Arg<'py>,
    bound: Arg<'py>,
    root: Arg<'py>,
    units: Arg<'py>,
    regularization: Arg<'py>,
    progress: Arg<'py>,
    method: Arg<'py>,
    marker_set: Arg<'py>,
    reweight: Arg<'py>,
    subject: Arg<'py>,
) -> PyResult<PyBody> {
    let pos = positions_from_py(positions, "positions")?;
    let labels: Vec<String> = extract(labels, "labels")?;
    let asked: BodyMethod = method.or("method", BodyMethod::default())?;
    let marker_set: Option<String> = marker_set.optional("marker_set")?;
    let named_set = marker_set.as_deref().is_some_and(|m| m != "auto");
    if asked == BodyMethod::Segments && named_set {
        return Err(PyValueError::new_err(
            "marker_set: used only with method='body'",
        ));
    }
    // None is the default for these two as well as absence.
    let spec = segments
        .optional::<SegmentSpec>("segments")?
        .unwrap_or(SegmentSpec::Prefix);
    // "auto": the core's rule (`BodyMethod::resolve`); a named marker set
    // asks for the skeleton.
    let method = match asked {
        BodyMethod::Auto if named_set => BodyMethod::Body,
        // The fit itself names the mismatch of labels and columns.
        BodyMethod::Auto if labels.len() != pos.markers() => BodyMethod::Segments,
        m => m.resolve(
            &labels,
            Some(&pos.seen_columns()),
            matches!(spec, SegmentSpec::Explicit(_)),
        )?,
    };
    let subject: Option<Vec<(String, f64)>> = subject.optional("subject")?;
    if asked == BodyMethod::Segments && subject.is_some() {
        return Err(PyValueError::new_err(
            "subject: used only with method='body'",
        ));
    }
    let reweight = reweight_arg(&reweight, asked, method)?;
    let jt = joint_types
        .optional::<JointTypes>("joint_types")?
        .unwrap_or(JointTypes::Auto);
    let parents = parents.optional::<Parents>("parents")?;
    let units: Option<Units> = units.optional("units")?;
    let d = FitOptions::default();
    let options = BodyOptions {
        fit: FitOptions {
            model: model.or("model", d.model)?,
            volume: volume.or("volume", d.volume)?,
            bound: bound.or("bound", d.bound)?,
            regularization: regularization_arg(&regularization)?,
            ..d
        },
        root: root.optional("root")?,
        ..Default::default()
    };
    let given = progress_arg(&progress)?;
    let _claim = given.as_ref().map(|p| p.get().claim()).transpose()?;
    let progress = given
        .as_ref()
        .map_or_else(|| Arc::new(FitProgress::new()), |p| p.get().inner.clone());
    let pairs = parents.map(|p| p.0);
    if method == BodyMethod::Body {
        let map = match spec {
            SegmentSpec::Explicit(groups) => Some(SegmentMap::from_parts(
                groups,
                pairs.unwrap_or_default(),
                "segments",
            )?),
            SegmentSpec::Prefix => None,
        };
        let set = marker_set.unwrap_or_else(|| "auto".into());
        let source = match &map {
            Some(m) if set == "auto" => BodySource::Map(m, "segments"),
            Some(_) => {
                return Err(PyValueError::new_err(format!(
                    "marker_set: give a marker set or segments, not both (got {set:?} and segments)"
                )))
            }
            None if set == "auto" => BodySource::Auto,
            None => BodySource::Set(&set),
        };
        let articulated = ArticulatedOptions {
            mm_per_unit: units.map_or(1.0, |u| u.to_metres() * 1000.0),
            soft_tissue: SoftTissueOptions::shape_keys(&options.fit),
            reweight,
            joint_widths: JointWidths::from_subject(subject.as_deref().unwrap_or_default()),
            ..Default::default()
        };
        let sk = py
            .detach(|| fit_body_skeleton(&pos, &labels, source, &options, &articulated, &progress))
            .map_err(|e| match e {
                // "auto" chose the body: say so, and how to get the segments.
                Error::InvalidInput(m) | Error::Unsolvable(m) if asked == BodyMethod::Auto => {
                    Error::invalid(format!(
                        "{m} (method='auto' fits a full-body marker set as one skeleton; \
                         method='segments' fits its segments alone)"
                    ))
                }
                e => e,
            })?;
        let SkeletonBody {
            body,
            fit,
            resolution,
        } = sk;
        return Ok(PyBody {
            inner: body,
            units,
            skeleton: Some(Arc::new(Skeleton { fit, resolution })),
        });
    }
    let body = py.detach(|| {
        fit_body_observed(
            &pos,
            &labels,
            spec,
            pairs.as_deref(),
            jt,
            &options,
            &progress,
        )
    })?;
    Ok(PyBody {
        inner: body,
        units,
        skeleton: None,
    })
}

/// synthetic_chain(kind: ChainKind = 'leg', frames: int = 400, soft_tissue_mm: float = 0.0,
///     noise: float = 0.0, seed: int = 1, rate: float = 100.0,
///     markers_per_segment: int | None = None) -> dict[str, Any]
///
/// Synthetic chain with known joints ("leg", "arm" or "legs"), in mm: a dict
/// with positions, labels, segments, parents (of each segment, None for the
/// root), markers by segment, rate, units, the true motions and joints.
#[pyfunction]
#[pyo3(
    signature = (kind=Arg::Absent, frames=Arg::Absent, soft_tissue_mm=Arg::Absent,
                 noise=Arg::Absent, seed=Arg::Absent, rate=Arg::Absent,
                 markers_per_segment=Arg::Absent),
    text_signature = "(kind='leg', frames=400, soft_tissue_mm=0.0, noise=0.0, seed=1, \
                      rate=100.0, markers_per_segment=None)"
)]
#[allow(clippy::too_many_arguments)]
fn synthetic_chain<'py>(
    py: Python<'py>,
    kind: Arg<'py>,
    frames: Arg<'py>,
    soft_tissue_mm: Arg<'py>,
    noise: Arg<'py>,
    seed: Arg<'py>,
    rate: Arg<'py>,
    markers_per_segment: Arg<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = ChainOptions::default();
    let opts = ChainOptions {
        kind: kind.or("kind", d.kind)?,
        frames: frames.or("frames", d.frames)?,
        rate: rate.or("rate", d.rate)?,
        soft_tissue_mm: soft_tissue_mm.or("soft_tissue_mm", d.soft_tissue_mm)?,
        noise_mm: noise.or("noise", d.noise_mm)?,
        seed: seed.or("seed", d.seed)?,
        markers_per_segment: markers_per_segment.optional("markers_per_segment")?,
    };
    let rate = opts.rate;
    let c = make_chain(&opts)?;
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

/// body_method(labels: Sequence[str], present: Sequence[bool] | None = None,
///     method: BodyMethod = 'auto', segments_given: bool = False) -> Literal['segments', 'body']
///
/// The method `fit_body` runs on a take with `labels` (`present[i]`:
/// column i is seen in some frame; None: all are): "auto" is "body" where
/// the labels follow a full-body marker set and `segments_given` is false,
/// else "segments"; "segments" and "body" are returned as they are. The
/// core's one rule (`BodyMethod::resolve`), for callers that prepare the
/// fit's inputs by method (the CLI's batch, the add-on).
#[pyfunction]
#[pyo3(
    signature = (labels, present=None, method=Arg::Absent, segments_given=false),
    text_signature = "(labels, present=None, method='auto', segments_given=False)"
)]
fn body_method(
    labels: Vec<String>,
    present: Option<Vec<bool>>,
    method: Arg<'_>,
    segments_given: bool,
) -> PyResult<&'static str> {
    let method: BodyMethod = method.or("method", BodyMethod::default())?;
    Ok(method
        .resolve(&labels, present.as_deref(), segments_given)?
        .as_str())
}

/// seen_markers(positions: Positions) -> list[bool]
///
/// Per marker column of `positions` (frames × markers × 3), whether it is
/// seen (finite) in some frame: the `present` of `body_method`,
/// `segment_labels` and `segment_take` (`Positions::seen_columns`, the one
/// rule the fits use themselves).
#[pyfunction]
#[pyo3(text_signature = "(positions)")]
fn seen_markers(positions: &Bound<'_, PyAny>) -> PyResult<Vec<bool>> {
    Ok(positions_from_py(positions, "positions")?.seen_columns())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBody>()?;
    m.add_function(wrap_pyfunction!(seen_markers, m)?)?;
    m.add_class::<PyJoint>()?;
    m.add_function(wrap_pyfunction!(fit_body, m)?)?;
    m.add_function(wrap_pyfunction!(body_method, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_chain, m)?)?;
    Ok(())
}
