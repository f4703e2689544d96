//! The segmentation policy: which markers form which segment for a take,
//! the same for the CLI (`quadrig fit --segments`) and the add-on (Find
//! Segments, Fit Rig).
//!
//! `Method::Auto` tries, in this order: a segment map (the one given, or
//! for a take on disk the map beside it: `<take>.segments.json`, else
//! `segments.json`), a standard marker set (`marker_sets::match_set`), the
//! label prefix (`prefix`). Whatever the method, groups with fewer than
//! `MIN_MARKERS` markers are skipped with one warning naming them (a rigid
//! fit needs 3 markers per frame, paper Sec. 2.1) and the joints to them are
//! dropped; only when no group is left is it an error.

use super::map::{find_beside, SegmentMap, FOLDER_MAP, SIDECAR_SUFFIX};
use super::{marker_sets, prefix};
use crate::error::{Error, Result};
use std::collections::HashSet;
use std::path::Path;

/// Markers a segment needs: a rigid motion is fixed by 3 points.
pub const MIN_MARKERS: usize = 3;

/// How the segments are to be found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Map, else marker set, else prefix.
    Auto,
    Map,
    MarkerSet,
    Prefix,
}

impl Method {
    /// `auto`, `map`, `marker_set` or `prefix` (any case; the add-on's
    /// `AUTO`, `MARKER_SET`, ...).
    pub fn parse(s: &str) -> Result<Method> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Method::Auto),
            "map" => Ok(Method::Map),
            "marker_set" => Ok(Method::MarkerSet),
            "prefix" => Ok(Method::Prefix),
            _ => Err(Error::invalid(format!(
                "unknown segmentation {s:?}: one of auto, map, marker_set, prefix"
            ))),
        }
    }
}

/// Segments found for a take, and how.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Segmentation {
    /// The rule that found them: `MAP`, `MARKER_SET`, `PREFIX`, or the
    /// caller's own name for segments it gave (`COLLECTIONS`, ...).
    pub method: String,
    /// Where they come from, for reports: the map's path, `marker set CGM
    /// 2`, `prefix`.
    pub source: String,
    /// Segments of at least `MIN_MARKERS` markers (the take's labels).
    pub segments: Vec<(String, Vec<String>)>,
    /// (parent, child) joints between kept segments, when the source knows
    /// the tree (a map's parents, a marker set's joints).
    pub parents: Vec<(String, String)>,
    /// Groups skipped for having fewer than `MIN_MARKERS` markers.
    pub skipped: Vec<(String, Vec<String>)>,
    /// A map's labels that are not in the take.
    pub missing: Vec<String>,
    /// Labels in no segment, kept or skipped.
    pub unassigned: Vec<String>,
    pub warnings: Vec<String>,
}

impl Segmentation {
    /// Segments given by the caller (the add-on's collections or bone
    /// parents) under the same rule: small groups skipped with a warning.
    pub fn from_groups(
        method: &str,
        source: &str,
        groups: Vec<(String, Vec<String>)>,
        parents: Vec<(String, String)>,
        labels: &[String],
    ) -> Segmentation {
        let mut seg = Segmentation {
            method: method.to_string(),
            source: source.to_string(),
            segments: groups,
            parents,
            ..Default::default()
        };
        seg.skip_small("segment");
        seg.set_unassigned(labels);
        seg
    }

    /// Move groups under `MIN_MARKERS` to `skipped` (one warning naming
    /// them, `what` saying what a group is) and drop joints to them.
    fn skip_small(&mut self, what: &str) {
        let (small, kept): (Vec<_>, Vec<_>) = std::mem::take(&mut self.segments)
            .into_iter()
            .partition(|(_, l)| l.len() < MIN_MARKERS);
        self.segments = kept;
        let names: HashSet<&str> = self.segments.iter().map(|(n, _)| n.as_str()).collect();
        self.parents
            .retain(|(p, c)| names.contains(p.as_str()) && names.contains(c.as_str()));
        if small.is_empty() {
            return;
        }
        self.warnings.push(format!(
            "{} {what}(s) with fewer than {MIN_MARKERS} markers skipped: {}",
            small.len(),
            small
                .iter()
                .map(|(n, l)| format!("{n} ({})", l.join(", ")))
                .collect::<Vec<_>>()
                .join("; ")
        ));
        self.skipped = small;
    }

    fn set_unassigned(&mut self, labels: &[String]) {
        let used: HashSet<&str> = self
            .segments
            .iter()
            .chain(&self.skipped)
            .flat_map(|(_, l)| l.iter().map(String::as_str))
            .collect();
        self.unassigned = labels
            .iter()
            .filter(|l| !used.contains(l.as_str()))
            .cloned()
            .collect();
    }
}

/// The segments of a take with `labels` (`present[i]`: marker i is seen in
/// some frame; None: all are) by `method`, `map` being the segment map to
/// use (with the name it is reported by), if any.
pub fn segment(
    labels: &[String],
    present: Option<&[bool]>,
    method: Method,
    map: Option<(&SegmentMap, &str)>,
) -> Result<Segmentation> {
    if let Some(p) = present {
        if p.len() != labels.len() {
            return Err(Error::invalid(format!(
                "{} presence flags for {} labels",
                p.len(),
                labels.len()
            )));
        }
    }
    let mut seg = match (method, map) {
        (Method::Map | Method::Auto, Some((m, source))) => by_map(m, source, labels)?,
        (Method::Map, None) => return Err(Error::invalid("no segment map given")),
        (Method::MarkerSet, _) => by_marker_set(labels).ok_or_else(|| {
            Error::invalid(format!(
                "no segments: the labels follow none of the standard marker sets ({})",
                marker_sets::names().join(", ")
            ))
        })?,
        (Method::Auto, None) => match by_marker_set(labels) {
            Some(s) => s,
            None => by_prefix(labels, present)?,
        },
        (Method::Prefix, _) => by_prefix(labels, present)?,
    };
    seg.set_unassigned(labels);
    Ok(seg)
}

fn by_map(m: &SegmentMap, source: &str, labels: &[String]) -> Result<Segmentation> {
    let (missing, present) = m.check_labels(labels);
    if present.iter().all(|(_, l)| l.is_empty()) {
        return Err(Error::invalid(format!(
            "{source}: none of the segment map's {} labels is a marker of the take",
            m.label_count()
        )));
    }
    let mut seg = Segmentation {
        method: "MAP".into(),
        source: source.into(),
        segments: present.into_iter().filter(|(_, l)| !l.is_empty()).collect(),
        parents: m.parents.clone(),
        ..Default::default()
    };
    let missing_text = format!(
        "{} label(s) of the segment map are not in the capture: {}",
        missing.len(),
        shown(&missing, 10)
    );
    if !missing.is_empty() {
        seg.warnings.push(missing_text.clone());
    }
    seg.missing = missing;
    // Segments none of whose labels are here are not groups at all: their
    // joints go, and their labels are reported as missing above.
    seg.skip_small("segment");
    if seg.segments.is_empty() {
        let why = if seg.missing.is_empty() {
            String::new()
        } else {
            format!(" ({missing_text})")
        };
        return Err(Error::invalid(format!(
            "{source}: no segments: every segment has fewer than {MIN_MARKERS} markers in the \
             take{why}"
        )));
    }
    Ok(seg)
}

fn by_marker_set(labels: &[String]) -> Option<Segmentation> {
    let (name, m) = marker_sets::match_set(labels)?;
    Some(Segmentation {
        method: "MARKER_SET".into(),
        source: format!("marker set {name}"),
        segments: m.segments,
        parents: m.parents,
        ..Default::default()
    })
}

fn by_prefix(labels: &[String], present: Option<&[bool]>) -> Result<Segmentation> {
    let seen: Vec<usize> = (0..labels.len())
        .filter(|&i| present.map_or(true, |p| p[i]))
        .collect();
    let seen_labels: Vec<&str> = seen.iter().map(|&i| labels[i].as_str()).collect();
    let g = prefix::group(&seen_labels);
    let mut seg = Segmentation {
        method: "PREFIX".into(),
        source: "prefix".into(),
        segments: g
            .groups
            .iter()
            .map(|(n, idx)| {
                let ls = idx.iter().map(|&k| seen_labels[k].to_string()).collect();
                (n.clone(), ls)
            })
            .collect(),
        ..Default::default()
    };
    if !g.unprefixed.is_empty() {
        let names: Vec<&str> = g.unprefixed.iter().map(|&k| seen_labels[k]).collect();
        seg.warnings.push(format!(
            "{} marker(s) without a segment prefix skipped: {}",
            names.len(),
            names.join(", ")
        ));
    }
    let absent: Vec<&str> = (0..labels.len())
        .filter(|&i| !present.map_or(true, |p| p[i]))
        .map(|i| labels[i].as_str())
        .collect();
    if !absent.is_empty() {
        seg.warnings.push(format!(
            "{} marker(s) never present skipped: {}",
            absent.len(),
            absent.join(", ")
        ));
    }
    seg.skip_small("prefix group");
    if seg.segments.is_empty() {
        return Err(Error::invalid(prefix::no_groups_message(
            g.unprefixed.len(),
            labels.len(),
        )));
    }
    Ok(seg)
}

fn shown(items: &[String], n: usize) -> String {
    let more = if items.len() > n { " ..." } else { "" };
    format!("{}{more}", items[..items.len().min(n)].join(", "))
}

/// The segments of the take at `path` by `method` (the CLI's policy): for
/// `Auto`, the map beside the take is used when there is one (a broken map
/// is an error naming it, not a fall back to guessing). `explicit`: a map
/// the user named, overriding the search.
pub fn for_take(
    path: &Path,
    labels: &[String],
    present: Option<&[bool]>,
    method: Method,
    explicit: Option<(&SegmentMap, &str)>,
) -> Result<Segmentation> {
    let beside;
    let mut map = explicit;
    if method == Method::Auto && map.is_none() {
        if let Some(found) = find_beside(path) {
            beside = (SegmentMap::load(&found)?, found.display().to_string());
            map = Some((&beside.0, beside.1.as_str()));
        }
    }
    segment(labels, present, method, map).map_err(|e| match (method, map, e) {
        (Method::Auto, None, Error::InvalidInput(m)) if m.starts_with("no segments") => {
            let stem = path
                .file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into());
            Error::InvalidInput(format!(
                "{m}. No segment map beside the take ({stem}{SIDECAR_SUFFIX} or {FOLDER_MAP}) \
                 and no standard marker set ({}) matched its labels: write a map and pass \
                 --segments MAP.json",
                marker_sets::names().join(", ")
            ))
        }
        (_, _, e) => e,
    })
}

/// The up axis a capture file is read with unless the user says otherwise:
/// `Y` for TRC (OpenSim's convention, which TRC writers follow), `Z` for C3D
/// (Vicon, Qualisys and the C3D standard's usual lab frame). The CLI's
/// `--up-axis auto` and the add-on importer's *Auto* both use it.
pub fn default_up_axis(path: &Path) -> &'static str {
    let trc = path
        .extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("trc"));
    if trc {
        "Y"
    } else {
        "Z"
    }
}
