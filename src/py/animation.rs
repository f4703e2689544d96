//! Python face of `crate::kinematic::Animation` (an articulated skeleton's
//! motion) and its outputs: `quadrig.Animation(...)` from numpy arrays,
//! forward kinematics, `write_bvh` (`crate::export::bvh`), `rig()` (the
//! connected rig dict the add-on writes, `crate::rig_build::articulated`)
//! and `export_gltf`.

use std::path::PathBuf;

use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::body::rig_dict;
use super::conversion::{extract, float_array as floats, got, Arg};
use crate::capture::Units;
use crate::export::bvh::{write as write_bvh_file, BvhOptions};
use crate::kinematic::{Animation, Bone, Dof, JointModel, MarkerAttach, Skeleton};
use crate::rig::Rig;
use crate::rig_build::build_articulated_rig;

fn array<'py>(py: Python<'py>, data: Vec<f64>, shape: Vec<usize>) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}

fn vec3s(v: &[f64]) -> Vec<Vector3<f64>> {
    v.chunks(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect()
}

fn unit(v: Vector3<f64>, name: &str, b: usize) -> PyResult<Unit<Vector3<f64>>> {
    let n = v.norm();
    if !(n.is_finite() && n > 0.0) {
        return Err(PyValueError::new_err(format!(
            "axes: bone {b} ({name}) has no usable axis"
        )));
    }
    Ok(Unit::new_normalize(v))
}

/// The joint of bone b from its model name and its two axes.
fn dof(model: JointModel, axes: &[Vector3<f64>], name: &str, b: usize) -> PyResult<Dof> {
    Ok(match model {
        JointModel::Free => Dof::Free,
        JointModel::Spherical => Dof::Spherical,
        JointModel::Hinge => Dof::Hinge {
            axis: unit(axes[0], name, b)?,
        },
        JointModel::Hinge2 => Dof::Hinge2 {
            flex: unit(axes[0], name, b)?,
            second: unit(axes[1], name, b)?,
        },
        JointModel::Auto => {
            return Err(PyValueError::new_err(format!(
                "joints: bone {b} ({name}): 'auto' is not a fitted joint"
            )))
        }
    })
}

/// An articulated skeleton's motion (`quadrig.Animation`).
#[pyclass(name = "Animation", module = "quadrig", frozen)]
pub struct PyAnimation {
    inner: Animation,
    rate: f64,
    units: Option<Units>,
}

impl PyAnimation {
    /// Wrap a core animation (for the body fit's bindings).
    #[allow(dead_code)]
    pub fn wrap(inner: Animation, rate: f64, units: Option<Units>) -> Self {
        PyAnimation { inner, rate, units }
    }

    fn unit_to_metres(&self, arg: &Arg<'_>) -> PyResult<f64> {
        match (arg.optional::<f64>("unit_to_metres")?, self.units) {
            (Some(u), _) => Ok(u),
            (None, Some(units)) => Ok(units.to_metres()),
            (None, None) => Err(PyValueError::new_err(
                "unit_to_metres: required when the animation's units are unknown \
                 (pass units= to Animation, or unit_to_metres= here)",
            )),
        }
    }

    /// `markers=`: None, or (label, bone name, offset (3,)) triples.
    fn markers(&self, arg: &Arg<'_>) -> PyResult<Vec<MarkerAttach>> {
        let Arg::Given(obj) = arg else {
            return Ok(Vec::new());
        };
        if obj.is_none() {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        for (k, item) in obj.try_iter()?.enumerate() {
            let item = item?;
            let what = format!("markers[{k}]");
            let (label, bone, offset): (Bound<'_, PyAny>, Bound<'_, PyAny>, Bound<'_, PyAny>) =
                item.extract().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "{what}: expected (label, bone name, offset), got {}",
                        got(&item)
                    ))
                })?;
            let label: String = extract(&label, &format!("{what} label"))?;
            let bone_name: String = extract(&bone, &format!("{what} bone"))?;
            let bone = self.inner.skeleton.index_of(&bone_name).ok_or_else(|| {
                PyValueError::new_err(format!("{what}: marker {label:?} is on bone {bone_name:?}, which is not in the skeleton"))
            })?;
            let (v, _) = floats(&offset, &format!("{what} offset"), &[Some(3)])?;
            out.push(MarkerAttach {
                label,
                bone,
                offset: Vector3::new(v[0], v[1], v[2]),
            });
        }
        Ok(out)
    }

    fn build_rig(
        &self,
        py: Python<'_>,
        name: &Arg<'_>,
        markers: &Arg<'_>,
        unit_to_metres: &Arg<'_>,
    ) -> PyResult<Rig> {
        let name: String = name.or("name", "quadrig".into())?;
        let markers = self.markers(markers)?;
        let u = self.unit_to_metres(unit_to_metres)?;
        let inner = &self.inner;
        let rate = self.rate;
        Ok(py.detach(|| build_articulated_rig(inner, &markers, &name, rate, u))?)
    }
}

#[pymethods]
impl PyAnimation {
    /// Animation(names, parents, joints, offsets, tails, rotations,
    ///     root_translation, valid=None, axes=None, rate=100.0, units=None)
    ///
    /// An articulated skeleton's motion from arrays (see `_core.pyi`);
    /// checked by `quadrig::kinematic::Animation::check`.
    #[new]
    #[pyo3(signature = (names, parents, joints, offsets, tails, rotations, root_translation,
                        valid=Arg::Absent, axes=Arg::Absent, rate=Arg::Absent, units=Arg::Absent),
           text_signature = "(names, parents, joints, offsets, tails, rotations, root_translation, \
                             valid=None, axes=None, rate=100.0, units=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        names: &Bound<'_, PyAny>,
        parents: &Bound<'_, PyAny>,
        joints: &Bound<'_, PyAny>,
        offsets: &Bound<'_, PyAny>,
        tails: &Bound<'_, PyAny>,
        rotations: &Bound<'_, PyAny>,
        root_translation: &Bound<'_, PyAny>,
        valid: Arg<'_>,
        axes: Arg<'_>,
        rate: Arg<'_>,
        units: Arg<'_>,
    ) -> PyResult<Self> {
        let names: Vec<String> = extract(names, "names")?;
        let nb = names.len();
        let parents: Vec<Option<usize>> = parents.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "parents: expected a list of int or None, got {}",
                got(parents)
            ))
        })?;
        let joints: Vec<String> = extract(joints, "joints")?;
        if parents.len() != nb || joints.len() != nb {
            return Err(PyValueError::new_err(format!(
                "parents, joints: {} and {} entries for {nb} bones",
                parents.len(),
                joints.len()
            )));
        }
        let (off, _) = floats(offsets, "offsets", &[Some(nb), Some(3)])?;
        let (tl, _) = floats(tails, "tails", &[Some(nb), Some(3)])?;
        let (rot, dims) = floats(rotations, "rotations", &[None, Some(nb), Some(4)])?;
        let nf = dims[0];
        let (root, _) = floats(root_translation, "root_translation", &[Some(nf), Some(3)])?;
        let axes = match &axes {
            Arg::Given(o) if !o.is_none() => {
                vec3s(&floats(o, "axes", &[Some(nb), Some(2), Some(3)])?.0)
            }
            _ => vec![Vector3::zeros(); 2 * nb],
        };
        let valid: Vec<bool> = match &valid {
            Arg::Given(o) if !o.is_none() => o.extract().map_err(|_| {
                PyTypeError::new_err(format!("valid: expected a list of bool, got {}", got(o)))
            })?,
            _ => vec![true; nf],
        };
        let (off, tl) = (vec3s(&off), vec3s(&tl));
        let mut bones = Vec::with_capacity(nb);
        for b in 0..nb {
            let model: JointModel = joints[b].parse().map_err(|e: crate::Error| {
                PyValueError::new_err(format!("joints: bone {b} ({}): {e}", names[b]))
            })?;
            bones.push(Bone {
                name: names[b].clone(),
                parent: parents[b],
                dof: dof(model, &axes[2 * b..2 * b + 2], &names[b], b)?,
                offset: off[b],
                tail: tl[b],
            });
        }
        let rotations = rot
            .chunks(4)
            .map(|c| UnitQuaternion::new_unchecked(Quaternion::new(c[0], c[1], c[2], c[3])))
            .collect();
        let inner = Animation::new(Skeleton { bones }, rotations, vec3s(&root), valid)?;
        inner.check()?;
        let rate: f64 = rate.or("rate", 100.0)?;
        if rate <= 0.0 {
            return Err(PyValueError::new_err(format!(
                "rate: expected a positive number, got {rate}"
            )));
        }
        Ok(PyAnimation {
            inner,
            rate,
            units: units.optional("units")?,
        })
    }

    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner
            .skeleton
            .bones
            .iter()
            .map(|b| b.name.clone())
            .collect()
    }
    #[getter]
    fn parents(&self) -> Vec<Option<usize>> {
        self.inner.skeleton.bones.iter().map(|b| b.parent).collect()
    }
    /// Joint models: "free", "spherical", "hinge" or "hinge2".
    #[getter]
    fn joints(&self) -> Vec<&'static str> {
        self.inner
            .skeleton
            .bones
            .iter()
            .map(|b| b.dof.model().as_str())
            .collect()
    }
    /// (B, 2, 3): hinge axis (two-dof: flexion then second axis), zeros
    /// where the joint has no axis.
    #[getter]
    fn axes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = self
            .inner
            .skeleton
            .bones
            .iter()
            .flat_map(|b| {
                let (a, c) = match b.dof {
                    Dof::Hinge { axis } => (axis.into_inner(), Vector3::zeros()),
                    Dof::Hinge2 { flex, second } => (flex.into_inner(), second.into_inner()),
                    _ => (Vector3::zeros(), Vector3::zeros()),
                };
                [a.x, a.y, a.z, c.x, c.y, c.z]
            })
            .collect();
        array(py, flat, vec![self.inner.bones(), 2, 3])
    }
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = self
            .inner
            .skeleton
            .bones
            .iter()
            .flat_map(|b| [b.offset.x, b.offset.y, b.offset.z])
            .collect();
        array(py, flat, vec![self.inner.bones(), 3])
    }
    #[getter]
    fn tails<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = self
            .inner
            .skeleton
            .bones
            .iter()
            .flat_map(|b| [b.tail.x, b.tail.y, b.tail.z])
            .collect();
        array(py, flat, vec![self.inner.bones(), 3])
    }
    /// (F, B, 4) local rotations as w, x, y, z.
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = self
            .inner
            .rotations
            .iter()
            .flat_map(|q| [q.w, q.i, q.j, q.k])
            .collect();
        array(py, flat, vec![self.inner.frames(), self.inner.bones(), 4])
    }
    #[getter]
    fn root_translation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = self
            .inner
            .root_translation
            .iter()
            .flat_map(|t| [t.x, t.y, t.z])
            .collect();
        array(py, flat, vec![self.inner.frames(), 3])
    }
    #[getter]
    fn valid(&self) -> Vec<bool> {
        self.inner.valid.clone()
    }
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }
    #[getter]
    fn rate(&self) -> f64 {
        self.rate
    }
    #[getter]
    fn units(&self) -> Option<&'static str> {
        self.units.map(|u| u.as_str())
    }

    /// (F, B, 3) world position of every joint centre (forward kinematics).
    fn joint_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = (0..self.inner.frames())
            .flat_map(|i| self.inner.joint_positions(i))
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        array(py, flat, vec![self.inner.frames(), self.inner.bones(), 3])
    }

    /// (F, B, 4, 4) world pose of every bone frame.
    fn world_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat = (0..self.inner.frames())
            .flat_map(|i| self.inner.world_poses(i))
            .flat_map(|p| {
                let h = p.to_homogeneous();
                (0..4)
                    .flat_map(move |r| (0..4).map(move |c| h[(r, c)]))
                    .collect::<Vec<_>>()
            })
            .collect();
        array(
            py,
            flat,
            vec![self.inner.frames(), self.inner.bones(), 4, 4],
        )
    }

    /// write_bvh(path: StrPath, up_axis: UpAxis = 'Z', scale: float = 1.0,
    ///     order: EulerOrder = 'ZXY') -> None
    ///
    /// Write BVH, Y up (`up_axis` is the capture's), lengths times `scale`,
    /// rotation channels in `order`, `Frame Time` 1 / rate; atomically
    /// (`quadrig::export::bvh`). The GIL is released while writing.
    #[pyo3(signature = (path, up_axis=Arg::Absent, scale=Arg::Absent, order=Arg::Absent),
           text_signature = "($self, path, up_axis='Z', scale=1.0, order='ZXY')")]
    fn write_bvh(
        &self,
        py: Python<'_>,
        path: &Bound<'_, PyAny>,
        up_axis: Arg<'_>,
        scale: Arg<'_>,
        order: Arg<'_>,
    ) -> PyResult<()> {
        let path: PathBuf = extract(path, "path")?;
        let d = BvhOptions::default();
        let options = BvhOptions {
            up_axis: super::export::up_axis_arg(&up_axis)?,
            scale: scale.or("scale", d.scale)?,
            rate: self.rate,
            order: order.or("order", d.order)?,
        };
        let inner = &self.inner;
        Ok(py.detach(|| write_bvh_file(inner, &path, &options))?)
    }

    /// rig(name: str = 'quadrig', markers: Sequence[MarkerAttach] | None = None,
    ///     unit_to_metres: float | None = None) -> dict[str, Any]
    ///
    /// The connected rig as plain lists / numpy arrays (what the add-on
    /// writes; `quadrig::rig_build::articulated`). `unit_to_metres`
    /// defaults to the animation's units when known.
    #[pyo3(signature = (name=Arg::Absent, markers=Arg::Absent, unit_to_metres=Arg::Absent),
           text_signature = "($self, name='quadrig', markers=None, unit_to_metres=None)")]
    fn rig<'py>(
        &self,
        py: Python<'py>,
        name: Arg<'py>,
        markers: Arg<'py>,
        unit_to_metres: Arg<'py>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rig = self.build_rig(py, &name, &markers, &unit_to_metres)?;
        rig_dict(py, &rig)
    }

    /// export_gltf(path: StrPath, name: str = 'quadrig',
    ///     markers: Sequence[MarkerAttach] | None = None,
    ///     unit_to_metres: float | None = None, up_axis: UpAxis = 'Z') -> None
    ///
    /// Write the connected rig as glTF 2.0 (`.glb`, or `.gltf` + `.bin`):
    /// metres, Y up, node hierarchy as the skeleton, local TRS per frame.
    #[pyo3(signature = (path, name=Arg::Absent, markers=Arg::Absent, unit_to_metres=Arg::Absent,
                        up_axis=Arg::Absent),
           text_signature = "($self, path, name='quadrig', markers=None, unit_to_metres=None, up_axis='Z')")]
    fn export_gltf<'py>(
        &self,
        py: Python<'py>,
        path: &Bound<'py, PyAny>,
        name: Arg<'py>,
        markers: Arg<'py>,
        unit_to_metres: Arg<'py>,
        up_axis: Arg<'py>,
    ) -> PyResult<()> {
        let path: PathBuf = extract(path, "path")?;
        let up = super::export::up_axis_arg(&up_axis)?;
        let rig = self.build_rig(py, &name, &markers, &unit_to_metres)?;
        super::export::export_rig(py, &rig, path, up)
    }

    fn __repr__(&self) -> String {
        format!(
            "Animation(bones={}, frames={}, rate={})",
            self.inner.bones(),
            self.inner.frames(),
            self.rate
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAnimation>()
}
