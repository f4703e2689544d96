//! Body → Rig: the rig reproduces every segment fit exactly, bones come
//! parents first, heads sit on the joints, hinge bones carry the axis.

use nalgebra::{Point3, Vector3};
use quadrig::body::{fit_body_with, Body, BodyOptions, JointTypes, SegmentSpec};
use quadrig::fit::{FitOptions, Model, COEFFICIENT_NAMES, GAMMA_33};
use quadrig::joints::JointKind;
use quadrig::rig_build::{build_rig, reference_frame};
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
use quadrig::synth::rng::SplitMix64;

fn body(kind: ChainKind, root: &str, model: Model) -> Body {
    let c = synthetic_chain(&ChainOptions {
        kind,
        frames: 120,
        noise_mm: 0.2,
        seed: 9,
        ..Default::default()
    })
    .unwrap();
    fit_body_with(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &BodyOptions {
            fit: FitOptions {
                model,
                ..Default::default()
            },
            root: Some(root.into()),
            ..Default::default()
        },
    )
    .unwrap()
}

/// Give every segment non-trivial quadratic coefficients within ±0.4 of the
/// rigid values (Γ33 = 1/(Γ11Γ22) under the volume constraint).
fn deform(body: &mut Body, volume: bool, seed: u64) {
    let mut rng = SplitMix64::new(seed);
    for (_, fit) in &mut body.segments {
        fit.model = Model::Quadratic;
        fit.options.volume = volume;
        for c in &mut fit.coefficients {
            for (k, v) in c.iter_mut().enumerate() {
                let rigid = if [0, 3, 5].contains(&k) { 1.0 } else { 0.0 };
                *v = rigid + rng.uniform(-0.4, 0.4);
            }
            if volume {
                c[GAMMA_33] = 1.0 / (c[0] * c[3]);
            }
        }
    }
}

#[test]
fn rig_reproduces_the_segment_fits() {
    for volume in [true, false] {
        for (kind, root) in [(ChainKind::Leg, "pelvis"), (ChainKind::TwoLegs, "pelvis")] {
            let mut b = body(kind, root, Model::Rigid);
            deform(&mut b, volume, 3);
            let rig = build_rig(&b, "test", 100.0, 1e-3).unwrap();
            assert_eq!(rig.frames, b.frames());
            assert_eq!(rig.meshes.len(), b.segments.len());
            for (m, mesh) in rig.meshes.iter().enumerate() {
                let s = b.segment_index(&mesh.name).unwrap();
                let fit = &b.segments[s].1;
                let want_keys = if volume { 17 } else { 18 };
                assert_eq!(mesh.keys.len(), want_keys);
                let names: Vec<&str> = mesh.keys.iter().map(|k| k.name.as_str()).collect();
                assert_eq!(names.contains(&"gamma_33"), !volume);
                assert!(names.iter().all(|n| COEFFICIENT_NAMES.contains(n)));
                assert_eq!(mesh.stretch.is_some(), volume);
                assert_eq!(mesh.marker_labels, b.markers[s]);
                assert!(!mesh.faces.is_empty(), "{}: no hull faces", mesh.name);
                for k in &mesh.keys {
                    assert!(k.min <= -fit.options.bound && k.max >= fit.options.bound);
                }
                for i in 0..rig.frames {
                    let got = rig.evaluate_mesh(m, i);
                    for (j, g) in got.iter().enumerate() {
                        let want = fit.reconstruct(i, j);
                        let err = (g - want).norm();
                        assert!(
                            err <= 1e-9 * want.norm(),
                            "volume {volume} {kind:?} mesh {} frame {i} vertex {j}: {g:?} vs {want:?}",
                            mesh.name
                        );
                    }
                }
                for i in 0..rig.frames {
                    let nk = mesh.keys.len();
                    for (slot, k) in mesh.keys.iter().enumerate() {
                        let w = mesh.weights[i * nk + slot];
                        assert!(w >= k.min && w <= k.max);
                    }
                }
            }
        }
    }
}

#[test]
fn a_rigid_fit_gives_no_keys_and_still_reproduces() {
    let b = body(ChainKind::Arm, "thorax", Model::Rigid);
    let rig = build_rig(&b, "arm", 100.0, 1e-3).unwrap();
    for (m, mesh) in rig.meshes.iter().enumerate() {
        assert!(mesh.keys.is_empty() && mesh.stretch.is_none());
        let fit = &b.segments[b.segment_index(&mesh.name).unwrap()].1;
        for i in [0, 57, 119] {
            for (j, g) in rig.evaluate_mesh(m, i).iter().enumerate() {
                let want = fit.reconstruct(i, j);
                assert!((g - want).norm() <= 1e-9 * want.norm());
            }
        }
    }
}

#[test]
fn bones_parents_first_heads_on_joints_hinge_x_axis() {
    for (kind, root) in [
        (ChainKind::Leg, "pelvis"),
        (ChainKind::Arm, "thorax"),
        (ChainKind::TwoLegs, "pelvis"),
    ] {
        let b = body(kind, root, Model::Rigid);
        let rig = build_rig(&b, "r", 100.0, 1e-3).unwrap();
        let reference = reference_frame(&b);
        assert_eq!(rig.bones[0].name, root);
        assert_eq!(rig.bones[0].joint, "root");
        for (k, bone) in rig.bones.iter().enumerate() {
            if let Some(p) = bone.parent {
                assert!(p < k, "{kind:?}: bone {} before its parent", bone.name);
                assert_eq!(
                    b.joint_of_child(&bone.name).unwrap().parent,
                    rig.bones[p].name
                );
            }
            // Rest = pose at the reference frame; head at its origin, tail on +y.
            let rest = &bone.rest;
            assert!(
                (rest.translation.vector - bone.pose[reference].translation.vector).norm() < 1e-9
            );
            assert!((rest.translation.vector - bone.head).norm() < 1e-9);
            let y = rest.rotation * Vector3::y();
            let ht = bone.tail - bone.head;
            assert!(ht.norm() > 50.0, "{}: bone length {}", bone.name, ht.norm());
            assert!((ht.normalize() - y).norm() < 1e-9);
            let s = b.segment_index(&bone.name).unwrap();
            let motion = &b.segments[s].1.motion;
            if let Some(j) = b.joint_of_child(&bone.name) {
                // Head = the joint centre (child's prediction) at every frame.
                for i in [0, 60, 119] {
                    let head = bone.pose[i] * Point3::origin();
                    let want = motion.apply(i, &j.centre_child);
                    assert!((head.coords - want).norm() < 1e-9);
                }
                assert_eq!(bone.joint, j.kind.as_str());
                if j.kind == JointKind::Hinge {
                    for i in [0, 60, 119] {
                        let x = bone.pose[i].rotation * Vector3::x();
                        let yy = bone.pose[i].rotation * Vector3::y();
                        let a = motion.rotations[i] * j.axis_child.unwrap();
                        let ortho = (a - yy * a.dot(&yy)).normalize();
                        assert!(
                            (x - ortho).norm() < 1e-9,
                            "{}: x {x:?} vs {ortho:?}",
                            bone.name
                        );
                        let leaf = !b.joints.iter().any(|c| c.parent == bone.name);
                        if leaf {
                            assert!(
                                (x - a).norm() < 1e-9,
                                "{}: leaf x is not the axis",
                                bone.name
                            );
                        }
                        assert!(
                            x.dot(&a) > 0.99,
                            "{}: hinge axis far from bone x: {}",
                            bone.name,
                            x.dot(&a)
                        );
                    }
                }
            }
            // Tail toward the first child joint.
            if let Some(cj) = b.joints.iter().find(|j| j.parent == bone.name) {
                let mr = b.segments[s].1.motion.apply(reference, &cj.centre_parent);
                assert!((bone.tail - mr).norm() < 1e-9);
            }
        }
    }
}

#[test]
fn bad_rig_arguments_are_errors() {
    let b = body(ChainKind::Leg, "pelvis", Model::Rigid);
    assert!(build_rig(&b, "x", 0.0, 1e-3).is_err());
    assert!(build_rig(&b, "x", 100.0, f64::NAN).is_err());
}

/// The rig of a body fitted with the default (quadratic) model reproduces
/// the fit as it comes out of `fit_segment`.
#[test]
fn rig_of_a_default_fit_reproduces_it() {
    let b = body(ChainKind::Leg, "pelvis", Model::Quadratic);
    let rig = build_rig(&b, "leg", 100.0, 1e-3).unwrap();
    for (m, mesh) in rig.meshes.iter().enumerate() {
        let fit = &b.segments[b.segment_index(&mesh.name).unwrap()].1;
        for i in 0..rig.frames {
            for (j, g) in rig.evaluate_mesh(m, i).iter().enumerate() {
                let want = fit.reconstruct(i, j);
                assert!(
                    (g - want).norm() <= 1e-9 * want.norm(),
                    "{} frame {i}",
                    mesh.name
                );
            }
        }
    }
}
