//! The synthetic full body (`crate::synth::humanoid`) and the full-body
//! marker-set skeletons (`crate::segments::skeletons`) for Python:
//! `synthetic_humanoid(...)` and `body_spec(labels, ...)`.

use super::conversion::{extract, got, positions_to_py, Arg, Parents};
use crate::body::SegmentSpec;
use crate::kinematic::{Animation, BodySpec};
use crate::segments::skeletons::{self, BodyResolution, BodySource};
use crate::segments::SegmentMap;
use crate::synth::humanoid::{synthetic_humanoid as make_humanoid, HumanoidOptions};
use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn array<'py>(py: Python<'py>, data: Vec<f64>, shape: Vec<usize>) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}

fn flat(v: &[Vector3<f64>]) -> Vec<f64> {
    v.iter().flat_map(|x| [x.x, x.y, x.z]).collect()
}

fn options(args: [&Arg<'_>; 9]) -> PyResult<HumanoidOptions> {
    let [frames, seed, soft, gaps, clusters, noise, rate, gap_frames, amplitude] = args;
    let d = HumanoidOptions::default();
    Ok(HumanoidOptions {
        frames: frames.or("frames", d.frames)?,
        seed: seed.or("seed", d.seed)?,
        soft_tissue_mm: soft.or("soft_tissue_mm", d.soft_tissue_mm)?,
        gaps: gaps.or("gaps", d.gaps)?,
        clusters: clusters.or("clusters", d.clusters)?,
        noise_mm: noise.or("noise", d.noise_mm)?,
        rate: rate.or("rate", d.rate)?,
        gap_frames: gap_frames.or("gap_frames", d.gap_frames)?,
        amplitude: amplitude.or("amplitude", d.amplitude)?,
    })
}

/// The truth's per-frame arrays: joint positions (F, B, 3), local
/// rotations (F, B, 3, 3), root translation (F, 3).
fn motion_arrays<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, a: &Animation) -> PyResult<()> {
    let (nf, nb) = (a.frames(), a.bones());
    let joints: Vec<Vector3<f64>> = (0..nf).flat_map(|f| a.joint_positions(f)).collect();
    d.set_item(
        "joint_positions",
        array(py, flat(&joints), vec![nf, nb, 3])?,
    )?;
    let rot: Vec<f64> = a
        .rotations
        .iter()
        .flat_map(|q| {
            let m = q.to_rotation_matrix().into_inner();
            (0..3).flat_map(move |i| (0..3).map(move |j| m[(i, j)]))
        })
        .collect();
    d.set_item("local_rotations", array(py, rot, vec![nf, nb, 3, 3])?)?;
    d.set_item(
        "root_translation",
        array(py, flat(&a.root_translation), vec![nf, 3])?,
    )?;
    Ok(())
}

/// synthetic_humanoid(frames: int = 600, seed: int = 1, soft_tissue_mm: float = 15.0,
///     gaps: int = 12, clusters: bool = False, noise: float = 0.0, rate: float = 100.0,
///     gap_frames: int = 30, amplitude: float = 1.0) -> dict[str, Any]
///
/// A synthetic full body (15 bones, Plug-in Gait's 39 markers) with its truth, in mm.
#[pyfunction]
#[pyo3(
    signature = (frames=Arg::Absent, seed=Arg::Absent, soft_tissue_mm=Arg::Absent,
                 gaps=Arg::Absent, clusters=Arg::Absent, noise=Arg::Absent, rate=Arg::Absent,
                 gap_frames=Arg::Absent, amplitude=Arg::Absent),
    text_signature = "(frames=600, seed=1, soft_tissue_mm=15.0, gaps=12, clusters=False, \
                      noise=0.0, rate=100.0, gap_frames=30, amplitude=1.0)"
)]
#[allow(clippy::too_many_arguments)]
fn synthetic_humanoid<'py>(
    py: Python<'py>,
    frames: Arg<'py>,
    seed: Arg<'py>,
    soft_tissue_mm: Arg<'py>,
    gaps: Arg<'py>,
    clusters: Arg<'py>,
    noise: Arg<'py>,
    rate: Arg<'py>,
    gap_frames: Arg<'py>,
    amplitude: Arg<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let o = options([
        &frames,
        &seed,
        &soft_tissue_mm,
        &gaps,
        &clusters,
        &noise,
        &rate,
        &gap_frames,
        &amplitude,
    ])?;
    let h = py.detach(|| make_humanoid(&o))?;
    let sk = &h.truth.skeleton;
    let (nf, nm) = (h.positions.frames(), h.labels.len());
    let d = PyDict::new(py);
    d.set_item("positions", positions_to_py(py, &h.positions)?)?;
    d.set_item("labels", h.labels.clone())?;
    let subject = PyDict::new(py);
    for (name, mm) in &h.subject {
        subject.set_item(name, mm)?;
    }
    d.set_item("subject", subject)?;
    spec_items(&d, &h.spec)?;
    let offsets: Vec<Vector3<f64>> = sk.bones.iter().map(|b| b.offset).collect();
    d.set_item(
        "offsets",
        array(py, flat(&offsets), vec![sk.bones.len(), 3])?,
    )?;
    let lengths = sk
        .segment_lengths()
        .iter()
        .map(|l| l.unwrap_or(f64::NAN))
        .collect();
    d.set_item("bone_lengths", array(py, lengths, vec![sk.bones.len()])?)?;
    motion_arrays(py, &d, &h.truth)?;
    let bones: Vec<usize> = h.attach.iter().map(|a| a.bone).collect();
    d.set_item("marker_bones", bones)?;
    let rest: Vec<Vector3<f64>> = h.attach.iter().map(|a| a.offset).collect();
    d.set_item("marker_offsets", array(py, flat(&rest), vec![nm, 3])?)?;
    d.set_item(
        "soft_tissue",
        array(py, flat(&h.soft_tissue), vec![nf, nm, 3])?,
    )?;
    let gaps: Vec<(usize, usize, usize)> = h
        .gaps
        .iter()
        .map(|g| (g.marker, g.start, g.frames))
        .collect();
    d.set_item("gaps", gaps)?;
    d.set_item("rate", h.rate)?;
    d.set_item("units", "mm")?;
    Ok(d)
}

/// A body spec's bones: names, parents (indices), joint models, marker
/// labels and columns.
fn spec_items(d: &Bound<'_, PyDict>, spec: &BodySpec) -> PyResult<()> {
    let b = &spec.bones;
    d.set_item(
        "bones",
        b.iter().map(|x| x.name.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item("parents", b.iter().map(|x| x.parent).collect::<Vec<_>>())?;
    d.set_item(
        "joint_models",
        b.iter().map(|x| x.joint.as_str()).collect::<Vec<_>>(),
    )?;
    let markers: Vec<Vec<String>> = b
        .iter()
        .map(|x| x.markers.iter().map(|&c| spec.labels[c].clone()).collect())
        .collect();
    d.set_item("markers", markers)?;
    d.set_item(
        "columns",
        b.iter().map(|x| x.markers.clone()).collect::<Vec<_>>(),
    )?;
    Ok(())
}

fn resolution_dict<'py>(py: Python<'py>, r: BodyResolution) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("source", r.source)?;
    spec_items(&d, &r.spec)?;
    d.set_item("dropped", r.dropped)?;
    d.set_item("missing", r.missing)?;
    d.set_item("unassigned", r.unassigned)?;
    d.set_item("warnings", r.warnings)?;
    Ok(d)
}

/// Presence flags: an iterable of True/False (a numpy bool array too).
fn flags(arg: &Arg<'_>) -> PyResult<Option<Vec<bool>>> {
    let Arg::Given(obj) = arg else {
        return Ok(None);
    };
    if obj.is_none() {
        return Ok(None);
    }
    let iter = obj.try_iter().map_err(|_| {
        PyTypeError::new_err(format!(
            "present: expected a sequence of bools, got {}",
            got(obj)
        ))
    })?;
    iter.enumerate()
        .map(|(i, item)| extract::<bool>(&item?, &format!("present[{i}]")))
        .collect::<PyResult<Vec<bool>>>()
        .map(Some)
}

/// The source of `body_spec`: a map from `segments` (and `parents`), else
/// the marker set named or `auto`.
fn map_of(marker_set: &str, segments: &Arg<'_>, parents: &Arg<'_>) -> PyResult<Option<SegmentMap>> {
    let parents = parents.optional::<Parents>("parents")?;
    let Some(spec) = segments.optional::<SegmentSpec>("segments")? else {
        return match parents {
            Some(_) => Err(PyValueError::new_err("parents: given without segments")),
            None => Ok(None),
        };
    };
    let SegmentSpec::Explicit(groups) = spec else {
        return Err(PyValueError::new_err(
            "segments: expected a dict segment name -> list of marker labels, got 'prefix'",
        ));
    };
    if !marker_set.eq_ignore_ascii_case("auto") {
        return Err(PyValueError::new_err(format!(
            "marker_set: give a marker set or segments, not both (got {marker_set:?} and segments)"
        )));
    }
    let pairs = parents.map_or(Vec::new(), |p| p.0);
    Ok(Some(SegmentMap::from_parts(groups, pairs, "segments")?))
}

/// body_spec(labels: Sequence[str], marker_set: str = 'auto',
///     present: Sequence[bool] | npt.NDArray[np.bool_] | None = None,
///     segments: Mapping[str, Sequence[str]] | None = None,
///     parents: ParentPairs | Mapping[str, str] | None = None) -> dict[str, Any]
///
/// The full-body skeleton of a take's labels: by a marker set (auto-detected, or named) or a segment map.
#[pyfunction]
#[pyo3(
    signature = (labels, marker_set=Arg::Absent, present=Arg::Absent, segments=Arg::Absent,
                 parents=Arg::Absent),
    text_signature = "(labels, marker_set='auto', present=None, segments=None, parents=None)"
)]
fn body_spec<'py>(
    py: Python<'py>,
    labels: Arg<'py>,
    marker_set: Arg<'py>,
    present: Arg<'py>,
    segments: Arg<'py>,
    parents: Arg<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let labels: Vec<String> = labels.or("labels", Vec::new())?;
    let marker_set: String = marker_set.or("marker_set", "auto".to_string())?;
    let present = flags(&present)?;
    let map = map_of(&marker_set, &segments, &parents)?;
    let source = match &map {
        Some(m) => BodySource::Map(m, "segments"),
        None if marker_set.eq_ignore_ascii_case("auto") => BodySource::Auto,
        None => BodySource::Set(&marker_set),
    };
    let r = skeletons::resolve(&labels, present.as_deref(), source)?;
    resolution_dict(py, r)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(synthetic_humanoid, m)?)?;
    m.add_function(wrap_pyfunction!(body_spec, m)?)?;
    m.add("BODY_MARKER_SET_NAMES", skeletons::names())?;
    Ok(())
}
