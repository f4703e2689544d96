//! Segment maps: which marker labels make which body segment, as JSON files
//! kept beside captures and reused across takes (`quadrig fit --segments`,
//! the add-on's *Group by Segment Map*, the evaluation maps of
//! `tests/data/segments`).
//!
//! Two layouts are read:
//!
//! - `{"R_thigh": ["R_THIGH_1", ...], ...}`: segment → marker labels;
//! - `{"segments": ..., "parents": ...}` where `segments` is that mapping or
//!   a list of `{"name": ..., "markers": [...]}` and `parents` is
//!   `{child: parent}` or a list of `[parent, child]` pairs (optional; other
//!   keys such as `"file"` or `"notes"` are kept as text or ignored).
//!
//! Every value's type is checked before it is used: a hostile file gives a
//! `Error::Format` naming the file and the problem, never a panic. Limits: a
//! file of at most `MAX_MAP_BYTES`, nesting of at most 128 levels
//! (serde_json's limit), UTF-8 text (a leading byte-order mark is skipped,
//! as Windows editors write one).

use super::json::{py_repr, Json};
use crate::error::{Error, Result};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// The largest map file read (a map of a full-body set is a few kB).
pub const MAX_MAP_BYTES: u64 = 16 << 20;
/// `<take>.segments.json` beside `<take>.c3d`: the map of one take.
pub const SIDECAR_SUFFIX: &str = ".segments.json";
/// `segments.json` in a take's folder: one map for a session's takes.
pub const FOLDER_MAP: &str = "segments.json";

/// A parsed, validated segment map: names unique and non-empty, every
/// segment with at least one label, no label in two segments, parents
/// naming segments and forming no cycle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SegmentMap {
    /// Segment name → marker labels, in file order.
    pub segments: Vec<(String, Vec<String>)>,
    /// (parent, child) pairs, in file order; may be empty (the order of
    /// `Body::tree` and of `fit_body`'s `parents`).
    pub parents: Vec<(String, String)>,
    /// The rich layout's `"file"` and `"notes"` texts, if given.
    pub file: Option<String>,
    pub notes: Option<String>,
}

fn fail<T>(source: &str, message: impl Into<String>) -> Result<T> {
    Err(Error::format(source, message))
}

/// An I/O error's message without Rust's " (os error N)" tail, as Python's
/// `strerror` gives it.
fn io_message(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(k) => s[..k].to_string(),
        None => s,
    }
}

impl SegmentMap {
    /// A map from JSON text; errors name `source`.
    pub fn parse(text: &str, source: &str) -> Result<SegmentMap> {
        if text.len() as u64 > MAX_MAP_BYTES {
            return fail(
                source,
                format!(
                    "{} bytes; a segment map is at most {MAX_MAP_BYTES} bytes",
                    text.len()
                ),
            );
        }
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let data: Json = serde_json::from_str(text)
            .map_err(|e| Error::format(source, format!("not valid JSON: {e}")))?;
        Self::from_json(&data, source)
    }

    /// A map from the bytes of a file: UTF-8 checked first.
    pub fn parse_bytes(bytes: &[u8], source: &str) -> Result<SegmentMap> {
        let text = std::str::from_utf8(bytes).map_err(|e| {
            Error::format(
                source,
                format!(
                    "not UTF-8 text (invalid byte at offset {})",
                    e.valid_up_to()
                ),
            )
        })?;
        Self::parse(text, source)
    }

    /// `parse` of a file; an unreadable or oversized file is an error too.
    pub fn load(path: &Path) -> Result<SegmentMap> {
        let source = path.display().to_string();
        let meta = std::fs::metadata(path)
            .map_err(|e| Error::format(path, format!("cannot read: {}", io_message(&e))))?;
        if meta.is_dir() {
            return fail(&source, "cannot read: Is a directory");
        }
        if meta.len() > MAX_MAP_BYTES {
            return fail(
                &source,
                format!(
                    "{} bytes; a segment map is at most {MAX_MAP_BYTES} bytes",
                    meta.len()
                ),
            );
        }
        let bytes = std::fs::read(path)
            .map_err(|e| Error::format(path, format!("cannot read: {}", io_message(&e))))?;
        Self::parse_bytes(&bytes, &source)
    }

    /// A map from parts already split (a map built in Python, a marker
    /// set): the same checks as a file gets.
    pub fn from_parts(
        segments: Vec<(String, Vec<String>)>,
        parents: Vec<(String, String)>,
        source: &str,
    ) -> Result<SegmentMap> {
        let items: Vec<(Json, Json)> = segments
            .into_iter()
            .map(|(n, ls)| {
                (
                    Json::Str(n),
                    Json::List(ls.into_iter().map(Json::Str).collect()),
                )
            })
            .collect();
        let segments = check_segments(&items, source)?;
        let pairs = parents
            .into_iter()
            .map(|(p, c)| (Json::Str(p), Json::Str(c)))
            .collect();
        let parents = check_parents(pairs, &segments, source)?;
        Ok(SegmentMap {
            segments,
            parents,
            file: None,
            notes: None,
        })
    }

    fn from_json(data: &Json, source: &str) -> Result<SegmentMap> {
        let Json::Obj(top) = data else {
            return fail(source, "must be a JSON object");
        };
        let raw = data.get("segments");
        let rich = match raw {
            Some(Json::Obj(_)) => true,
            Some(Json::List(v)) if v.is_empty() => {
                return fail(
                    source,
                    "'segments' is an empty list: no segments (give {segment: [marker labels]})",
                );
            }
            Some(Json::List(v)) => v.iter().all(|s| matches!(s, Json::Obj(_))),
            _ => false,
        };
        if !rich {
            let items: Vec<(Json, Json)> = top
                .iter()
                .map(|(k, v)| (Json::Str(k.clone()), v.clone()))
                .collect();
            return Ok(SegmentMap {
                segments: check_segments(&items, source)?,
                ..Default::default()
            });
        }
        for key in ["segments", "parents", "file", "notes"] {
            if top.iter().filter(|(k, _)| k == key).count() > 1 {
                return fail(source, format!("{} is given twice", py_repr(key)));
            }
        }
        let items = segment_items(raw.expect("rich layout has segments"), source)?;
        let segments = check_segments(&items, source)?;
        let pairs = parent_pairs(data.get("parents"), source)?;
        let parents = check_parents(pairs, &segments, source)?;
        let text = |key: &str| -> Result<Option<String>> {
            match data.get(key) {
                None | Some(Json::Null) => Ok(None),
                Some(Json::Str(s)) => Ok(Some(s.clone())),
                Some(other) => fail(
                    source,
                    format!("{} must be a string, not {}", py_repr(key), other.repr()),
                ),
            }
        };
        Ok(SegmentMap {
            segments,
            parents,
            file: text("file")?,
            notes: text("notes")?,
        })
    }

    pub fn segment(&self, name: &str) -> Option<&[String]> {
        self.segments
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, l)| l.as_slice())
    }

    pub fn parent_of(&self, name: &str) -> Option<&str> {
        self.parents
            .iter()
            .find(|(_, c)| c == name)
            .map(|(p, _)| p.as_str())
    }

    /// Segment names, every parent before its children (otherwise in map
    /// order).
    pub fn parent_order(&self) -> Vec<String> {
        let parent: HashMap<&str, &str> = self
            .parents
            .iter()
            .map(|(p, c)| (c.as_str(), p.as_str()))
            .collect();
        let mut done: HashSet<&str> = HashSet::new();
        let mut out = Vec::new();
        for (name, _) in &self.segments {
            // Ancestors not yet placed, nearest first (no cycles: checked).
            let mut chain = vec![name.as_str()];
            while let Some(&p) = parent.get(chain.last().unwrap()) {
                if done.contains(p) || chain.contains(&p) {
                    break;
                }
                chain.push(p);
            }
            for n in chain.into_iter().rev() {
                if done.insert(n) {
                    out.push(n.to_string());
                }
            }
        }
        out
    }

    /// (missing, present): see `match_labels`.
    pub fn check_labels(&self, labels: &[String]) -> (Vec<String>, Vec<(String, Vec<String>)>) {
        match_labels(&self.segments, labels)
    }

    /// Number of labels the map lists.
    pub fn label_count(&self) -> usize {
        self.segments.iter().map(|(_, l)| l.len()).sum()
    }
}

/// The one label-matching rule of maps and marker sets: (missing, present),
/// the map's labels found in none of `labels` (in map order), and the map
/// with each found label replaced by the capture's own: the same label, or
/// else the one label whose marker part after a `Subject:` prefix is it
/// (`LASI` → `Bob:LASI`; two subjects with that marker: not found).
pub fn match_labels(
    segments: &[(String, Vec<String>)],
    labels: &[String],
) -> (Vec<String>, Vec<(String, Vec<String>)>) {
    let have: HashSet<&str> = labels.iter().map(String::as_str).collect();
    let mut by_marker: HashMap<&str, Vec<&str>> = HashMap::new();
    for lab in labels {
        if let Some(k) = lab.rfind(':') {
            by_marker.entry(&lab[k + 1..]).or_default().push(lab);
        }
    }
    let find = |lab: &str| -> Option<String> {
        if have.contains(lab) {
            return Some(lab.to_string());
        }
        match by_marker.get(lab) {
            Some(c) if c.len() == 1 => Some(c[0].to_string()),
            _ => None,
        }
    };
    let mut missing = Vec::new();
    let mut present = Vec::with_capacity(segments.len());
    for (s, ls) in segments {
        let mut got = Vec::new();
        for lab in ls {
            match find(lab) {
                Some(g) => got.push(g),
                None => missing.push(lab.clone()),
            }
        }
        present.push((s.clone(), got));
    }
    (missing, present)
}

/// (name, markers) values of the rich layout's `segments`.
fn segment_items(raw: &Json, source: &str) -> Result<Vec<(Json, Json)>> {
    match raw {
        Json::Obj(items) => Ok(items
            .iter()
            .map(|(k, v)| (Json::Str(k.clone()), v.clone()))
            .collect()),
        Json::List(list) => list
            .iter()
            .enumerate()
            .map(|(k, s)| match (s.get("name"), s.get("markers")) {
                (Some(n), Some(m)) => Ok((n.clone(), m.clone())),
                _ => fail(
                    source,
                    format!("segments[{k}] must be an object with 'name' and 'markers'"),
                ),
            })
            .collect(),
        _ => fail(
            source,
            "'segments' must map names to marker lists or list {name, markers}",
        ),
    }
}

fn check_segments(items: &[(Json, Json)], source: &str) -> Result<Vec<(String, Vec<String>)>> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    let mut owner: HashMap<String, String> = HashMap::new();
    for (name, labels) in items {
        let name = match name {
            Json::Str(s) if !s.is_empty() => s.clone(),
            other => {
                return fail(
                    source,
                    format!("segment name {} is not a non-empty string", other.repr()),
                )
            }
        };
        let q = py_repr(&name);
        if out.iter().any(|(n, _)| *n == name) {
            return fail(source, format!("segment {q} is given twice"));
        }
        let list = match labels {
            Json::List(v) if v.iter().all(|x| matches!(x, Json::Str(_))) => v,
            _ => {
                return fail(
                    source,
                    format!("segment {q}: markers must be a list of label strings"),
                )
            }
        };
        if list.is_empty() {
            return fail(source, format!("segment {q} lists no markers"));
        }
        let mut ls = Vec::with_capacity(list.len());
        for lab in list.iter().filter_map(Json::as_str) {
            if lab.is_empty() {
                return fail(source, format!("segment {q}: a marker label is empty"));
            }
            if let Some(other) = owner.get(lab) {
                let msg = if *other == name {
                    format!("segment {q} lists marker {} twice", py_repr(lab))
                } else {
                    format!(
                        "marker {} is in two segments ({} and {q})",
                        py_repr(lab),
                        py_repr(other)
                    )
                };
                return fail(source, msg);
            }
            owner.insert(lab.to_string(), name.clone());
            ls.push(lab.to_string());
        }
        out.push((name, ls));
    }
    if out.is_empty() {
        return fail(source, "no segments");
    }
    Ok(out)
}

const PARENTS_SHAPE: &str = "'parents' must be {child: parent} or a list of [parent, child] pairs";

/// (parent, child) values of `parents`, shapes checked.
fn parent_pairs(raw: Option<&Json>, source: &str) -> Result<Vec<(Json, Json)>> {
    match raw {
        None | Some(Json::Null) => Ok(Vec::new()),
        Some(Json::Obj(items)) => Ok(items
            .iter()
            .map(|(c, p)| (p.clone(), Json::Str(c.clone())))
            .collect()),
        Some(Json::List(list)) => list
            .iter()
            .map(|x| match x {
                Json::List(v) if v.len() == 2 => Ok((v[0].clone(), v[1].clone())),
                _ => fail(source, PARENTS_SHAPE),
            })
            .collect(),
        Some(_) => fail(source, PARENTS_SHAPE),
    }
}

/// (parent, child) pairs, every name a segment, one parent each, no cycle.
fn check_parents(
    pairs: Vec<(Json, Json)>,
    segments: &[(String, Vec<String>)],
    source: &str,
) -> Result<Vec<(String, String)>> {
    let names: HashSet<&str> = segments.iter().map(|(n, _)| n.as_str()).collect();
    let mut out: Vec<(String, String)> = Vec::new();
    for (p, c) in pairs {
        let mut both = Vec::with_capacity(2);
        for n in [&p, &c] {
            let Json::Str(s) = n else {
                return fail(
                    source,
                    format!("parents: segment names must be strings, not {}", n.repr()),
                );
            };
            if !names.contains(s.as_str()) {
                return fail(
                    source,
                    format!("parents name {}, which is not a segment", py_repr(s)),
                );
            }
            both.push(s.clone());
        }
        let (p, c) = (both.remove(0), both.remove(0));
        if let Some((old, _)) = out.iter().find(|(_, oc)| *oc == c) {
            return fail(
                source,
                format!(
                    "segment {} has two parents ({} and {})",
                    py_repr(&c),
                    py_repr(old),
                    py_repr(&p)
                ),
            );
        }
        out.push((p, c));
    }
    let parent: HashMap<&str, &str> = out.iter().map(|(p, c)| (c.as_str(), p.as_str())).collect();
    for (_, start) in &out {
        let mut seen: HashSet<&str> = HashSet::from([start.as_str()]);
        let mut n = parent[start.as_str()];
        while let Some(&next) = parent.get(n) {
            if !seen.insert(n) {
                return fail(
                    source,
                    format!("parents form a cycle through {}", py_repr(n)),
                );
            }
            n = next;
        }
    }
    Ok(out)
}

/// The segment map kept beside a capture, or None: `<take>.segments.json`
/// (`walk01.c3d` → `walk01.segments.json`), else `segments.json` in the
/// same folder.
pub fn find_beside(capture: &Path) -> Option<PathBuf> {
    let stem = capture.file_stem()?.to_string_lossy().into_owned();
    [
        capture.with_file_name(stem + SIDECAR_SUFFIX),
        capture.with_file_name(FOLDER_MAP),
    ]
    .into_iter()
    .find(|p| p.is_file())
}
