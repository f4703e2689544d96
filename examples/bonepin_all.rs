//! Every shared bone-pin / fluoroscopy take (`groundtruth/`, MANIFEST.md):
//! per segment with ≥ 3 skin markers and a true pose, the mean relative-
//! motion error against the bone (degrees, mm; `eval::relative`) of
//! per-frame least-squares rigid (Kabsch on the markers visible in that
//! frame, against the first complete frame) beside quadrig's rigid,
//! weighted and quadratic fits (default options), and the quadratic fit with
//! `frame = optimal` (last column). Parameters are the same
//! for every take; the last lines average per lab and over all segments.
//!
//! `cargo run --release --features eval --example bonepin_all`

use nalgebra::{Matrix3, Vector3};
use quadrig::eval::relative::relative_motion_errors;
use quadrig::eval::truth::read_truth_poses;
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model};
use quadrig::markers::Positions;
use quadrig::motion::RigidMotion;
use std::collections::BTreeMap;
use std::path::PathBuf;

fn shared() -> PathBuf {
    match std::env::var_os("QUADRIG_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    }
}

/// Per-frame Kabsch of the visible markers onto the first complete frame.
fn kabsch_motion(pos: &Positions) -> RigidMotion {
    let (nf, np) = (pos.frames(), pos.markers());
    let reference = (0..nf).find(|&f| (0..np).all(|j| pos.get(f, j).is_some()));
    let mut rotations = vec![Matrix3::identity(); nf];
    let mut translations = vec![Vector3::zeros(); nf];
    let mut valid = vec![false; nf];
    let Some(r0) = reference else {
        return RigidMotion {
            rotations,
            translations,
            valid,
        };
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
        rotations[f] = r;
        translations[f] = cb - r * ca;
        valid[f] = true;
    }
    RigidMotion {
        rotations,
        translations,
        valid,
    }
}

fn main() -> quadrig::Result<()> {
    let dir = shared().join("data/groundtruth");
    let mut takes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let s = p.to_string_lossy();
            s.ends_with(".trc") && !s.ends_with("_truth_landmarks.trc")
        })
        .collect();
    takes.sort();
    let methods = ["kabsch", "rigid", "weighted", "quadratic", "optimal"];
    println!(
        "{:<28} {:<10} {:>3} {:>5}  {}",
        "take",
        "segment",
        "mk",
        "frm",
        methods.map(|m| format!("{m:>16}")).join("")
    );
    // lab -> method -> (sum deg, sum mm, n)
    let mut labs: BTreeMap<String, BTreeMap<&str, (f64, f64, usize)>> = BTreeMap::new();
    for take in &takes {
        let cap = quadrig::io::read(take)?;
        let stem = take.file_stem().unwrap().to_string_lossy().to_string();
        let lab = stem.split('_').nth(1).unwrap_or("?").to_string();
        let truth = read_truth_poses(&dir.join(format!("{stem}_truth_poses.csv")))?;
        let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (k, l) in cap.labels.iter().enumerate() {
            if let Some((seg, _)) = l.rsplit_once('_') {
                groups.entry(seg.to_string()).or_default().push(k);
            }
        }
        for (seg, idx) in groups.iter().filter(|(_, i)| i.len() >= 3) {
            let Some((_, bone)) = truth.iter().find(|(n, _)| n == seg) else {
                continue;
            };
            let pos = cap.positions.select(idx);
            let mut cells = Vec::new();
            for m in methods {
                let motion = match m {
                    "kabsch" => kabsch_motion(&pos),
                    _ => {
                        let model = match m {
                            "rigid" => Model::Rigid,
                            "weighted" => Model::Weighted,
                            _ => Model::Quadratic,
                        };
                        let opts = FitOptions {
                            model,
                            frame: if m == "optimal" {
                                LocalFrame::Optimal
                            } else {
                                FitOptions::default().frame
                            },
                            ..Default::default()
                        };
                        fit_segment(&pos, &opts)?.motion
                    }
                };
                let e = relative_motion_errors(&motion, bone)?;
                let acc = labs
                    .entry(lab.clone())
                    .or_default()
                    .entry(m)
                    .or_insert((0.0, 0.0, 0));
                acc.0 += e.mean_rotation_deg;
                acc.1 += e.mean_translation;
                acc.2 += 1;
                cells.push(format!(
                    "{:>16}",
                    format!("{:.2}° {:.2}", e.mean_rotation_deg, e.mean_translation)
                ));
            }
            println!(
                "{:<28} {:<10} {:>3} {:>5}  {}",
                stem.trim_start_matches("sta_"),
                seg,
                idx.len(),
                pos.frames(),
                cells.join("")
            );
        }
    }
    println!("\nmean over segments, per lab (deg mm):");
    let mut all: BTreeMap<&str, (f64, f64, usize)> = BTreeMap::new();
    for (lab, per) in &labs {
        let row: Vec<String> = methods
            .iter()
            .map(|m| {
                let (d, t, n) = per[m];
                let a = all.entry(m).or_insert((0.0, 0.0, 0));
                a.0 += d;
                a.1 += t;
                a.2 += n;
                format!(
                    "{:>16}",
                    format!("{:.2}° {:.2}", d / n as f64, t / n as f64)
                )
            })
            .collect();
        println!(
            "{:<28} {:>3} segs       {}",
            lab,
            per["kabsch"].2,
            row.join("")
        );
    }
    let row: Vec<String> = methods
        .iter()
        .map(|m| {
            let (d, t, n) = all[m];
            format!(
                "{:>16}",
                format!("{:.2}° {:.2}", d / n as f64, t / n as f64)
            )
        })
        .collect();
    println!(
        "{:<28} {:>3} segs       {}",
        "all",
        all["kabsch"].2,
        row.join("")
    );
    Ok(())
}
