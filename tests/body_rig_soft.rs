//! Soft-tissue shape keys on the whole-body rig (#17 "shape keys as
//! today"; `rig_build::body_soft`): the synthetic leg (`synth::chain`, 15 mm
//! of soft tissue, 0.1 mm noise, 200 frames, seed 4: pelvis, thigh, shank
//! with 4–8 markers each, so every bone deforms) fitted as
//! `fit_body(method="body")` fits it.
//!
//! Measured (19 Dec 2026): the rig's meshes evaluate to the body model's
//! marker reconstruction (rigid body + soft) within 6.3e-16 of the capture
//! size (1,483 mm); the soft tissue moves markers up to 4.76 mm off the
//! rigid body, and the reconstruction is 0.830 mm RMS from the observed
//! markers against the rigid body's 1.350 mm (0.61×; bone RMS pelvis /
//! thigh / shank 0.31 / 0.78 / 1.13 mm against 0.52 / 1.41 / 1.75; J
//! 3829 → 1912); the half-step leaves the rigid fit bit for bit as it was;
//! the glTF (skin + 17 morph targets a mesh) validates clean and evaluates
//! from the file to the core within 9.1e-8 m of 1.26 m (f32).

#[path = "common/body_chain.rs"]
mod body_chain;
#[path = "common/gltf_eval.rs"]
mod gltf_eval;

use body_chain::{capture_size, fit_chain};
use nalgebra::Vector3;
use quadrig::export::gltf::{write, GltfOptions, UpAxis};
use quadrig::kinematic::ArticulatedFit;
use quadrig::markers::Positions;
use quadrig::rig_build::body_soft::reconstruction;
use quadrig::rig_build::build_body_rig;
use quadrig::synth::chain::ChainKind;

/// RMS distance of `model(i)` (per attached marker) from the observed
/// samples over the take.
fn rms(
    fit: &ArticulatedFit,
    pos: &Positions,
    labels: &[String],
    model: impl Fn(usize) -> Vec<Vector3<f64>>,
) -> f64 {
    let cols: Vec<usize> = fit
        .markers
        .iter()
        .map(|m| labels.iter().position(|l| *l == m.label).unwrap())
        .collect();
    let (mut ss, mut n) = (0.0, 0);
    for i in 0..pos.frames() {
        for (x, &c) in model(i).iter().zip(&cols) {
            if let Some(y) = pos.get(i, c) {
                ss += (x - y).norm_squared();
                n += 1;
            }
        }
    }
    (ss / n as f64).sqrt()
}

#[test]
fn body_rig_keys_reproduce_the_body_model() {
    let c = body_chain::soft_chain(ChainKind::Leg);
    let size = capture_size(&c.positions);
    let sk = fit_chain(&c, true);
    let rigid = fit_chain(&c, false);
    // The half-step (a) leaves the rigid body fit as it was.
    let (a, b) = (&sk.fit.animation, &rigid.fit.animation);
    assert_eq!(a.rotations, b.rotations);
    assert_eq!(a.root_translation, b.root_translation);
    for (x, y) in sk.fit.markers.iter().zip(&rigid.fit.markers) {
        assert_eq!(x.offset, y.offset);
    }
    let soft = sk.fit.soft_tissue.as_ref().expect("soft tissue");
    assert_eq!(soft.bones.len(), 3, "every bone has 4 markers or more");
    assert_eq!(soft.rounds, 0);
    assert!(soft.costs.len() == 2 && soft.costs[1] < soft.costs[0]);
    assert!(rigid.fit.soft_tissue.is_none());

    let rig = build_body_rig(&sk.fit, "leg", 100.0, 0.001).unwrap();
    assert!(rig.bones.iter().skip(1).all(|b| b.connected));
    assert_eq!(rig.meshes.len(), 3);
    for m in &rig.meshes {
        assert_eq!(m.keys.len(), 17, "{}", m.name);
        assert!(m.stretch.is_some());
    }
    let index = |l: &String| sk.fit.markers.iter().position(|m| &m.label == l).unwrap();
    let mut worst: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for i in 0..rig.frames {
        let want = reconstruction(&sk.fit, i);
        let still = sk.fit.animation.marker_positions(i, &sk.fit.markers);
        for (m, mesh) in rig.meshes.iter().enumerate() {
            let got = rig.evaluate_mesh(m, i);
            for (v, l) in mesh.marker_labels.iter().enumerate() {
                let k = index(l);
                worst = worst.max((got[v] - want[k]).norm() / size);
                moved = moved.max((want[k] - still[k]).norm());
            }
        }
    }
    let soft_rms = rms(&sk.fit, &c.positions, &c.labels, |i| {
        reconstruction(&sk.fit, i)
    });
    let rigid_rms = rms(&rigid.fit, &c.positions, &c.labels, |i| {
        rigid.fit.animation.marker_positions(i, &rigid.fit.markers)
    });
    println!(
        "body rig keys vs reconstruction: {worst:.2e} of the capture size {size:.0} mm; \
         soft moves markers up to {moved:.2} mm off the rigid body; RMS to the observed \
         markers soft {soft_rms:.3} mm, rigid {rigid_rms:.3} mm; J {:.1} -> {:.1}; \
         bone RMS soft {:?} rigid {:?}",
        soft.costs[0], soft.costs[1], sk.fit.bone_rms, rigid.fit.bone_rms
    );
    assert!(worst < 1e-9, "{worst}");
    assert!(moved > 1.0, "the keys deform: {moved} mm");
    assert!(soft_rms < 0.8 * rigid_rms, "{soft_rms} vs {rigid_rms}");
    for (s, r) in sk.fit.bone_rms.iter().zip(&rigid.fit.bone_rms) {
        assert!(s < r, "bone RMS {s} vs {r}");
    }
}

#[test]
fn body_rig_gltf_with_morph_targets_validates_and_evaluates() {
    let c = body_chain::soft_chain(ChainKind::Leg);
    let sk = fit_chain(&c, true);
    let rig = build_body_rig(&sk.fit, "leg", 100.0, 0.001).unwrap();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    for (up, ext) in [(UpAxis::Z, "glb"), (UpAxis::Y, "gltf")] {
        let path = dir.join(format!("body_rig_soft_{up:?}.{ext}"));
        write(&rig, &path, &GltfOptions { up_axis: up }).unwrap();
        let issues = &gltf_eval::validate(&path)["issues"];
        assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
        assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
        let f = gltf_eval::load(&path);
        let prim = f.doc.meshes().next().unwrap().primitives().next().unwrap();
        assert_eq!(prim.morph_targets().count(), 17);
        let to_y = up.to_y_up();
        let (mut worst, mut extent): (f64, f64) = (0.0, 0.0);
        for i in [0, 37, 120, 199] {
            let got = gltf_eval::positions(&f, i as f64 / rig.rate);
            assert_eq!(got.len(), rig.meshes.len());
            for (m, g) in got.iter().enumerate() {
                for (a, b) in g.iter().zip(rig.evaluate_mesh(m, i)) {
                    let want = to_y * (b * rig.unit_to_metres);
                    worst = worst.max((a - want).norm());
                    extent = extent.max(want.norm());
                }
            }
        }
        println!(
            "body rig glTF {up:?}: worst {worst:.2e} m of {extent:.2} m, infos {}",
            issues["numInfos"]
        );
        assert!(worst < 1e-6 * extent, "{worst}");
    }
}
