//! The bone-pin takes (STA open data, Cereatti et al. 2017;
//! `../shared/data/groundtruth`, MANIFEST.md).
//!
//! - **Loading**, one rule for `examples/bonepin_all.rs`,
//!   `examples/bonepin_body.rs` and the tests: `take_paths` (every take's
//!   skin-marker TRC, sorted, without the landmark files), `load_take` (the
//!   capture, the lab from the name `sta_<LAB>_<motion>`, the true poses,
//!   and the segments: labels `<segment>_<marker>` grouped, kept where a
//!   segment has ≥ 3 markers and a true pose), `kabsch_motion` (per-frame
//!   least-squares rigid fit onto the first complete frame) and
//!   `bone_motion` (a body fit's bone as a `RigidMotion`).
//! - **The OTTAWA walking study** (`run`, `format`): segment fits of the
//!   skin markers scored against the true bone motion, and the knee joint
//!   from skin markers against the knee computed from the true bone poses.

use super::joint_compare::{axis_vs_reference, centre_vs_reference};
use super::relative::{relative_motion_errors, MotionErrors};
use super::segments::SegmentMap;
use super::truth::read_truth_poses;
use crate::capture::Capture;
use crate::error::{Error, Result};
use crate::fit::linalg::nearest_rotation;
use crate::fit::{fit_segment, FitOptions, Model};
use crate::joints::{estimate_joint, Joint, JointChoice, JointKind, JointOptions};
use crate::kinematic::{Animation, ArticulatedFit, BodySpec};
use crate::markers::Positions;
use crate::motion::RigidMotion;
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One bone-pin take (module docs).
#[derive(Clone, Debug)]
pub struct Take {
    /// File stem, e.g. `sta_OTTAWA_walking`.
    pub stem: String,
    /// The lab, e.g. `OTTAWA`.
    pub lab: String,
    pub positions: Positions,
    pub labels: Vec<String>,
    /// Segments with ≥ 3 skin markers and a true pose, by name, with their
    /// marker columns.
    pub segments: Vec<(String, Vec<usize>)>,
    /// True bone motion per segment of the poses file.
    pub truth: Vec<(String, RigidMotion)>,
}

impl Take {
    pub fn truth_of(&self, segment: &str) -> Option<&RigidMotion> {
        self.truth.iter().find(|(n, _)| n == segment).map(|t| &t.1)
    }
}

/// The skin-marker TRC of every take in `dir`, sorted; with `only`, the
/// takes whose path contains it.
pub fn take_paths(dir: &Path, only: Option<&str>) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|source| Error::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let s = p.to_string_lossy();
            s.ends_with(".trc") && !s.ends_with("_truth_landmarks.trc")
        })
        .filter(|p| only.map_or(true, |o| p.to_string_lossy().contains(o)))
        .collect();
    paths.sort();
    Ok(paths)
}

/// Read one take (`path` its TRC, the poses file beside it).
pub fn load_take(path: &Path) -> Result<Take> {
    let cap = crate::io::read(path)?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let lab = stem.split('_').nth(1).unwrap_or("?").to_string();
    let dir = path.parent().unwrap_or(Path::new("."));
    let truth = read_truth_poses(&dir.join(format!("{stem}_truth_poses.csv")))?;
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (k, l) in cap.labels.iter().enumerate() {
        if let Some((seg, _)) = l.rsplit_once('_') {
            groups.entry(seg.to_string()).or_default().push(k);
        }
    }
    let segments = groups
        .into_iter()
        .filter(|(s, i)| i.len() >= 3 && truth.iter().any(|(n, _)| n == s))
        .collect();
    Ok(Take {
        stem,
        lab,
        positions: cap.positions,
        labels: cap.labels,
        segments,
        truth,
    })
}

/// Per-frame Kabsch of the visible markers onto the first complete frame
/// (frames with fewer than 3 visible markers, or every frame when no frame
/// is complete, are invalid).
pub fn kabsch_motion(pos: &Positions) -> RigidMotion {
    let (nf, np) = (pos.frames(), pos.markers());
    let mut m = RigidMotion {
        rotations: vec![Matrix3::identity(); nf],
        translations: vec![Vector3::zeros(); nf],
        valid: vec![false; nf],
    };
    let Some(r0) = (0..nf).find(|&f| (0..np).all(|j| pos.get(f, j).is_some())) else {
        return m;
    };
    for f in 0..nf {
        let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = (0..np)
            .filter_map(|j| Some((pos.get(r0, j)?, pos.get(f, j)?)))
            .collect();
        if pairs.len() < 3 {
            continue;
        }
        let n = pairs.len() as f64;
        let ca = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
        let cb = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
        let mut h = Matrix3::zeros();
        for (a, b) in &pairs {
            h += (b - cb) * (a - ca).transpose();
        }
        let r = nearest_rotation(&h);
        m.rotations[f] = r;
        m.translations[f] = cb - r * ca;
        m.valid[f] = true;
    }
    m
}

/// World motion of every bone of an animation (valid where it is).
pub fn animation_motions(a: &Animation) -> Vec<RigidMotion> {
    let nf = a.frames();
    let poses: Vec<Vec<_>> = (0..nf).map(|i| a.world_poses(i)).collect();
    (0..a.bones())
        .map(|b| RigidMotion {
            rotations: poses
                .iter()
                .map(|p| *p[b].rotation.to_rotation_matrix().matrix())
                .collect(),
            translations: poses.iter().map(|p| p[b].translation.vector).collect(),
            valid: a.valid.clone(),
        })
        .collect()
}

/// Mean relative-motion error (degrees, mm) of the bones with ≥ 3 markers
/// against `truth`: of the fitted animation `got`, and of per-frame Kabsch
/// on the same markers (the synthetic humanoid's score).
pub fn pose_errors_beside_kabsch(
    truth: &Animation,
    got: &Animation,
    positions: &Positions,
    spec: &BodySpec,
) -> Result<((f64, f64), (f64, f64))> {
    let (tm, gm) = (animation_motions(truth), animation_motions(got));
    let (mut body, mut kab, mut n) = ((0.0, 0.0), (0.0, 0.0), 0.0);
    for (b, bone) in spec
        .bones
        .iter()
        .enumerate()
        .filter(|(_, s)| s.markers.len() >= 3)
    {
        let e = relative_motion_errors(&gm[b], &tm[b])?;
        let k = relative_motion_errors(&kabsch_motion(&positions.select(&bone.markers)), &tm[b])?;
        body = (body.0 + e.mean_rotation_deg, body.1 + e.mean_translation);
        kab = (kab.0 + k.mean_rotation_deg, kab.1 + k.mean_translation);
        n += 1.0;
    }
    Ok(((body.0 / n, body.1 / n), (kab.0 / n, kab.1 / n)))
}

/// World motion of bone b of a body fit (valid where the animation is).
pub fn bone_motion(fit: &ArticulatedFit, b: usize) -> RigidMotion {
    animation_motions(&fit.animation).swap_remove(b)
}

pub const MODELS: [Model; 3] = [Model::Rigid, Model::Weighted, Model::Quadratic];

#[derive(Clone, Debug)]
pub struct MotionRow {
    pub segment: String,
    pub model: Model,
    pub error_percent: f64,
    pub errors: MotionErrors,
}

#[derive(Clone, Debug)]
pub struct KneeRow {
    pub model: Model,
    /// Universal centre: mean distance (mm) in the true thigh frame from
    /// the universal centre of the true bone poses, and its part
    /// perpendicular to the true hinge axis.
    pub universal_centre: f64,
    pub universal_centre_perp: f64,
    /// Hinge: mean axis angle (degrees) and mean distance (mm) of the true
    /// hinge centre from the fitted axis line, in the true thigh frame.
    pub hinge_axis_deg: f64,
    pub hinge_line_distance: f64,
    pub frames: usize,
}

pub struct BonePin {
    pub motion: Vec<MotionRow>,
    pub knee: Vec<KneeRow>,
    /// The knee from the true bone poses (universal, hinge).
    pub true_universal: Joint,
    pub true_hinge: Joint,
}

fn truth_of<'a>(t: &'a [(String, RigidMotion)], name: &str) -> Result<&'a RigidMotion> {
    t.iter()
        .find(|(n, _)| n == name)
        .map(|(_, m)| m)
        .ok_or_else(|| Error::invalid(format!("truth poses have no segment {name:?}")))
}

// Long on purpose: one study read top to bottom (fit the three models,
// score each against the pins, Kabsch beside them); split, the same dozen
// locals would only be passed around.
/// Run the study. `map` is the segment map of the TRC (segments `R_thigh`,
/// `R_shank`), `truth_csv` the pose file.
pub fn run(capture: &Capture, map: &SegmentMap, truth_csv: &Path) -> Result<BonePin> {
    let truth = read_truth_poses(truth_csv)?;
    let cols = map.columns(capture)?;
    let col = |n: &str| {
        cols.iter()
            .find(|c| c.0 == n)
            .map(|c| c.1.clone())
            .ok_or_else(|| Error::invalid(format!("{}: no segment {n:?}", map.file)))
    };
    let (thigh_cols, shank_cols) = (col("R_thigh")?, col("R_shank")?);
    let (t_thigh, t_shank) = (truth_of(&truth, "R_thigh")?, truth_of(&truth, "R_shank")?);
    if t_thigh.frames() != capture.frames() {
        return Err(Error::invalid(format!(
            "truth has {} frames, {} has {}",
            t_thigh.frames(),
            capture.source,
            capture.frames()
        )));
    }
    let jo = JointOptions::default();
    let true_universal = estimate_joint(
        "R_thigh",
        t_thigh,
        "R_shank",
        t_shank,
        JointChoice::Forced(JointKind::Universal),
        &jo,
    )?;
    let true_hinge = estimate_joint(
        "R_thigh",
        t_thigh,
        "R_shank",
        t_shank,
        JointChoice::Forced(JointKind::Hinge),
        &jo,
    )?;
    let true_axis = true_hinge.axis_parent;
    let (mut motion, mut knee) = (Vec::new(), Vec::new());
    for model in MODELS {
        let opts = FitOptions {
            model,
            ..FitOptions::default()
        };
        let ft = fit_segment(&capture.positions.select(&thigh_cols), &opts)?;
        let fs = fit_segment(&capture.positions.select(&shank_cols), &opts)?;
        for (name, fit, tr) in [("R_thigh", &ft, t_thigh), ("R_shank", &fs, t_shank)] {
            motion.push(MotionRow {
                segment: name.to_string(),
                model,
                error_percent: fit.error_percent,
                errors: relative_motion_errors(&fit.motion, tr)?,
            });
        }
        let ju = estimate_joint(
            "R_thigh",
            &ft.motion,
            "R_shank",
            &fs.motion,
            JointChoice::Forced(JointKind::Universal),
            &jo,
        )?;
        let jh = estimate_joint(
            "R_thigh",
            &ft.motion,
            "R_shank",
            &fs.motion,
            JointChoice::Forced(JointKind::Hinge),
            &jo,
        )?;
        let cu = centre_vs_reference(
            &ju,
            &ft.motion,
            &fs.motion,
            &true_universal,
            t_thigh,
            true_axis.as_ref(),
        );
        let (ang, dist) = axis_vs_reference(&jh, &ft.motion, &fs.motion, &true_hinge, t_thigh)
            .unwrap_or((f64::NAN, f64::NAN));
        knee.push(KneeRow {
            model,
            universal_centre: cu.mean,
            universal_centre_perp: cu.mean_perpendicular.unwrap_or(f64::NAN),
            hinge_axis_deg: ang,
            hinge_line_distance: dist,
            frames: cu.frames,
        });
    }
    Ok(BonePin {
        motion,
        knee,
        true_universal,
        true_hinge,
    })
}

pub fn format(b: &BonePin) -> String {
    let mut s = String::from(
        "bone-pin relative motion (frame i vs first frame; translation of the true bone origin)\n",
    );
    s += &format!(
        "{:<8} {:<10} {:>7} {:>9} {:>9} {:>9} {:>9} {:>6}\n",
        "segment", "model", "err%", "meanRot°", "maxRot°", "meanT mm", "maxT mm", "frames"
    );
    for r in &b.motion {
        s += &format!(
            "{:<8} {:<10} {:>7.3} {:>9.3} {:>9.3} {:>9.2} {:>9.2} {:>6}\n",
            r.segment,
            format!("{:?}", r.model),
            r.error_percent,
            r.errors.mean_rotation_deg,
            r.errors.max_rotation_deg,
            r.errors.mean_translation,
            r.errors.max_translation,
            r.errors.frames
        );
    }
    let (u, h) = (&b.true_universal, &b.true_hinge);
    s += &format!(
        "true knee from bone poses: universal residual {:.2} mm (conditioning {:.3}, degenerate {}), \
         hinge off-axis {:.2}°, rotation {:.1}°\n",
        u.residual, u.conditioning, u.degenerate, h.off_axis_deg, h.rotation_deg
    );
    s += "knee from skin markers vs knee from bone poses (true thigh bone frame)\n";
    s += &format!(
        "{:<10} {:>12} {:>14} {:>12} {:>14} {:>6}\n",
        "model", "univ c mm", "univ c ⊥ax mm", "hinge ax °", "true c→axis mm", "frames"
    );
    for k in &b.knee {
        s += &format!(
            "{:<10} {:>12.2} {:>14.2} {:>12.2} {:>14.2} {:>6}\n",
            format!("{:?}", k.model),
            k.universal_centre,
            k.universal_centre_perp,
            k.hinge_axis_deg,
            k.hinge_line_distance,
            k.frames
        );
    }
    s
}
