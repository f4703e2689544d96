//! A synthetic full body with known joints (issue #17): 15 bones in the
//! tree of `crate::segments::skeletons::FULL_BODY` (pelvis root, thorax,
//! head, and per side thigh, shank, foot, upper arm, forearm, hand), 39
//! Plug-in Gait markers, a walk plus a range of motion in every joint, soft
//! tissue and gaps.
//!
//! **Frames** (the contract's, `crate::kinematic::skeleton`): every bone's
//! origin is its proximal joint centre (the pelvis': 75 mm above and 15
//! mm behind the hip centres' midpoint), and at zero rotation all frames
//! are parallel to the root's: x to the subject's left, y up, z forward;
//! limbs hang along −y. Millimetres, a plausible adult (thigh 430, shank 420, upper
//! arm 300, forearm 255, hip centres 170 apart, shoulders 350 apart),
//! every length scaled by one factor in [0.92, 1.08] drawn per seed.
//!
//! **Markers** (Plug-in Gait's 39, `MARKERS`): pelvis LASI RASI LPSI RPSI;
//! thorax C7 T10 CLAV STRN RBAK; head L/R FHD BHD; thigh THI KNE; shank TIB
//! ANK; foot HEE TOE; upper arm SHO UPA ELB; forearm FRM WRA WRB; hand FIN.
//! Joint markers sit at their joint's level, on the skin over the centre
//! (KNE on the knee's flexion axis, ANK on the malleolus, ELB on the
//! epicondyle, WRA/WRB on the styloids, SHO on the acromion above the
//! shoulder centre) and are attached to one bone each, the proximal one
//! (KNE → thigh, ANK → shank, ELB → upper arm, WRA/WRB → forearm) except
//! SHO → upper arm (the acromion keeps its distance to the humeral head;
//! the humerus is its nearest bone here, there being no scapula): the same
//! choice as `crate::segments::skeletons`. **Joint widths** vary per
//! seed: the joint markers' offset across their joint (KNE, ANK, ELB from
//! the centre along the flexion axis, nominal 50, 40 and 38 mm; the wrist
//! bar's WRA–WRB half-width, nominal 28 mm) is scaled by a factor drawn
//! per seed and joint in [0.85, 1.15] (`WIDTH_SPREAD`, both sides alike,
//! from a stream of its own so the seed's other draws are unchanged), so a
//! width rule (`crate::kinematic::joint_width`) is never exactly the
//! truth. Every marker is moved by up to 4 mm per coordinate per seed
//! (placement). **Subject measurements** (`SyntheticHumanoid::subject`):
//! the knee, ankle and elbow widths a lab measures for Plug-in Gait
//! (`LKneeWidth`, ... mm), such that the nominal joint marker sits at half
//! the width plus half a 14 mm marker from its centre (2·offset − 14),
//! each measured to ± `WIDTH_MEASUREMENT_MM` (calipers; a stream of its
//! own), before the placement. `clusters`: thigh and shank
//! carry a plate of 4 markers (`LTH1..4`, `LTB1..4`, as in OpenSim's
//! walking2 take) instead of THI and TIB, so they hold 5 markers.
//!
//! **Motion**: every joint angle is `centre + walk·sin(ωt + phase) +
//! amplitude·range·s(t)` (degrees; `s` the smooth random signal of
//! `chain`, in [−1, 1]), clamped to an anatomical range: a walk at 0.9
//! strides a second and 1.2 m/s (hip flexion 10 ± 25°, knee 30 ± 28°, arm
//! swing ± 15°, the right side half a stride behind) plus random excursions
//! in every degree of freedom (hip ± 25° flexion, ± 15° ab/adduction and
//! rotation; shoulder ± 40°, ± 30°, ± 30°; knee ± 20° flexion, ± 5° axial
//! rotation; elbow ± 35° flexion, ± 30° pronation). `amplitude = 0` leaves
//! the pure walk (whose hips hardly abduct: the case for a regression
//! prior). Spherical joints rotate as Rx·Rz·Ry (flexion, abduction,
//! rotation), knees and elbows as `Dof::Hinge2` (flexion about ±x, then the
//! long axis y).
//!
//! **Soft tissue**: each bone's markers move in the bone's frame by `a · g ·
//! δ(p)`, `δ` the field of `chain` (normalised to 1 at the bone's largest
//! marker displacement), `a` drawn per bone in [⅔, 4⁄3] × `soft_tissue_mm`
//! (10–20 mm at the default 15), `g ∈ [0, 1]` the rotation angle of the
//! bone's proximal joint over its largest in the take (the pelvis: both
//! hips'); the head (a headband) is rigid. Then Gaussian noise
//! (`noise_mm`) and `gaps` occlusions, each one marker missing for 3 to
//! `gap_frames` frames.
//!
//! Measured (seed 1, defaults: 600 frames at 100 Hz): largest soft-tissue
//! displacement per bone 10.7–19.8 mm (its `a`, reached at the frame of its
//! joint's largest angle), largest joint rotations hip 47–59°, knee 75°,
//! shoulder 53–55°, elbow 58–63°; 1.1 % of the samples missing; the ankle
//! centre 59–130 mm above y = 0 (the floor).

use crate::error::{Error, Result};
use crate::kinematic::joint_width::MARKER_DIAMETER_MM;
use crate::kinematic::{Animation, BodySpec, Bone, BoneSpec, Dof, MarkerAttach, Skeleton};
use crate::markers::Positions;
use crate::segments::skeletons::FULL_BODY;
use crate::synth::chain::{smooth_signal, SoftField};
use crate::synth::{check_size, SplitMix64};
use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

type V = Vector3<f64>;

/// Strides per second and walking speed (mm/s) of the walk.
const STRIDE_HZ: f64 = 0.9;
const SPEED_MM_S: f64 = 1200.0;
/// Shortest occlusion, in frames.
pub const MIN_GAP_FRAMES: usize = 3;
/// Most occlusions a take may be given.
pub const MAX_GAPS: usize = 100_000;

#[derive(Clone, Debug, PartialEq)]
pub struct HumanoidOptions {
    pub frames: usize,
    /// Frames per second.
    pub rate: f64,
    pub seed: u64,
    /// Mean of the bones' largest soft-tissue displacement (mm; each bone's
    /// is drawn in [⅔, 4⁄3] of it); 0 for rigid bones.
    pub soft_tissue_mm: f64,
    /// Standard deviation of Gaussian noise on every coordinate (mm).
    pub noise_mm: f64,
    /// Number of occlusions (one marker missing for several frames).
    pub gaps: usize,
    /// Longest occlusion, in frames (each is 3 to this long, at most the
    /// take).
    pub gap_frames: usize,
    /// 4-marker plates on thighs and shanks instead of THI and TIB.
    pub clusters: bool,
    /// Scale of the random range of motion added to the walk (0: walk only).
    pub amplitude: f64,
}

impl Default for HumanoidOptions {
    fn default() -> Self {
        HumanoidOptions {
            frames: 600,
            rate: 100.0,
            seed: 1,
            soft_tissue_mm: 15.0,
            noise_mm: 0.0,
            gaps: 12,
            gap_frames: 30,
            clusters: false,
            amplitude: 1.0,
        }
    }
}

impl HumanoidOptions {
    /// Checks every option; the error names the option and its value.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid(format!("synthetic humanoid: {m}")));
        if self.frames < 2 {
            return bad(format!("frames must be at least 2, got {}", self.frames));
        }
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return bad(format!("rate must be positive, got {}", self.rate));
        }
        for (name, x, hi) in [
            ("soft_tissue_mm", self.soft_tissue_mm, 100.0),
            ("noise_mm", self.noise_mm, 100.0),
            ("amplitude", self.amplitude, 2.0),
        ] {
            if !(x.is_finite() && (0.0..=hi).contains(&x)) {
                return bad(format!("{name} must be in [0, {hi}], got {x}"));
            }
        }
        if self.gaps > MAX_GAPS {
            return bad(format!(
                "gaps must be at most {MAX_GAPS}, got {}",
                self.gaps
            ));
        }
        if self.gaps > 0 && self.gap_frames < MIN_GAP_FRAMES {
            return bad(format!(
                "gap_frames must be at least {MIN_GAP_FRAMES}, got {}",
                self.gap_frames
            ));
        }
        if self.gaps > 0 && self.frames < MIN_GAP_FRAMES {
            return bad(format!(
                "gaps need at least {MIN_GAP_FRAMES} frames, got {} (set gaps to 0)",
                self.frames
            ));
        }
        Ok(())
    }
}

/// One occlusion: `marker` missing for `frames` frames from `start`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    pub marker: usize,
    pub start: usize,
    pub frames: usize,
}

/// A generated take with its truth.
#[derive(Clone, Debug)]
pub struct SyntheticHumanoid {
    /// Marker positions (mm), gaps missing.
    pub positions: Positions,
    pub labels: Vec<String>,
    /// The true skeleton and its motion.
    pub truth: Animation,
    /// Every marker's bone and true rest offset in the bone's frame.
    pub attach: Vec<MarkerAttach>,
    /// What a solver is given: bones, parents, joint models, marker columns.
    pub spec: BodySpec,
    /// `soft_tissue[f * markers + m]`: marker m's displacement at frame f,
    /// in its bone's frame; positions are `T_b(f) · (offset + this)` plus
    /// noise.
    pub soft_tissue: Vec<V>,
    pub gaps: Vec<Gap>,
    pub rate: f64,
    /// The subject's measured knee, ankle and elbow widths (module docs),
    /// as `Capture::subject` holds a file's: `LKneeWidth`, `RKneeWidth`,
    /// `LAnkleWidth`, ... in mm.
    pub subject: Vec<(String, f64)>,
}

/// One joint angle (degrees): `centre + walk·sin(ωt + phase) +
/// amplitude·range·s(t)`, clamped to [lo, hi].
#[derive(Clone, Copy, Debug)]
struct Channel {
    centre: f64,
    walk: f64,
    phase: f64,
    range: f64,
    lo: f64,
    hi: f64,
}

const fn ch(centre: f64, walk: f64, phase: f64, range: f64) -> Channel {
    Channel {
        centre,
        walk,
        phase,
        range,
        lo: -180.0,
        hi: 180.0,
    }
}

const fn clamped(c: Channel, lo: f64, hi: f64) -> Channel {
    Channel { lo, hi, ..c }
}

/// A bone of the template adult, left side (mm; the right is mirrored).
struct Template {
    offset: [f64; 3],
    tail: [f64; 3],
    dof: Dof,
    /// Spherical and the root: [x, z, y]; Hinge2: [flex, second].
    channels: [Option<Channel>; 3],
}

fn hinge2(flex: V) -> Dof {
    Dof::Hinge2 {
        flex: Unit::new_normalize(flex),
        second: Vector3::y_axis(),
    }
}

// Long on purpose: a table, one entry per bone (offset, tail, joint, and
// its angles' centre, walk and range).
/// The template of a bone by its name without side.
fn template(bone: &str) -> Template {
    let t = |offset, tail, dof, c: [Channel; 3]| Template {
        offset,
        tail,
        dof,
        channels: [Some(c[0]), Some(c[1]), Some(c[2])],
    };
    let h = |offset, tail, dof, a: Channel, b: Channel| Template {
        offset,
        tail,
        dof,
        channels: [Some(a), Some(b), None],
    };
    let s = Dof::Spherical;
    match bone {
        "pelvis" => t(
            [0.0; 3],
            [0.0, 60.0, -70.0],
            Dof::Free,
            [
                ch(0.0, 2.0, 0.0, 8.0),
                ch(0.0, 3.0, FRAC_PI_2, 6.0),
                ch(0.0, 5.0, 0.0, 15.0),
            ],
        ),
        "thorax" => t(
            [0.0, 60.0, -70.0],
            [0.0, 470.0, 20.0],
            s,
            [
                ch(5.0, 2.0, 0.0, 12.0),
                ch(0.0, 2.0, FRAC_PI_2, 10.0),
                ch(0.0, -6.0, 0.0, 15.0),
            ],
        ),
        "head" => t(
            [0.0, 470.0, 20.0],
            [0.0, 220.0, 20.0],
            s,
            [
                ch(0.0, 0.0, 0.0, 15.0),
                ch(0.0, 0.0, 0.0, 10.0),
                ch(0.0, 0.0, 0.0, 25.0),
            ],
        ),
        "thigh" => t(
            [85.0, -75.0, 15.0],
            [0.0, -430.0, 0.0],
            s,
            [
                clamped(ch(-10.0, -25.0, 0.0, 25.0), -100.0, 30.0),
                ch(0.0, 0.0, 0.0, 15.0),
                ch(0.0, 0.0, 0.0, 15.0),
            ],
        ),
        "shank" => h(
            [0.0, -430.0, 0.0],
            [0.0, -420.0, 0.0],
            hinge2(Vector3::x()),
            clamped(ch(30.0, 28.0, FRAC_PI_2, 20.0), 0.0, 130.0),
            ch(0.0, 0.0, 0.0, 5.0),
        ),
        "foot" => t(
            [0.0, -420.0, 0.0],
            [0.0, -60.0, 150.0],
            s,
            [
                ch(0.0, 15.0, 0.0, 15.0),
                ch(0.0, 0.0, 0.0, 10.0),
                ch(0.0, 0.0, 0.0, 10.0),
            ],
        ),
        "upper_arm" => t(
            [175.0, 400.0, 30.0],
            [0.0, -300.0, 0.0],
            s,
            [
                ch(0.0, 15.0, 0.0, 40.0),
                clamped(ch(15.0, 0.0, 0.0, 30.0), -10.0, 90.0),
                ch(0.0, 0.0, 0.0, 30.0),
            ],
        ),
        "forearm" => h(
            [0.0, -300.0, 0.0],
            [0.0, -255.0, 0.0],
            hinge2(-Vector3::x()),
            clamped(ch(30.0, 10.0, 0.0, 35.0), 0.0, 145.0),
            ch(0.0, 0.0, 0.0, 30.0),
        ),
        "hand" => t(
            [0.0, -255.0, 0.0],
            [0.0, -190.0, 0.0],
            s,
            [
                ch(0.0, 0.0, 0.0, 25.0),
                ch(0.0, 0.0, 0.0, 15.0),
                ch(0.0, 0.0, 0.0, 5.0),
            ],
        ),
        other => unreachable!("no template for bone {other}"),
    }
}

/// Which markers a take has.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Use {
    Always,
    /// Without clusters only (THI, TIB).
    Plain,
    /// With clusters only.
    Cluster,
}

/// Plug-in Gait markers: (label, bone, left-side offset in the bone's
/// frame, when). `{x}` is the side (L, R) in the label and the bone; a
/// label without it is on the midline bone as given (RBAK: right scapula).
const MARKERS: &[(&str, &str, [f64; 3], Use)] = &[
    ("{x}ASI", "pelvis", [120.0, 0.0, 70.0], Use::Always),
    ("{x}PSI", "pelvis", [45.0, 15.0, -95.0], Use::Always),
    ("C7", "thorax", [0.0, 480.0, -35.0], Use::Always),
    ("T10", "thorax", [0.0, 230.0, -50.0], Use::Always),
    ("CLAV", "thorax", [0.0, 430.0, 110.0], Use::Always),
    ("STRN", "thorax", [0.0, 250.0, 150.0], Use::Always),
    ("RBAK", "thorax", [-80.0, 340.0, -50.0], Use::Always),
    ("{x}FHD", "head", [65.0, 150.0, 95.0], Use::Always),
    ("{x}BHD", "head", [65.0, 130.0, -75.0], Use::Always),
    ("{x}THI", "{x}_thigh", [70.0, -250.0, 10.0], Use::Plain),
    ("{x}TH1", "{x}_thigh", [75.0, -210.0, 30.0], Use::Cluster),
    ("{x}TH2", "{x}_thigh", [75.0, -210.0, -25.0], Use::Cluster),
    ("{x}TH3", "{x}_thigh", [70.0, -300.0, 30.0], Use::Cluster),
    ("{x}TH4", "{x}_thigh", [70.0, -300.0, -25.0], Use::Cluster),
    ("{x}KNE", "{x}_thigh", [50.0, -430.0, 0.0], Use::Always),
    ("{x}TIB", "{x}_shank", [55.0, -250.0, 15.0], Use::Plain),
    ("{x}TB1", "{x}_shank", [50.0, -150.0, 35.0], Use::Cluster),
    ("{x}TB2", "{x}_shank", [50.0, -150.0, -15.0], Use::Cluster),
    ("{x}TB3", "{x}_shank", [45.0, -250.0, 35.0], Use::Cluster),
    ("{x}TB4", "{x}_shank", [45.0, -250.0, -15.0], Use::Cluster),
    ("{x}ANK", "{x}_shank", [40.0, -420.0, -5.0], Use::Always),
    ("{x}HEE", "{x}_foot", [5.0, -45.0, -65.0], Use::Always),
    ("{x}TOE", "{x}_foot", [10.0, -55.0, 140.0], Use::Always),
    ("{x}SHO", "{x}_upper_arm", [15.0, 45.0, 0.0], Use::Always),
    (
        "{x}UPA",
        "{x}_upper_arm",
        [45.0, -170.0, -15.0],
        Use::Always,
    ),
    ("{x}ELB", "{x}_upper_arm", [38.0, -300.0, -5.0], Use::Always),
    ("{x}FRM", "{x}_forearm", [30.0, -120.0, -25.0], Use::Always),
    ("{x}WRA", "{x}_forearm", [10.0, -255.0, 28.0], Use::Always),
    ("{x}WRB", "{x}_forearm", [-5.0, -255.0, -28.0], Use::Always),
    ("{x}FIN", "{x}_hand", [15.0, -85.0, 20.0], Use::Always),
];

/// +1 for a left bone, −1 for a right one, 0 for the midline; and the name
/// without its side.
fn side_of(bone: &str) -> (f64, &str) {
    match bone.split_once('_') {
        Some(("L", rest)) => (1.0, rest),
        Some(("R", rest)) => (-1.0, rest),
        _ => (0.0, bone),
    }
}

/// A left-side point mirrored to `side` (x negated on the right).
fn sided(p: [f64; 3], side: f64) -> V {
    let sx = if side < 0.0 { -1.0 } else { 1.0 };
    Vector3::new(sx * p[0], p[1], p[2])
}

fn bone_index(name: &str) -> usize {
    FULL_BODY
        .iter()
        .position(|(n, _, _)| *n == name)
        .expect("marker table names a FULL_BODY bone")
}

/// The true skeleton at `scale`.
fn skeleton(scale: f64) -> Skeleton {
    let bones = FULL_BODY
        .iter()
        .map(|(name, parent, _)| {
            let (side, base) = side_of(name);
            let t = template(base);
            Bone {
                name: name.to_string(),
                parent: parent.map(bone_index),
                dof: t.dof,
                offset: sided(t.offset, side) * scale,
                tail: sided(t.tail, side) * scale,
            }
        })
        .collect();
    Skeleton { bones }
}

/// Nominal joint widths are scaled per seed by a factor in
/// [1 − `WIDTH_SPREAD`, 1 + `WIDTH_SPREAD`] (knee, ankle, elbow, wrist).
pub const WIDTH_SPREAD: f64 = 0.15;

/// The subject's joint-width factors (knee, ankle, elbow, wrist), from a
/// stream of their own (the seed's other draws are unchanged by them).
fn joint_widths(seed: u64) -> [f64; 4] {
    let mut rng = SplitMix64::new(seed ^ 0x5749_4454_4853_0001);
    [0; 4].map(|_| rng.uniform(1.0 - WIDTH_SPREAD, 1.0 + WIDTH_SPREAD))
}

/// How far a measured joint width may be off the subject's (mm, uniform).
pub const WIDTH_MEASUREMENT_MM: f64 = 3.0;

/// The widths a lab measures (module docs, "Subject measurements"): the
/// nominal marker offset across the joint (x of KNE, ANK, ELB in
/// `MARKERS`) widened and scaled, as 2·offset − 14 mm, ± the measurement.
fn measured_widths(seed: u64, scale: f64, widths: &[f64; 4]) -> Vec<(String, f64)> {
    let mut rng = SplitMix64::new(seed ^ 0x4D45_4153_5552_4544);
    let mut out = Vec::new();
    for (joint, label) in [("Knee", "{x}KNE"), ("Ankle", "{x}ANK"), ("Elbow", "{x}ELB")] {
        let &(_, _, p, _) = MARKERS.iter().find(|m| m.0 == label).expect("joint marker");
        let offset = widened(label, p, widths)[0] * scale;
        for side in ["L", "R"] {
            let error = rng.uniform(-WIDTH_MEASUREMENT_MM, WIDTH_MEASUREMENT_MM);
            out.push((
                format!("{side}{joint}Width"),
                2.0 * offset - MARKER_DIAMETER_MM + error,
            ));
        }
    }
    out
}

/// A joint marker's offset with its joint's width factor: the component
/// across the joint (x for KNE, ANK, ELB on the flexion axis; z for the
/// wrist bar WRA/WRB) scaled.
fn widened(label: &str, p: [f64; 3], widths: &[f64; 4]) -> [f64; 3] {
    match label {
        "{x}KNE" => [p[0] * widths[0], p[1], p[2]],
        "{x}ANK" => [p[0] * widths[1], p[1], p[2]],
        "{x}ELB" => [p[0] * widths[2], p[1], p[2]],
        "{x}WRA" | "{x}WRB" => [p[0], p[1], p[2] * widths[3]],
        _ => p,
    }
}

/// (label, bone, rest offset) of every marker the options ask for, before
/// the placement jitter; joint markers at the subject's joint widths.
fn marker_table(clusters: bool, scale: f64, widths: &[f64; 4]) -> Vec<(String, usize, V)> {
    let mut out = Vec::new();
    for &(label, bone, p, when) in MARKERS {
        let wanted = match when {
            Use::Always => true,
            Use::Plain => !clusters,
            Use::Cluster => clusters,
        };
        if !wanted {
            continue;
        }
        let sides: &[(&str, f64)] = if label.contains("{x}") {
            &[("L", 1.0), ("R", -1.0)]
        } else {
            &[("", 1.0)]
        };
        for &(x, side) in sides {
            let b = bone_index(&bone.replace("{x}", x));
            let p = widened(label, p, widths);
            out.push((label.replace("{x}", x), b, sided(p, side) * scale));
        }
    }
    out
}

/// Per bone, its channels' angles per frame (degrees, mirrored on the
/// right); `angles[b][k][f]`.
fn joint_angles(rng: &mut SplitMix64, o: &HumanoidOptions) -> Vec<Vec<Vec<f64>>> {
    let omega = TAU * STRIDE_HZ;
    FULL_BODY
        .iter()
        .map(|(name, _, _)| {
            let (side, base) = side_of(name);
            let phase = if side < 0.0 { PI } else { 0.0 };
            let t = template(base);
            t.channels
                .iter()
                .enumerate()
                .filter_map(|(k, c)| c.map(|c| (k, c)))
                .map(|(k, c)| {
                    let s = smooth_signal(rng, o.frames, o.rate);
                    // Mirror: rotations about z and y change sign on the right.
                    let m = if side < 0.0 && k > 0 { -1.0 } else { 1.0 };
                    (0..o.frames)
                        .map(|f| {
                            let t = f as f64 / o.rate;
                            let a = c.centre
                                + c.walk * (omega * t + c.phase + phase).sin()
                                + o.amplitude * c.range * s[f];
                            m * a.clamp(c.lo, c.hi)
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// A bone's local rotation from its angles (degrees).
fn local_rotation(dof: &Dof, a: &[f64]) -> UnitQuaternion<f64> {
    let r = |axis: &Unit<V>, deg: f64| UnitQuaternion::from_axis_angle(axis, deg.to_radians());
    match dof {
        Dof::Free | Dof::Spherical => {
            r(&Vector3::x_axis(), a[0]) * r(&Vector3::z_axis(), a[1]) * r(&Vector3::y_axis(), a[2])
        }
        Dof::Hinge { axis } => r(axis, a[0]),
        Dof::Hinge2 { flex, second } => r(flex, a[0]) * r(second, a[1]),
    }
}

/// The true motion: rotations from the angles, the root walking along +z
/// with sway and bounce.
fn animation(
    rng: &mut SplitMix64,
    o: &HumanoidOptions,
    sk: Skeleton,
    scale: f64,
) -> Result<Animation> {
    let angles = joint_angles(rng, o);
    let drift: Vec<Vec<f64>> = (0..3)
        .map(|_| smooth_signal(rng, o.frames, o.rate))
        .collect();
    let omega = TAU * STRIDE_HZ;
    let nb = sk.bones.len();
    let mut rotations = Vec::with_capacity(o.frames * nb);
    let mut root = Vec::with_capacity(o.frames);
    for f in 0..o.frames {
        for (b, bone) in sk.bones.iter().enumerate() {
            let a: Vec<f64> = angles[b].iter().map(|c| c[f]).collect();
            rotations.push(local_rotation(&bone.dof, &a));
        }
        let t = f as f64 / o.rate;
        root.push(Vector3::new(
            20.0 * (omega * t).sin() + o.amplitude * 30.0 * drift[0][f],
            scale * 980.0 + 12.0 * (2.0 * omega * t).cos() + o.amplitude * 20.0 * drift[1][f],
            SPEED_MM_S * t + o.amplitude * 30.0 * drift[2][f],
        ));
    }
    Animation::new(sk, rotations, root, vec![true; o.frames])
}

/// Per bone, `g(f) ∈ [0, 1]`: its proximal joint's rotation angle over the
/// largest in the take (the pelvis: both hips'; the head: none, 0).
fn soft_gains(truth: &Animation) -> Vec<Vec<f64>> {
    let drivers = |b: usize| -> Vec<usize> {
        match FULL_BODY[b].0 {
            "pelvis" => vec![bone_index("L_thigh"), bone_index("R_thigh")],
            "head" => vec![],
            _ => vec![b],
        }
    };
    (0..truth.bones())
        .map(|b| {
            let d = drivers(b);
            let drive: Vec<f64> = (0..truth.frames())
                .map(|f| d.iter().map(|&j| truth.local_rotation(f, j).angle()).sum())
                .collect();
            let most = drive.iter().cloned().fold(0.0, f64::max);
            drive
                .iter()
                .map(|x| if most > 0.0 { x / most } else { 0.0 })
                .collect()
        })
        .collect()
}

/// Per bone, its soft-tissue amplitude (mm) and field.
fn soft_fields(
    rng: &mut SplitMix64,
    o: &HumanoidOptions,
    sk: &Skeleton,
    attach: &[MarkerAttach],
) -> Vec<(f64, SoftField)> {
    (0..sk.bones.len())
        .map(|b| {
            let markers: Vec<V> = attach
                .iter()
                .filter(|m| m.bone == b)
                .map(|m| m.offset)
                .collect();
            let mut support = markers.clone();
            support.extend([Vector3::zeros(), sk.bones[b].tail]);
            let amp = o.soft_tissue_mm * rng.uniform(2.0 / 3.0, 4.0 / 3.0);
            (amp, SoftField::with_support(rng, &support, &markers))
        })
        .collect()
}

/// Marker trajectories: `T_b(f) · (offset + soft)` plus noise; returns the
/// positions and the soft-tissue displacements.
fn trajectories(
    rng: &mut SplitMix64,
    o: &HumanoidOptions,
    truth: &Animation,
    attach: &[MarkerAttach],
    fields: &[(f64, SoftField)],
) -> (Positions, Vec<V>) {
    let gains = soft_gains(truth);
    let nm = attach.len();
    let mut positions = Positions::missing(o.frames, nm);
    let mut soft = Vec::with_capacity(o.frames * nm);
    #[allow(clippy::needless_range_loop)] // f indexes poses, gains and positions
    for f in 0..o.frames {
        let poses = truth.world_poses(f);
        for (m, a) in attach.iter().enumerate() {
            let (amp, field) = &fields[a.bone];
            let d = field.at(&a.offset) * (amp * gains[a.bone][f]);
            let mut w = (poses[a.bone] * Point3::from(a.offset + d)).coords;
            if o.noise_mm > 0.0 {
                w += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * o.noise_mm;
            }
            positions.set(f, m, Some(w));
            soft.push(d);
        }
    }
    (positions, soft)
}

/// Occlusions: `o.gaps` runs of 3..=`gap_frames` frames (at most the
/// take) of one marker.
fn occlude(rng: &mut SplitMix64, o: &HumanoidOptions, positions: &mut Positions) -> Vec<Gap> {
    (0..o.gaps)
        .map(|_| {
            let marker = rng.below(positions.markers());
            let frames = rng.range_inclusive(MIN_GAP_FRAMES, o.gap_frames.min(o.frames));
            let start = rng.below(o.frames - frames + 1);
            for f in start..start + frames {
                positions.set(f, marker, None);
            }
            Gap {
                marker,
                start,
                frames,
            }
        })
        .collect()
}

/// What a solver gets: the tree, anatomical joint models and marker
/// columns, no offsets.
fn body_spec(attach: &[MarkerAttach], labels: &[String]) -> BodySpec {
    let bones = FULL_BODY
        .iter()
        .enumerate()
        .map(|(b, (name, parent, joint))| BoneSpec {
            name: name.to_string(),
            parent: parent.map(bone_index),
            joint: *joint,
            markers: (0..attach.len()).filter(|&m| attach[m].bone == b).collect(),
        })
        .collect();
    BodySpec {
        bones,
        labels: labels.to_vec(),
    }
}

/// Generate a take (module docs).
pub fn synthetic_humanoid(o: &HumanoidOptions) -> Result<SyntheticHumanoid> {
    o.validate()?;
    let mut rng = SplitMix64::new(o.seed);
    let scale = rng.uniform(0.92, 1.08);
    let widths = joint_widths(o.seed);
    let table = marker_table(o.clusters, scale, &widths);
    check_size("synthetic humanoid", o.frames, table.len())?;
    let attach: Vec<MarkerAttach> = table
        .into_iter()
        .map(|(label, bone, p)| {
            let jitter = Vector3::from_fn(|_, _| rng.uniform(-4.0, 4.0));
            MarkerAttach {
                label,
                bone,
                offset: p + jitter,
            }
        })
        .collect();
    let labels: Vec<String> = attach.iter().map(|m| m.label.clone()).collect();
    let sk = skeleton(scale);
    let fields = soft_fields(&mut rng, o, &sk, &attach);
    let truth = animation(&mut rng, o, sk, scale)?;
    let (mut positions, soft_tissue) = trajectories(&mut rng, o, &truth, &attach, &fields);
    let gaps = occlude(&mut rng, o, &mut positions);
    let spec = body_spec(&attach, &labels);
    spec.validate()?;
    Ok(SyntheticHumanoid {
        positions,
        labels,
        truth,
        attach,
        spec,
        soft_tissue,
        gaps,
        rate: o.rate,
        subject: measured_widths(o.seed, scale, &widths),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::JointModel;

    fn take(o: HumanoidOptions) -> SyntheticHumanoid {
        synthetic_humanoid(&o).unwrap()
    }

    fn bits(p: &Positions) -> Vec<u64> {
        p.as_slice().iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn deterministic_per_seed() {
        let o = HumanoidOptions {
            frames: 200,
            noise_mm: 0.5,
            ..Default::default()
        };
        let (a, b) = (take(o.clone()), take(o.clone()));
        assert_eq!(bits(&a.positions), bits(&b.positions));
        assert_eq!(a.gaps, b.gaps);
        assert_eq!(a.truth.skeleton, b.truth.skeleton);
        let c = take(HumanoidOptions { seed: 2, ..o });
        assert_ne!(bits(&a.positions), bits(&c.positions));
        assert_ne!(a.truth.skeleton, c.truth.skeleton, "size drawn per seed");
    }

    fn markers_on(h: &SyntheticHumanoid, bone: &str) -> Vec<String> {
        let b = h.truth.skeleton.index_of(bone).unwrap();
        h.spec.bones[b]
            .markers
            .iter()
            .map(|&c| h.labels[c].clone())
            .collect()
    }

    #[test]
    fn full_body_counts_and_joint_models() {
        let h = take(HumanoidOptions {
            frames: 50,
            ..Default::default()
        });
        let sk = &h.truth.skeleton;
        sk.validate().unwrap();
        assert!(sk.bones.len() >= 15);
        assert_eq!(h.labels.len(), 39, "Plug-in Gait's 39 markers");
        assert_eq!(h.spec.bones.len(), sk.bones.len());
        for (spec, bone) in h.spec.bones.iter().zip(&sk.bones) {
            assert_eq!((&spec.name, spec.parent), (&bone.name, bone.parent));
            assert_eq!(spec.joint, bone.dof.model(), "{}", bone.name);
        }
        for side in ["L", "R"] {
            for limb in ["thigh", "shank", "foot", "upper_arm", "forearm"] {
                let n = markers_on(&h, &format!("{side}_{limb}")).len();
                assert!((2..=4).contains(&n), "{side}_{limb}: {n} markers");
            }
            assert_eq!(
                markers_on(&h, &format!("{side}_hand")),
                [format!("{side}FIN")]
            );
            let joint = |b: &str| h.spec.bones[sk.index_of(&format!("{side}_{b}")).unwrap()].joint;
            for b in ["thigh", "foot", "upper_arm", "hand"] {
                assert_eq!(joint(b), JointModel::Spherical, "{side}_{b}");
            }
            for b in ["shank", "forearm"] {
                assert_eq!(joint(b), JointModel::Hinge2, "{side}_{b}");
            }
        }
        let clustered = take(HumanoidOptions {
            frames: 50,
            clusters: true,
            ..Default::default()
        });
        for b in ["L_thigh", "R_shank"] {
            assert_eq!(markers_on(&clustered, b).len(), 5, "{b}");
        }
    }

    /// Joint markers are on their joint: at the joint's level within the
    /// 4 mm placement jitter, and within 70 mm (skin, the widest joint at
    /// the largest size and width factors: 50 · 1.08 · 1.15 + 4) of the
    /// centre.
    #[test]
    fn joint_markers_sit_on_their_joints() {
        let h = take(HumanoidOptions {
            frames: 20,
            ..Default::default()
        });
        let sk = &h.truth.skeleton;
        for side in ["L", "R"] {
            for (marker, bone, child) in [
                ("KNE", "thigh", "shank"),
                ("ANK", "shank", "foot"),
                ("ELB", "upper_arm", "forearm"),
                ("WRA", "forearm", "hand"),
                ("WRB", "forearm", "hand"),
            ] {
                let m = h
                    .attach
                    .iter()
                    .find(|a| a.label == format!("{side}{marker}"))
                    .unwrap();
                assert_eq!(sk.bones[m.bone].name, format!("{side}_{bone}"));
                let centre = sk.bones[sk.index_of(&format!("{side}_{child}")).unwrap()].offset;
                assert!(
                    (m.offset.y - centre.y).abs() <= 4.0 + 1e-9,
                    "{side}{marker}"
                );
                assert!((m.offset - centre).norm() < 70.0, "{side}{marker}");
            }
        }
    }

    /// Joint widths differ between seeds, stay within the spread, and leave
    /// the seed's other draws alone (the same truth for the same seed).
    #[test]
    fn joint_widths_vary_per_seed_within_the_spread() {
        let (a, b) = (joint_widths(1), joint_widths(2));
        assert_ne!(a, b);
        for s in 1..=50 {
            for w in joint_widths(s) {
                assert!(
                    (1.0 - WIDTH_SPREAD..=1.0 + WIDTH_SPREAD).contains(&w),
                    "{w}"
                );
            }
        }
        let h = take(HumanoidOptions {
            frames: 20,
            ..Default::default()
        });
        let sk = &h.truth.skeleton;
        let width = |m: &str, child: &str| {
            let a = h.attach.iter().find(|a| a.label == m).unwrap();
            let c = sk.bones[sk.index_of(child).unwrap()].offset;
            (a.offset.x - c.x).abs()
        };
        // KNE's lateral offset is the nominal 50 mm times size and width,
        // within the 4 mm jitter.
        let scale = sk.bones[sk.index_of("L_shank").unwrap()].offset.norm() / 430.0;
        let w = joint_widths(1);
        assert!((width("LKNE", "L_shank") - 50.0 * scale * w[0]).abs() <= 4.0 + 1e-9);
        assert!((width("RANK", "R_foot") - 40.0 * scale * w[1]).abs() <= 4.0 + 1e-9);
        // The lab's measurements: the marker at half the width plus half a
        // marker from the centre (before the placement), ± the calipers.
        let measured = |name: &str| h.subject.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(h.subject.len(), 6);
        for (name, nominal, k) in [
            ("LKneeWidth", 50.0, 0),
            ("RKneeWidth", 50.0, 0),
            ("LAnkleWidth", 40.0, 1),
            ("RElbowWidth", 38.0, 2),
        ] {
            let truth = 2.0 * nominal * scale * w[k] - MARKER_DIAMETER_MM;
            let error = measured(name) - truth;
            assert!(
                error.abs() <= WIDTH_MEASUREMENT_MM + 1e-9,
                "{name}: {error}"
            );
        }
        let widths = crate::kinematic::joint_width::JointWidths::from_subject(&h.subject);
        assert!(widths.knee.iter().chain(&widths.elbow).all(Option::is_some));
    }

    #[test]
    fn markers_are_forward_kinematics_plus_soft_tissue() {
        let h = take(HumanoidOptions {
            frames: 120,
            ..Default::default()
        });
        let nm = h.labels.len();
        let mut checked = 0;
        for f in 0..120 {
            let poses = h.truth.world_poses(f);
            for (m, a) in h.attach.iter().enumerate() {
                let Some(p) = h.positions.get(f, m) else {
                    continue;
                };
                let want = poses[a.bone] * Point3::from(a.offset + h.soft_tissue[f * nm + m]);
                assert!((p - want.coords).norm() < 1e-9, "frame {f} {}", a.label);
                checked += 1;
            }
        }
        assert!(checked > 100 * nm);
        let rigid = take(HumanoidOptions {
            frames: 120,
            soft_tissue_mm: 0.0,
            gaps: 0,
            ..Default::default()
        });
        assert!(rigid.soft_tissue.iter().all(|d| d.norm() == 0.0));
        for f in [0, 60, 119] {
            let want = rigid.truth.marker_positions(f, &rigid.attach);
            for (m, w) in want.iter().enumerate() {
                assert!((rigid.positions.get(f, m).unwrap() - w).norm() < 1e-9);
            }
        }
    }

    /// Per bone, the largest displacement is reached at its joint's largest
    /// angle and is 10–20 mm (the head: none).
    #[test]
    fn soft_tissue_is_10_to_20_mm_at_the_largest_joint_angle() {
        let h = take(HumanoidOptions::default());
        let (nf, nm) = (h.positions.frames(), h.labels.len());
        for (b, bone) in h.truth.skeleton.bones.iter().enumerate() {
            let largest = |f: usize| -> f64 {
                (0..nm)
                    .filter(|&m| h.attach[m].bone == b)
                    .map(|m| h.soft_tissue[f * nm + m].norm())
                    .fold(0.0, f64::max)
            };
            let peak = (0..nf).map(largest).fold(0.0, f64::max);
            if bone.name == "head" {
                assert_eq!(peak, 0.0);
                continue;
            }
            let driver = if b == 0 {
                h.truth.skeleton.index_of("L_thigh").unwrap()
            } else {
                b
            };
            let angle = |f: usize| h.truth.local_rotation(f, driver).angle();
            let widest = (0..nf)
                .max_by(|&i, &j| angle(i).total_cmp(&angle(j)))
                .unwrap();
            let calm = (0..nf)
                .min_by(|&i, &j| angle(i).total_cmp(&angle(j)))
                .unwrap();
            assert!((10.0..=20.0).contains(&peak), "{}: {peak:.2} mm", bone.name);
            if b > 0 {
                assert!((largest(widest) - peak).abs() < 1e-9, "{}", bone.name);
                assert!(largest(calm) < 0.8 * peak, "{}", bone.name);
            }
        }
    }

    #[test]
    fn gaps_are_runs_of_several_frames_and_nothing_else_is_missing() {
        let o = HumanoidOptions {
            frames: 300,
            gaps: 20,
            gap_frames: 25,
            ..Default::default()
        };
        let h = take(o.clone());
        assert_eq!(h.gaps.len(), 20);
        let mut hole = vec![false; 300 * h.labels.len()];
        for g in &h.gaps {
            assert!((MIN_GAP_FRAMES..=25).contains(&g.frames) && g.start + g.frames <= 300);
            for f in g.start..g.start + g.frames {
                hole[f * h.labels.len() + g.marker] = true;
            }
        }
        for f in 0..300 {
            for m in 0..h.labels.len() {
                assert_eq!(h.positions.is_visible(f, m), !hole[f * h.labels.len() + m]);
            }
        }
        assert!(hole.iter().filter(|&&x| x).count() >= 20 * MIN_GAP_FRAMES);
        let none = take(HumanoidOptions { gaps: 0, ..o });
        assert!(none.positions.as_slice().iter().all(|x| x.is_finite()));
    }

    /// Every joint moves enough in every degree of freedom to be determined:
    /// spans of the hip's and shoulder's three angles, the knee's and
    /// elbow's flexion.
    #[test]
    fn every_joint_has_range_and_amplitude_scales_it() {
        let o = HumanoidOptions::default();
        let span = |amplitude: f64, bone: &str, k: usize| {
            let a = joint_angles(
                &mut SplitMix64::new(3),
                &HumanoidOptions {
                    amplitude,
                    ..o.clone()
                },
            );
            let c = &a[bone_index(bone)][k];
            c.iter().cloned().fold(f64::MIN, f64::max) - c.iter().cloned().fold(f64::MAX, f64::min)
        };
        for (bone, k, least) in [
            ("L_thigh", 0, 60.0),
            ("L_thigh", 1, 20.0),
            ("R_thigh", 2, 20.0),
            ("L_upper_arm", 0, 60.0),
            ("R_upper_arm", 1, 30.0),
            ("L_upper_arm", 2, 40.0),
            ("R_shank", 0, 60.0),
            ("L_forearm", 0, 50.0),
            ("L_forearm", 1, 40.0),
        ] {
            let s = span(1.0, bone, k);
            assert!(s >= least, "{bone} channel {k}: span {s:.1}°");
        }
        // Walk only: the hip flexes 50° but neither abducts nor rotates.
        assert!((span(0.0, "L_thigh", 0) - 50.0).abs() < 1.0);
        assert!(span(0.0, "L_thigh", 1) < 1e-9);
    }

    #[test]
    fn bad_options_are_named() {
        let base = HumanoidOptions::default();
        for (o, word) in [
            (
                HumanoidOptions {
                    frames: 1,
                    ..base.clone()
                },
                "frames",
            ),
            (
                HumanoidOptions {
                    rate: 0.0,
                    ..base.clone()
                },
                "rate",
            ),
            (
                HumanoidOptions {
                    soft_tissue_mm: -1.0,
                    ..base.clone()
                },
                "soft_tissue_mm",
            ),
            (
                HumanoidOptions {
                    noise_mm: f64::NAN,
                    ..base.clone()
                },
                "noise_mm",
            ),
            (
                HumanoidOptions {
                    amplitude: 5.0,
                    ..base.clone()
                },
                "amplitude",
            ),
            (
                HumanoidOptions {
                    gap_frames: 2,
                    ..base.clone()
                },
                "gap_frames",
            ),
            (
                HumanoidOptions {
                    frames: 10_000_000,
                    ..base.clone()
                },
                "samples",
            ),
        ] {
            let e = synthetic_humanoid(&o).unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
    }

    #[test]
    fn noise_has_the_asked_deviation() {
        let o = HumanoidOptions {
            frames: 200,
            gaps: 0,
            ..Default::default()
        };
        let clean = take(o.clone());
        let noisy = take(HumanoidOptions { noise_mm: 2.0, ..o });
        let d: Vec<f64> = clean
            .positions
            .as_slice()
            .iter()
            .zip(noisy.positions.as_slice())
            .map(|(a, b)| b - a)
            .collect();
        let sd = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        assert!((sd - 2.0).abs() < 0.05, "sd {sd}");
    }
}
