//! Speed and shape of the whole-body kinematic fit (`kinematic::fit_articulated`):
//! CMU 01_01 (its full-body set resolved by `segments::skeletons`) with
//! its bone lengths, residuals and time, and its joint centres' distances
//! from their joint markers (SHO, KNE, ELB; the shoulder's offset from SHO
//! in the thorax's marker axes); then the synthetic humanoid
//! (`synth::humanoid`, 39 Plug-in Gait markers, 15 bones) at 500 and
//! 50,000 frames, time per frame.
//!
//! `cargo run --release --example body_speed` (`-- --long` adds 10,000
//! and 50,000 frames, `--sizes 500,2000` picks the humanoid sizes,
//! `--humanoid` skips CMU, `--cmu` skips the humanoid, `--trace` prints
//! the LM rows, `--iterations N` sets the iteration limit, `--function-tolerance X`
//! the LM's function tolerance, `--seed N` the
//! humanoid's seed, `--cmu-frames N` fits CMU's first N frames only, `--check-init` reports a non-finite initial state, `--no-coarse` fits
//! every frame from the start, without `kinematic::coarse`,
//! `--reweight-rounds N` the covariance-reweighted fit with N rounds,
//! `kinematic::reweight`, `--unweighted` the fit without per-marker
//! weights; by default the core's: covariance weights since 22 Dec 2026,
//! session 14)

use quadrig::kinematic::coarse::stride;
use quadrig::kinematic::{fit_articulated, ArticulatedFit, ArticulatedOptions};
use quadrig::markers::Positions;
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

fn describe(fit: &ArticulatedFit, positions: &Positions, labels: &[String]) {
    let sk = &fit.animation.skeleton;
    if let Some(c) = &fit.coarse {
        println!(
            "  coarse subsample: LM iterations {} (accepted {}), cost {:.4e} -> {:.4e}, {}",
            c.iterations.len(),
            c.accepted_steps(),
            c.initial_cost,
            c.final_cost,
            c.termination.as_str()
        );
    }
    if let Some(r) = &fit.reweighting {
        println!(
            "  reweighted ({}): {} rounds, {} iterations on {} frames, P {:?}",
            r.kind.as_str(),
            r.rounds,
            r.iterations,
            r.frames,
            r.objective
        );
    }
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
    joint_marker_distances(fit, positions, labels);
    for w in &fit.warnings {
        println!("  warning: {w}");
    }
}

/// The fitted joint centres' distances from their joint markers (SHO on the
/// upper arm: from its origin; KNE on the thigh, ELB on the upper arm:
/// from the child's origin), and the shoulder centre's offset from SHO in
/// the thorax's marker axes (up: T10/STRN → C7/CLAV; forward: C7 → CLAV;
/// left), mean over frames of the take's SHO.
fn joint_marker_distances(fit: &ArticulatedFit, positions: &Positions, labels: &[String]) {
    let sk = &fit.animation.skeleton;
    let base = |l: &str| l.rsplit(':').next().unwrap_or(l).to_string();
    let find = |bone: usize, name: &str| {
        fit.markers
            .iter()
            .find(|m| m.bone == bone && base(&m.label) == name)
    };
    let Some(th) = sk.bones.iter().position(|b| b.name == "thorax") else {
        return;
    };
    let th_m = |n: &str| find(th, n).map(|m| m.offset);
    let axes = match (th_m("C7"), th_m("CLAV"), th_m("T10"), th_m("STRN")) {
        (Some(c7), Some(cl), Some(t10), Some(st)) => {
            let up = ((c7 + cl) - (t10 + st)).normalize();
            let fw = cl - c7;
            let fw = (fw - up * up.dot(&fw)).normalize();
            Some((up, fw, up.cross(&fw)))
        }
        _ => None,
    };
    for (b, bone) in sk.bones.iter().enumerate() {
        let Some(p) = bone.parent else { continue };
        for (side, which) in [("L", "SHO"), ("R", "SHO")] {
            if bone.name != format!("{side}_upper_arm") {
                continue;
            }
            if let Some(m) = find(b, &format!("{side}{which}")) {
                let d = m.offset.norm();
                let (mut s, mut n) = (nalgebra::Vector3::zeros(), 0);
                if let Some((up, fw, left)) = axes {
                    // SHO in the thorax frame at every frame, minus the centre.
                    for i in 0..fit.animation.frames() {
                        let poses = fit.animation.world_poses(i);
                        let w = poses[b] * nalgebra::Point3::from(m.offset);
                        let local = poses[p].inverse() * w;
                        let v = local.coords - bone.offset;
                        s += nalgebra::Vector3::new(v.dot(&up), v.dot(&fw), v.dot(&left));
                        n += 1;
                    }
                }
                let v = s / n.max(1) as f64;
                // The take's SHO (not the model's) from the thorax origin.
                if let Some(col) = labels.iter().position(|l| *l == m.label) {
                    let (mut q, mut k) = (nalgebra::Vector3::zeros(), 0);
                    for i in 0..fit.animation.frames() {
                        if let Some(y) = positions.get(i, col) {
                            let poses = fit.animation.world_poses(i);
                            q += (poses[p].inverse() * nalgebra::Point3::from(y)).coords;
                            k += 1;
                        }
                    }
                    let q = q / k.max(1) as f64;
                    if let Some((up, fw, left)) = axes {
                        println!(
                            "  take's {side}{which} from the thorax origin {:.1} (up, forward, left {:.1} {:.1} {:.1})",
                            q.norm(), q.dot(&up), q.dot(&fw), q.dot(&left)
                        );
                    }
                }
                println!(
                    "  {} centre {d:.1} from {side}{which}; {side}{which} - centre in thorax axes (up, forward, left) {:.1} {:.1} {:.1}; offset from {} {:.1}",
                    bone.name, v.x, v.y, v.z, sk.bones[p].name, bone.offset.norm()
                );
            }
        }
        for which in ["KNE", "ELB"] {
            let side = &bone.name[..1];
            if let Some(m) = find(p, &format!("{side}{which}")) {
                println!(
                    "  {} centre {:.1} from {side}{which}",
                    bone.name,
                    (bone.offset - m.offset).norm()
                );
            }
        }
    }
}

/// The LM's iterations (cost, step norm, damping, accepted) in one line each.
fn trace(fit: &ArticulatedFit) {
    if !flag("--trace") {
        return;
    }
    let coarse = fit.coarse.iter().flat_map(|c| &c.iterations);
    for it in coarse.chain(&fit.summary.iterations) {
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
    if !flag("--humanoid") {
        cmu()?;
    }
    if flag("--cmu") {
        return Ok(());
    }
    humanoids()
}

fn flag(name: &str) -> bool {
    std::env::args().any(|a| a == name)
}

/// The value after `name` on the command line.
fn value(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// `--seed N` for the humanoid (default: the generator's).
fn seed() -> u64 {
    value("--seed").map_or(HumanoidOptions::default().seed, |v| {
        v.parse().expect("--seed N")
    })
}

fn options() -> ArticulatedOptions {
    let mut o = ArticulatedOptions {
        coarse_to_fine: !flag("--no-coarse"),
        ..Default::default()
    };
    if let Some(n) = value("--iterations") {
        o.max_iterations = n.parse().expect("--iterations N");
    }
    if let Some(f) = value("--function-tolerance") {
        o.function_tolerance = f.parse().expect("--function-tolerance X");
    }
    if flag("--unweighted") {
        o.reweight = None;
    }
    if let Some(r) = value("--reweight-rounds") {
        o.reweight = Some(quadrig::kinematic::ReweightOptions {
            rounds: r.parse().expect("--reweight-rounds N"),
            ..Default::default()
        });
    }
    o
}

fn cmu() -> quadrig::Result<()> {
    let path = shared().join("data/c3d/cmu_01_01.c3d");
    let mut cap = quadrig::io::read(&path)?;
    if let Some(n) = value("--cmu-frames") {
        // The take's first N frames only.
        let n: usize = n.parse().expect("--cmu-frames N");
        let (nm, all) = (cap.positions.markers(), cap.positions.as_slice());
        let n = n.min(cap.positions.frames());
        cap.positions = Positions::new(n, nm, all[..n * nm * 3].to_vec())?;
    }
    let present: Vec<bool> = (0..cap.positions.markers())
        .map(|k| (0..cap.positions.frames()).any(|f| cap.positions.get(f, k).is_some()))
        .collect();
    let body = resolve(&cap.labels, Some(&present), BodySource::Auto)?;
    let options = ArticulatedOptions {
        mm_per_unit: cap.units.to_metres() * 1000.0,
        ..options()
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
    describe(&fit, &cap.positions, &cap.labels);
    Ok(())
}

fn humanoids() -> quadrig::Result<()> {
    let sizes: Vec<usize> = match value("--sizes") {
        Some(s) => s
            .split(',')
            .map(|v| v.parse().expect("--sizes 500,2000"))
            .collect(),
        None if flag("--long") => vec![500, 2_000, 10_000, 50_000],
        None => vec![500, 2_000],
    };
    for frames in sizes {
        if flag("--check-init") {
            check_init(frames)?;
        }
        let h = synthetic_humanoid(&HumanoidOptions {
            frames,
            gaps: frames / 50,
            seed: seed(),
            ..Default::default()
        })?;
        let t = Instant::now();
        let fit = fit_articulated(&h.positions, &h.spec, &options(), None)?;
        let s = t.elapsed().as_secs_f64();
        if flag("--trace") {
            trace(&fit);
        }
        let it = fit.summary.iterations.len();
        // The coarse stage's iterations in full-take iterations (F_sub / F).
        let sub = frames.div_ceil(stride(frames)) as f64 / frames as f64;
        let coarse = fit.coarse.as_ref().map_or(0, |c| c.iterations.len());
        let work = it as f64 + coarse as f64 * sub;
        println!(
            "humanoid {frames} frames: {s:.2} s, {:.3} ms per frame, {:.4} ms per frame-iteration, {it} iterations after {coarse} on the subsample ({} accepted, {}), cost {:.4e} -> {:.4e} ({:.4e} per frame)",
            1e3 * s / frames as f64,
            1e3 * s / (frames as f64 * work.max(1.0)),
            fit.summary.accepted_steps(),
            fit.summary.termination.as_str(),
            fit.summary.initial_cost,
            fit.summary.final_cost,
            fit.summary.final_cost / frames as f64
        );
    }
    Ok(())
}

/// Where the initial state of the humanoid at `frames` is not finite
/// (bones, frames), and its initial cost.
fn check_init(frames: usize) -> quadrig::Result<()> {
    use quadrig::kinematic::init::initialise;
    let h = synthetic_humanoid(&HumanoidOptions {
        frames,
        gaps: frames / 50,
        seed: seed(),
        ..Default::default()
    })?;
    let o = ArticulatedOptions::default();
    let init = initialise(&h.positions, &h.spec, &o.init_options())?;
    let s = &init.state;
    let nb = s.frames.bones;
    let bad_q: Vec<(usize, usize)> = (0..s.frames.quats.len())
        .filter(|&k| !s.frames.quats[k].coords.iter().all(|v| v.is_finite()))
        .map(|k| (k / nb, k % nb))
        .collect();
    let bad_a: Vec<(usize, usize)> = (0..s.frames.angles.len())
        .filter(|&k| !s.frames.angles[k].iter().all(|v| v.is_finite()))
        .map(|k| (k / nb, k % nb))
        .collect();
    let bad_root: Vec<usize> = (0..s.frames.root.len())
        .filter(|&f| !s.frames.root[f].iter().all(|v| v.is_finite()))
        .collect();
    let bad_off: Vec<usize> = (0..nb)
        .filter(|&b| !s.shared.offsets[b].iter().all(|v| v.is_finite()))
        .collect();
    let bad_m: Vec<usize> = (0..s.shared.markers.len())
        .filter(|&k| !s.shared.markers[k].iter().all(|v| v.is_finite()))
        .collect();
    let bad_ax: Vec<usize> = (0..nb)
        .filter(|&b| !s.shared.axes[b].iter().all(|v| v.is_finite()))
        .collect();
    let names =
        |v: &[usize]| -> Vec<String> { v.iter().map(|&b| h.spec.bones[b].name.clone()).collect() };
    println!(
        "init {frames} frames: non-finite quats {} (first {:?}), angles {} (first {:?}), roots {} (first {:?}), offsets {:?}, markers {:?}, axes {:?}; sources {:?}",
        bad_q.len(),
        bad_q.first().map(|&(f, b)| (f, h.spec.bones[b].name.clone())),
        bad_a.len(),
        bad_a.first().map(|&(f, b)| (f, h.spec.bones[b].name.clone())),
        bad_root.len(),
        bad_root.first(),
        names(&bad_off),
        bad_m,
        names(&bad_ax),
        init.centre_source
    );
    Ok(())
}
