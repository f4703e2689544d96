//! Segmentation (`crate::segments`) for Python: map parsing and checking,
//! the label rule, marker sets, the auto policy and the up-axis rule.
//! Maps cross as `(segments, parents)`: `[(name, [labels])]` and
//! `[(parent, child)]` (the order of `Body.tree` and `fit_body`'s
//! `parents`), in file order; `quadrig.segment_map` wraps them.

use super::conversion::to_pyerr;
use crate::segments::{self, marker_sets, Method, SegmentMap, Segmentation};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

type Segs = Vec<(String, Vec<String>)>;
type Pairs = Vec<(String, String)>;

fn parts(m: SegmentMap) -> (Segs, Pairs) {
    (m.segments, m.parents)
}

/// parse_segment_map(data: str | bytes, source: str = 'segment map') -> tuple[SegmentGroups, ParentPairs]
///
/// A map from JSON text or bytes: its segments and (parent, child) pairs; ValueError naming `source`.
#[pyfunction]
#[pyo3(signature = (data, source="segment map"))]
fn parse_segment_map(data: &Bound<'_, PyAny>, source: &str) -> PyResult<(Segs, Pairs)> {
    let m = if let Ok(bytes) = data.extract::<&[u8]>() {
        SegmentMap::parse_bytes(bytes, source)
    } else {
        let text: String = data
            .extract()
            .map_err(|e| PyValueError::new_err(format!("{source}: not text: {e}")))?;
        SegmentMap::parse(&text, source)
    };
    m.map(parts).map_err(to_pyerr)
}

/// load_segment_map(path: StrPath) -> tuple[SegmentGroups, ParentPairs]
///
/// A map file: its segments and (parent, child) pairs; ValueError naming the file (unreadable ones too).
#[pyfunction]
fn load_segment_map(py: Python<'_>, path: PathBuf) -> PyResult<(Segs, Pairs)> {
    py.detach(|| SegmentMap::load(&path))
        .map(parts)
        .map_err(to_pyerr)
}

/// check_segment_map(segments: SegmentGroups, parents: ParentPairs, source: str = 'segment map') -> tuple[SegmentGroups, ParentPairs]
///
/// The map's checks on parts built in Python; returns them unchanged.
#[pyfunction]
#[pyo3(signature = (segments, parents, source="segment map"))]
fn check_segment_map(segments: Segs, parents: Pairs, source: &str) -> PyResult<(Segs, Pairs)> {
    SegmentMap::from_parts(segments, parents, source)
        .map(parts)
        .map_err(to_pyerr)
}

/// match_labels(segments: SegmentGroups, labels: Sequence[str]) -> tuple[list[str], SegmentGroups]
///
/// (missing, present) of a map's segments against a take's labels (`Subject:` prefixes matched when unique).
#[pyfunction]
fn match_labels(segments: Segs, labels: Vec<String>) -> (Vec<String>, Segs) {
    segments::match_labels(&segments, &labels)
}

/// parent_order(segments: SegmentGroups, parents: ParentPairs) -> list[str]
///
/// Segment names, parents first.
#[pyfunction]
fn parent_order(segments: Segs, parents: Pairs) -> Vec<String> {
    SegmentMap {
        segments,
        parents,
        ..Default::default()
    }
    .parent_order()
}

/// match_marker_set(labels: Sequence[str]) -> tuple[str, SegmentGroups, ParentPairs] | None
///
/// (name, segments, parents) of the standard set the labels follow, or None.
#[pyfunction]
fn match_marker_set(labels: Vec<String>) -> Option<(String, Segs, Pairs)> {
    marker_sets::match_set(&labels).map(|(n, m)| (n.to_string(), m.segments, m.parents))
}

/// find_segment_map(path: StrPath) -> pathlib.Path | None
///
/// The map beside a capture (`<take>.segments.json`, else `segments.json`), or None.
#[pyfunction]
fn find_segment_map(path: PathBuf) -> Option<PathBuf> {
    segments::find_beside(&path)
}

/// default_up_axis(path: StrPath) -> UpAxis
///
/// The up axis a capture file is read with by default: "Y" for TRC, "Z" otherwise.
#[pyfunction]
fn default_up_axis(path: PathBuf) -> &'static str {
    segments::default_up_axis(&path)
}

fn seg_dict<'py>(py: Python<'py>, s: Segmentation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("method", s.method)?;
    d.set_item("source", s.source)?;
    d.set_item("segments", s.segments)?;
    d.set_item("parents", s.parents)?;
    d.set_item("skipped", s.skipped)?;
    d.set_item("missing", s.missing)?;
    d.set_item("unassigned", s.unassigned)?;
    d.set_item("warnings", s.warnings)?;
    Ok(d)
}

type MapArg = Option<(Segs, Pairs, String)>;

fn map_of(map: MapArg) -> PyResult<Option<(SegmentMap, String)>> {
    map.map(|(s, p, source)| {
        SegmentMap::from_parts(s, p, &source)
            .map(|m| (m, source))
            .map_err(to_pyerr)
    })
    .transpose()
}

/// segment_labels(labels: Sequence[str], method: str = 'auto', present: Sequence[bool] | None = None, map: MapParts | None = None) -> dict[str, Any]
///
/// The segmentation policy on a take's labels: `method` auto, map,
/// marker_set or prefix; `present`: marker seen in some frame; `map`:
/// (segments, parents, source) of the map to use. A dict: method, source,
/// segments, parents, skipped, missing, unassigned, warnings.
#[pyfunction]
#[pyo3(signature = (labels, method="auto", present=None, map=None))]
fn segment_labels<'py>(
    py: Python<'py>,
    labels: Vec<String>,
    method: &str,
    present: Option<Vec<bool>>,
    map: MapArg,
) -> PyResult<Bound<'py, PyDict>> {
    policy(py, None, labels, method, present, map)
}

/// The policy for `segment_labels` (no path) and `segment_take` (a take:
/// its map beside it under auto).
fn policy<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    labels: Vec<String>,
    method: &str,
    present: Option<Vec<bool>>,
    map: MapArg,
) -> PyResult<Bound<'py, PyDict>> {
    let method = Method::parse(method).map_err(to_pyerr)?;
    let map = map_of(map)?;
    let map = map.as_ref().map(|(m, s)| (m, s.as_str()));
    let s = match path {
        Some(path) => segments::for_take(&path, &labels, present.as_deref(), method, map),
        None => segments::segment(&labels, present.as_deref(), method, map),
    }
    .map_err(to_pyerr)?;
    seg_dict(py, s)
}

/// segment_take(path: StrPath, labels: Sequence[str], method: str = 'auto', present: Sequence[bool] | None = None, map: MapParts | None = None) -> dict[str, Any]
///
/// As `segment_labels` for the take at `path`: with method auto and no
/// `map`, the map beside the take is used when there is one.
#[pyfunction]
#[pyo3(signature = (path, labels, method="auto", present=None, map=None))]
fn segment_take<'py>(
    py: Python<'py>,
    path: PathBuf,
    labels: Vec<String>,
    method: &str,
    present: Option<Vec<bool>>,
    map: MapArg,
) -> PyResult<Bound<'py, PyDict>> {
    policy(py, Some(path), labels, method, present, map)
}

/// segments_from_groups(method: str, source: str, groups: SegmentGroups, parents: ParentPairs, labels: Sequence[str]) -> dict[str, Any]
///
/// Segments the caller found itself (collections, bone parents) under the
/// policy's rule: groups under MIN_MARKERS skipped with a warning.
#[pyfunction]
fn segments_from_groups<'py>(
    py: Python<'py>,
    method: &str,
    source: &str,
    groups: Segs,
    parents: Pairs,
    labels: Vec<String>,
) -> PyResult<Bound<'py, PyDict>> {
    seg_dict(
        py,
        Segmentation::from_groups(method, source, groups, parents, &labels),
    )
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("MIN_MARKERS", segments::MIN_MARKERS)?;
    m.add("MARKER_SET_NAMES", marker_sets::names())?;
    m.add("SEGMENT_MAP_SUFFIX", segments::map::SIDECAR_SUFFIX)?;
    m.add("SEGMENT_FOLDER_MAP", segments::map::FOLDER_MAP)?;
    m.add_function(wrap_pyfunction!(parse_segment_map, m)?)?;
    m.add_function(wrap_pyfunction!(load_segment_map, m)?)?;
    m.add_function(wrap_pyfunction!(check_segment_map, m)?)?;
    m.add_function(wrap_pyfunction!(match_labels, m)?)?;
    m.add_function(wrap_pyfunction!(parent_order, m)?)?;
    m.add_function(wrap_pyfunction!(match_marker_set, m)?)?;
    m.add_function(wrap_pyfunction!(find_segment_map, m)?)?;
    m.add_function(wrap_pyfunction!(default_up_axis, m)?)?;
    m.add_function(wrap_pyfunction!(segment_labels, m)?)?;
    m.add_function(wrap_pyfunction!(segment_take, m)?)?;
    m.add_function(wrap_pyfunction!(segments_from_groups, m)?)?;
    Ok(())
}
