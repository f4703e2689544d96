//! Joint centres placed from joint markers (issue #17): where the motion
//! does not determine a joint centre (a bone with 1–2 markers, no SCoRE),
//! the initialisation (`init`) places it from the markers that sit on the
//! joint, by the conventional gait model's rules, and the fit holds it
//! there by the weak marker prior (`ArticulatedOptions::marker_prior_weight`).
//!
//! **Joint markers** by label (Plug-in Gait and its CMU variant, CGM 2;
//! side letter L/R first, a subject prefix `name:` ignored): knee KNE
//! (lateral epicondyle) and KNM (medial), ankle ANK (lateral malleolus)
//! and MED (medial), elbow ELB (lateral epicondyle), wrist WRA and WRB
//! (the wrist bar's radial and ulnar ends). The joint marker of a bone is
//! its parent's marker nearest to the bone's markers (`init`).
//!
//! **Rules.**
//! - Both ends present (KNE + KNM, ANK + MED, WRA + WRB): the centre is
//!   their midpoint (Plug-in Gait's wrist centre; the medial-marker
//!   variants of the knee and ankle).
//! - One lateral marker (KNE, ANK, ELB): Plug-in Gait puts the centre
//!   medially of it by (joint width + marker diameter)/2 along the joint's
//!   flexion axis (Plug-in Gait Reference Guide, Vicon 2016: the "chord"
//!   construction with the subject's measured knee, ankle and elbow
//!   widths). There are no subject measurements here, so the width is an
//!   anthropometric proportion of the parent's segment length L (the
//!   distance from the parent's proximal centre to the joint marker):
//!   adult bony breadths of about 0.055 H (knee, femoral bicondylar),
//!   0.041 H (ankle, bimalleolar) and 0.040 H (elbow, humeral
//!   biepicondylar) for a stature H (typical survey means, ≈ 97, 72 and
//!   70 mm at H = 1.75 m; the subject-to-subject spread is ±10–15 %, so
//!   the result is a prior, not a measurement) over the segment
//!   proportions of Winter (2009, *Biomechanics and Motor Control of Human
//!   Movement*, Fig. 4.1, after Drillis & Contini 1966): thigh 0.245 H,
//!   shank 0.246 H, upper arm 0.186 H. Hence width = `WIDTH_OF_LENGTH` ×
//!   L: knee 0.224, ankle 0.167, elbow 0.215; marker diameter 14 mm
//!   (Plug-in Gait's default). The flexion axis is the child's hinge axis
//!   (knee, elbow) or the parent's (ankle: the shank's knee axis, the
//!   malleoli being near parallel to it); "medially" is the sign along it
//!   toward the root's origin (the body's midline) across the parent's
//!   long axis (the component of marker → root along the parent's origin →
//!   marker removed: that component is the larger, and with an axis a few
//!   tens of degrees off it gave the wrong side, measured on seeds 1 and 8
//!   of the humanoid, the right knee 105 mm off). No axis: no offset.
//! - **The chord.** The offset is not taken along the fitted axis as it
//!   is, but as Plug-in Gait's chord function does: in the plane of the
//!   parent's proximal centre and the axis, with the marker's offset
//!   square to the segment's line from that centre to the joint centre
//!   (c − m ⟂ o − c, |c − m| = (width + marker)/2; `chord`). So only the
//!   axis's part square to the segment sets the direction, and the
//!   centre sits at the marker's level along the segment (a lateral
//!   epicondyle or malleolus on the flexion axis). Taken along the axis
//!   as fitted, a hinge axis 15–25° off the true one (common on a walk:
//!   `init`'s docs) put the centre 15–25 mm up or down the segment, which
//!   went straight into the bone lengths. Measured 22 Dec 2026, along
//!   the axis → chord: synthetic humanoid (`examples/humanoid_fit`, seeds
//!   1–10) knees 17.4 / 15.4 → 11.0 / 7.9 mm (L / R mean), ankles 10.7 /
//!   11.2 → 8.4 / 10.4, mean centre over the 14 joints 7.8 → 6.5 mm, worst
//!   centre per seed 22.1 → 15.2 mm (largest 30.7 → 21.1), worst bone
//!   length per seed 5.16 → 4.05 % (thighs −7.1…+6.0 → −3.0…+3.2 %), bone
//!   pose 1.45° / 2.16 → 1.44° / 2.14 mm; Vicon CGM walk against CGM
//!   2.4's centres (`tests/body_cgm.rs`) knees 30.3 / 32.9 → 29.3 / 32.6
//!   mm, ankles 8.4 / 8.7 → 7.6 / 8.1; CMU 01_01 shanks 486 / 465 → 460 /
//!   458 mm (the markers' KNE–ANK 429 / 432) and its fit converges sooner
//!   (coarse 151 + full 20 → 119 + 16 iterations). The elbows of the
//!   humanoid come from SCoRE and do not use the rule (unchanged).
//!
//! - **Measured widths.** Where the subject's knee, ankle or elbow width
//!   was measured (`JointWidths`: Plug-in Gait's `LKneeWidth`, ...; Vicon
//!   Nexus stores them in a C3D's PROCESSING group, `Capture::subject`),
//!   it replaces the proportion, as in Plug-in Gait itself. Measured 22
//!   Dec 2026 on the Vicon CGM walk (knee widths 102 / 101 mm, ankles 72 /
//!   72; `tests/body_cgm.rs`): knees
//!   16.2 / 16.9 → 13.6 / 15.6 mm from CGM 2.4's, ankles 6.7 / 7.4 → 6.5 /
//!   7.0, hips unchanged to 0.2 mm.
//!
//! **Shoulder** (SHO, the acromion marker; on the upper arm, not its
//! parent: `segments::skeletons`). Rab, Petuskey & Bagley (2002, "A method
//! for determination of upper extremity kinematics", *Gait & Posture* 15,
//! 113–119) place the glenohumeral centre below the acromion marker by
//! 17 % of the acromion–elbow marker distance (`SHOULDER_DROP_OF_ARM`);
//! "below" here is Plug-in Gait's thorax axis, midpoint(C7, CLAV) −
//! midpoint(T10, STRN) (`thorax_up`), and SHO is its mean position in the
//! thorax's track, the SHO–ELB distance its mean over frames. Plug-in
//! Gait's own construction (the centre offset from SHO by the measured
//! shoulder offset plus the marker radius) needs a subject measurement
//! that a take does not carry; Rab's proportion is a population rule, like
//! the widths above (≈ 60 mm on CMU 01_01's arms: SHO–ELB 355.5 / 372.4
//! mm). `init` uses it only where SCoRE does not fix the shoulder (its
//! docs, "the shoulder").
//!
//! Measured on the synthetic humanoid (`examples/humanoid_fit`, 18 Dec
//! 2026): see `init`'s docs.

use crate::kinematic::skeleton::BodySpec;
use nalgebra::Vector3;

/// Plug-in Gait's default marker diameter (mm).
pub const MARKER_DIAMETER_MM: f64 = 14.0;

/// The joint a joint marker sits on, and on which side of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointMarker {
    KneeLateral,
    KneeMedial,
    AnkleLateral,
    AnkleMedial,
    ElbowLateral,
    WristRadial,
    WristUlnar,
}

impl JointMarker {
    /// The marker on the joint's other side, if the set has one.
    pub fn partner(self) -> Option<JointMarker> {
        use JointMarker::*;
        match self {
            KneeLateral => Some(KneeMedial),
            KneeMedial => Some(KneeLateral),
            AnkleLateral => Some(AnkleMedial),
            AnkleMedial => Some(AnkleLateral),
            WristRadial => Some(WristUlnar),
            WristUlnar => Some(WristRadial),
            ElbowLateral => None,
        }
    }
    /// Joint width over the parent's segment length (module docs), for a
    /// lateral marker alone.
    pub fn width_of_length(self) -> Option<f64> {
        match self {
            JointMarker::KneeLateral => Some(WIDTH_OF_LENGTH[0]),
            JointMarker::AnkleLateral => Some(WIDTH_OF_LENGTH[1]),
            JointMarker::ElbowLateral => Some(WIDTH_OF_LENGTH[2]),
            _ => None,
        }
    }
    /// Whether a knee centre from SCoRE/SARA takes its position along the
    /// flexion axis from this marker's rule (`init`, pass two). SARA's
    /// axial position is only its minimum-norm point, and a knee's
    /// secondary rotations are too small for the hinge2 fit to fix it: on
    /// the Vicon CGM walk the fitted knees sat 59.9 / 54.8 mm from CGM
    /// 2.4's, 53–58 mm of it lateral along the axis; slid, 29.9 / 32.8 mm
    /// (`tests/body_cgm.rs`, 18 Dec 2026). Not the elbow: on the synthetic
    /// humanoid's range of motion the forearm's pronation fixes it, and
    /// sliding the elbows too raised their mean error from 7.8 / 6.3 to
    /// 10.7 / 9.4 mm (L / R; `examples/humanoid_fit`, seeds 1–10 without
    /// seed 5 for the left, whose fit stops at the iteration limit on a
    /// path that changes with rounding).
    pub fn slides_score_centre(self) -> bool {
        matches!(self, JointMarker::KneeLateral | JointMarker::KneeMedial)
    }
    /// Whether the flexion axis is the parent's hinge axis (the ankle,
    /// below the knee) rather than the child's.
    pub fn axis_from_parent(self) -> bool {
        matches!(self, JointMarker::AnkleLateral | JointMarker::AnkleMedial)
    }
}

/// Knee, ankle and elbow width as a fraction of the thigh, shank and upper
/// arm length (module docs: 0.055/0.245, 0.041/0.246, 0.040/0.186).
pub const WIDTH_OF_LENGTH: [f64; 3] = [0.055 / 0.245, 0.041 / 0.246, 0.040 / 0.186];

/// Joint widths measured on the subject (mm; index 0 left, 1 right), by
/// Plug-in Gait's subject parameter names (`LKneeWidth`, `RKneeWidth`,
/// `LAnkleWidth`, `RAnkleWidth`, `LElbowWidth`, `RElbowWidth`; Vicon
/// Nexus stores them in a C3D's PROCESSING group, `Capture::subject`).
/// Where one is given the rule uses it instead of the anthropometric
/// proportion (module docs, "Measured widths").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointWidths {
    pub knee: [Option<f64>; 2],
    pub ankle: [Option<f64>; 2],
    pub elbow: [Option<f64>; 2],
}

impl JointWidths {
    /// The widths among a subject's measurements (names matched without
    /// regard to case; a value ≤ 0, Nexus' "not measured", is none).
    pub fn from_subject(subject: &[(String, f64)]) -> JointWidths {
        let find = |name: &str| {
            subject
                .iter()
                .find(|(n, _)| n.eq_ignore_ascii_case(name))
                .map(|&(_, v)| v)
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let sides = |joint: &str| [find(&width_name(0, joint)), find(&width_name(1, joint))];
        JointWidths {
            knee: sides("Knee"),
            ankle: sides("Ankle"),
            elbow: sides("Elbow"),
        }
    }

    /// Whether no width is given.
    pub fn is_empty(&self) -> bool {
        *self == JointWidths::default()
    }

    /// The measured width (mm) at the joint a lateral marker labelled
    /// `label` sits on, if given.
    pub fn of(&self, label: &str) -> Option<f64> {
        self.named(label).map(|(_, v)| v)
    }

    /// The measured width at the joint of a lateral marker labelled `label`,
    /// if given, with its Plug-in Gait name (`LKNE` → `LKneeWidth`).
    fn named(&self, label: &str) -> Option<(String, f64)> {
        let (side, _) = sided(label)?;
        let (joint, width) = match joint_marker(label)? {
            JointMarker::KneeLateral => ("Knee", self.knee[side]),
            JointMarker::AnkleLateral => ("Ankle", self.ankle[side]),
            JointMarker::ElbowLateral => ("Elbow", self.elbow[side]),
            _ => return None,
        };
        Some((width_name(side, joint), width?))
    }

    /// The given widths the joint-marker rules use on a take with marker
    /// `labels` (those whose lateral marker it has), by their Plug-in Gait
    /// names, in the order of the labels.
    pub fn used_by(&self, labels: &[String]) -> Vec<(String, f64)> {
        let mut out: Vec<(String, f64)> = Vec::new();
        for (name, v) in labels.iter().filter_map(|l| self.named(l)) {
            if !out.iter().any(|(n, _)| *n == name) {
                out.push((name, v));
            }
        }
        out
    }
}

/// The Plug-in Gait name of a measured joint width (side 0 left, 1 right;
/// `joint` "Knee", "Ankle" or "Elbow"): `LKneeWidth`, ...
fn width_name(side: usize, joint: &str) -> String {
    format!("{}{joint}Width", ["L", "R"][side])
}

/// A label's marker name, its subject prefix `name:` dropped.
pub fn marker_name(label: &str) -> &str {
    label.rsplit(':').next().unwrap_or(label)
}

/// A sided marker label's side (0 left, 1 right: its first letter L or R)
/// and the rest of its marker name in upper case (`LKNE` → (0, "KNE")).
fn sided(label: &str) -> Option<(usize, String)> {
    let upper = marker_name(label).to_ascii_uppercase();
    let side = match upper.chars().next()? {
        'L' => 0,
        'R' => 1,
        _ => return None,
    };
    Some((side, upper[1..].to_string()))
}

/// The joint marker a label names (module docs), None for any other.
pub fn joint_marker(label: &str) -> Option<JointMarker> {
    let (_, rest) = sided(label)?;
    Some(match rest.as_str() {
        "KNE" => JointMarker::KneeLateral,
        "KNM" => JointMarker::KneeMedial,
        "ANK" => JointMarker::AnkleLateral,
        "MED" => JointMarker::AnkleMedial,
        "ELB" => JointMarker::ElbowLateral,
        "WRA" => JointMarker::WristRadial,
        "WRB" => JointMarker::WristUlnar,
        _ => return None,
    })
}

/// What the rule needs of one joint, in the parent's track coordinates.
pub struct JointSite<'a> {
    /// The parent's markers (positions, take columns).
    pub markers: &'a [Vector3<f64>],
    pub columns: &'a [usize],
    /// Index (into `markers`) of the joint marker found for the bone.
    pub nearest: usize,
    /// The parent's proximal joint centre (its origin).
    pub origin: Vector3<f64>,
    /// The flexion axes: the child's and the parent's hinge axes.
    pub child_axis: Option<Vector3<f64>>,
    pub parent_axis: Option<Vector3<f64>>,
    /// A point on the body's midline (the root's origin), mean over frames.
    pub midline: Vector3<f64>,
    pub mm_per_unit: f64,
    /// The subject's measured joint widths, where given.
    pub widths: &'a JointWidths,
}

/// Index (into `s.markers`) of the joint marker's partner on the joint's
/// other side (KNM for KNE, WRB for WRA, ...), if the parent carries it.
fn partner_of(spec: &BodySpec, s: &JointSite) -> Option<usize> {
    let partner = joint_marker(&spec.labels[s.columns[s.nearest]])?.partner()?;
    (0..s.markers.len())
        .find(|&j| j != s.nearest && joint_marker(&spec.labels[s.columns[j]]) == Some(partner))
}

/// The markers (indices into `s.markers`) the rule places the centre
/// from: the joint marker and its partner when both are there. The fit's
/// marker prior holds the centre at its offset from their mean (`init`),
/// so the centre follows these markers when the fit moves the parent's
/// origin.
pub fn rule_markers(spec: &BodySpec, s: &JointSite) -> Vec<usize> {
    std::iter::once(s.nearest)
        .chain(partner_of(spec, s))
        .collect()
}

/// The joint centre by the rules of the module docs, None when the nearest
/// parent marker is not a joint marker or no rule applies.
pub fn centre_from_joint_markers(spec: &BodySpec, s: &JointSite) -> Option<Vector3<f64>> {
    let m = s.markers[s.nearest];
    let kind = joint_marker(&spec.labels[s.columns[s.nearest]])?;
    if let Some(j) = partner_of(spec, s) {
        return Some((m + s.markers[j]) * 0.5);
    }
    let ratio = kind.width_of_length()?;
    let axis = if kind.axis_from_parent() {
        s.parent_axis
    } else {
        s.child_axis
    }?
    .try_normalize(1e-12)?;
    let label = &spec.labels[s.columns[s.nearest]];
    let width_mm = s
        .widths
        .of(label)
        .unwrap_or_else(|| ratio * (m - s.origin).norm() * s.mm_per_unit);
    let half = 0.5 * (width_mm + MARKER_DIAMETER_MM) / s.mm_per_unit;
    // Toward the midline across the parent's long axis (origin → marker):
    // the midline point is mostly along that axis (the pelvis above the
    // knee), so a tilted axis would otherwise take its sign from it.
    let long = (m - s.origin)
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::zeros);
    let to_mid = s.midline - m;
    let across = to_mid - long * long.dot(&to_mid);
    let medial = if across.dot(&axis) >= 0.0 {
        axis
    } else {
        -axis
    };
    Some(m + chord(medial, m, s.origin, half))
}

/// Plug-in Gait's chord (module docs, "the chord"): the offset of length
/// `half` from the joint marker `m` to the centre c, in the plane of the
/// parent's proximal centre `origin` and the flexion axis `medial`, such
/// that c − m ⟂ origin − c (the marker on the flexion axis through c, the
/// axis square to the segment's line origin → c). With u the unit of
/// origin − m, L = |origin − m| and d the medial direction square to u,
/// c − m = half (cos β u + sin β d), cos β = half / L (Thales: c on the
/// circle with diameter origin → m). An axis along the segment, or a
/// segment shorter than `half`: along the axis as given.
fn chord(medial: Vector3<f64>, m: Vector3<f64>, origin: Vector3<f64>, half: f64) -> Vector3<f64> {
    let to_origin = origin - m;
    let length = to_origin.norm();
    let u = to_origin / length;
    match (medial - u * u.dot(&medial)).try_normalize(1e-6) {
        Some(d) if length > half => {
            let cos = half / length;
            (u * cos + d * (1.0 - cos * cos).sqrt()) * half
        }
        _ => medial * half,
    }
}

/// Rab, Petuskey & Bagley (2002): the glenohumeral centre lies below the
/// acromion marker by this fraction of the acromion–elbow distance (module
/// docs, "shoulder").
pub const SHOULDER_DROP_OF_ARM: f64 = 0.17;

/// Whether a label names an acromion marker (SHO with its side letter; a
/// subject prefix `name:` ignored).
pub fn is_acromion(label: &str) -> bool {
    sided(label).is_some_and(|(_, rest)| rest == "SHO")
}

/// Plug-in Gait's thorax "up" axis from its markers (points indexed like
/// `labels`): midpoint(C7, CLAV) − midpoint(T10, STRN), unit length; None
/// when one of the four is missing.
pub fn thorax_up(labels: &[&str], points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    let at = |name: &str| {
        labels
            .iter()
            .position(|l| marker_name(l).eq_ignore_ascii_case(name))
            .map(|i| points[i])
    };
    let up = (at("C7")? + at("CLAV")?) - (at("T10")? + at("STRN")?);
    up.try_normalize(1e-12)
}

/// The shoulder centre by Rab et al.'s rule (module docs): the acromion
/// marker moved down the thorax's `up` axis by `SHOULDER_DROP_OF_ARM` of
/// the acromion–elbow distance (any unit: the rule is a proportion).
pub fn shoulder_centre(
    acromion: Vector3<f64>,
    acromion_elbow: f64,
    up: Vector3<f64>,
) -> Vector3<f64> {
    acromion - up.normalize() * (SHOULDER_DROP_OF_ARM * acromion_elbow)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::{BoneSpec, JointModel};

    #[test]
    fn labels_are_recognised_with_side_and_prefix() {
        assert_eq!(joint_marker("LKNE"), Some(JointMarker::KneeLateral));
        assert_eq!(joint_marker("subj:rwrb"), Some(JointMarker::WristUlnar));
        assert_eq!(joint_marker("RMED"), Some(JointMarker::AnkleMedial));
        assert_eq!(joint_marker("KNE"), None, "no side");
        assert_eq!(joint_marker("LTHI"), None);
    }

    fn spec(labels: &[&str]) -> BodySpec {
        BodySpec {
            bones: vec![BoneSpec {
                name: "thigh".into(),
                parent: None,
                joint: JointModel::Free,
                markers: (0..labels.len()).collect(),
            }],
            labels: labels.iter().map(|s| s.to_string()).collect(),
        }
    }

    /// A thigh 400 mm along −y with THI and KNE 50 mm lateral (+x).
    const THIGH: [Vector3<f64>; 2] = [
        Vector3::new(30.0, -200.0, 0.0),
        Vector3::new(50.0, -400.0, 0.0),
    ];

    /// KNE's site on `THIGH`: hip at the origin, flexion axis along −x,
    /// the midline at x < 0.
    fn thigh_site(widths: &JointWidths) -> JointSite<'_> {
        JointSite {
            markers: &THIGH,
            columns: &[0, 1],
            nearest: 1,
            origin: Vector3::zeros(),
            child_axis: Some(Vector3::new(-1.0, 0.0, 0.0)),
            parent_axis: None,
            midline: Vector3::new(-100.0, 50.0, 0.0),
            mm_per_unit: 1.0,
            widths,
        }
    }

    #[test]
    fn lateral_marker_moves_medially_by_half_the_width_on_the_chord() {
        let markers = THIGH;
        let sp = spec(&["LTHI", "LKNE"]);
        let none = JointWidths::default();
        let site = thigh_site(&none);
        let c = centre_from_joint_markers(&sp, &site).unwrap();
        let half = 0.5 * (WIDTH_OF_LENGTH[0] * (markers[1].norm()) + MARKER_DIAMETER_MM);
        let m = markers[1];
        // Half the width from the marker, medially, in the plane of the
        // segment and the axis, with the marker's offset square to the
        // segment's line origin → centre (the chord).
        assert!(((c - m).norm() - half).abs() < 1e-9, "{c}");
        assert!(c.x < m.x && c.z.abs() < 1e-12, "{c}");
        assert!((c - m).dot(&(site.origin - c)).abs() < 1e-9, "{c}");
        // An axis tilted along the segment (the fitted hinge axis is often
        // 10–25° off) gives the same centre: only its part square to the
        // segment sets the direction.
        let tilted = centre_from_joint_markers(
            &sp,
            &JointSite {
                child_axis: Some(Vector3::new(-1.0, 0.4, 0.0)),
                ..site
            },
        )
        .unwrap();
        assert!((tilted - c).norm() < 1e-9, "{tilted} vs {c}");
        // The same in metres.
        let m2: Vec<_> = markers.iter().map(|v| v / 1000.0).collect();
        let c2 = centre_from_joint_markers(
            &sp,
            &JointSite {
                markers: &m2,
                midline: site.midline / 1000.0,
                mm_per_unit: 1000.0,
                ..site
            },
        )
        .unwrap();
        assert!((c2 * 1000.0 - c).norm() < 1e-9);
        // A thigh marker is not a joint marker.
        assert!(centre_from_joint_markers(&sp, &JointSite { nearest: 0, ..site }).is_none());
        // No axis, no rule.
        assert!(centre_from_joint_markers(
            &sp,
            &JointSite {
                child_axis: None,
                ..site
            }
        )
        .is_none());
    }

    #[test]
    fn measured_widths_replace_the_proportion_by_side_and_joint() {
        let subject: Vec<(String, f64)> = [
            ("LKneeWidth", 102.0),
            ("RKneeWidth", 0.0), // Nexus' "not measured"
            ("lanklewidth", 72.0),
            ("Bodymass", 77.6),
        ]
        .iter()
        .map(|&(n, v)| (n.to_string(), v))
        .collect();
        let w = JointWidths::from_subject(&subject);
        assert_eq!(w.knee, [Some(102.0), None]);
        assert_eq!(w.ankle, [Some(72.0), None]);
        assert_eq!(w.elbow, [None, None]);
        assert_eq!(w.of("subj:LKNE"), Some(102.0));
        assert_eq!(w.of("RKNE"), None);
        assert_eq!(w.of("LANK"), Some(72.0));
        assert_eq!(w.of("LWRA"), None, "no width for the wrist bar");
        assert!(JointWidths::default().is_empty() && !w.is_empty());
        // Those a take's markers use, by their Plug-in Gait names, once.
        let labels: Vec<String> = ["subj:LKNE", "RKNE", "LTHI", "LKNE", "LANK"]
            .iter()
            .map(|l| l.to_string())
            .collect();
        let used = w.used_by(&labels);
        assert_eq!(
            used,
            vec![
                ("LKneeWidth".to_string(), 102.0),
                ("LAnkleWidth".to_string(), 72.0)
            ]
        );
        assert!(w.used_by(&labels[1..3]).is_empty());
        // The rule then offsets the marker by (width + marker) / 2.
        let markers = THIGH;
        let site = thigh_site(&w);
        let c = centre_from_joint_markers(&spec(&["LTHI", "LKNE"]), &site).unwrap();
        assert!(((c - markers[1]).norm() - 0.5 * (102.0 + MARKER_DIAMETER_MM)).abs() < 1e-9);
        let c = centre_from_joint_markers(&spec(&["RTHI", "RKNE"]), &site).unwrap();
        let half = 0.5 * (WIDTH_OF_LENGTH[0] * markers[1].norm() + MARKER_DIAMETER_MM);
        assert!(
            ((c - markers[1]).norm() - half).abs() < 1e-9,
            "no right width: the proportion"
        );
    }

    #[test]
    fn both_ends_give_the_midpoint() {
        let markers = [
            Vector3::new(10.0, -250.0, 28.0),
            Vector3::new(-5.0, -255.0, -28.0),
        ];
        let sp = spec(&["RWRA", "RWRB"]);
        let c = centre_from_joint_markers(
            &sp,
            &JointSite {
                markers: &markers,
                columns: &[0, 1],
                nearest: 1,
                origin: Vector3::zeros(),
                child_axis: None,
                parent_axis: None,
                midline: Vector3::zeros(),
                mm_per_unit: 1.0,
                widths: &JointWidths::default(),
            },
        )
        .unwrap();
        assert!((c - Vector3::new(2.5, -252.5, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn shoulder_lies_below_the_acromion_by_rabs_proportion() {
        assert!(is_acromion("LSHO") && is_acromion("subj:rsho"));
        assert!(!is_acromion("SHO") && !is_acromion("LSHOX") && !is_acromion("LELB"));
        // Plug-in Gait's thorax, tilted forward: up is C7/CLAV over T10/STRN.
        let labels = ["C7", "T10", "CLAV", "STRN", "RBAK"];
        let points = [
            Vector3::new(0.0, 480.0, -35.0),
            Vector3::new(0.0, 230.0, -50.0),
            Vector3::new(0.0, 430.0, 110.0),
            Vector3::new(0.0, 250.0, 150.0),
            Vector3::new(-80.0, 340.0, -50.0),
        ];
        let up = thorax_up(&labels, &points).unwrap();
        let expect = Vector3::new(0.0, 215.0, -12.5).normalize();
        assert!((up - expect).norm() < 1e-12, "{up}");
        assert!(thorax_up(&labels[1..], &points[1..]).is_none(), "no C7");
        // 340 mm from the acromion marker to the elbow: 57.8 mm below it,
        // in any unit.
        let sho = Vector3::new(180.0, 470.0, -20.0);
        let c = shoulder_centre(sho, 340.0, up);
        assert!((c - (sho - expect * 57.8)).norm() < 1e-9, "{c}");
        let c_m = shoulder_centre(sho / 1000.0, 0.340, up * 3.0);
        assert!((c_m * 1000.0 - c).norm() < 1e-9);
    }
}
