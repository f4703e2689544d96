//! Every shared bone-pin / fluoroscopy take (`groundtruth/`, MANIFEST.md)
//! fitted as a 2-bone body (thigh–shank joined by the knee, scapula–humerus
//! by the glenohumeral joint) with `kinematic::fit_articulated`, beside
//! per-frame Kabsch and the per-segment quadratic fit (default options):
//! the mean relative-motion error against the bone (degrees / mm,
//! `eval::relative`), per take, per lab and overall. The knee's model
//! (spherical, hinge, hinge2) is one parameter; the body with quadratic
//! soft tissue (`ArticulatedOptions::soft_tissue`, knee hinge2) has its
//! prior weight ρ from the fixed grid `PRIORS`: every column is shown, and
//! leave-one-lab-out rows pick the knee, ρ, or any body variant on 5 labs
//! (sum over their segments of the error relative to Kabsch, rotation plus
//! translation) and score the 6th. The reweighted body
//! (`ArticulatedOptions::reweight`, knee hinge2): covariance weights at
//! each floor of `FLOORS`, a scalar weight and Huber weights, with LOLO
//! rows choosing the floor or the variant (`BONEPIN_COLUMNS=reweight`
//! computes only Kabsch, the rigid body and these columns). The shoulder is always spherical. Then joint centres against the true ones
//! (the landmarks file): the FOROIT hip (pelvis from virtual markers on its
//! true pose) and the S2M glenohumeral centre, body fit vs SCoRE on Kabsch.
//!
//! `cargo run --release --features eval --example bonepin_body`
//! (`BONEPIN_TAKE=S2M` for the takes whose name contains S2M)

mod common;

use nalgebra::Vector3;
use quadrig::eval::bonepin::{bone_motion, kabsch_motion, load_take, take_paths, Take};
use quadrig::eval::relative::relative_motion_errors;
use quadrig::fit::{fit_segment, FitOptions, Regularization};
use quadrig::joints::{estimate_joint, JointChoice, JointKind, JointOptions};
use quadrig::kinematic::{
    fit_articulated, ArticulatedOptions, BodySpec, BoneSpec, JointModel, ReweightKind,
    ReweightOptions, SoftTissueOptions,
};
use quadrig::markers::Positions;
use quadrig::motion::RigidMotion;
use std::collections::BTreeMap;
use std::path::Path;

const KNEES: [JointModel; 3] = [JointModel::Spherical, JointModel::Hinge, JointModel::Hinge2];

/// The soft-tissue prior weights ρ tried (fixed grid; the knee is hinge2).
const PRIORS: [f64; 4] = [0.03, 0.1, 0.3, 1.0];

/// The eigenvalue floors of the reweighted body (`kinematic::reweight`,
/// covariance weights; fixed grid).
const FLOORS: [f64; 3] = [0.03, 0.1, 0.3];

/// The joint-laxity weights w tried (`ArticulatedOptions::joint_laxity`;
/// fixed grid).
const LAXITIES: [f64; 4] = [0.1, 0.3, 1.0, 3.0];

/// The ridge weights of the knee centre's path with flexion tried
/// (`ArticulatedOptions::flexion_translation`; fixed grid).
const FLEXION_PRIORS: [f64; 3] = [0.01, 0.1, 1.0];

/// One column: how its bones are fitted.
// A dozen candidates built once: the options inline, not boxed.
#[allow(clippy::large_enum_variant)]
enum Method {
    Kabsch,
    Quadratic,
    Body(JointModel, ArticulatedOptions),
}

/// The columns, Kabsch first (the LOLO score is relative to it). With
/// `BONEPIN_COLUMNS=reweight` only Kabsch, the rigid body (knee hinge2)
/// and the reweighted bodies.
fn columns() -> Vec<(String, Method)> {
    let mode = std::env::var("BONEPIN_COLUMNS").unwrap_or_default();
    let mut c = vec![("Kabsch".to_string(), Method::Kabsch)];
    if mode == "laxity" {
        // Elastic knees (hinge2), each weight, unweighted and reweighted.
        let rw = || reweight_options(ReweightKind::Covariance, 0.1);
        c.push((
            "body + reweight cov f=0.1".into(),
            Method::Body(JointModel::Hinge2, rw()),
        ));
        for &w in &LAXITIES {
            c.push((
                format!("body + lax w={w} + reweight"),
                Method::Body(
                    JointModel::Hinge2,
                    ArticulatedOptions {
                        joint_laxity: Some(w),
                        ..rw()
                    },
                ),
            ));
        }
        for k in [JointModel::Hinge2] {
            c.push((
                format!("body, knee {}", k.as_str()),
                Method::Body(k, ArticulatedOptions::unweighted()),
            ));
            for &w in &LAXITIES {
                c.push((
                    format!("body + lax w={w}"),
                    Method::Body(
                        k,
                        ArticulatedOptions {
                            joint_laxity: Some(w),
                            ..ArticulatedOptions::unweighted()
                        },
                    ),
                ));
            }
        }
        return c;
    }
    if mode == "flexion" {
        // Knee centres moving with flexion, unweighted and reweighted.
        let rw = || reweight_options(ReweightKind::Covariance, 0.1);
        c.push((
            "body, knee hinge2".into(),
            Method::Body(JointModel::Hinge2, ArticulatedOptions::unweighted()),
        ));
        c.push((
            "body + reweight cov f=0.1".into(),
            Method::Body(JointModel::Hinge2, rw()),
        ));
        for &w in &FLEXION_PRIORS {
            for weighted in [false, true] {
                let base = if weighted {
                    rw()
                } else {
                    ArticulatedOptions::unweighted()
                };
                c.push((
                    format!(
                        "body + flexion path w={w}{}",
                        if weighted { " + reweight" } else { "" }
                    ),
                    Method::Body(
                        JointModel::Hinge2,
                        ArticulatedOptions {
                            flexion_translation: Some(w),
                            ..base
                        },
                    ),
                ));
            }
        }
        return c;
    }
    let quick = mode == "reweight";
    if !quick {
        c.push(("quadratic".into(), Method::Quadratic));
    }
    for &k in &KNEES {
        if !quick || k == JointModel::Hinge2 {
            c.push((
                format!("body, knee {}", k.as_str()),
                Method::Body(k, ArticulatedOptions::unweighted()),
            ));
        }
    }
    if !quick {
        // The rigid body fit (knee hinge2) with the LM budget of the
        // soft-tissue fit (1 + `SoftTissueOptions::rounds` runs of the LM):
        // is a gain the soft tissue's or only more iterations'?
        c.push((
            format!(
                "body, knee hinge2, {} iterations",
                long_options().max_iterations
            ),
            Method::Body(JointModel::Hinge2, long_options()),
        ));
        for &r in &PRIORS {
            c.push((
                format!("body + soft ρ={r}"),
                Method::Body(JointModel::Hinge2, soft_options(r)),
            ));
        }
    }
    for &f in &FLOORS {
        c.push((
            format!("body + reweight cov f={f}"),
            Method::Body(
                JointModel::Hinge2,
                reweight_options(ReweightKind::Covariance, f),
            ),
        ));
    }
    c.push((
        "body + reweight scalar f=0.1".into(),
        Method::Body(
            JointModel::Hinge2,
            reweight_options(ReweightKind::Scalar, 0.1),
        ),
    ));
    c.push((
        "body + reweight Huber".into(),
        Method::Body(
            JointModel::Hinge2,
            reweight_options(ReweightKind::Huber, 0.1),
        ),
    ));
    c
}

fn reweight_options(kind: ReweightKind, floor: f64) -> ArticulatedOptions {
    ArticulatedOptions {
        reweight: Some(ReweightOptions {
            kind,
            floor,
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The columns whose names start with `prefix` (a LOLO choice set).
fn group(names: &[String], prefix: &str) -> Vec<usize> {
    (0..names.len())
        .filter(|&c| names[c].starts_with(prefix))
        .collect()
}

fn long_options() -> ArticulatedOptions {
    let d = ArticulatedOptions::unweighted();
    ArticulatedOptions {
        max_iterations: d.max_iterations * (1 + SoftTissueOptions::default().rounds),
        ..d
    }
}

fn soft_options(rho: f64) -> ArticulatedOptions {
    ArticulatedOptions {
        soft_tissue: Some(SoftTissueOptions {
            prior: Regularization::Fixed(rho),
            ..Default::default()
        }),
        ..ArticulatedOptions::unweighted()
    }
}

/// The take's two segments, parent first (thigh before shank, scapula
/// before humerus).
fn parent_first(t: &Take) -> Vec<(String, Vec<usize>)> {
    let mut s = t.segments.clone();
    s.sort_by_key(|(s, _)| !(s.contains("thigh") || s.contains("scapula")));
    s
}

fn spec(t: &Take, knee: JointModel) -> BodySpec {
    let seg = parent_first(t);
    let joint = if seg[1].0.contains("humerus") {
        JointModel::Spherical
    } else {
        knee
    };
    BodySpec {
        bones: vec![
            BoneSpec {
                name: seg[0].0.clone(),
                parent: None,
                joint: JointModel::Free,
                markers: seg[0].1.clone(),
            },
            BoneSpec {
                name: seg[1].0.clone(),
                parent: Some(0),
                joint,
                markers: seg[1].1.clone(),
            },
        ],
        labels: t.labels.clone(),
    }
}

/// (deg, mm) per segment for one method.
type Errors = Vec<(f64, f64)>;

fn score(t: &Take, motions: &[RigidMotion]) -> quadrig::Result<Errors> {
    parent_first(t)
        .iter()
        .zip(motions)
        .map(|((s, _), m)| {
            let truth = t
                .truth_of(s)
                .ok_or_else(|| quadrig::Error::invalid(format!("{}: no truth {s}", t.stem)))?;
            let e = relative_motion_errors(m, truth)?;
            Ok((e.mean_rotation_deg, e.mean_translation))
        })
        .collect()
}

/// One error list per column of `columns()`.
fn evaluate(t: &Take) -> quadrig::Result<Vec<Errors>> {
    let seg = parent_first(t);
    let mut out = Vec::new();
    for (_, method) in columns() {
        let motions: Vec<RigidMotion> = match method {
            Method::Kabsch => seg
                .iter()
                .map(|(_, c)| kabsch_motion(&t.positions.select(c)))
                .collect(),
            Method::Quadratic => seg
                .iter()
                .map(|(_, c)| {
                    Ok(fit_segment(&t.positions.select(c), &FitOptions::default())?.motion)
                })
                .collect::<quadrig::Result<_>>()?,
            Method::Body(knee, options) => {
                let fit = fit_articulated(&t.positions, &spec(t, knee), &options, None)?;
                report_rounds(t, knee, &fit);
                vec![bone_motion(&fit, 0), bone_motion(&fit, 1)]
            }
        };
        out.push(score(t, &motions)?);
    }
    Ok(out)
}

/// The soft-tissue or reweighting rounds of a fit, on stderr.
fn report_rounds(t: &Take, knee: JointModel, fit: &quadrig::kinematic::ArticulatedFit) {
    if let Some(s) = &fit.soft_tissue {
        let c = &s.costs;
        eprintln!(
            "  {} knee {} soft: {} bones, {} rounds{}, J {:.4e} -> {:.4e}",
            t.stem,
            knee.as_str(),
            s.bones.len(),
            s.rounds,
            if s.rejected {
                " (last (b) rejected)"
            } else {
                ""
            },
            c.first().copied().unwrap_or(f64::NAN),
            c.last().copied().unwrap_or(f64::NAN)
        );
    }
    if let Some(r) = &fit.reweighting {
        eprintln!(
            "  {} reweight: {} rounds{}, P {:?}",
            t.stem,
            r.rounds,
            if r.rejected { " (last rejected)" } else { "" },
            r.objective
                .iter()
                .map(|v| format!("{v:.5e}"))
                .collect::<Vec<_>>()
        );
    }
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

/// Leave one lab out: choose among `candidates` (columns) on the other
/// labs, score the held-out lab's segments with it. Returns per lab
/// (column chosen, errors).
fn leave_one_lab_out(
    rows: &[(String, Vec<Errors>)],
    candidates: &[usize],
) -> Vec<(String, usize, Errors)> {
    let labs: Vec<String> = rows
        .iter()
        .map(|r| r.0.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    labs.iter()
        .map(|lab| {
            let train: Vec<_> = rows.iter().filter(|r| &r.0 != lab).cloned().collect();
            let best = *candidates
                .iter()
                .min_by(|&&a, &&b| relative(&train, a).total_cmp(&relative(&train, b)))
                .unwrap();
            let held: Errors = rows
                .iter()
                .filter(|r| &r.0 == lab)
                .flat_map(|r| r.1[best].clone())
                .collect();
            (lab.clone(), best, held)
        })
        .collect()
}

/// Column names (the header of every table).
fn column_names() -> Vec<String> {
    columns().into_iter().map(|(n, _)| n).collect()
}

fn header(first: &[&str]) {
    let names = column_names();
    println!("\n| {} | {} |", first.join(" | "), names.join(" | "));
    println!("|{}", "---|".repeat(first.len() + names.len()));
}

fn print_tables(rows: &[(String, Vec<Errors>)]) {
    let names = column_names();
    let ncol = names.len();
    let mut labs: BTreeMap<String, Vec<Errors>> = BTreeMap::new();
    for (lab, cols) in rows {
        let entry = labs
            .entry(lab.clone())
            .or_insert_with(|| vec![Vec::new(); ncol]);
        for (c, e) in cols.iter().enumerate() {
            entry[c].extend(e.iter().copied());
        }
    }
    header(&["lab (segments)"]);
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
    let knees: Vec<usize> = group(&names, "body, knee")
        .into_iter()
        .filter(|&c| !names[c].contains("iterations"))
        .collect();
    let choices: Vec<(&str, Vec<usize>)> = [
        ("body (knee chosen)", knees),
        ("body + soft (ρ chosen)", group(&names, "body + soft")),
        ("body + lax (w, knee chosen)", group(&names, "body + lax")),
        (
            "body + flexion path (w chosen)",
            group(&names, "body + flexion path"),
        ),
        (
            "body + reweight cov (f chosen)",
            group(&names, "body + reweight cov"),
        ),
        (
            "body + reweight (variant chosen)",
            group(&names, "body + reweight"),
        ),
        ("body (variant chosen)", group(&names, "body")),
    ]
    .into_iter()
    .filter(|(_, c)| !c.is_empty())
    .collect();
    let picks: Vec<Vec<(String, usize, Errors)>> = choices
        .iter()
        .map(|(_, c)| leave_one_lab_out(rows, c))
        .collect();
    println!(
        "\nleave one lab out (each column chosen on the other 5 labs among: {}):",
        choices
            .iter()
            .map(|(n, c)| format!("{n}: {} columns", c.len()))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let titles: Vec<&str> = choices.iter().map(|(n, _)| *n).collect();
    println!("| held-out lab | Kabsch | {} |", titles.join(" | "));
    println!("|{}", "---|".repeat(2 + titles.len()));
    let mut held: Vec<Errors> = vec![Vec::new(); choices.len()];
    for (l, lab) in labs.keys().enumerate() {
        let mut cells = vec![cell(mean(&labs[lab][0]))];
        for (g, p) in picks.iter().enumerate() {
            let (_, chosen, e) = &p[l];
            cells.push(format!("{} ({})", cell(mean(e)), names[*chosen]));
            held[g].extend(e.iter().copied());
        }
        println!("| {lab} | {} |", cells.join(" | "));
    }
    let mut cells = vec![cell(mean(&all[0]))];
    cells.extend(held.iter().map(|e| cell(mean(e))));
    println!("| all | {} |", cells.join(" | "));
}

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    let dir = quadrig::eval::shared_data_dir().join("groundtruth");
    // `BONEPIN_TAKE=FOROIT` keeps the takes whose name contains it.
    let only = std::env::var("BONEPIN_TAKE").ok();
    let paths = take_paths(&dir, only.as_deref())?;
    header(&["take", "segment"]);
    let mut rows = Vec::new();
    for p in &paths {
        let t = load_take(p)?;
        if t.segments.len() != 2 {
            eprintln!(
                "{}: {} segments with markers and truth, skipped",
                t.stem,
                t.segments.len()
            );
            continue;
        }
        let cols = evaluate(&t)?;
        for (s, (name, _)) in parent_first(&t).iter().enumerate() {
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
        // The unweighted body and the default (reweighted) one.
        let mut body = Vec::new();
        for o in [
            ArticulatedOptions::unweighted(),
            ArticulatedOptions::default(),
        ] {
            let fit = fit_articulated(&t.positions, &spec(t, JointModel::Spherical), &o, None)?;
            let c: Vec<_> = (0..fit.animation.frames())
                .map(|i| fit.animation.joint_positions(i)[1])
                .collect();
            body.push(centre_error(&c, &truth));
        }
        let m: Vec<RigidMotion> = parent_first(t)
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
            "  {} glenohumeral centre: body {:.1} mm (reweighted, the default: {:.1}), SCoRE on Kabsch {:.1} mm",
            t.stem,
            body[0],
            body[1],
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
    let hip_prior = ArticulatedOptions::default().hip_prior_weight;
    for (w, base, what) in [
        (0.0, ArticulatedOptions::unweighted(), ""),
        (hip_prior, ArticulatedOptions::unweighted(), ""),
        (1.0, ArticulatedOptions::unweighted(), ""),
        (
            hip_prior,
            ArticulatedOptions::default(),
            ", reweighted: the default",
        ),
    ] {
        let o = ArticulatedOptions {
            hip_prior_weight: w,
            ..base
        };
        let fit = fit_articulated(&pos, &spec, &o, None)?;
        let body: Vec<_> = (0..nf)
            .map(|i| fit.animation.joint_positions(i)[1])
            .collect();
        row.push(format!(
            "body (hip prior weight {w}{what}) {:.1} mm",
            centre_error(&body, &truth)
        ));
    }
    let thigh = kabsch_motion(&t.positions.select(&parent_first(t)[0].1));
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
