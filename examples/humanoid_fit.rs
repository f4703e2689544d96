//! Accuracy of the whole-body fit (`kinematic::fit_articulated`) on the
//! synthetic humanoid (`synth::humanoid`: 39 Plug-in Gait markers, 15
//! bones, 15 mm soft tissue, 4 gaps), seeds 1–10 at 200 frames as
//! `tests/body_articulated.rs::humanoid_scores`: per seed the worst joint
//! centre error, the worst bone length error (bones whose parent is not the
//! root), the mean bone-pose error of the fit and of per-frame Kabsch on
//! the bones with ≥ 3 markers, the LM iterations, termination and cost;
//! then per joint the centre error (mean over frames) of every seed, the
//! same for the initial state (`kinematic::init`), the signed mean error
//! in the true parent's frame (x, y, z: fit, [initial]), per bone the
//! signed length error (the parent's proximal joint to this joint; fit,
//! [initial]), and per bone its marker RMS. The worst length names the
//! bone whose length it is (the parent of the joint).
//!
//! `cargo run --release --features eval --example humanoid_fit`
//! (`-- --seeds 1 3` for seeds 1..=3, `--frames N`, `--iterations N`,
//! `--reweight cov|scalar|huber` for the reweighted body fit,
//! `kinematic::reweight`, with `--floor-percent P` its floor in %; without
//! it the fit is unweighted, as in every measurement quoted from this
//! example, although since 22 Dec 2026 (session 14) the core's default is
//! `--reweight cov`;
//! `--function-tolerance X` the LM's, `--measured` the subject's measured
//! knee, ankle and elbow widths, `SyntheticHumanoid::subject`,
//! `--soft-tissue MM` the soft-tissue amplitude, 0 for rigid bones,
//! `--marker-prior W` / `--hip-prior W` the joint-marker and hip-regression
//! prior weights per frame, `ArticulatedOptions`; `--flexion W` hinge
//! centres moving with flexion, `ArticulatedOptions::flexion_translation`)

use quadrig::eval::bonepin::pose_errors_beside_kabsch;
use quadrig::kinematic::init::initialise;
use quadrig::kinematic::joint_width::JointWidths;
use quadrig::kinematic::problem::pose;
use quadrig::kinematic::{fit_articulated, ArticulatedOptions, ReweightKind, ReweightOptions};
use quadrig::synth::humanoid::{synthetic_humanoid, HumanoidOptions};
use std::time::Instant;

mod common;

fn arg(name: &str, k: usize) -> Option<usize> {
    let args: Vec<String> = std::env::args().collect();
    let i = args.iter().position(|a| a == name)?;
    args.get(i + 1 + k)?.parse().ok()
}

/// Per seed: worst centre, mean centre, worst length, body and Kabsch
/// pose errors, LM iterations.
type Row = (f64, f64, f64, (f64, f64), (f64, f64), usize);

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    let (first, last) = (
        arg("--seeds", 0).unwrap_or(1) as u64,
        arg("--seeds", 1).unwrap_or(10) as u64,
    );
    let frames = arg("--frames", 0).unwrap_or(200);
    let args: Vec<String> = std::env::args().collect();
    let kind = args
        .iter()
        .position(|a| a == "--reweight")
        .and_then(|i| args.get(i + 1))
        .map(|k| match k.as_str() {
            "cov" => Ok(ReweightKind::Covariance),
            "scalar" => Ok(ReweightKind::Scalar),
            "huber" => Ok(ReweightKind::Huber),
            o => Err(quadrig::Error::invalid(format!(
                "--reweight cov|scalar|huber, got {o}"
            ))),
        })
        .transpose()?;
    let reweight = kind.map(|kind| ReweightOptions {
        kind,
        floor: arg("--floor-percent", 0)
            .map_or(ReweightOptions::default().floor, |p| p as f64 / 100.0),
        ..Default::default()
    });
    let options = ArticulatedOptions {
        max_iterations: arg("--iterations", 0).unwrap_or(50),
        reweight,
        ..ArticulatedOptions::unweighted()
    };
    let weight = |name: &str, default: f64| -> f64 {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.parse().expect("a weight"))
    };
    let options = ArticulatedOptions {
        marker_prior_weight: weight("--marker-prior", options.marker_prior_weight),
        hip_prior_weight: weight("--hip-prior", options.hip_prior_weight),
        flexion_translation: args
            .iter()
            .any(|a| a == "--flexion")
            .then(|| weight("--flexion", 0.01)),
        ..options
    };
    let options = ArticulatedOptions {
        function_tolerance: args
            .iter()
            .position(|a| a == "--function-tolerance")
            .and_then(|i| args.get(i + 1))
            .map_or(options.function_tolerance, |v| {
                v.parse().expect("--function-tolerance X")
            }),
        ..options
    };
    let mut per_joint: Vec<(String, Vec<f64>)> = Vec::new();
    let mut per_bone_rms: Vec<(String, Vec<f64>)> = Vec::new();
    let mut per_joint_init: Vec<Vec<f64>> = Vec::new();
    let mut per_length: Vec<(String, Vec<[f64; 2]>)> = Vec::new();
    let mut per_joint_xyz: Vec<Vec<[f64; 6]>> = Vec::new();
    let mut rows = Vec::new();
    println!("| seed | worst centre mm (joint) | mean centre mm | worst length % (bone) | body deg / mm | kabsch deg / mm | iterations | termination | cost | s |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for seed in first..=last {
        let h = synthetic_humanoid(&HumanoidOptions {
            frames,
            gaps: 4,
            seed,
            soft_tissue_mm: arg("--soft-tissue", 0)
                .map_or(HumanoidOptions::default().soft_tissue_mm, |v| v as f64),
            ..Default::default()
        })?;
        // `--measured`: the subject's measured joint widths, as Plug-in
        // Gait asks a lab for (`SyntheticHumanoid::subject`).
        let options = ArticulatedOptions {
            joint_widths: if args.iter().any(|a| a == "--measured") {
                JointWidths::from_subject(&h.subject)
            } else {
                JointWidths::default()
            },
            ..options.clone()
        };
        let init = initialise(&h.positions, &h.spec, &options.init_options())?;
        let t = Instant::now();
        let fit = fit_articulated(&h.positions, &h.spec, &options, None)?;
        let secs = t.elapsed().as_secs_f64();
        let (truth, got) = (&h.truth, &fit.animation);
        let nb = truth.bones();
        if per_joint.is_empty() {
            per_joint = (1..nb)
                .map(|b| (truth.skeleton.bones[b].name.clone(), Vec::new()))
                .collect();
            per_bone_rms = (0..nb)
                .map(|b| (truth.skeleton.bones[b].name.clone(), Vec::new()))
                .collect();
            per_joint_init = vec![Vec::new(); nb - 1];
            per_joint_xyz = vec![Vec::new(); nb - 1];
        }
        let init_poses: Vec<_> = (0..frames)
            .map(|i| pose(&init.layout, &init.state, i))
            .collect();
        // Signed mean error of each joint centre in the true parent's frame
        // (fit, then initial state).
        for b in 1..nb {
            let p = truth.skeleton.bones[b].parent.expect("non-root");
            let mut acc = [0.0; 6];
            for (i, init_pose) in init_poses.iter().enumerate() {
                let r = truth.world_poses(i)[p].rotation.inverse();
                let t = truth.joint_positions(i)[b];
                let d1 = r * (got.joint_positions(i)[b] - t);
                let d0 = r * (init_pose.p[b] - t);
                for k in 0..3 {
                    acc[k] += d1[k] / frames as f64;
                    acc[k + 3] += d0[k] / frames as f64;
                }
            }
            per_joint_xyz[b - 1].push(acc);
        }
        for b in 1..nb {
            let e = (0..frames)
                .map(|i| (truth.joint_positions(i)[b] - init_poses[i].p[b]).norm())
                .sum::<f64>()
                / frames as f64;
            per_joint_init[b - 1].push(e);
        }
        let (mut worst, mut worst_at, mut sum) = (0.0f64, 0, 0.0);
        let (mut length, mut length_at) = (0.0f64, 0);
        for b in 1..nb {
            let e = (0..frames)
                .map(|i| (truth.joint_positions(i)[b] - got.joint_positions(i)[b]).norm())
                .sum::<f64>()
                / frames as f64;
            per_joint[b - 1].1.push(e);
            sum += e;
            if e > worst {
                (worst, worst_at) = (e, b);
            }
            if truth.skeleton.bones[b].parent != Some(0) {
                let (t, g) = (
                    truth.skeleton.bones[b].offset.norm(),
                    got.skeleton.bones[b].offset.norm(),
                );
                let pct = 100.0 * (g - t).abs() / t;
                // The length of the parent: its proximal to this joint.
                let p = truth.skeleton.bones[b].parent.expect("non-root");
                let key = format!(
                    "{} (to {})",
                    truth.skeleton.bones[p].name, truth.skeleton.bones[b].name
                );
                let g0 = init.state.shared.offsets[b].norm();
                let both = [100.0 * (g - t) / t, 100.0 * (g0 - t) / t];
                match per_length.iter_mut().find(|e| e.0 == key) {
                    Some(e) => e.1.push(both),
                    None => per_length.push((key, vec![both])),
                }
                if pct > length {
                    (length, length_at) = (pct, p);
                }
            }
        }
        for (b, r) in fit.bone_rms.iter().enumerate() {
            per_bone_rms[b].1.push(*r);
        }
        let (body, kab) = pose_errors_beside_kabsch(truth, got, &h.positions, &h.spec)?;
        let name = |b: usize| truth.skeleton.bones[b].name.clone();
        let row: Row = (
            worst,
            sum / (nb - 1) as f64,
            length,
            body,
            kab,
            fit.summary.iterations.len(),
        );
        println!(
            "| {seed} | {:.1} ({}) | {:.1} | {:.2} ({}) | {:.2} / {:.2} | {:.2} / {:.2} | {} | {} | {:.4e} | {secs:.1} |",
            row.0,
            name(worst_at),
            row.1,
            row.2,
            name(length_at),
            row.3 .0,
            row.3 .1,
            row.4 .0,
            row.4 .1,
            row.5,
            fit.summary.termination.as_str(),
            fit.summary.final_cost
        );
        rows.push(row);
    }
    let n = rows.len() as f64;
    let mean = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / n;
    println!(
        "\nmean over seeds: worst centre {:.1} mm (largest {:.1}), mean centre {:.1} mm, worst length {:.2} % (largest {:.2}), body {:.2}° / {:.2} mm, kabsch {:.2}° / {:.2} mm (ratio {:.2} / {:.2}), iterations {:.1}",
        mean(&|r| r.0),
        rows.iter().map(|r| r.0).fold(0.0, f64::max),
        mean(&|r| r.1),
        mean(&|r| r.2),
        rows.iter().map(|r| r.2).fold(0.0, f64::max),
        mean(&|r| r.3 .0),
        mean(&|r| r.3 .1),
        mean(&|r| r.4 .0),
        mean(&|r| r.4 .1),
        mean(&|r| r.3 .0) / mean(&|r| r.4 .0),
        mean(&|r| r.3 .1) / mean(&|r| r.4 .1),
        mean(&|r| r.5 as f64)
    );
    println!("\n| joint (child bone) | centre error mm per seed | mean |");
    println!("|---|---|---|");
    for (name, e) in &per_joint {
        let list: Vec<String> = e.iter().map(|x| format!("{x:.1}")).collect();
        println!(
            "| {name} | {} | {:.1} |",
            list.join(" "),
            e.iter().sum::<f64>() / e.len() as f64
        );
    }
    println!("\n| joint (child bone) | initial centre error mm per seed | mean |");
    println!("|---|---|---|");
    for ((name, _), e) in per_joint.iter().zip(&per_joint_init) {
        let list: Vec<String> = e.iter().map(|x| format!("{x:.1}")).collect();
        println!(
            "| {name} | {} | {:.1} |",
            list.join(" "),
            e.iter().sum::<f64>() / e.len() as f64
        );
    }
    println!(
        "\n| joint | signed mean error x y z mm in the true parent frame per seed: fit [init] |"
    );
    println!("|---|---|");
    for ((name, _), e) in per_joint.iter().zip(&per_joint_xyz) {
        let list: Vec<String> = e
            .iter()
            .map(|a| {
                format!(
                    "{:+.0} {:+.0} {:+.0} [{:+.0} {:+.0} {:+.0}]",
                    a[0], a[1], a[2], a[3], a[4], a[5]
                )
            })
            .collect();
        println!("| {name} | {} |", list.join(" ; "));
    }
    println!("\n| bone length (proximal to distal joint) | signed error % per seed: fit [init] |");
    println!("|---|---|");
    for (name, e) in &per_length {
        let list: Vec<String> = e
            .iter()
            .map(|x| format!("{:+.1} [{:+.1}]", x[0], x[1]))
            .collect();
        println!("| {name} | {} |", list.join(" "));
    }
    println!("\n| bone | marker RMS mm per seed |");
    println!("|---|---|");
    for (name, e) in &per_bone_rms {
        let list: Vec<String> = e.iter().map(|x| format!("{x:.2}")).collect();
        println!("| {name} | {} |", list.join(" "));
    }
    Ok(())
}
