//! The soft tissue of the body rig's shape keys on CMU 01_01
//! (`SoftTissueOptions::shape_keys`: one half-step (a) of
//! `kinematic::soft` on the rigid body fit; `rig_build::body_soft`): which
//! bones deform, the joint cost before and after, the RMS distance of the
//! model's markers from the observed ones with and without it, per bone,
//! and its cost in seconds.
//!
//! `cargo run --release --features eval --example body_soft` (`--
//! --iterations N` sets the LM limit of the full fit, default 50;
//! `--repeats N` the pairs timed for the cost, default 3). The cost is the
//! difference of two fits that differ only by the half-step, both with a
//! 3-iteration LM (so that the machine's load matters less), the smallest
//! of `--repeats` runs each.

use nalgebra::Vector3;
use quadrig::kinematic::{fit_articulated, ArticulatedFit, ArticulatedOptions, SoftTissueOptions};
use quadrig::markers::Positions;
use quadrig::rig_build::body_soft::reconstruction;
use quadrig::rig_build::build_body_rig;
use quadrig::segments::skeletons::{resolve, BodySource};
use std::path::PathBuf;
use std::time::Instant;

mod common;

fn shared() -> PathBuf {
    match std::env::var_os("QUADRIG_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    }
}

fn value(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default, |v| v.parse().expect("a count"))
}

/// Per bone (sum of squares, samples) of `model(i)` against the take.
fn per_bone(
    fit: &ArticulatedFit,
    pos: &Positions,
    columns: &[usize],
    model: impl Fn(usize) -> Vec<Vector3<f64>>,
) -> Vec<(f64, usize)> {
    let mut out = vec![(0.0, 0); fit.animation.bones()];
    for i in 0..pos.frames() {
        for (k, x) in model(i).iter().enumerate() {
            if let Some(y) = pos.get(i, columns[k]) {
                let acc = &mut out[fit.markers[k].bone];
                acc.0 += (x - y).norm_squared();
                acc.1 += 1;
            }
        }
    }
    out
}

fn rms(a: (f64, usize)) -> f64 {
    (a.0 / a.1.max(1) as f64).sqrt()
}

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    let path = shared().join("data/c3d/cmu_01_01.c3d");
    let cap = quadrig::io::read(&path)?;
    let present: Vec<bool> = (0..cap.positions.markers())
        .map(|k| (0..cap.positions.frames()).any(|f| cap.positions.get(f, k).is_some()))
        .collect();
    let body = resolve(&cap.labels, Some(&present), BodySource::Auto)?;
    let base = ArticulatedOptions {
        mm_per_unit: cap.units.to_metres() * 1000.0,
        max_iterations: value("--iterations", 50),
        ..Default::default()
    };
    let soft = ArticulatedOptions {
        soft_tissue: SoftTissueOptions::shape_keys(&Default::default()),
        ..base.clone()
    };
    let t = Instant::now();
    let fit = fit_articulated(&cap.positions, &body.spec, &soft, None)?;
    let wall = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let rig = build_body_rig(&fit, "cmu", 120.0, 0.001)?;
    let rig_s = t.elapsed().as_secs_f64();
    let s = fit.soft_tissue.as_ref().expect("soft tissue");
    println!(
        "CMU 01_01 ({} frames, {} markers, {} bones): fit with soft keys {wall:.2} s ({}), body rig {rig_s:.2} s, {} keyed meshes",
        cap.positions.frames(),
        fit.markers.len(),
        fit.animation.bones(),
        fit.summary.message,
        rig.meshes.iter().filter(|m| !m.keys.is_empty()).count()
    );
    println!("  J {:.5e} -> {:.5e}", s.costs[0], s.costs[1]);
    let columns: Vec<usize> = fit
        .markers
        .iter()
        .map(|m| cap.labels.iter().position(|l| *l == m.label).unwrap())
        .collect();
    let rigid = per_bone(&fit, &cap.positions, &columns, |i| {
        fit.animation.marker_positions(i, &fit.markers)
    });
    let model = per_bone(&fit, &cap.positions, &columns, |i| reconstruction(&fit, i));
    println!("  | bone | markers | rigid RMS mm | soft RMS mm |");
    println!("  |---|---|---|---|");
    let (mut r_all, mut s_all) = ((0.0, 0), (0.0, 0));
    for sb in &s.bones {
        let b = sb.bone;
        println!(
            "  | {} | {} | {:.2} | {:.2} |",
            fit.animation.skeleton.bones[b].name,
            sb.markers.len(),
            rms(rigid[b]),
            rms(model[b])
        );
        r_all = (r_all.0 + rigid[b].0, r_all.1 + rigid[b].1);
        s_all = (s_all.0 + model[b].0, s_all.1 + model[b].1);
    }
    println!(
        "  deforming bones together: rigid {:.2} mm, soft {:.2} mm",
        rms(r_all),
        rms(s_all)
    );
    // The half-step's cost: two short fits that differ only by it.
    let short = |o: &ArticulatedOptions| ArticulatedOptions {
        max_iterations: 3,
        ..o.clone()
    };
    let (mut t_rigid, mut t_soft) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..value("--repeats", 3) {
        let t = Instant::now();
        fit_articulated(&cap.positions, &body.spec, &short(&base), None)?;
        t_rigid = t_rigid.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        fit_articulated(&cap.positions, &body.spec, &short(&soft), None)?;
        t_soft = t_soft.min(t.elapsed().as_secs_f64());
    }
    println!(
        "  3-iteration fits: rigid {t_rigid:.2} s, with the half-step {t_soft:.2} s: the half-step costs {:.2} s",
        t_soft - t_rigid
    );
    Ok(())
}
