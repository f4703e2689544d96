//! Every shared bone-pin / fluoroscopy take (`groundtruth/`, MANIFEST.md)
//! fitted as a 2-bone body (thigh–shank joined by the knee, scapula–humerus
//! by the glenohumeral joint) with `kinematic::fit_articulated`, beside
//! per-frame Kabsch and the per-segment quadratic fit (default options):
//! the mean relative-motion error against the bone (degrees / mm,
//! `eval::relative`), per take, per lab and overall. The knee's model
//! (spherical, hinge, hinge2) is the one parameter: every column is shown,
//! and a leave-one-lab-out row picks it on 5 labs and scores the 6th. The
//! shoulder is always spherical. Then joint centres against the true ones
//! (the landmarks file): the FOROIT hip (pelvis from virtual markers on its
//! true pose) and the S2M glenohumeral centre, body fit vs SCoRE on Kabsch.
//!
//! `cargo run --release --features eval --example bonepin_body`
//! (`BONEPIN_TAKE=S2M` for the takes whose name contains S2M)

mod common;

use nalgebra::{Matrix3, Vector3};
use quadrig::eval::relative::relative_motion_errors;
use quadrig::eval::truth::read_truth_poses;
use quadrig::fit::{fit_segment, FitOptions};
use quadrig::joints::{estimate_joint, JointChoice, JointKind, JointOptions};
use quadrig::kinematic::{
    fit_articulated, ArticulatedFit, ArticulatedOptions, BodySpec, BoneSpec, JointModel,
};
use quadrig::markers::Positions;
use quadrig::motion::RigidMotion;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const KNEES: [JointModel; 3] = [JointModel::Spherical, JointModel::Hinge, JointModel::Hinge2];

fn shared() -> PathBuf {
    match std::env::var_os("QUADRIG_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    }
}

/// Per-frame Kabsch of the visible markers onto the first complete frame
/// (as `bonepin_all`).
fn kabsch_motion(pos: &Positions) -> RigidMotion {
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
        let svd = h.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let d = (u * vt).determinant().signum();
        let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
        m.rotations[f] = r;
        m.translations[f] = cb - r * ca;
        m.valid[f] = true;
    }
    m
}

/// World motion of bone b of a body fit.
fn bone_motion(fit: &ArticulatedFit, b: usize) -> RigidMotion {
    let nf = fit.animation.frames();
    let poses: Vec<_> = (0..nf).map(|i| fit.animation.world_poses(i)[b]).collect();
    RigidMotion {
        rotations: poses
            .iter()
            .map(|p| *p.rotation.to_rotation_matrix().matrix())
            .collect(),
        translations: poses.iter().map(|p| p.translation.vector).collect(),
        valid: fit.animation.valid.clone(),
    }
}

/// One take: its two segments (parent first) and their marker columns.
struct Take {
    stem: String,
    lab: String,
    positions: Positions,
    labels: Vec<String>,
    segments: Vec<(String, Vec<usize>)>,
    truth: Vec<(String, RigidMotion)>,
}

fn load(dir: &Path, path: &Path) -> quadrig::Result<Take> {
    let cap = quadrig::io::read(path)?;
    let stem = path.file_stem().unwrap().to_string_lossy().to_string();
    let lab = stem.split('_').nth(1).unwrap_or("?").to_string();
    let truth = read_truth_poses(&dir.join(format!("{stem}_truth_poses.csv")))?;
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (k, l) in cap.labels.iter().enumerate() {
        if let Some((seg, _)) = l.rsplit_once('_') {
            groups.entry(seg.to_string()).or_default().push(k);
        }
    }
    let mut segments: Vec<(String, Vec<usize>)> = groups
        .into_iter()
        .filter(|(s, i)| i.len() >= 3 && truth.iter().any(|(n, _)| n == s))
        .collect();
    // Parent first: thigh before shank, scapula before humerus.
    segments.sort_by_key(|(s, _)| !(s.contains("thigh") || s.contains("scapula")));
    Ok(Take {
        stem,
        lab,
        positions: cap.positions,
        labels: cap.labels,
        segments,
        truth,
    })
}

fn spec(t: &Take, knee: JointModel) -> BodySpec {
    let joint = if t.segments[1].0.contains("humerus") {
        JointModel::Spherical
    } else {
        knee
    };
    BodySpec {
        bones: vec![
            BoneSpec {
                name: t.segments[0].0.clone(),
                parent: None,
                joint: JointModel::Free,
                markers: t.segments[0].1.clone(),
            },
            BoneSpec {
                name: t.segments[1].0.clone(),
                parent: Some(0),
                joint,
                markers: t.segments[1].1.clone(),
            },
        ],
        labels: t.labels.clone(),
    }
}

/// (deg, mm) per segment for one method.
type Errors = Vec<(f64, f64)>;

fn truth_of<'a>(t: &'a Take, seg: &str) -> &'a RigidMotion {
    &t.truth.iter().find(|(n, _)| n == seg).unwrap().1
}

fn score(t: &Take, motions: &[RigidMotion]) -> quadrig::Result<Errors> {
    t.segments
        .iter()
        .zip(motions)
        .map(|((s, _), m)| {
            let e = relative_motion_errors(m, truth_of(t, s))?;
            Ok((e.mean_rotation_deg, e.mean_translation))
        })
        .collect()
}

/// Columns: kabsch, quadratic, body with each knee model.
fn evaluate(t: &Take) -> quadrig::Result<Vec<Errors>> {
    let kabsch: Vec<RigidMotion> = t
        .segments
        .iter()
        .map(|(_, c)| kabsch_motion(&t.positions.select(c)))
        .collect();
    let quad: Vec<RigidMotion> = t
        .segments
        .iter()
        .map(|(_, c)| Ok(fit_segment(&t.positions.select(c), &FitOptions::default())?.motion))
        .collect::<quadrig::Result<_>>()?;
    let mut out = vec![score(t, &kabsch)?, score(t, &quad)?];
    for knee in KNEES {
        let fit = fit_articulated(
            &t.positions,
            &spec(t, knee),
            &ArticulatedOptions::default(),
            None,
        )?;
        out.push(score(t, &[bone_motion(&fit, 0), bone_motion(&fit, 1)])?);
    }
    Ok(out)
}

fn cell(e: (f64, f64)) -> String {
    format!("{:>15}", format!("{:.2}° {:.2}", e.0, e.1))
}

fn mean(v: &[(f64, f64)]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    (
        v.iter().map(|e| e.0).sum::<f64>() / n,
        v.iter().map(|e| e.1).sum::<f64>() / n,
    )
}

/// Relative score of a method against Kabsch over segments (lower better).
fn relative(rows: &[(String, Vec<Errors>)], col: usize) -> f64 {
    let mut s = 0.0;
    for (_, cols) in rows {
        for (e, k) in cols[col].iter().zip(&cols[0]) {
            s += e.0 / k.0 + e.1 / k.1;
        }
    }
    s
}

/// Leave one lab out: choose the knee model on the other labs, score the
/// held-out lab's segments with it. Returns per lab (choice, errors).
fn leave_one_lab_out(rows: &[(String, Vec<Errors>)]) -> Vec<(String, JointModel, Errors)> {
    let labs: Vec<String> = rows
        .iter()
        .map(|r| r.0.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    labs.iter()
        .map(|lab| {
            let train: Vec<_> = rows.iter().filter(|r| &r.0 != lab).cloned().collect();
            let best = (0..KNEES.len())
                .min_by(|&a, &b| relative(&train, 2 + a).total_cmp(&relative(&train, 2 + b)))
                .unwrap();
            let held: Errors = rows
                .iter()
                .filter(|r| &r.0 == lab)
                .flat_map(|r| r.1[2 + best].clone())
                .collect();
            (lab.clone(), KNEES[best], held)
        })
        .collect()
}

fn print_tables(rows: &[(String, Vec<Errors>)]) {
    let ncol = 2 + KNEES.len();
    let mut labs: BTreeMap<String, Vec<Errors>> = BTreeMap::new();
    for (lab, cols) in rows {
        let entry = labs
            .entry(lab.clone())
            .or_insert_with(|| vec![Vec::new(); ncol]);
        for (c, e) in cols.iter().enumerate() {
            entry[c].extend(e.iter().copied());
        }
    }
    println!("\n| lab (segments) | Kabsch | quadratic | body, knee spherical | body, knee hinge | body, knee hinge2 |");
    println!("|---|---|---|---|---|---|");
    let mut all: Vec<Errors> = vec![Vec::new(); ncol];
    for (lab, cols) in &labs {
        let cells: Vec<String> = cols.iter().map(|c| cell(mean(c))).collect();
        println!("| {lab} ({}) | {} |", cols[0].len(), cells.join(" | "));
        for (c, e) in cols.iter().enumerate() {
            all[c].extend(e.iter().copied());
        }
    }
    let cells: Vec<String> = all.iter().map(|c| cell(mean(c))).collect();
    println!("| all ({}) | {} |", all[0].len(), cells.join(" | "));
    println!("\nleave one lab out (knee model chosen on the other 5 labs):");
    println!("| held-out lab | knee chosen | Kabsch | body |");
    println!("|---|---|---|---|");
    let mut held_all = Vec::new();
    for (lab, knee, held) in leave_one_lab_out(rows) {
        let k = mean(&labs[&lab][0]);
        println!(
            "| {lab} | {} | {} | {} |",
            knee.as_str(),
            cell(k),
            cell(mean(&held))
        );
        held_all.extend(held);
    }
    println!(
        "| all | | {} | {} |",
        cell(mean(&all[0])),
        cell(mean(&held_all))
    );
}

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    let dir = shared().join("data/groundtruth");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| quadrig::Error::invalid(format!("{}: {e}", dir.display())))?
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let s = p.to_string_lossy();
            s.ends_with(".trc") && !s.ends_with("_truth_landmarks.trc")
        })
        .collect();
    paths.sort();
    // `BONEPIN_TAKE=FOROIT` keeps the takes whose name contains it.
    if let Ok(only) = std::env::var("BONEPIN_TAKE") {
        paths.retain(|p| p.to_string_lossy().contains(&only));
    }
    println!("| take | segment | Kabsch | quadratic | body, knee spherical | body, knee hinge | body, knee hinge2 |");
    println!("|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for p in &paths {
        let t = load(&dir, p)?;
        if t.segments.len() != 2 {
            eprintln!(
                "{}: {} segments with markers and truth, skipped",
                t.stem,
                t.segments.len()
            );
            continue;
        }
        let cols = evaluate(&t)?;
        for (s, (name, _)) in t.segments.iter().enumerate() {
            let cells: Vec<String> = cols.iter().map(|c| cell(c[s])).collect();
            println!(
                "| {} | {name} | {} |",
                t.stem.trim_start_matches("sta_"),
                cells.join(" | ")
            );
        }
        joint_centres(&dir, &t)?;
        rows.push((t.lab.clone(), cols));
    }
    print_tables(&rows);
    Ok(())
}

/// True joint centre per frame from the landmarks file, if it has one.
fn true_centre(
    dir: &Path,
    t: &Take,
    label: &str,
) -> quadrig::Result<Option<Vec<Option<Vector3<f64>>>>> {
    let path = dir.join(format!("{}_truth_landmarks.trc", t.stem));
    if !path.exists() {
        return Ok(None);
    }
    let cap = quadrig::io::read(&path)?;
    let Some(k) = cap.labels.iter().position(|l| l == label) else {
        return Ok(None);
    };
    Ok(Some(
        (0..cap.positions.frames())
            .map(|f| cap.positions.get(f, k))
            .collect(),
    ))
}

fn centre_error(world: &[Vector3<f64>], truth: &[Option<Vector3<f64>>]) -> f64 {
    let e: Vec<f64> = world
        .iter()
        .zip(truth)
        .filter_map(|(w, t)| Some((w - (*t)?).norm()))
        .filter(|e| e.is_finite())
        .collect();
    e.iter().sum::<f64>() / e.len().max(1) as f64
}

/// S2M glenohumeral centre: body fit (spherical shoulder) vs SCoRE on the
/// Kabsch motions; FOROIT hip: pelvis from virtual markers on its true pose.
fn joint_centres(dir: &Path, t: &Take) -> quadrig::Result<()> {
    if t.lab == "S2M" {
        let Some(truth) = true_centre(dir, t, "L_humerus_GHC")? else {
            return Ok(());
        };
        let fit = fit_articulated(
            &t.positions,
            &spec(t, JointModel::Spherical),
            &ArticulatedOptions::default(),
            None,
        )?;
        let body: Vec<_> = (0..fit.animation.frames())
            .map(|i| fit.animation.joint_positions(i)[1])
            .collect();
        let m: Vec<RigidMotion> = t
            .segments
            .iter()
            .map(|(_, c)| kabsch_motion(&t.positions.select(c)))
            .collect();
        let j = estimate_joint(
            "scapula",
            &m[0],
            "humerus",
            &m[1],
            JointChoice::Forced(JointKind::Universal),
            &JointOptions::default(),
        )?;
        println!(
            "  {} glenohumeral centre: body {:.1} mm, SCoRE on Kabsch {:.1} mm",
            t.stem,
            centre_error(&body, &truth),
            centre_error(&j.centre_world, &truth)
        );
    }
    if t.stem.contains("FOROIT") {
        hip_centre(dir, t)?;
    }
    Ok(())
}

/// The FOROIT hip: a 3-bone body pelvis – thigh – shank, the pelvis given
/// by its landmarks LASI, RASI, LPSI, RPSI (moved with the true pelvis
/// pose) as markers, so the Harrington prior applies.
fn hip_centre(dir: &Path, t: &Take) -> quadrig::Result<()> {
    let Some(truth) = true_centre(dir, t, "pelvis_RHJC")? else {
        return Ok(());
    };
    let names = ["LASI", "RASI", "LPSI", "RPSI"];
    let mut virt = Vec::new();
    for n in names {
        let Some(v) = true_centre(dir, t, &format!("pelvis_{n}"))? else {
            return Ok(());
        };
        virt.push(v);
    }
    let (nf, np) = (t.positions.frames(), t.positions.markers());
    let mut pos = Positions::missing(nf, np + 4);
    for f in 0..nf {
        for k in 0..np {
            pos.set(f, k, t.positions.get(f, k));
        }
        for (v, traj) in virt.iter().enumerate() {
            pos.set(f, np + v, traj[f]);
        }
    }
    let mut labels = t.labels.clone();
    labels.extend(names.iter().map(|n| n.to_string()));
    let mut bones = spec(t, JointModel::Hinge2).bones;
    bones[0].parent = Some(0);
    bones[0].joint = JointModel::Spherical;
    bones[1].parent = Some(1);
    bones.insert(
        0,
        BoneSpec {
            name: "pelvis".into(),
            parent: None,
            joint: JointModel::Free,
            markers: (np..np + 4).collect(),
        },
    );
    let spec = BodySpec { bones, labels };
    let mut row = Vec::new();
    for w in [0.0, ArticulatedOptions::default().hip_prior_weight, 1.0] {
        let o = ArticulatedOptions {
            hip_prior_weight: w,
            ..Default::default()
        };
        let fit = fit_articulated(&pos, &spec, &o, None)?;
        let body: Vec<_> = (0..nf)
            .map(|i| fit.animation.joint_positions(i)[1])
            .collect();
        row.push(format!(
            "body (hip prior weight {w}) {:.1} mm",
            centre_error(&body, &truth)
        ));
    }
    let thigh = kabsch_motion(&t.positions.select(&t.segments[0].1));
    let pel = kabsch_motion(&pos.select(&(np..np + 4).collect::<Vec<_>>()));
    let j = estimate_joint(
        "pelvis",
        &pel,
        "thigh",
        &thigh,
        JointChoice::Forced(JointKind::Universal),
        &JointOptions::default(),
    )?;
    let reg: Vec<Vector3<f64>> = (0..nf)
        .map(|f| {
            let m = quadrig::kinematic::hip_regression::find_pelvis_markers(&spec.labels).unwrap();
            quadrig::kinematic::hip_regression::harrington(&pos, &m, f, 1.0)
                .map_or(Vector3::repeat(f64::NAN), |h| h[1])
        })
        .collect();
    println!(
        "  {} hip centre: {}, SCoRE on Kabsch {:.1} mm, Harrington alone {:.1} mm",
        t.stem,
        row.join(", "),
        centre_error(&j.centre_world, &truth),
        centre_error(&reg, &truth)
    );
    Ok(())
}
