use quadrig::body::{fit_body_with, BodyOptions, JointTypes, SegmentSpec};
use quadrig::joints::{JointOptions, PairSystem};
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
fn main() {
    for kind in [ChainKind::Leg, ChainKind::Arm, ChainKind::TwoLegs] {
        for seed in 0..5 {
            let c = synthetic_chain(&ChainOptions {
                kind,
                frames: 300,
                soft_tissue_mm: 20.0,
                noise_mm: 0.5,
                seed,
                ..Default::default()
            })
            .unwrap();
            let t = std::time::Instant::now();
            let b = fit_body_with(
                &c.positions,
                &c.labels,
                SegmentSpec::Prefix,
                None,
                JointTypes::Auto,
                &BodyOptions::default(),
            )
            .unwrap();
            let dt = t.elapsed();
            let js: Vec<String> = b
                .joints
                .iter()
                .map(|j| {
                    format!(
                        "{} {} res {:.2} off {:.2} rot {:.1} cond {:.3} deg {}",
                        j.name(),
                        j.kind.as_str(),
                        j.residual,
                        j.off_axis_deg,
                        j.rotation_deg,
                        j.conditioning,
                        j.degenerate
                    )
                })
                .collect();
            // pairwise relative residuals for all pairs
            let mut pairs = Vec::new();
            for a in 0..b.segments.len() {
                for bb in a + 1..b.segments.len() {
                    let s =
                        PairSystem::new(&b.segments[a].1.motion, &b.segments[bb].1.motion).unwrap();
                    let j = quadrig::joints::estimate_joint(
                        "a",
                        &b.segments[a].1.motion,
                        "b",
                        &b.segments[bb].1.motion,
                        quadrig::joints::JointChoice::Forced(quadrig::joints::JointKind::Universal),
                        &JointOptions::default(),
                    )
                    .unwrap();
                    let size = quadrig::body::segment_size(&b.segments[a].1)
                        .max(quadrig::body::segment_size(&b.segments[bb].1));
                    pairs.push(format!(
                        "{}-{}:{:.3}/{:.0}",
                        b.segments[a].0,
                        b.segments[bb].0,
                        j.residual / size,
                        s.rotation_spread.to_degrees()
                    ));
                }
            }
            println!(
                "{kind:?} {seed} root {} {:?} {dt:?}\n  {}\n  {}",
                b.root,
                b.tree(),
                js.join("\n  "),
                pairs.join(" ")
            );
        }
    }
    let c = synthetic_chain(&ChainOptions {
        kind: ChainKind::TwoLegs,
        frames: 20000,
        soft_tissue_mm: 15.0,
        noise_mm: 0.5,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    let t = std::time::Instant::now();
    let b = fit_body_with(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &BodyOptions::default(),
    )
    .unwrap();
    println!("20000 frames two legs: {:?} {:?}", t.elapsed(), b.tree());
    let t = std::time::Instant::now();
    let r = quadrig::rig_build::build_rig(&b, "x", 100.0, 1e-3).unwrap();
    println!("rig {:?} bones {}", t.elapsed(), r.bones.len());
}
