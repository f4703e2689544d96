//! Segment maps of standard marker sets, so that a capture made with one of
//! them fits without a map file (the auto policy tries them when the take
//! has no map of its own).
//!
//! Only segments that a set covers with at least 3 markers on one body
//! segment are listed (a rigid fit needs 3): Plug-in Gait's thigh and shank
//! carry two markers each plus a wand, so for plain Plug-in Gait only the
//! pelvis, head, thorax, feet and hands are fitted; the CGM 2.x sets add
//! thigh and tibia clusters. Labels are matched as maps match them
//! (`map::match_labels`: exactly, or through a unique `Subject:` prefix); a
//! segment lists every label that different variants of the set use for
//! its markers, and a take uses those it has.

use super::map::{match_labels, SegmentMap};
use super::policy::MIN_MARKERS;

/// A set is used only when its fitted segments hold at least this fraction
/// of the take's markers: a take that merely shares a few labels (OpenSim's
/// walking2 has Plug-in Gait's head, thorax and pelvis, 12 of its 44
/// markers) is not one.
pub const MIN_COVERAGE: f64 = 0.5;

/// The coverage rule, for segment sets here and the full-body skeletons
/// (`super::skeletons`): a set matching `covered` of a take's `total`
/// labels is the take's set when it holds `MIN_COVERAGE` of them.
pub fn covers(covered: usize, total: usize) -> bool {
    covered as f64 >= MIN_COVERAGE * total as f64
}

/// A standard marker set: its segments (`{s}` in a name and `{x}` in a
/// label stand for the side, L and R) and its joints as (child, parent).
struct MarkerSet {
    name: &'static str,
    segments: &'static [(&'static str, &'static [&'static str])],
    parents: &'static [(&'static str, &'static str)],
}

/// CGM 2.x (pyCGM2's lower limb with thigh and tibia clusters; the Vicon
/// walking01 capture in ../shared/data).
const CGM2: MarkerSet = MarkerSet {
    name: "CGM 2",
    segments: &[
        ("pelvis", &["LASI", "RASI", "LPSI", "RPSI", "SACR"]),
        (
            "{s}_thigh",
            &["{x}THI", "{x}THAP", "{x}THAD", "{x}KNE", "{x}KNM"],
        ),
        (
            "{s}_shank",
            &["{x}TIB", "{x}TIAP", "{x}TIAD", "{x}ANK", "{x}MED"],
        ),
        (
            "{s}_foot",
            &["{x}HEE", "{x}TOE", "{x}FMH", "{x}VMH", "{x}SMH"],
        ),
    ],
    parents: &[
        ("pelvis", "L_thigh"),
        ("pelvis", "R_thigh"),
        ("L_thigh", "L_shank"),
        ("R_thigh", "R_shank"),
        ("L_shank", "L_foot"),
        ("R_shank", "R_foot"),
    ],
};

/// Plug-in Gait full body, with the CMU database's variant of it (waist
/// markers LFWT/RFWT/LBWT/RBWT for the pelvis, RBAC for RBAK, MT5 on the
/// foot). The limbs between pelvis and feet, thorax and hands carry fewer
/// than 3 markers per segment: feet and hands are roots of their own.
const PLUG_IN_GAIT: MarkerSet = MarkerSet {
    name: "Plug-in Gait",
    segments: &[
        ("head", &["LFHD", "RFHD", "LBHD", "RBHD"]),
        ("thorax", &["C7", "T10", "CLAV", "STRN", "RBAK", "RBAC"]),
        (
            "pelvis",
            &[
                "LASI", "RASI", "LPSI", "RPSI", "SACR", "LFWT", "RFWT", "LBWT", "RBWT",
            ],
        ),
        ("{s}_foot", &["{x}HEE", "{x}TOE", "{x}MT5"]),
        ("{s}_hand", &["{x}WRA", "{x}WRB", "{x}FIN"]),
    ],
    parents: &[("pelvis", "thorax"), ("thorax", "head")],
};

/// The sets tried, in order (ties go to the first).
const MARKER_SETS: [MarkerSet; 2] = [CGM2, PLUG_IN_GAIT];

impl MarkerSet {
    /// The set as a map, `{s}` segments expanded into L and R.
    fn map(&self) -> SegmentMap {
        let mut segments = Vec::new();
        for (name, labels) in self.segments {
            if name.contains("{s}") {
                for s in ["L", "R"] {
                    segments.push((
                        name.replace("{s}", s),
                        labels.iter().map(|l| l.replace("{x}", s)).collect(),
                    ));
                }
            } else {
                segments.push((
                    name.to_string(),
                    labels.iter().map(|l| l.to_string()).collect(),
                ));
            }
        }
        let parents = self
            .parents
            .iter()
            .map(|(p, c)| (p.to_string(), c.to_string()))
            .collect();
        SegmentMap {
            segments,
            parents,
            file: None,
            notes: None,
        }
    }
}

/// Names of the standard sets, in the order they are tried.
pub fn names() -> Vec<&'static str> {
    MARKER_SETS.iter().map(|m| m.name).collect()
}

/// The whole segment map of a standard set by name (all variants' labels).
pub fn set_map(name: &str) -> Option<SegmentMap> {
    MARKER_SETS
        .iter()
        .find(|m| m.name == name)
        .map(MarkerSet::map)
}

/// The standard marker set that best covers `labels`: (name, map restricted
/// to the segments with at least `MIN_MARKERS` of its markers present, with
/// the take's own labels), or None when no set gives 2 such segments
/// holding `MIN_COVERAGE` of the labels. Ties go to the set listed first.
/// The set's joints come along where both segments are present; a segment
/// whose parent is missing becomes a root of its own (the skeleton is then
/// a forest) rather than being joined to a segment it does not articulate
/// with.
pub fn match_set(labels: &[String]) -> Option<(&'static str, SegmentMap)> {
    let mut best: Option<(&'static str, SegmentMap)> = None;
    for ms in &MARKER_SETS {
        let full = ms.map();
        let (_, present) = match_labels(&full.segments, labels);
        let segs: Vec<(String, Vec<String>)> = present
            .into_iter()
            .filter(|(_, ls)| ls.len() >= MIN_MARKERS)
            .collect();
        let covered: usize = segs.iter().map(|(_, l)| l.len()).sum();
        if segs.len() < 2 || !covers(covered, labels.len()) {
            continue;
        }
        if best
            .as_ref()
            .map_or(true, |(_, b)| segs.len() > b.segments.len())
        {
            let has = |n: &str| segs.iter().any(|(s, _)| s == n);
            let parents = full
                .parents
                .iter()
                .filter(|(p, c)| has(p) && has(c))
                .cloned()
                .collect();
            best = Some((
                ms.name,
                SegmentMap {
                    segments: segs,
                    parents,
                    file: None,
                    notes: None,
                },
            ));
        }
    }
    best
}
