//! Full-body marker-set skeletons (issue #17): the standard sets as
//! complete trees of bones, resolved against a take's labels into a
//! `BodySpec` for the whole-body solver.
//!
//! Unlike `marker_sets` (segments of ≥ 3 markers for per-segment rigid
//! fits), every bone of a set is kept here, even with 1–2 markers: the
//! solver places such a bone from its parent's joint and its children.
//! The sets (`SETS`), all on the tree `FULL_BODY` (CGM 2: its pelvis and
//! legs):
//!
//! - **Plug-in Gait** full body (39 markers): pelvis LASI RASI LPSI RPSI
//!   (or SACR); thorax C7 T10 CLAV STRN RBAK; head L/R FHD BHD; thigh THI
//!   KNE; shank TIB ANK; foot HEE TOE; upper arm SHO UPA ELB; forearm FRM
//!   WRA WRB; hand FIN. Thigh and shank plates TH1–TH4 and TB1–TB4 (as in
//!   OpenSim's walking2 take and `synth::humanoid`'s clusters) are taken as
//!   variants of THI and TIB.
//! - **CMU** (the CMU database's 41-marker variant): pelvis LFWT RFWT LBWT
//!   RBWT, RBAC for RBAK, SHN for TIB, MT5 on the foot.
//! - **CGM 2** lower limb (pyCGM2; the Vicon walking01 take): pelvis, thigh
//!   THI THAP THAD KNE (KNM), shank TIB TIAP TIAD ANK (MED), foot HEE TOE
//!   FMH VMH (SMH); labels in parentheses are optional variants.
//!
//! **Joint markers** are attached to one bone, the proximal one: KNE (and
//! KNM) → thigh, ANK (and MED) → shank, ELB → upper arm, WRA/WRB →
//! forearm; so the hand has FIN alone. SHO (the acromion) → upper arm:
//! there is no scapula bone, and the acromion keeps its distance to the
//! humeral head, while the thorax would see it move with every shrug.
//! Joint models follow the anatomy (`FULL_BODY`): hips, shoulders, spine,
//! neck, ankles and wrists spherical; knees and elbows `Hinge2`.
//!
//! **A set matched in part**: a bone with none of its markers in the take
//! is left out with a warning naming it when no bone below it has markers
//! (a take without hand markers has no hands); it is an error, naming the
//! bone and the child that needs it, when a bone below it has markers (the
//! tree cannot connect). Labels of a kept bone missing from the take and
//! take labels on no bone are warned about too. Markers never present in
//! the take count as absent.
//!
//! **Segment maps** (`from_map`): a map's segments and parents become
//! bones of one tree with `JointModel::Auto` (the root free), under the
//! same rule; a map giving several trees is an error.
//!
//! **Auto-detection** (`detect`): the set matching the most of the take's
//! present labels, if it holds `marker_sets::MIN_COVERAGE` of them
//! (`marker_sets::covers`, the segment sets' rule) on at least 2 bones;
//! ties go to the set leaving fewer bones out, then to the first listed.
//! Measured on the shared takes (`tests/body_skeletons.rs`): CMU 01_01 →
//! CMU, 15 bones of 1–5 markers, 41 of its 42 labels (RBAC-1, the
//! duplicate, on no bone); Vicon walking01 → CGM 2, 7 bones of 4 markers,
//! 28 of its 30 present labels (two CGM 2.4 model outputs on no bone);
//! OpenSim walking2 → Plug-in Gait in part, 24 of 44 labels on 7 bones,
//! feet and arms (8 bones) left out and named; the other 7 shared takes
//! follow no set.

use super::map::{match_labels, SegmentMap};
use super::marker_sets::covers;
use crate::error::{Error, Result};
use crate::kinematic::{BodySpec, BoneSpec, JointModel};
use std::collections::{HashMap, HashSet};

/// The anatomical full-body tree every full-body set and the synthetic
/// humanoid (`crate::synth::humanoid`) use: (bone, parent, joint model),
/// parents first. Hips, shoulders, the spine (pelvis–thorax), neck, ankles
/// and wrists are spherical; knees and elbows flexion plus one more
/// rotation (`Hinge2`: the knee's axial rotation, the forearm's
/// pronation).
pub const FULL_BODY: [(&str, Option<&str>, JointModel); 15] = [
    ("pelvis", None, JointModel::Free),
    ("thorax", Some("pelvis"), JointModel::Spherical),
    ("head", Some("thorax"), JointModel::Spherical),
    ("L_thigh", Some("pelvis"), JointModel::Spherical),
    ("L_shank", Some("L_thigh"), JointModel::Hinge2),
    ("L_foot", Some("L_shank"), JointModel::Spherical),
    ("R_thigh", Some("pelvis"), JointModel::Spherical),
    ("R_shank", Some("R_thigh"), JointModel::Hinge2),
    ("R_foot", Some("R_shank"), JointModel::Spherical),
    ("L_upper_arm", Some("thorax"), JointModel::Spherical),
    ("L_forearm", Some("L_upper_arm"), JointModel::Hinge2),
    ("L_hand", Some("L_forearm"), JointModel::Spherical),
    ("R_upper_arm", Some("thorax"), JointModel::Spherical),
    ("R_forearm", Some("R_upper_arm"), JointModel::Hinge2),
    ("R_hand", Some("R_forearm"), JointModel::Spherical),
];

/// One bone of a set: its name (`{s}`: the side, L or R, as in
/// `FULL_BODY`), the set's labels for it (`{x}`: the side) and optional
/// variants (never reported missing).
struct SetBone {
    bone: &'static str,
    labels: &'static [&'static str],
    variants: &'static [&'static str],
}

const fn b(
    bone: &'static str,
    labels: &'static [&'static str],
    variants: &'static [&'static str],
) -> SetBone {
    SetBone {
        bone,
        labels,
        variants,
    }
}

/// A full-body marker set: its bones in `FULL_BODY` order.
pub struct SkeletonSet {
    pub name: &'static str,
    bones: &'static [SetBone],
}

const HEAD: SetBone = b("head", &["LFHD", "RFHD", "LBHD", "RBHD"], &[]);
const HAND: SetBone = b("{s}_hand", &["{x}FIN"], &[]);
const UPPER_ARM: SetBone = b("{s}_upper_arm", &["{x}SHO", "{x}UPA", "{x}ELB"], &[]);
const FOREARM: SetBone = b("{s}_forearm", &["{x}FRM", "{x}WRA", "{x}WRB"], &[]);

/// The sets, in the order ties go.
pub const SETS: [SkeletonSet; 3] = [
    SkeletonSet {
        name: "Plug-in Gait",
        bones: &[
            b("pelvis", &["LASI", "RASI", "LPSI", "RPSI"], &["SACR"]),
            b("thorax", &["C7", "T10", "CLAV", "STRN", "RBAK"], &[]),
            HEAD,
            b(
                "{s}_thigh",
                &["{x}THI", "{x}KNE"],
                &["{x}TH1", "{x}TH2", "{x}TH3", "{x}TH4"],
            ),
            b(
                "{s}_shank",
                &["{x}TIB", "{x}ANK"],
                &["{x}TB1", "{x}TB2", "{x}TB3", "{x}TB4"],
            ),
            b("{s}_foot", &["{x}HEE", "{x}TOE"], &[]),
            UPPER_ARM,
            FOREARM,
            HAND,
        ],
    },
    SkeletonSet {
        name: "CMU",
        bones: &[
            b("pelvis", &["LFWT", "RFWT", "LBWT", "RBWT"], &[]),
            b("thorax", &["C7", "T10", "CLAV", "STRN", "RBAC"], &[]),
            HEAD,
            b("{s}_thigh", &["{x}THI", "{x}KNE"], &[]),
            b("{s}_shank", &["{x}SHN", "{x}ANK"], &[]),
            b("{s}_foot", &["{x}HEE", "{x}TOE", "{x}MT5"], &[]),
            UPPER_ARM,
            FOREARM,
            HAND,
        ],
    },
    SkeletonSet {
        name: "CGM 2",
        bones: &[
            b("pelvis", &["LASI", "RASI", "LPSI", "RPSI"], &["SACR"]),
            b(
                "{s}_thigh",
                &["{x}THI", "{x}THAP", "{x}THAD", "{x}KNE"],
                &["{x}KNM"],
            ),
            b(
                "{s}_shank",
                &["{x}TIB", "{x}TIAP", "{x}TIAD", "{x}ANK"],
                &["{x}MED"],
            ),
            b(
                "{s}_foot",
                &["{x}HEE", "{x}TOE", "{x}FMH", "{x}VMH"],
                &["{x}SMH"],
            ),
        ],
    },
];

/// Names of the full-body sets, in the order ties go.
pub fn names() -> Vec<&'static str> {
    SETS.iter().map(|s| s.name).collect()
}

/// A set by name (any case).
pub fn set(name: &str) -> Result<&'static SkeletonSet> {
    SETS.iter()
        .find(|s| s.name.eq_ignore_ascii_case(name))
        .ok_or_else(|| {
            Error::invalid(format!(
                "unknown full-body marker set {name:?}: one of {} (or auto)",
                names().join(", ")
            ))
        })
}

/// A take's body as resolved against a set or a map.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyResolution {
    /// `marker set CMU`, or the map's name.
    pub source: String,
    pub spec: BodySpec,
    /// Bones of the set or map left out, having no marker in the take.
    pub dropped: Vec<String>,
    /// (label, bone) of the set's labels of kept bones not in the take.
    pub missing: Vec<(String, String)>,
    /// Present labels of the take on no bone.
    pub unassigned: Vec<String>,
    pub warnings: Vec<String>,
}

/// A bone before pruning: `labels` its set's or map's labels (variants
/// excluded), `columns` the take's columns found for it.
struct Candidate {
    name: String,
    parent: Option<usize>,
    joint: JointModel,
    labels: Vec<String>,
    columns: Vec<usize>,
}

impl SkeletonSet {
    /// The set's bones in `FULL_BODY` order, `{s}` and `{x}` expanded:
    /// (bone, labels, variants).
    fn expanded(&self) -> Vec<(String, Vec<String>, Vec<String>)> {
        FULL_BODY
            .iter()
            .filter_map(|(name, _, _)| {
                let (x, template) = match name.split_once('_') {
                    Some((s @ ("L" | "R"), rest)) => (s, format!("{{s}}_{rest}")),
                    _ => ("", name.to_string()),
                };
                let sb = self.bones.iter().find(|sb| sb.bone == template)?;
                let side = |ls: &[&str]| ls.iter().map(|l| l.replace("{x}", x)).collect();
                Some((name.to_string(), side(sb.labels), side(sb.variants)))
            })
            .collect()
    }

    /// Candidates of this set against the take's present labels.
    fn candidates(&self, take: &Take) -> Vec<Candidate> {
        let bones = self.expanded();
        let names: Vec<String> = bones.iter().map(|(n, _, _)| n.clone()).collect();
        let groups: Vec<(String, Vec<String>)> = bones
            .iter()
            .map(|(n, ls, vs)| (n.clone(), ls.iter().chain(vs).cloned().collect()))
            .collect();
        let found = take.columns(&groups);
        bones
            .into_iter()
            .zip(found)
            .map(|((name, labels, _), columns)| {
                let (_, parent, joint) = FULL_BODY
                    .iter()
                    .find(|(f, _, _)| *f == name)
                    .expect("set bones are FULL_BODY bones");
                Candidate {
                    parent: parent.and_then(|p| names.iter().position(|n| *n == p)),
                    joint: *joint,
                    name,
                    labels,
                    columns,
                }
            })
            .collect()
    }
}

/// A take's labels, with those never present set aside.
struct Take<'a> {
    labels: &'a [String],
    seen: Vec<bool>,
    present: Vec<String>,
    column: HashMap<&'a str, usize>,
}

impl<'a> Take<'a> {
    fn new(labels: &'a [String], present: Option<&[bool]>) -> Result<Take<'a>> {
        if let Some(p) = present {
            if p.len() != labels.len() {
                return Err(Error::invalid(format!(
                    "{} presence flags for {} labels",
                    p.len(),
                    labels.len()
                )));
            }
        }
        let seen = |i: usize| present.map_or(true, |p| p[i]);
        let mut column = HashMap::new();
        for (i, l) in labels.iter().enumerate().filter(|(i, _)| seen(*i)) {
            column.entry(l.as_str()).or_insert(i);
        }
        let present = (0..labels.len())
            .filter(|&i| seen(i))
            .map(|i| labels[i].clone())
            .collect();
        Ok(Take {
            labels,
            seen: (0..labels.len()).map(seen).collect(),
            present,
            column,
        })
    }

    /// Per group, the columns of its labels found in the take, in column
    /// order (`map::match_labels`: exactly or through a unique `Subject:`
    /// prefix).
    fn columns(&self, groups: &[(String, Vec<String>)]) -> Vec<Vec<usize>> {
        let (_, found) = match_labels(groups, &self.present);
        found
            .into_iter()
            .map(|(_, ls)| {
                let mut cols: Vec<usize> = ls.iter().map(|l| self.column[l.as_str()]).collect();
                cols.sort_unstable();
                cols
            })
            .collect()
    }

    /// Whether the take has `label` (as `columns` matches it).
    fn has(&self, label: &str) -> bool {
        let one = [(String::new(), vec![label.to_string()])];
        !self.columns(&one)[0].is_empty()
    }
}

/// Bones kept (those with markers, and their ancestors) or the error of a
/// bone without markers that a bone below it needs.
fn keep(source: &str, cands: &[Candidate]) -> Result<Vec<bool>> {
    let mut below = vec![false; cands.len()];
    for (i, c) in cands.iter().enumerate().rev() {
        below[i] |= !c.columns.is_empty();
        if let (true, Some(p)) = (below[i], c.parent) {
            below[p] = true;
        }
    }
    if let Some(i) = (0..cands.len()).find(|&i| below[i] && cands[i].columns.is_empty()) {
        let child = (0..cands.len())
            .find(|&c| below[c] && cands[c].parent == Some(i))
            .map_or(String::new(), |c| cands[c].name.clone());
        return Err(Error::invalid(format!(
            "{source}: bone '{}' has none of its markers ({}) in the take, but '{child}' below \
             it has: the tree cannot connect without it (label its markers, or give a segment \
             map without it)",
            cands[i].name,
            cands[i].labels.join(", ")
        )));
    }
    if !below.iter().any(|&k| k) {
        return Err(Error::invalid(format!(
            "{source}: none of its labels is a marker of the take"
        )));
    }
    let roots: Vec<&str> = (0..cands.len())
        .filter(|&i| below[i] && cands[i].parent.is_none())
        .map(|i| cands[i].name.as_str())
        .collect();
    if roots.len() > 1 {
        return Err(Error::invalid(format!(
            "{source}: {} separate trees (roots {}): a body is one tree; give parents so that \
             every segment but one has a parent",
            roots.len(),
            roots.join(", ")
        )));
    }
    Ok(below)
}

/// The body of the kept candidates (`keep`), the rest reported.
fn prune(source: &str, cands: Vec<Candidate>, take: &Take) -> Result<BodyResolution> {
    let kept = keep(source, &cands)?;
    let mut index = vec![None; cands.len()];
    let mut bones = Vec::new();
    let (mut dropped, mut missing) = (Vec::new(), Vec::new());
    for (i, c) in cands.into_iter().enumerate() {
        if !kept[i] {
            dropped.push((c.name, c.labels));
            continue;
        }
        for l in c.labels.iter().filter(|l| !take.has(l)) {
            missing.push((l.clone(), c.name.clone()));
        }
        index[i] = Some(bones.len());
        bones.push(BoneSpec {
            parent: c.parent.and_then(|p| index[p]),
            name: c.name,
            joint: c.joint,
            markers: c.columns,
        });
    }
    let spec = BodySpec {
        bones,
        labels: take.labels.to_vec(),
    };
    spec.validate()?;
    let used: HashSet<usize> = spec.bones.iter().flat_map(|b| b.markers.clone()).collect();
    let unassigned = (0..take.labels.len())
        .filter(|c| take.seen[*c] && !used.contains(c))
        .map(|c| take.labels[c].clone())
        .collect();
    let mut out = BodyResolution {
        source: source.to_string(),
        spec,
        dropped: dropped.iter().map(|(n, _)| n.clone()).collect(),
        missing,
        unassigned,
        warnings: Vec::new(),
    };
    out.warnings = warnings(&out, &dropped);
    Ok(out)
}

/// One warning per kind: bones left out, set labels missing, take labels
/// on no bone.
fn warnings(r: &BodyResolution, dropped: &[(String, Vec<String>)]) -> Vec<String> {
    let mut w = Vec::new();
    let s = &r.source;
    if !dropped.is_empty() {
        let list: Vec<String> = dropped
            .iter()
            .map(|(n, ls)| format!("{n} ({})", ls.join(", ")))
            .collect();
        w.push(format!(
            "{s}: {} bone(s) left out, none of their markers being in the take: {}",
            dropped.len(),
            list.join("; ")
        ));
    }
    if !r.missing.is_empty() {
        let list: Vec<String> = r
            .missing
            .iter()
            .map(|(l, b)| format!("{l} ({b})"))
            .collect();
        w.push(format!(
            "{s}: {} label(s) not in the take: {}",
            list.len(),
            list.join(", ")
        ));
    }
    if !r.unassigned.is_empty() {
        w.push(format!(
            "{s}: {} marker(s) of the take on no bone: {}",
            r.unassigned.len(),
            r.unassigned.join(", ")
        ));
    }
    w
}

/// The body of `labels` (`present[i]`: column i is seen in some frame;
/// None: all are) by the full-body set `name` (module docs).
pub fn resolve_set(
    name: &str,
    labels: &[String],
    present: Option<&[bool]>,
) -> Result<BodyResolution> {
    let set = set(name)?;
    let take = Take::new(labels, present)?;
    prune(
        &format!("marker set {}", set.name),
        set.candidates(&take),
        &take,
    )
}

/// The full-body set a take follows (module docs), or None.
pub fn detect(labels: &[String], present: Option<&[bool]>) -> Result<Option<&'static str>> {
    let take = Take::new(labels, present)?;
    let mut best: Option<(usize, usize, &'static str)> = None;
    for set in &SETS {
        let cands = set.candidates(&take);
        let covered: usize = cands.iter().map(|c| c.columns.len()).sum();
        let empty = cands.iter().filter(|c| c.columns.is_empty()).count();
        let with = cands.len() - empty;
        if with < 2 || !covers(covered, take.present.len()) {
            continue;
        }
        if best.map_or(true, |(c, e, _)| {
            (covered, std::cmp::Reverse(empty)) > (c, std::cmp::Reverse(e))
        }) {
            best = Some((covered, empty, set.name));
        }
    }
    Ok(best.map(|(_, _, n)| n))
}

/// The body of a segment map (`source` names it): its segments as bones,
/// parents first, with `JointModel::Auto` (the root `Free`), under the
/// rule of the module docs.
pub fn from_map(
    map: &SegmentMap,
    source: &str,
    labels: &[String],
    present: Option<&[bool]>,
) -> Result<BodyResolution> {
    let take = Take::new(labels, present)?;
    let order = map.parent_order();
    let groups: Vec<(String, Vec<String>)> = order
        .iter()
        .map(|n| (n.clone(), map.segment(n).unwrap_or_default().to_vec()))
        .collect();
    let found = take.columns(&groups);
    let cands = groups
        .into_iter()
        .zip(found)
        .map(|((name, labels), columns)| {
            let parent = map
                .parent_of(&name)
                .and_then(|p| order.iter().position(|o| o == p));
            Candidate {
                joint: if parent.is_none() {
                    JointModel::Free
                } else {
                    JointModel::Auto
                },
                parent,
                name,
                labels,
                columns,
            }
        })
        .collect();
    prune(source, cands, &take)
}

/// Where a take's body comes from.
#[derive(Clone, Copy, Debug)]
pub enum BodySource<'a> {
    /// The full-body set the labels follow (`detect`).
    Auto,
    /// A full-body set by name.
    Set(&'a str),
    /// A segment map and the name it is reported by.
    Map(&'a SegmentMap, &'a str),
}

/// The body of a take with `labels` from `source`; for `Auto`, an error
/// naming the sets when none matches.
pub fn resolve(
    labels: &[String],
    present: Option<&[bool]>,
    source: BodySource,
) -> Result<BodyResolution> {
    match source {
        BodySource::Set(name) => resolve_set(name, labels, present),
        BodySource::Map(map, name) => from_map(map, name, labels, present),
        BodySource::Auto => match detect(labels, present)? {
            Some(name) => resolve_set(name, labels, present),
            None => Err(Error::invalid(format!(
                "no full-body marker set matches the take's labels: {} each cover less than \
                 half of its markers on 2 bones or more; give a segment map (segments and \
                 parents)",
                names().join(", ")
            ))),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::humanoid::{synthetic_humanoid, HumanoidOptions};

    fn humanoid_labels(clusters: bool) -> (Vec<String>, BodySpec) {
        let h = synthetic_humanoid(&HumanoidOptions {
            frames: 10,
            gaps: 0,
            clusters,
            ..Default::default()
        })
        .unwrap();
        (h.labels, h.spec)
    }

    fn without(labels: &[String], gone: &[&str]) -> Vec<String> {
        labels
            .iter()
            .filter(|l| !gone.contains(&l.as_str()))
            .cloned()
            .collect()
    }

    /// The generator's labels resolve to the generator's own body: one
    /// tree, one rule.
    #[test]
    fn synthetic_humanoid_resolves_to_its_own_spec() {
        for clusters in [false, true] {
            let (labels, spec) = humanoid_labels(clusters);
            assert_eq!(detect(&labels, None).unwrap(), Some("Plug-in Gait"));
            let r = resolve(&labels, None, BodySource::Auto).unwrap();
            assert_eq!(r.spec, spec, "clusters {clusters}");
            assert!(r.dropped.is_empty() && r.unassigned.is_empty());
            if clusters {
                let gone: Vec<&str> = r.missing.iter().map(|(l, _)| l.as_str()).collect();
                assert_eq!(gone, ["LTHI", "LTIB", "RTHI", "RTIB"]);
                assert!(r.warnings[0].contains("LTHI (L_thigh)"), "{:?}", r.warnings);
            } else {
                assert!(r.warnings.is_empty(), "{:?}", r.warnings);
            }
        }
    }

    #[test]
    fn a_limb_without_markers_is_left_out_with_a_warning_naming_it() {
        let (labels, _) = humanoid_labels(false);
        let take = without(&labels, &["LFIN", "RFIN"]);
        let r = resolve(&take, None, BodySource::Auto).unwrap();
        assert_eq!(r.spec.bones.len(), 13);
        assert_eq!(r.dropped, ["L_hand", "R_hand"]);
        assert!(r
            .warnings
            .iter()
            .any(|w| w.contains("L_hand (LFIN)") && w.contains("R_hand (RFIN)")));
        // The same when the markers are there but never seen.
        let present: Vec<bool> = labels.iter().map(|l| l != "LFIN").collect();
        let r = resolve(&labels, Some(&present), BodySource::Auto).unwrap();
        assert_eq!(r.dropped, ["L_hand"]);
        assert!(
            r.unassigned.is_empty(),
            "a never-present label is not unassigned"
        );
    }

    #[test]
    fn a_bone_without_markers_between_bones_with_markers_is_an_error() {
        let (labels, _) = humanoid_labels(false);
        let take = without(&labels, &["LTHI", "LKNE"]);
        let e = resolve(&take, None, BodySource::Auto)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'L_thigh'") && e.contains("'L_shank'") && e.contains("cannot connect"),
            "{e}"
        );
        // CMU's pelvis labels are not Plug-in Gait's: the root is missing.
        let e = resolve(&labels, None, BodySource::Set("cmu"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("'pelvis'") && e.contains("LFWT"), "{e}");
    }

    #[test]
    fn labels_of_no_set_and_unknown_sets_are_errors_naming_the_sets() {
        let labels: Vec<String> = ["A1", "A2", "A3", "LASI"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(detect(&labels, None).unwrap(), None);
        let e = resolve(&labels, None, BodySource::Auto)
            .unwrap_err()
            .to_string();
        assert!(e.contains("Plug-in Gait, CMU, CGM 2"), "{e}");
        let e = resolve(&labels, None, BodySource::Set("Helen Hayes"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"Helen Hayes\"") && e.contains("CMU"), "{e}");
        // Half of the labels foreign: the set no longer covers the take.
        let (mut pig, _) = humanoid_labels(false);
        pig.extend((0..40).map(|k| format!("X{k}")));
        assert_eq!(detect(&pig, None).unwrap(), None);
        let e = detect(&pig, Some(&[true])).unwrap_err().to_string();
        assert!(e.contains("1 presence flags for 79 labels"), "{e}");
    }

    #[test]
    fn subject_prefixes_and_extra_labels() {
        let (labels, spec) = humanoid_labels(false);
        let mut take: Vec<String> = labels.iter().map(|l| format!("Jo:{l}")).collect();
        take.push("Jo:EXTRA".into());
        let r = resolve(&take, None, BodySource::Set("plug-in gait")).unwrap();
        assert_eq!(r.spec.bones, spec.bones);
        assert_eq!(r.unassigned, ["Jo:EXTRA"]);
        assert!(r
            .warnings
            .iter()
            .any(|w| w.contains("on no bone: Jo:EXTRA")));
    }

    fn map(segments: &[(&str, &[&str])], parents: &[(&str, &str)]) -> SegmentMap {
        let s = segments
            .iter()
            .map(|(n, ls)| (n.to_string(), ls.iter().map(|l| l.to_string()).collect()))
            .collect();
        let p = parents
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        SegmentMap::from_parts(s, p, "test map").unwrap()
    }

    #[test]
    fn a_segment_map_gives_a_tree_of_auto_joints() {
        let labels: Vec<String> = ["a1", "a2", "b1", "c1", "c2", "c3"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let m = map(
            &[
                ("arm", &["b1"]),
                ("trunk", &["a1", "a2"]),
                ("hand", &["c1", "c2", "c3"]),
                ("tail", &["t1"]),
            ],
            &[("trunk", "arm"), ("arm", "hand"), ("trunk", "tail")],
        );
        let r = resolve(&labels, None, BodySource::Map(&m, "test map")).unwrap();
        let names: Vec<&str> = r.spec.bones.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["trunk", "arm", "hand"]);
        let joints: Vec<JointModel> = r.spec.bones.iter().map(|b| b.joint).collect();
        assert_eq!(
            joints,
            [JointModel::Free, JointModel::Auto, JointModel::Auto]
        );
        assert_eq!(r.spec.bones[2].parent, Some(1));
        assert_eq!(r.spec.bones[2].markers, [3, 4, 5]);
        assert_eq!(r.dropped, ["tail"]);
        assert!(r.warnings[0].contains("tail (t1)"), "{:?}", r.warnings);
        // Without the parent of the hand: two trees.
        let forest = map(&[("trunk", &["a1", "a2"]), ("hand", &["c1", "c2"])], &[]);
        let e = from_map(&forest, "test map", &labels, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 separate trees (roots trunk, hand)"), "{e}");
    }
}
