//! Initialisation of the articulated fit from what the per-segment tools
//! give, and the gauge rows.
//!
//! 1. Every bone with ≥ 3 markers: a per-frame rigid track (`track`).
//! 2. In tree order, each joint centre in the parent's frame: SCoRE/SARA
//!    (`crate::joints::estimate_joint`) when both bones have a track and
//!    the estimate is not degenerate; else the Harrington regression for
//!    a hip (`hip_regression`); else the parent's marker nearest to the
//!    bone's markers (the marker on the joint: knee, ankle, elbow, wrist).
//!    A bone with 1–2 markers is then tracked from its joint centre plus
//!    its markers (plus its children's markers if it has none).
//!    **Pass two**: a centre placed from a joint marker is placed again by
//!    the joint-width rules (`joint_width`: Plug-in Gait's medial offset
//!    along the flexion axis, which needs pass one's hinge axes; the
//!    midpoint of WRA/WRB), and every bone is placed again from those
//!    centres (their tracks hang on them: the shank's KNE–TIB–ANK is near
//!    collinear, the knee centre–TIB–ANK is not). The marker prior then
//!    holds the centre near the rule's point. A knee centre from SCoRE/SARA
//!    (hinge or hinge2, the thigh carrying KNE/KNM) keeps SARA's position
//!    across the flexion axis and takes the rule's along it, held there by
//!    the same weak prior along the axis only
//!    (`joint_width::JointMarker::slides_score_centre`).
//!
//!    Measured (`examples/humanoid_fit`, seeds 1–10, 200 frames, 18 Dec
//!    2026), before → after: knee centres 19–62 → 3–29 mm (mean 46 → 16),
//!    mean over the 14 joints 14.7 → 9.7 mm, the right knee's initial
//!    axis on seeds 1 and 8 33° / 41° → 13° / 24° off (the wrong basin of
//!    `fit`'s docs), fits at the 50-iteration limit 4 → 3 of 10 (all
//!    converge by the function tolerance within 111 iterations), and no
//!    NaN fit (seed 6 ended NaN before: `track::swing_between`).
//!
//!    **The prior's anchor.** Where the parent's origin is free (its
//!    centre from SCoRE/SARA, not slid: `origin_is_free`) the marker
//!    prior holds P(o_b − m̄) at its initial value, m̄ the mean of the
//!    parent's markers the rule used (WRA + WRB on the forearm;
//!    `marker_prior`), not o_b alone: o_b is measured from the parent's
//!    origin, which the fit moves relative to the parent's markers (the
//!    SCoRE elbow in the forearm's frame), and a prior on o_b alone kept
//!    the wrist where the initial elbow put it, so the forearm came out
//!    5–12 % short on 17 of 20 arms. Where the origin is held (a thigh
//!    below a regression hip, `origin_is_free` false) a prior on o_b
//!    alone let the parent's markers slide around the centre instead:
//!    CMU 01_01's left knee ended 177 mm from LKNE (57 mm after the
//!    initialisation), its shank 568 mm against the right's 457 (the
//!    markers say ≈ 430: LKNE–LANK 428.8 ± 6.2 mm, RKNE–RANK 432.2 ± 6.4).
//!    So there the weight is split between two priors, on o_b and on
//!    P(o_b − m̄) of the rule's markers (each at weight/2 in the squared
//!    sense, so the rule counts as much as before). Measured 22 Dec 2026
//!    (before → after): CMU left knee 177 → 54 mm from LKNE (the right
//!    73 → 57), shanks 568 / 457 → 486 / 465 mm, thighs 392 / 435 → 406 /
//!    437; Vicon CGM walk (`tests/body_cgm.rs`) ankles 18.5 / 11.2 → 8.4 /
//!    8.7 mm from CGM 2.4's, knees 29.9 / 32.8 → 30.3 / 32.9, hips within
//!    0.6 mm; humanoid (seeds 1–10) mean centre 8.4 → 7.8 mm, worst length
//!    5.59 → 5.16 % (largest 8.23 → 7.33), bone pose 1.48° / 2.18 → 1.45° /
//!    2.16 mm. Tried and not kept: the second prior at full weight (seed
//!    2's left knee 21.1 → 26.4 mm), along the knee axis only (CMU's knee
//!    stays 177 mm off), the anchored prior alone (the Vicon CGM left knee
//!    104 mm from CGM 2.4's: the thigh turned about its hip–KNE line). On
//!    CMU the left shoulder (SCoRE on a planar arm swing, held by nothing
//!    along the swing axis) ends in another basin with it: 122 → 20 mm
//!    from LSHO, thorax origin to shoulder 424 → 511 mm against the
//!    right's 418 (until the shoulder rule below). The slid
//!    SCoRE knee (a thigh with its own cluster under a regression hip,
//!    the Vicon CGM walk) had the same weakness along its axis: held in
//!    the thigh's frame only, the cluster turned and KNE ended 33 / 29 mm
//!    from the knee instead of the rule's 54; its axial prior is now split
//!    the same way (one loop for both kinds of rule centre), measured 22
//!    Dec 2026: Vicon CGM knees 29.3 / 32.6 → 16.2 / 16.9 mm from CGM
//!    2.4's (`tests/body_cgm.rs`), ankles 7.6 / 8.1 → 6.7 / 7.4, hips
//!    within 1.4 mm; the humanoid and CMU 01_01 (their knees are placed
//!    from KNE, not slid) unchanged. **Pass two's
//!    frames.** A rule's point is in pass one's parent track coordinates;
//!    a parent without a track of its own (the shank: knee centre, TIB,
//!    ANK) is tracked again from its moved centre, so the point is carried
//!    to the new track (`place_all`); before, the ankle landed ≈ 20 mm
//!    medial of the rule's point (rule 56–62 mm from ANK instead of its
//!    39–43 mm).
//!
//!    **The shoulder.** An upper arm carrying SHO and ELB under Plug-in
//!    Gait's thorax markers (C7, T10, CLAV, STRN) whose centre SCoRE did
//!    not place (degenerate: the nearest-point rule put it on a thorax
//!    marker) or placed ill-conditioned (conditioning below
//!    `SHOULDER_WEAK_SCORE` = 2 × `JointOptions::min_conditioning`, where
//!    SCoRE itself drops a direction) takes its centre from Rab et al.'s
//!    rule (`joint_width`: 17 % of SHO–ELB below SHO along the thorax's
//!    up axis), held by two priors splitting the marker prior's weight
//!    (`shoulder_priors`): SHO's offset in the upper arm (the centre
//!    relative to the acromion marker) and the centre in the thorax frame
//!    relative to the thorax markers' mean (the acromion rides on the
//!    scapula, which follows the thorax more than the humerus: the model
//!    attaches SHO to the humerus, `segments::skeletons`, and with only the
//!    first prior the fit rotated the arm to pull the centre towards SHO).
//!    Measured 22 Dec 2026 on CMU 01_01 (`examples/body_speed --cmu`),
//!    before → after: SCoRE's conditioning 0.068 (left, near-planar swing)
//!    and 0.038 (right, degenerate); shoulders 18.3 / 129.2 → 47.0 / 45.5
//!    mm from LSHO / RSHO (the rule 54.5 / 59.7; the right was on a thorax
//!    marker), thorax origin to shoulder 511.1 / 418.4 → 463.9 / 450.6 mm
//!    (18 → 2.9 %: no symmetry warning), the centre 40 / 35 mm below SHO
//!    along the thorax's up axis (the left was 10 mm above it) and 21 / 22
//!    mm medial of it; upper arms (shoulder
//!    to elbow) 377 / 394 → 341 / 347 mm; knees 53.7 / 57.6 → 52.4 / 56.8
//!    mm from KNE, shanks 486 / 465 → 486 / 461, thighs 406 / 437 → 404 /
//!    434; upper-arm marker RMS 7.5 / 7.9 → 9.1 / 8.8 mm and the final
//!    cost 1.81e6 → 2.13e6 (the priors hold the centre against SHO's pull);
//!    converged (coarse 91 + full 29 iterations, 151 + 20 before). On the
//!    humanoid (seeds 1–10) the shoulders' conditioning is 0.094–0.234:
//!    only seed 4's left shoulder (0.094) takes the rule, its initial
//!    error 7.7 → 16.3 mm (the humanoid's SHO, 45 mm above and 15 mm
//!    lateral of the centre, is the generator's choice, not anatomy; the
//!    rule puts the centre ≈ 59 mm below it), fitted 5.4 → 5.0 mm; every
//!    summary number unchanged (mean centre 7.8 mm, worst length 5.16 %,
//!    pose 1.45° / 2.16 mm). Tried and not kept (CMU L / R from the thorax
//!    origin, from SHO; humanoid): the rule at every shoulder with the SHO
//!    prior alone, 515 / 438 mm (15.0 %), 42 / 60 mm, humanoid shoulders
//!    fitted 2.5 / 1.9 → 3.9 / 3.3 mm, pose 1.45° → 1.97°; SCoRE's
//!    centre slid to the rule along the swing axis (the knee's way) with
//!    a prior along it, 520 / 440 mm (15.4 %: still warned), pose 1.75°;
//!    the second prior on the centre in the thorax frame from its origin
//!    instead of the markers' mean, 462 / 427 mm but the left knee 58.8 mm
//!    from LKNE and its shank 494 mm; both priors at full weight, 460 /
//!    445 mm, 50 / 50 mm, seed 4's shoulder 5.4 → 7.1 mm.
//!
//!    Measured (`examples/humanoid_fit`, seeds 1–10, 200 frames, 19 Dec
//!    2026), before → after both: mean centre over the 14 joints 10.2 →
//!    8.4 mm, wrists (hands) 15.6 / 15.5 → 6.8 / 6.0 mm, ankles 12.4 /
//!    17.6 → 12.3 / 14.2 mm (the rule now 39–43 mm from ANK, the truth
//!    33–52), worst bone length per seed 4.3–14.7 → 2.7–8.2 % (forearms
//!    −12…+1 → −7…+8 %), bone pose 2.19° / 2.49 mm → 1.48° / 2.18 mm
//!    against Kabsch's 2.14° / 3.84 (rotation 31 % below on the mean);
//!    seed 5's left forearm 46.8 → 6.5 mm. Knees unchanged (16–17 mm
//!    mean: the knee rule's width, 51–58 mm from KNE against the truth's
//!    41–60). 9 of 10 fits stop at the 50-iteration limit (3 before);
//!    with 300 iterations the mean centre is 8.2 mm and 2 still stop.
//! 3. Bone frames (a hinge2's second axis: the bone's long axis made
//!    orthogonal to the flexion axis): the root's is its track frame (origin at its markers'
//!    centroid), every other bone's is its parent's at the reference frame
//!    (all local rotations ≈ identity there); hinge axes are the principal
//!    direction of the local rotation vectors; angles are the twists.
//!
//! **Gauge.** A bone's frame orientation is arbitrary (q_b → q_b·C with
//! its markers and children's offsets rotated by Cᵀ), the root's origin too
//! (t → t + R c with its points moved by −c). Fixed by linear rows on the
//! shared parameters that are exactly zero on the gauge orbit's point
//! nearest the initialisation: per bone Σ_p p⁰ × p = 0 over its markers
//! and its children's offsets (the Procrustes condition; for a hinge only
//! its component along the axis, for a hinge2 along the second axis), and
//! for the root mean(p) = mean(p⁰).

use crate::error::{Error, Result};
use crate::joints::{estimate_joint, JointChoice, JointKind, JointOptions};
use crate::kinematic::hip_regression::{find_pelvis_markers, harrington};
use crate::kinematic::joint_width::{
    centre_from_joint_markers, is_acromion, joint_marker, rule_markers, shoulder_centre, thorax_up,
    JointMarker, JointSite, JointWidths,
};
use crate::kinematic::params::{BodyState, Frames, Kind, Layout, Shared};
use crate::kinematic::problem::{Prior, Ref};
use crate::kinematic::skeleton::{BodySpec, JointModel};
use crate::kinematic::track::{track_points, track_two, PointTracks, Track};
use crate::markers::Positions;
use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};

/// The initial state with its layout and rows.
pub struct Init {
    pub layout: Layout,
    pub state: BodyState,
    pub priors: Vec<Prior>,
    pub warnings: Vec<String>,
    /// Per bone: where its joint centre came from ("score", "regression",
    /// "marker", "root").
    pub centre_source: Vec<&'static str>,
    /// Per bone: the take columns of the parent's joint markers its centre
    /// was placed from by a rule (`joint_width`; empty: no rule), for
    /// `drift`.
    pub rule_columns: Vec<Vec<usize>>,
    /// Per bone whose centre SCoRE placed and no rule moved (an elbow,
    /// `JointMarker::slides_score_centre`): the take columns of the joint
    /// markers beside it that a rule would have used (ELB), for `drift`;
    /// empty elsewhere. No prior holds such a centre to them.
    pub score_columns: Vec<Vec<usize>>,
}

/// Settings the initialisation reads.
pub struct InitOptions<'a> {
    pub joints: &'a JointOptions,
    pub hip_prior_weight: f64,
    pub marker_prior_weight: f64,
    pub mm_per_unit: f64,
    /// The subject's measured joint widths (`joint_width::JointWidths`).
    pub widths: &'a JointWidths,
}

/// Tracks and joint centres in track coordinates, before the bone frames.
struct Centres {
    tracks: Vec<Track>,
    /// Joint centre in the parent's track coordinates.
    parent_side: Vec<Vector3<f64>>,
    /// Bone origin in its own track coordinates.
    origin: Vec<Vector3<f64>>,
    kinds: Vec<Kind>,
    source: Vec<&'static str>,
    /// SCoRE's conditioning per bone (smallest / largest singular value),
    /// where SCoRE ran; 0 where it did not.
    conditioning: Vec<f64>,
    /// Hip regression per bone (parent track coordinates).
    hip: Vec<Option<Vector3<f64>>>,
}

fn column_points(pos: &Positions, cols: &[usize]) -> PointTracks {
    cols.iter()
        .map(|&c| (0..pos.frames()).map(|f| pos.get(f, c)).collect())
        .collect()
}

/// The frame with the most visible markers of the body (first of ties).
fn reference_frame(pos: &Positions, spec: &BodySpec) -> usize {
    let cols: Vec<usize> = spec
        .bones
        .iter()
        .flat_map(|b| b.markers.iter().copied())
        .collect();
    (0..pos.frames())
        .max_by_key(|&f| {
            let n = cols.iter().filter(|&&c| pos.get(f, c).is_some()).count();
            (n, usize::MAX - f)
        })
        .unwrap_or(0)
}

fn kind_of(model: JointModel) -> Kind {
    match model {
        JointModel::Free => Kind::Root,
        JointModel::Spherical | JointModel::Auto => Kind::Spherical,
        JointModel::Hinge => Kind::Hinge,
        JointModel::Hinge2 => Kind::Hinge2,
    }
}

/// All markers of bone b's descendants (for bones with no markers).
fn descendant_markers(spec: &BodySpec, b: usize) -> Vec<usize> {
    let mut out = Vec::new();
    for (c, bone) in spec.bones.iter().enumerate() {
        if bone.parent == Some(b) {
            out.extend(bone.markers.iter().copied());
            if bone.markers.is_empty() {
                out.extend(descendant_markers(spec, c));
            }
        }
    }
    out
}

/// Hip centres (root track coordinates) for the root's children that sit
/// below the pelvis on one side, when the pelvis markers are on the root.
fn hip_centres(
    pos: &Positions,
    spec: &BodySpec,
    root: &Track,
    o: &InitOptions,
) -> Vec<Option<Vector3<f64>>> {
    let mut out = vec![None; spec.bones.len()];
    let Some(pm) = find_pelvis_markers(&spec.labels) else {
        return out;
    };
    if ![pm.lasi, pm.rasi, pm.lpsi, pm.rpsi]
        .iter()
        .all(|c| spec.bones[0].markers.contains(c))
    {
        return out;
    }
    let (mut sum, mut n) = ([Vector3::zeros(); 2], 0usize);
    for f in (0..pos.frames()).filter(|&f| root.valid[f]) {
        if let Some(h) = harrington(pos, &pm, f, o.mm_per_unit) {
            sum[0] += root.to_local(f, &h[0]);
            sum[1] += root.to_local(f, &h[1]);
            n += 1;
        }
    }
    if n == 0 {
        return out;
    }
    let hips = [sum[0] / n as f64, sum[1] / n as f64];
    let mid = (hips[0] + hips[1]) * 0.5;
    let lateral = (hips[1] - hips[0]).normalize();
    let centroid = root.local.iter().sum::<Vector3<f64>>() / root.local.len() as f64;
    let down = mid - centroid;
    let taken = &mut [false; 2];
    for (c, bone) in spec.bones.iter().enumerate().skip(1) {
        if bone.parent != Some(0) || bone.markers.is_empty() || bone.joint == JointModel::Hinge {
            continue;
        }
        let mean = mean_local(pos, &bone.markers, root);
        let Some(m) = mean else { continue };
        // Below the hips (past their midpoint, seen from the pelvis
        // markers' centroid) and on one side.
        let side = if (m - mid).dot(&lateral) > 0.0 { 1 } else { 0 };
        if (m - mid).dot(&down) > 0.0 && !taken[side] {
            taken[side] = true;
            out[c] = Some(hips[side]);
        }
    }
    out
}

/// Mean of the markers' samples in a track's coordinates.
fn mean_local(pos: &Positions, cols: &[usize], t: &Track) -> Option<Vector3<f64>> {
    let step = (pos.frames() / 200).max(1);
    let (mut s, mut n) = (Vector3::zeros(), 0usize);
    for f in (0..pos.frames()).step_by(step).filter(|&f| t.valid[f]) {
        for &c in cols {
            if let Some(y) = pos.get(f, c) {
                s += t.to_local(f, &y);
                n += 1;
            }
        }
    }
    (n > 0).then(|| s / n as f64)
}

/// The parent's point (marker or origin) nearest on average to `cols`.
fn nearest_parent_point(
    pos: &Positions,
    parent: &Track,
    origin: &Vector3<f64>,
    cols: &[usize],
) -> Vector3<f64> {
    let Some(target) = mean_local(pos, cols, parent) else {
        return *origin;
    };
    parent
        .local
        .iter()
        .chain(std::iter::once(origin))
        .min_by(|a, b| (*a - target).norm().total_cmp(&(*b - target).norm()))
        .copied()
        .unwrap_or(*origin)
}

fn choice(model: JointModel) -> JointChoice {
    match model {
        JointModel::Hinge | JointModel::Hinge2 => JointChoice::Forced(JointKind::Hinge),
        JointModel::Auto => JointChoice::Auto,
        _ => JointChoice::Forced(JointKind::Universal),
    }
}

/// The parent-side point `cp` in the child's track coordinates, mean over
/// the frames the child's track is valid.
fn mean_in_child(ptrack: &Track, t: &Track, cp: &Vector3<f64>, nf: usize) -> Vector3<f64> {
    let (s, n) = (0..nf)
        .filter(|&f| t.valid[f])
        .fold((Vector3::zeros(), 0usize), |(s, n), f| {
            (s + t.to_local(f, &ptrack.apply(f, cp)), n + 1)
        });
    s / n.max(1) as f64
}

/// Joint centre of non-root bone b (parent already placed) and its track;
/// returns the track and the bone's markers in track coordinates.
#[allow(clippy::too_many_arguments)] // the initialisation's shared context
fn place_bone(
    pos: &Positions,
    spec: &BodySpec,
    b: usize,
    c: &mut Centres,
    own: Option<Track>,
    reference: usize,
    o: &InitOptions,
    fixed: Option<Vector3<f64>>,
    warnings: &mut Vec<String>,
) -> Result<(Track, Vec<Vector3<f64>>)> {
    let bone = &spec.bones[b];
    let p = bone.parent.expect("non-root bone");
    let pname = &spec.bones[p].name;
    if let Some(t) = &own {
        match estimate_joint(
            pname,
            &c.tracks[p].motion(),
            &bone.name,
            &t.motion(),
            choice(bone.joint),
            o.joints,
        ) {
            Ok(j) if !j.degenerate => {
                if bone.joint == JointModel::Auto && j.kind == JointKind::Hinge {
                    c.kinds[b] = Kind::Hinge;
                }
                c.parent_side[b] = j.centre_parent;
                c.origin[b] = j.centre_child;
                c.source[b] = "score";
                c.conditioning[b] = j.conditioning;
                warnings.extend(j.warnings);
                // Pass two: SCoRE's centre slid along the flexion axis to
                // the joint-marker rule (`joint_marker_centres`); the child
                // side is the same world point in the child's track.
                if let Some(f) = fixed {
                    c.parent_side[b] = f;
                    c.origin[b] = mean_in_child(&c.tracks[p], t, &f, pos.frames());
                }
                let local = t.local.clone();
                return Ok((own.expect("checked"), local));
            }
            Ok(_) => warnings.push(format!(
                "joint {pname}-{}: the motion does not determine the centre (SCoRE degenerate)",
                bone.name
            )),
            Err(e) => warnings.push(e.to_string()),
        }
    }
    let cols = if bone.markers.is_empty() {
        descendant_markers(spec, b)
    } else {
        bone.markers.clone()
    };
    if cols.is_empty() {
        return Err(Error::invalid(format!(
            "body bone '{}' has no markers and no children with markers: nothing places it",
            bone.name
        )));
    }
    let ptrack = &c.tracks[p];
    let (cp, src) = match (c.hip[b], fixed) {
        (Some(h), _) => (h, "regression"),
        (None, Some(f)) => (f, "marker"),
        (None, None) => (
            nearest_parent_point(pos, ptrack, &c.origin[p], &cols),
            "marker",
        ),
    };
    c.parent_side[b] = cp;
    c.source[b] = src;
    let nf = pos.frames();
    let centre: Vec<Vector3<f64>> = (0..nf).map(|f| ptrack.apply(f, &cp)).collect();
    if let Some(t) = own {
        c.origin[b] = mean_in_child(ptrack, &t, &cp, nf);
        let local = t.local.clone();
        return Ok((t, local));
    }
    let mut pts: PointTracks = vec![centre.iter().map(|v| Some(*v)).collect()];
    pts.extend(column_points(pos, &cols));
    let t = if pts.len() >= 3 {
        track_points(&pts, nf, reference)
    } else {
        track_two(&centre, &pts[1], &ptrack.rot, reference)
    }
    .ok_or_else(|| {
        Error::Unsolvable(format!(
            "body bone '{}': no frame shows its markers",
            bone.name
        ))
    })?;
    c.origin[b] = t.local[0];
    let local = if bone.markers.is_empty() {
        Vec::new()
    } else {
        t.local[1..].to_vec()
    };
    Ok((t, local))
}

/// Twist angle of q about the unit axis a, in (−π, π].
fn twist(q: &UnitQuaternion<f64>, a: &Vector3<f64>) -> f64 {
    let t = 2.0 * q.imag().dot(a).atan2(q.w);
    if t > std::f64::consts::PI {
        t - std::f64::consts::TAU
    } else if t <= -std::f64::consts::PI {
        t + std::f64::consts::TAU
    } else {
        t
    }
}

/// Principal direction of the local rotation vectors of bone b.
fn hinge_axis(quats: &[UnitQuaternion<f64>], nb: usize, b: usize) -> Unit<Vector3<f64>> {
    let mut m = Matrix3::zeros();
    for q in quats.iter().skip(b).step_by(nb) {
        let w = q.scaled_axis();
        m += w * w.transpose();
    }
    let e = m.symmetric_eigen();
    let k = e.eigenvalues.imax();
    let a = e.eigenvectors.column(k).into_owned();
    Unit::new_normalize(if a.norm() > 0.5 { a } else { Vector3::x() })
}

/// One placement pass: centres and tracks, every bone's markers in its
/// track coordinates, warnings.
type Placed = (Centres, Vec<Vec<Vector3<f64>>>, Vec<String>);

/// Tracks, centres and markers in track coordinates of one placement
/// pass; `fixed` overrides the centres placed from a joint marker.
fn place_all(
    pos: &Positions,
    spec: &BodySpec,
    own: &[Option<Track>],
    reference: usize,
    o: &InitOptions,
    fixed: &[Option<Vector3<f64>>],
    first: Option<&[Track]>,
) -> Result<Placed> {
    let nb = spec.bones.len();
    let mut warnings = Vec::new();
    let Some(root) = own[0].clone() else {
        return Err(Error::invalid(format!(
            "body root '{}' needs at least 3 markers visible together in some frame",
            spec.bones[0].name
        )));
    };
    let hip = hip_centres(pos, spec, &root, o);
    let mut c = Centres {
        origin: vec![Vector3::zeros(); nb],
        parent_side: vec![Vector3::zeros(); nb],
        kinds: spec.bones.iter().map(|b| kind_of(b.joint)).collect(),
        source: vec!["root"; nb],
        conditioning: vec![0.0; nb],
        hip,
        tracks: vec![root.clone()],
    };
    c.kinds[0] = Kind::Root;
    let mut marker_local = vec![root.local.clone()];
    c.origin[0] = root.local.iter().sum::<Vector3<f64>>() / root.local.len() as f64;
    for (b, t) in own.iter().enumerate().skip(1) {
        // `fixed` is in pass one's parent track coordinates; a parent
        // without a track of its own hangs on its (moved) centre and was
        // placed again, so its coordinates changed: carry the point over
        // (mean over frames of the same world point). Without this the
        // ankle, placed in the shank's pass-one frame (knee centre on KNE),
        // landed ≈ 20 mm medial of the rule's point once the knee centre
        // moved medially (seeds 1–10, 19 Dec 2026).
        let p = spec.bones[b].parent.expect("non-root");
        let fixed_b = match (fixed[b], first) {
            (Some(f), Some(first)) if own[p].is_none() => {
                Some(mean_in_child(&first[p], &c.tracks[p], &f, pos.frames()))
            }
            (f, _) => f,
        };
        let (track, local) = place_bone(
            pos,
            spec,
            b,
            &mut c,
            t.clone(),
            reference,
            o,
            fixed_b,
            &mut warnings,
        )?;
        c.tracks.push(track);
        marker_local.push(local);
    }
    Ok((c, marker_local, warnings))
}

/// A centre from a joint-marker rule: the point (parent track
/// coordinates) and the parent's marker columns it was placed from.
type RuleCentre = (Vector3<f64>, Vec<usize>);

/// Centres from joint markers (`joint_width`) for the bones placed from a
/// marker in pass one, in the parent's track coordinates.
fn joint_marker_centres(
    pos: &Positions,
    spec: &BodySpec,
    c: &Centres,
    marker_local: &[Vec<Vector3<f64>>],
    state: &BodyState,
    cm: &[Matrix3<f64>],
    o: &InitOptions,
) -> (Vec<Option<RuleCentre>>, Vec<Vec<usize>>) {
    let nb = spec.bones.len();
    let mut beside = vec![Vec::new(); nb];
    let axis = |b: usize| -> Option<Vector3<f64>> {
        c.kinds[b]
            .has_axis()
            .then(|| state.shared.axes[b].into_inner())
    };
    let rules = (0..nb)
        .map(|b| {
            // SCoRE fixes a hinge's centre across its axis but hardly
            // along it (a pure hinge not at all): there the rule gives
            // the axial position only.
            let slide = c.source[b] == "score" && c.kinds[b].has_axis();
            if b == 0 || !(c.source[b] == "marker" || slide) {
                return None;
            }
            let p = spec.bones[b].parent?;
            let cols = if spec.bones[b].markers.is_empty() {
                descendant_markers(spec, b)
            } else {
                spec.bones[b].markers.clone()
            };
            let target = mean_local(pos, &cols, &c.tracks[p])?;
            let markers = &marker_local[p];
            let nearest = (0..markers.len()).min_by(|&i, &j| {
                (markers[i] - target)
                    .norm()
                    .total_cmp(&(markers[j] - target).norm())
            })?;
            // The parent's origin nearer than any of its markers: no joint
            // marker (the nearest-point rule keeps it).
            if (c.origin[p] - target).norm() < (markers[nearest] - target).norm() {
                return None;
            }
            // Axes in the parent's track coordinates: a bone's frame is
            // its parent's at the reference frame (`assemble`), so both
            // hinge axes are expressed with cm of the parent.
            let to_track = |a: Vector3<f64>| cm[p].transpose() * a;
            let pt = &c.tracks[p];
            let step = (pos.frames() / 200).max(1);
            let (mut mid, mut n) = (Vector3::zeros(), 0usize);
            for f in (0..pos.frames()).step_by(step).filter(|&f| pt.valid[f]) {
                mid += pt.to_local(f, &c.tracks[0].apply(f, &c.origin[0]));
                n += 1;
            }
            if n == 0 {
                return None;
            }
            let site = JointSite {
                markers,
                columns: &spec.bones[p].markers,
                nearest,
                origin: c.origin[p],
                child_axis: axis(b).map(to_track),
                parent_axis: axis(p).map(to_track),
                midline: mid / n as f64,
                mm_per_unit: o.mm_per_unit,
                widths: o.widths,
            };
            let rule = centre_from_joint_markers(spec, &site)?;
            let used: Vec<usize> = rule_markers(spec, &site)
                .into_iter()
                .map(|j| spec.bones[p].markers[j])
                .collect();
            if !slide {
                return Some((rule, used));
            }
            let kind = joint_marker(&spec.labels[spec.bones[p].markers[nearest]])?;
            if !kind.slides_score_centre() {
                beside[b] = used;
                return None;
            }
            let a = site.child_axis?.try_normalize(1e-12)?;
            let cp = c.parent_side[b];
            Some((cp + a * a.dot(&(rule - cp)), used))
        })
        .collect();
    (rules, beside)
}

/// A SCoRE shoulder whose conditioning (smallest / largest singular value)
/// is below this multiple of `JointOptions::min_conditioning` (where SCoRE
/// itself drops a direction) is placed by the shoulder rule instead (module
/// docs, "the shoulder").
pub const SHOULDER_WEAK_SCORE: f64 = 2.0;

/// Shoulder centres by Rab et al.'s rule (`joint_width::shoulder_centre`)
/// for the bones that carry an acromion marker (SHO) and an elbow marker
/// (ELB) under a parent with Plug-in Gait's thorax markers, where SCoRE
/// did not place the centre or placed it ill-conditioned (below
/// `SHOULDER_WEAK_SCORE` × `JointOptions::min_conditioning`): in the
/// parent's track coordinates, with the SHO column (a marker of the bone
/// itself, not of its parent).
fn shoulder_centres(
    pos: &Positions,
    spec: &BodySpec,
    c: &Centres,
    marker_local: &[Vec<Vector3<f64>>],
    o: &InitOptions,
) -> Vec<Option<RuleCentre>> {
    (0..spec.bones.len())
        .map(|b| {
            let bone = &spec.bones[b];
            let p = bone.parent?;
            let weak = SHOULDER_WEAK_SCORE * o.joints.min_conditioning;
            if !(c.source[b] == "marker" || c.source[b] == "score" && c.conditioning[b] < weak) {
                return None;
            }
            let of = |pred: &dyn Fn(&str) -> bool| {
                bone.markers
                    .iter()
                    .copied()
                    .find(|&col| pred(&spec.labels[col]))
            };
            let sho = of(&is_acromion)?;
            let elb = of(&|l| joint_marker(l) == Some(JointMarker::ElbowLateral))?;
            let labels: Vec<&str> = spec.bones[p]
                .markers
                .iter()
                .map(|&col| spec.labels[col].as_str())
                .collect();
            let up = thorax_up(&labels, &marker_local[p])?;
            let acromion = mean_local(pos, &[sho], &c.tracks[p])?;
            let (mut sum, mut n) = (0.0, 0usize);
            for f in 0..pos.frames() {
                if let (Some(a), Some(e)) = (pos.get(f, sho), pos.get(f, elb)) {
                    sum += (a - e).norm();
                    n += 1;
                }
            }
            (n > 0).then(|| (shoulder_centre(acromion, sum / n as f64, up), vec![sho]))
        })
        .collect()
}

/// The two priors of a shoulder placed by its rule (module docs, "the
/// shoulder"), each at weight √(w · frames / 2): the bone's SHO marker
/// offset in its own frame (the centre relative to the acromion marker)
/// and the centre's offset in the parent's frame relative to the mean of
/// the parent's markers (the thorax's).
fn shoulder_priors(
    layout: &Layout,
    state: &BodyState,
    spec: &BodySpec,
    b: usize,
    acromion: &[usize],
    o: &InitOptions,
    nf: usize,
) -> [Prior; 2] {
    let weight = (o.marker_prior_weight * nf as f64 / 2.0).sqrt();
    let ks = markers_at_columns(layout, b, acromion);
    let n = ks.len().max(1) as f64;
    let own = Prior {
        terms: ks
            .iter()
            .map(|&k| (Ref::Marker(k), Matrix3::identity() / n))
            .collect(),
        target: mean_offset(state, &ks).unwrap_or_else(Vector3::zeros),
        weight,
    };
    let p = spec.bones[b].parent.expect("non-root");
    let mut parent = marker_prior(
        layout,
        state,
        b,
        &spec.bones[p].markers,
        Matrix3::identity(),
        o,
        nf,
    );
    parent.weight = weight;
    [own, parent]
}

/// Initial state, layout, gauge rows and hip priors (module docs).
pub fn initialise(pos: &Positions, spec: &BodySpec, o: &InitOptions) -> Result<Init> {
    let (nb, nf) = (spec.bones.len(), pos.frames());
    let reference = reference_frame(pos, spec);
    let own: Vec<Option<Track>> = spec
        .bones
        .iter()
        .map(|b| {
            (b.markers.len() >= 3)
                .then(|| track_points(&column_points(pos, &b.markers), nf, reference))
                .flatten()
        })
        .collect();
    let (mut c, mut marker_local, mut warnings) =
        place_all(pos, spec, &own, reference, o, &vec![None; nb], None)?;
    let (mut layout, mut state, cm) = assemble(spec, &c, &marker_local, reference, nf);
    // Pass two: the centres placed from a joint marker by the joint-width
    // rules (they need pass one's hinge axes), and every track that hangs
    // on them again.
    let (mut rules, score_beside) =
        joint_marker_centres(pos, spec, &c, &marker_local, &state, &cm, o);
    let shoulders = shoulder_centres(pos, spec, &c, &marker_local, o);
    for (b, s) in shoulders.iter().enumerate() {
        if s.is_some() {
            rules[b] = s.clone();
        }
    }
    let fixed: Vec<Option<Vector3<f64>>> = rules.iter().map(|r| r.as_ref().map(|r| r.0)).collect();
    if fixed.iter().any(|f| f.is_some()) {
        let first = c.tracks.clone();
        (c, marker_local, warnings) =
            place_all(pos, spec, &own, reference, o, &fixed, Some(&first))?;
        (layout, state, _) = assemble(spec, &c, &marker_local, reference, nf);
    }
    let mut priors = gauge_rows(&layout, &state, &spec_children(spec));
    // Centres placed from a joint marker are weakly determined when the
    // bone has 1–2 markers: a weak prior keeps them at their offset from
    // the marker(s) they were placed from (`marker_prior`). A SCoRE hinge
    // centre slid to the rule: the same prior along the flexion axis only
    // (across it the motion fixes the centre). Shoulders have their own
    // priors (`shoulder_priors`).
    for b in (1..nb).filter(|&b| shoulders[b].is_none()) {
        let project = match (c.source[b], fixed[b]) {
            ("marker", _) => Matrix3::identity(),
            ("score", Some(_)) => {
                let a = state.shared.axes[b].into_inner();
                a * a.transpose()
            }
            _ => continue,
        };
        let free = origin_is_free(spec, &c, &fixed, b);
        let anchor = match &rules[b] {
            _ if !free => Vec::new(),
            Some((_, used)) => used.clone(),
            None => nearest_marker_column(spec, &c, &marker_local, b),
        };
        let mut prior = marker_prior(&layout, &state, b, &anchor, project, o, nf);
        // A held origin: the rule's relation to its joint markers too, the
        // weight split between the two (module docs, "the prior's anchor").
        if let (Some((_, used)), false) = (&rules[b], free) {
            let mut second = marker_prior(&layout, &state, b, used, project, o, nf);
            second.weight *= std::f64::consts::FRAC_1_SQRT_2;
            prior.weight *= std::f64::consts::FRAC_1_SQRT_2;
            priors.push(second);
        }
        priors.push(prior);
    }
    for (b, rule) in shoulders.iter().enumerate() {
        if let Some((_, acromion)) = rule {
            priors.extend(shoulder_priors(&layout, &state, spec, b, acromion, o, nf));
        }
    }
    for (b, h) in c.hip.iter().enumerate() {
        if let Some(h) = h {
            priors.push(Prior {
                terms: vec![(Ref::Offset(b), Matrix3::identity())],
                target: h - c.origin[0],
                weight: (o.hip_prior_weight * nf as f64).sqrt(),
            });
        }
    }
    let score_columns = (0..nb)
        .map(|b| match (&rules[b], c.source[b]) {
            (None, "score") => score_beside[b].clone(),
            _ => Vec::new(),
        })
        .collect();
    Ok(Init {
        layout,
        state,
        priors,
        warnings,
        centre_source: c.source,
        rule_columns: rules
            .iter()
            .map(|r| r.as_ref().map_or_else(Vec::new, |(_, used)| used.clone()))
            .collect(),
        score_columns,
    })
}

/// Whether the fit may move the origin of b's parent relative to the
/// parent's markers: its centre came from SCoRE/SARA (the motion places
/// it) and no prior holds it. The root's origin is tied to its markers'
/// mean by the gauge, and a centre from a joint marker or the hip
/// regression is held by its own prior, so there b's prior is on o_b
/// (split with one on the rule's markers, if a rule placed it: module
/// docs). So does a knee slid to the rule (`fixed`): along its axis the
/// motion hardly fixes it, and b's prior measured from it helps hold it
/// (anchored on ANK instead, the Vicon CGM walk's left knee slid 102 mm
/// laterally, `tests/body_cgm.rs`, 19 Dec 2026).
fn origin_is_free(spec: &BodySpec, c: &Centres, fixed: &[Option<Vector3<f64>>], b: usize) -> bool {
    spec.bones[b]
        .parent
        .is_some_and(|p| c.source[p] == "score" && fixed[p].is_none())
}

/// The parent's marker column at bone b's centre when the nearest-point
/// rule put it on a marker (`nearest_parent_point`), else none.
fn nearest_marker_column(
    spec: &BodySpec,
    c: &Centres,
    marker_local: &[Vec<Vector3<f64>>],
    b: usize,
) -> Vec<usize> {
    let Some(p) = spec.bones[b].parent else {
        return Vec::new();
    };
    marker_local[p]
        .iter()
        .position(|m| *m == c.parent_side[b])
        .map(|j| vec![spec.bones[p].markers[j]])
        .unwrap_or_default()
}

/// The marker prior of bone b's centre: P (o_b − mean of the anchor
/// markers m_k on the parent) held at its initial value, weight
/// √(w · frames). Anchored on the markers the centre was placed from
/// (when `origin_is_free`), the centre follows them when the fit moves
/// the parent's origin relative to its markers (it does: the SCoRE elbow
/// in the forearm's frame is corrected by the fit, and a prior on o_b
/// alone left the wrist where the initial elbow put it, the forearm
/// 5–12 % short; `examples/humanoid_fit`, 19 Dec 2026). No anchor: P o_b
/// held at its initial value.
fn marker_prior(
    layout: &Layout,
    state: &BodyState,
    b: usize,
    anchor_columns: &[usize],
    project: Matrix3<f64>,
    o: &InitOptions,
    nf: usize,
) -> Prior {
    let p = layout.bones[b].parent.expect("non-root");
    let ks = markers_at_columns(layout, p, anchor_columns);
    let n = ks.len().max(1) as f64;
    let mean = mean_offset(state, &ks).unwrap_or_else(Vector3::zeros);
    let mut terms = vec![(Ref::Offset(b), project)];
    terms.extend(ks.iter().map(|&k| (Ref::Marker(k), -project / n)));
    Prior {
        terms,
        target: project * (state.shared.offsets[b] - mean),
        weight: (o.marker_prior_weight * nf as f64).sqrt(),
    }
}

/// The attached markers (layout indices) of bone `p` at take columns
/// `columns`.
pub fn markers_at_columns(layout: &Layout, p: usize, columns: &[usize]) -> Vec<usize> {
    columns
        .iter()
        .filter_map(|&col| {
            (0..layout.marker_bone.len())
                .find(|&k| layout.marker_bone[k] == p && layout.marker_column[k] == col)
        })
        .collect()
}

/// The mean offset of attached markers `ks` in their bone's frame (None:
/// no markers).
pub fn mean_offset(state: &BodyState, ks: &[usize]) -> Option<Vector3<f64>> {
    (!ks.is_empty()).then(|| {
        ks.iter()
            .map(|&k| state.shared.markers[k])
            .sum::<Vector3<f64>>()
            / ks.len() as f64
    })
}

fn spec_children(spec: &BodySpec) -> Vec<Vec<usize>> {
    (0..spec.bones.len())
        .map(|b| {
            (0..spec.bones.len())
                .filter(|&c| spec.bones[c].parent == Some(b))
                .collect()
        })
        .collect()
}

/// Bone frames, offsets, markers and per-frame parameters (module docs, 3).
fn assemble(
    spec: &BodySpec,
    c: &Centres,
    marker_local: &[Vec<Vector3<f64>>],
    reference: usize,
    nf: usize,
) -> (Layout, BodyState, Vec<Matrix3<f64>>) {
    let nb = spec.bones.len();
    let parents: Vec<Option<usize>> = spec.bones.iter().map(|b| b.parent).collect();
    let mut cm = vec![Matrix3::identity(); nb];
    for b in 1..nb {
        let p = parents[b].expect("non-root");
        cm[b] = cm[p] * c.tracks[p].rot[reference].transpose() * c.tracks[b].rot[reference];
    }
    let mut offsets = vec![Vector3::zeros(); nb];
    for b in 1..nb {
        let p = parents[b].expect("non-root");
        offsets[b] = cm[p] * (c.parent_side[b] - c.origin[p]);
    }
    let mut attach = Vec::new();
    let mut markers = Vec::new();
    for (b, bone) in spec.bones.iter().enumerate() {
        for (j, &col) in bone.markers.iter().enumerate() {
            attach.push((b, col));
            markers.push(cm[b] * (marker_local[b][j] - c.origin[b]));
        }
    }
    let layout = Layout::new(&c.kinds, &parents, &attach);
    let mut quats = Vec::with_capacity(nf * nb);
    let mut root = Vec::with_capacity(nf);
    for f in 0..nf {
        let world: Vec<Matrix3<f64>> = (0..nb)
            .map(|b| c.tracks[b].rot[f] * cm[b].transpose())
            .collect();
        for b in 0..nb {
            let local = match parents[b] {
                None => world[b],
                Some(p) => world[p].transpose() * world[b],
            };
            quats.push(crate::fit::linalg::quaternion_of(&local));
        }
        root.push(c.tracks[0].apply(f, &c.origin[0]));
    }
    let mut shared = Shared {
        offsets,
        markers,
        axes: vec![Vector3::x_axis(); nb],
        seconds: vec![Vector3::z_axis(); nb],
        flexion: vec![[Vector3::zeros(); 2]; nb],
    };
    let mut angles = vec![[0.0; 2]; nf * nb];
    for b in (1..nb).filter(|&b| layout.bones[b].kind.has_axis()) {
        let a = hinge_axis(&quats, nb, b);
        shared.axes[b] = a;
        let long = long_axis(&layout, &shared, b, &spec_children(spec)[b]);
        // The second axis: the bone's long axis, made orthogonal to the
        // flexion (axial rotation: knee rotation, forearm pronation).
        let s = long - a.into_inner() * a.dot(&long);
        shared.seconds[b] = Unit::try_new(s, 1e-9)
            .unwrap_or_else(|| Unit::new_normalize(a.cross(&Vector3::new(a.z, a.x, a.y))));
        for f in 0..nf {
            let q = quats[f * nb + b];
            let t1 = twist(&q, &a);
            let rest = UnitQuaternion::from_axis_angle(&a, -t1) * q;
            angles[f * nb + b] = [t1, twist(&rest, &shared.seconds[b])];
        }
    }
    let children = spec_children(spec);
    for b in (1..nb).filter(|&b| layout.bones[b].kind == Kind::Hinge) {
        slide_hinge_centre(&layout, &mut shared, b, &children[b]);
    }
    let frames = Frames {
        bones: nb,
        quats,
        angles,
        root,
        lax: Vec::new(),
    };
    (layout, BodyState { frames, shared }, cm)
}

/// A hinge's centre is free along its axis (the cost does not change when
/// o_b moves by s·a and b's points by −s·a): put it at the projection of
/// the mean of b's points (markers, children's centres) onto the axis.
fn slide_hinge_centre(l: &Layout, s: &mut Shared, b: usize, children: &[usize]) {
    let a = s.axes[b].into_inner();
    let shift = a * a.dot(&long_axis(l, s, b, children));
    s.offsets[b] += shift;
    for k in (0..l.marker_bone.len()).filter(|&k| l.marker_bone[k] == b) {
        s.markers[k] -= shift;
    }
    for &c in children {
        s.offsets[c] -= shift;
    }
}

/// Mean of bone b's marker and children offsets (its long axis direction).
fn long_axis(l: &Layout, s: &Shared, b: usize, children: &[usize]) -> Vector3<f64> {
    let pts: Vec<Vector3<f64>> = (0..l.marker_bone.len())
        .filter(|&k| l.marker_bone[k] == b)
        .map(|k| s.markers[k])
        .chain(children.iter().map(|&c| s.offsets[c]))
        .collect();
    pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The gauge rows of the module docs at the initial state.
pub fn gauge_rows(l: &Layout, x: &BodyState, children: &[Vec<usize>]) -> Vec<Prior> {
    let mut out = Vec::new();
    for (b, bl) in l.bones.iter().enumerate() {
        let refs: Vec<Ref> = (0..l.marker_bone.len())
            .filter(|&k| l.marker_bone[k] == b)
            .map(Ref::Marker)
            .chain(children[b].iter().map(|&c| Ref::Offset(c)))
            .collect();
        let value = |r: &Ref| match r {
            Ref::Marker(k) => x.shared.markers[*k],
            Ref::Offset(c) => x.shared.offsets[*c],
            Ref::Flexion(c, j) => x.shared.flexion[*c][*j],
        };
        let size: f64 = refs
            .iter()
            .map(|r| value(r).norm_squared())
            .sum::<f64>()
            .sqrt();
        if refs.is_empty() || size == 0.0 {
            continue;
        }
        let project = match bl.kind {
            Kind::Root | Kind::Spherical => Matrix3::identity(),
            Kind::Hinge => x.shared.axes[b].into_inner() * x.shared.axes[b].transpose(),
            Kind::Hinge2 => x.shared.seconds[b].into_inner() * x.shared.seconds[b].transpose(),
        };
        out.push(Prior {
            terms: refs
                .iter()
                .map(|r| (*r, project * skew(&value(r))))
                .collect(),
            target: Vector3::zeros(),
            weight: 1.0 / size,
        });
        if bl.kind == Kind::Hinge {
            // The slide along the axis (`slide_hinge_centre`): mean(aᵀp) fixed.
            let a = x.shared.axes[b].into_inner();
            let n = refs.len() as f64;
            let row = Matrix3::from_rows(&[
                a.transpose() / n,
                Vector3::zeros().transpose(),
                Vector3::zeros().transpose(),
            ]);
            let mean = refs.iter().map(|r| a.dot(&value(r))).sum::<f64>() / n;
            out.push(Prior {
                terms: refs.iter().map(|r| (*r, row)).collect(),
                target: Vector3::new(mean, 0.0, 0.0),
                weight: 1.0,
            });
        }
        if bl.kind == Kind::Root {
            let n = refs.len() as f64;
            let mean = refs.iter().map(value).sum::<Vector3<f64>>() / n;
            out.push(Prior {
                terms: refs.iter().map(|r| (*r, Matrix3::identity() / n)).collect(),
                target: mean,
                weight: 1.0,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::humanoid::{synthetic_humanoid, HumanoidOptions};

    /// The upper arms' rule columns (SHO's label where the shoulder rule
    /// placed the centre) on the humanoid at `amplitude`.
    fn shoulder_rules(amplitude: f64) -> Vec<Vec<String>> {
        let h = synthetic_humanoid(&HumanoidOptions {
            frames: 200,
            seed: 1,
            amplitude,
            ..Default::default()
        })
        .unwrap();
        let joints = JointOptions::default();
        let init = initialise(
            &h.positions,
            &h.spec,
            &InitOptions {
                joints: &joints,
                hip_prior_weight: 1.0,
                marker_prior_weight: 0.05,
                mm_per_unit: 1.0,
                widths: &JointWidths::default(),
            },
        )
        .unwrap();
        ["L_upper_arm", "R_upper_arm"]
            .iter()
            .map(|name| {
                let b = h.spec.bones.iter().position(|x| x.name == *name).unwrap();
                init.rule_columns[b]
                    .iter()
                    .map(|&c| h.spec.labels[c].clone())
                    .collect()
            })
            .collect()
    }

    #[test]
    fn shoulders_take_the_rule_only_where_score_is_weak() {
        // The range of motion in every joint fixes the shoulders (SCoRE's
        // conditioning 0.094-0.234 over seeds 1-10): no rule.
        assert_eq!(shoulder_rules(1.0), vec![Vec::<String>::new(); 2]);
        // A walk alone swings the arms about one axis: the rule, from SHO.
        assert_eq!(shoulder_rules(0.0), vec![vec!["LSHO"], vec!["RSHO"]]);
    }
}
