//! Speed and shape of the whole-body kinematic fit (`kinematic::fit_articulated`):
//! CMU 01_01 (its full-body set resolved by `segments::skeletons`) with
//! its bone lengths, residuals and time; then the synthetic humanoid
//! (`synth::humanoid`, 39 Plug-in Gait markers, 15 bones) at 500 and
//! 50,000 frames, time per frame.
//!
//! `cargo run --release --example body_speed` (`-- --long` adds 50,000
//! frames, `--humanoid` skips CMU, `--trace` prints the humanoid LM rows)

use quadrig::kinematic::{fit_articulated, ArticulatedFit, ArticulatedOptions};
use quadrig::segments::skeletons::{resolve, BodySource};
use quadrig::synth::humanoid::{synthetic_humanoid, HumanoidOptions};
use std::path::PathBuf;
use std::time::Instant;

mod common;

fn shared() -> PathBuf {
    match std::env::var_os("QUADRIG_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    }
}

fn describe(fit: &ArticulatedFit) {
    let sk = &fit.animation.skeleton;
    println!("  {} bones; {}", sk.bones.len(), fit.summary.message);
    println!(
        "  LM iterations {} (accepted {}), cost {:.4e} -> {:.4e}",
        fit.summary.iterations.len(),
        fit.summary.accepted_steps(),
        fit.summary.initial_cost,
        fit.summary.final_cost
    );
    trace(fit);
    println!("  | bone | parent | joint | length | rms | centre from |");
    println!("  |---|---|---|---|---|---|");
    for (b, bone) in sk.bones.iter().enumerate() {
        println!(
            "  | {} | {} | {} | {:.1} | {:.2} | {} |",
            bone.name,
            bone.parent
                .map_or("-".to_string(), |p| sk.bones[p].name.clone()),
            bone.dof.model().as_str(),
            bone.offset.norm(),
            fit.bone_rms[b],
            fit.centre_source[b]
        );
    }
    for w in &fit.warnings {
        println!("  warning: {w}");
    }
}

/// The LM's iterations (cost, step norm, damping, accepted) in one line each.
fn trace(fit: &ArticulatedFit) {
    for it in &fit.summary.iterations {
        println!(
            "    it {:>3} cost {:.6e} step {:.3e} damping {:.1e} {}",
            it.iteration,
            it.cost,
            it.step_norm,
            it.damping,
            if it.accepted { "accepted" } else { "rejected" }
        );
    }
}

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    if !std::env::args().any(|a| a == "--humanoid") {
        cmu()?;
    }
    humanoids()
}

fn cmu() -> quadrig::Result<()> {
    let path = shared().join("data/c3d/cmu_01_01.c3d");
    let cap = quadrig::io::read(&path)?;
    let present: Vec<bool> = (0..cap.positions.markers())
        .map(|k| (0..cap.positions.frames()).any(|f| cap.positions.get(f, k).is_some()))
        .collect();
    let body = resolve(&cap.labels, Some(&present), BodySource::Auto)?;
    let options = ArticulatedOptions {
        mm_per_unit: cap.units.to_metres() * 1000.0,
        ..Default::default()
    };
    let t = Instant::now();
    let fit = fit_articulated(&cap.positions, &body.spec, &options, None)?;
    println!(
        "CMU 01_01 ({}, {} frames, {} markers): {:.2} s",
        body.source,
        cap.positions.frames(),
        fit.markers.len(),
        t.elapsed().as_secs_f64()
    );
    describe(&fit);
    Ok(())
}

fn humanoids() -> quadrig::Result<()> {
    let long = std::env::args().any(|a| a == "--long");
    let sizes: &[usize] = if long {
        &[500, 2_000, 50_000]
    } else {
        &[500, 2_000]
    };
    for &frames in sizes {
        let h = synthetic_humanoid(&HumanoidOptions {
            frames,
            gaps: frames / 50,
            ..Default::default()
        })?;
        let t = Instant::now();
        let fit = fit_articulated(&h.positions, &h.spec, &ArticulatedOptions::default(), None)?;
        let s = t.elapsed().as_secs_f64();
        if std::env::args().any(|a| a == "--trace") {
            trace(&fit);
        }
        println!(
            "humanoid {frames} frames: {s:.2} s, {:.3} ms per frame, {} iterations ({})",
            1e3 * s / frames as f64,
            fit.summary.iterations.len(),
            fit.summary.termination.as_str()
        );
    }
    Ok(())
}
