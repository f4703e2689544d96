//! Joint centres, hinge axes, joint types and degenerate motion on
//! synthetic chains with known ground truth.

use nalgebra::{Matrix3, Rotation3, Vector3};
use quadrig::body::{fit_body_with, Body, BodyOptions, JointTypes, SegmentSpec};
use quadrig::fit::{FitOptions, Model};
use quadrig::joints::{estimate_joint, JointChoice, JointKind, JointOptions};
use quadrig::motion::RigidMotion;
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions, SyntheticChain};

fn fit(chain: &SyntheticChain, root: &str, model: Model) -> Body {
    fit_typed(chain, root, model, JointTypes::Auto)
}

/// Joint types forced to the true ones.
fn true_types(chain: &SyntheticChain) -> JointTypes {
    JointTypes::Forced(
        chain
            .joints
            .iter()
            .map(|j| (j.child.clone(), j.kind))
            .collect(),
    )
}

/// The true (parent, child) pairs.
fn true_parents(chain: &SyntheticChain) -> Vec<(String, String)> {
    chain
        .joints
        .iter()
        .map(|j| (j.parent.clone(), j.child.clone()))
        .collect()
}

fn fit_typed(chain: &SyntheticChain, root: &str, model: Model, types: JointTypes) -> Body {
    fit_tree(chain, root, model, types, None)
}

fn fit_tree(
    chain: &SyntheticChain,
    root: &str,
    model: Model,
    types: JointTypes,
    parents: Option<&[(String, String)]>,
) -> Body {
    let opts = BodyOptions {
        fit: FitOptions {
            model,
            ..Default::default()
        },
        root: Some(root.to_string()),
        ..Default::default()
    };
    fit_body_with(
        &chain.positions,
        &chain.labels,
        SegmentSpec::Prefix,
        parents,
        types,
        &opts,
    )
    .unwrap()
}

/// Distance from p to the line through c along unit u.
fn line_distance(p: &Vector3<f64>, c: &Vector3<f64>, u: &Vector3<f64>) -> f64 {
    let d = p - c;
    (d - u * d.dot(u)).norm()
}

struct Errors {
    /// Mean centre error per joint (mm): 3D for universal joints, distance
    /// from the true centre to the fitted axis for hinges.
    centre: Vec<(String, f64)>,
    /// Mean hinge-axis angle error (degrees), signed axes compared.
    axis: Vec<(String, f64)>,
}

fn errors(chain: &SyntheticChain, body: &Body) -> Errors {
    let mut centre = Vec::new();
    let mut axis = Vec::new();
    for t in &chain.joints {
        let j = body
            .joints
            .iter()
            .find(|j| j.parent == t.parent && j.child == t.child)
            .unwrap_or_else(|| {
                panic!(
                    "joint {}-{} not found in {:?}",
                    t.parent,
                    t.child,
                    body.tree()
                )
            });
        assert_eq!(j.kind, t.kind, "joint {}-{} kind", t.parent, t.child);
        let ci = body.segment_index(&j.child).unwrap();
        let child = &body.segments[ci].1.motion;
        let pi = body.segment_index(&j.parent).unwrap();
        let parent = &body.segments[pi].1.motion;
        let nf = t.centre_world.len();
        let mut ce = 0.0;
        let mut ae = 0.0;
        for f in 0..nf {
            match t.kind {
                JointKind::Universal => ce += (j.centre_world[f] - t.centre_world[f]).norm(),
                JointKind::Hinge => {
                    // World axis from whichever segment is valid.
                    let u = if child.valid[f] {
                        child.rotations[f] * j.axis_child.unwrap()
                    } else {
                        parent.rotations[f] * j.axis_parent.unwrap()
                    };
                    let tu = t.axis_world.as_ref().unwrap()[f];
                    ce += line_distance(&t.centre_world[f], &j.centre_world[f], &u);
                    ae += u.dot(&tu).clamp(-1.0, 1.0).acos().to_degrees();
                }
            }
        }
        centre.push((j.child.clone(), ce / nf as f64));
        if t.kind == JointKind::Hinge {
            axis.push((j.child.clone(), ae / nf as f64));
        }
    }
    Errors { centre, axis }
}

fn chain(kind: ChainKind, seed: u64, soft: f64, noise: f64) -> SyntheticChain {
    synthetic_chain(&ChainOptions {
        kind,
        frames: 300,
        soft_tissue_mm: soft,
        noise_mm: noise,
        seed,
        ..Default::default()
    })
    .unwrap()
}

#[test]
fn rigid_chains_recover_centres_and_axes() {
    for (kind, root) in [(ChainKind::Leg, "pelvis"), (ChainKind::Arm, "thorax")] {
        for seed in 1..=4 {
            for noise in [0.0, 0.5] {
                let c = chain(kind, seed, 0.0, noise);
                let body = fit(&c, root, Model::Rigid);
                let e = errors(&c, &body);
                for (n, v) in &e.centre {
                    assert!(
                        *v < 2.0,
                        "{kind:?} seed {seed} noise {noise}: {n} centre error {v} mm"
                    );
                }
                for (n, v) in &e.axis {
                    assert!(
                        *v < 2.0,
                        "{kind:?} seed {seed} noise {noise}: {n} axis error {v}°"
                    );
                }
                if noise == 0.0 {
                    for (n, v) in e.centre.iter().chain(&e.axis) {
                        assert!(*v < 1e-6, "{kind:?} seed {seed}: {n} exact-data error {v}");
                    }
                    for j in &body.joints {
                        assert!(!j.degenerate, "{}: {:?}", j.name(), j.warnings);
                        assert!(j.residual < 1e-6, "{} residual {}", j.name(), j.residual);
                    }
                }
            }
        }
    }
}

#[test]
fn automatic_types_and_forced_types() {
    let c = chain(ChainKind::Leg, 3, 0.0, 0.3);
    let body = fit(&c, "pelvis", Model::Rigid);
    let kinds: Vec<(String, JointKind, bool)> = body
        .joints
        .iter()
        .map(|j| (j.child.clone(), j.kind, j.forced))
        .collect();
    assert_eq!(
        kinds,
        vec![
            ("thigh".to_string(), JointKind::Universal, false),
            ("shank".to_string(), JointKind::Hinge, false)
        ]
    );
    // Forcing the hip to a hinge: flagged as not a hinge; the knee by its
    // "parent-child" name to universal: flagged degenerate along the axis.
    let forced = JointTypes::Forced(vec![
        ("thigh".into(), JointKind::Hinge),
        ("thigh-shank".into(), JointKind::Universal),
    ]);
    let body = fit_body_with(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        forced,
        &BodyOptions {
            fit: FitOptions {
                model: Model::Rigid,
                ..Default::default()
            },
            root: Some("pelvis".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let hip = body.joint_of_child("thigh").unwrap();
    assert_eq!(hip.kind, JointKind::Hinge);
    assert!(hip.forced);
    assert!(hip.off_axis_deg > 5.0, "hip off-axis {}", hip.off_axis_deg);
    assert!(
        hip.warnings.iter().any(|w| w.contains("not a hinge")),
        "{:?}",
        hip.warnings
    );
    let knee = body.joint_of_child("shank").unwrap();
    assert_eq!(knee.kind, JointKind::Universal);
    assert!(knee.degenerate);
    assert!(body.warnings.iter().any(|w| w.contains("thigh-shank")));
    // Unknown joint names are errors.
    let bad = fit_body_with(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Forced(vec![("pelvis".into(), JointKind::Hinge)]),
        &BodyOptions {
            fit: FitOptions {
                model: Model::Rigid,
                ..Default::default()
            },
            root: Some("pelvis".into()),
            ..Default::default()
        },
    );
    assert!(bad.unwrap_err().to_string().contains("pelvis"));
}

/// Motions of a parent fixed at the origin and a child turning about a
/// hinge through `centre` along `axis`, with optional tiny wobble.
fn hinge_pair(
    frames: usize,
    range_deg: f64,
    centre: Vector3<f64>,
    axis: Vector3<f64>,
) -> (RigidMotion, RigidMotion) {
    let r0 = *Rotation3::from_euler_angles(0.2, -0.4, 0.7).matrix();
    let mut m1 = RigidMotion {
        rotations: Vec::new(),
        translations: Vec::new(),
        valid: vec![true; frames],
    };
    let mut m2 = m1.clone();
    for f in 0..frames {
        let a = (range_deg * (f as f64 * 0.05).sin()).to_radians();
        // Parent moves too (rotation about another axis, translation).
        let rp =
            *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3 * (f as f64 * 0.03).cos()).matrix();
        let tp = Vector3::new(f as f64, 10.0, -5.0);
        let rel = *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a).matrix();
        // child local origin at 200 below the centre in the parent's frame
        let child_origin_rel = centre + rel * Vector3::new(0.0, -200.0, 30.0);
        m1.rotations.push(rp);
        m1.translations.push(tp);
        m2.rotations.push(rp * rel * r0);
        m2.translations.push(rp * child_origin_rel + tp);
    }
    (m1, m2)
}

#[test]
fn pure_hinge_asked_for_a_centre_is_flagged_and_stays_near() {
    let centre = Vector3::new(0.0, -200.0, 0.0);
    let axis = Vector3::new(1.0, 0.2, 0.0).normalize();
    let (m1, m2) = hinge_pair(200, 40.0, centre, axis);
    let o = JointOptions::default();
    let u = estimate_joint(
        "a",
        &m1,
        "b",
        &m2,
        JointChoice::Forced(JointKind::Universal),
        &o,
    )
    .unwrap();
    assert!(u.degenerate, "{u:?}");
    assert!(u
        .warnings
        .iter()
        .any(|w| w.contains("unconstrained along the axis")));
    // On the axis (exact data) and not far away: within 300 of both origins.
    assert!(line_distance(&u.centre_parent, &centre, &axis) < 1e-6);
    assert!(u.centre_parent.norm() < 300.0 && u.centre_child.norm() < 300.0);
    assert!(u.residual < 1e-6);
    // Auto picks the hinge, not degenerate; the axis matches up to sign rule.
    let h = estimate_joint("a", &m1, "b", &m2, JointChoice::Auto, &o).unwrap();
    assert_eq!(h.kind, JointKind::Hinge);
    assert!(!h.degenerate);
    let a1 = h.axis_parent.unwrap();
    assert!(a1.cross(&axis).norm() < 1e-6);
    assert!(line_distance(&h.centre_parent, &centre, &axis) < 1e-6);
    // Hinge point = universal minimum-norm point on the same axis.
    assert!((h.centre_parent - u.centre_parent).norm() < 1e-6);
}

#[test]
fn almost_no_rotation_is_flagged() {
    let (m1, m2) = hinge_pair(200, 0.3, Vector3::new(0.0, -200.0, 0.0), Vector3::x());
    let o = JointOptions::default();
    for choice in [
        JointChoice::Auto,
        JointChoice::Forced(JointKind::Universal),
        JointChoice::Forced(JointKind::Hinge),
    ] {
        let j = estimate_joint("a", &m1, "b", &m2, choice, &o).unwrap();
        assert!(j.degenerate, "{choice:?}: {j:?}");
        assert!(j
            .warnings
            .iter()
            .any(|w| w.contains("almost no relative rotation")));
        assert!(
            j.centre_parent.norm() < 400.0,
            "{choice:?}: {:?}",
            j.centre_parent
        );
        assert!(j.rotation_deg < 1.0);
    }
}

#[test]
fn hinge_axis_sign_follows_flexion() {
    // Parent along −y from its centroid to the centre, child bending toward
    // −z about +x: u_p × u_c is +x, so the axis is +x whatever the SVD sign.
    let n = 100;
    let m1 = RigidMotion {
        rotations: vec![Matrix3::identity(); n],
        translations: vec![Vector3::new(0.0, 200.0, 0.0); n],
        valid: vec![true; n],
    };
    let mut m2 = m1.clone();
    for f in 0..n {
        let a = (10.0 + 80.0 * f as f64 / n as f64).to_radians();
        let r = *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix();
        m2.rotations[f] = r;
        m2.translations[f] = r * Vector3::new(0.0, -200.0, 0.0);
    }
    let h = estimate_joint(
        "p",
        &m1,
        "c",
        &m2,
        JointChoice::Auto,
        &JointOptions::default(),
    )
    .unwrap();
    assert_eq!(h.kind, JointKind::Hinge);
    assert!(
        (h.axis_parent.unwrap() - Vector3::x()).norm() < 1e-9,
        "{:?}",
        h.axis_parent
    );
    assert!((h.axis_child.unwrap() - Vector3::x()).norm() < 1e-9);
    // Bending the other way flips it.
    let mut m3 = m2.clone();
    for f in 0..n {
        let a = -(10.0 + 80.0 * f as f64 / n as f64).to_radians();
        let r = *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix();
        m3.rotations[f] = r;
        m3.translations[f] = r * Vector3::new(0.0, -200.0, 0.0);
    }
    let h = estimate_joint(
        "p",
        &m1,
        "c",
        &m3,
        JointChoice::Auto,
        &JointOptions::default(),
    )
    .unwrap();
    assert!((h.axis_parent.unwrap() + Vector3::x()).norm() < 1e-9);
}

#[test]
fn invalid_frames_are_skipped() {
    let mut c = chain(ChainKind::Arm, 5, 0.0, 0.0);
    // Hide all forearm markers in 40 frames: the joint uses the others.
    let fore: Vec<usize> = (0..c.labels.len())
        .filter(|&p| c.labels[p].starts_with("forearm_"))
        .collect();
    for f in 100..140 {
        for &p in &fore {
            c.positions.set(f, p, None);
        }
    }
    let body = fit(&c, "thorax", Model::Rigid);
    let elbow = body.joint_of_child("forearm").unwrap();
    assert_eq!(elbow.frames_used, 260);
    // World centre still defined from the parent's prediction there.
    assert!(elbow.centre_world[120].iter().all(|v| v.is_finite()));
    let e = errors(&c, &body);
    for (n, v) in &e.centre {
        assert!(*v < 1e-6, "{n}: {v}");
    }
}

/// Rigid-based vs quadratic-based centre errors with soft tissue, averaged
/// over 10 seeds. Passes with the default (automatic) prior toward rigid;
/// unregularised, the quadratic fit is far worse (leg 11.8 mm vs rigid
/// 3.1 mm, see `Regularization`).
#[test]
fn quadratic_beats_rigid_with_soft_tissue() {
    let mut results = Vec::new();
    for (kind, root) in [(ChainKind::Leg, "pelvis"), (ChainKind::Arm, "thorax")] {
        let (mut rigid, mut quad) = (0.0, 0.0);
        let mut count = 0.0;
        for seed in 0..10 {
            let c = chain(kind, seed, 15.0, 0.2);
            // Tree and joint types given: this compares centres only.
            let tp = true_parents(&c);
            let er = errors(
                &c,
                &fit_tree(&c, root, Model::Rigid, true_types(&c), Some(&tp)),
            );
            let eq = errors(
                &c,
                &fit_tree(&c, root, Model::Quadratic, true_types(&c), Some(&tp)),
            );
            for ((_, r), (_, q)) in er.centre.iter().zip(&eq.centre) {
                rigid += r;
                quad += q;
                count += 1.0;
            }
        }
        let (rigid, quad) = (rigid / count, quad / count);
        println!("{kind:?}: mean centre error rigid {rigid:.3} mm, quadratic {quad:.3} mm");
        results.push((kind, rigid, quad));
    }
    for (kind, rigid, quad) in results {
        assert!(
            quad < rigid,
            "{kind:?}: quadratic {quad} mm not below rigid {rigid} mm"
        );
    }
}

fn fit_opts(
    chain: &SyntheticChain,
    root: &str,
    fit: FitOptions,
    types: JointTypes,
    parents: Option<&[(String, String)]>,
) -> Body {
    let opts = BodyOptions {
        fit,
        root: Some(root.to_string()),
        ..Default::default()
    };
    fit_body_with(
        &chain.positions,
        &chain.labels,
        SegmentSpec::Prefix,
        parents,
        types,
        &opts,
    )
    .unwrap()
}

/// Measurement (not a check): QUADRIG_REG="0,0.01,auto" sweeps ρ;
/// QUADRIG_SOFT, QUADRIG_NOISE (mm) and QUADRIG_MARKERS (per segment) set the chains.
#[test]
#[ignore]
fn measure_regularization() {
    let regs = std::env::var("QUADRIG_REG").unwrap_or("auto".into());
    let soft: f64 = std::env::var("QUADRIG_SOFT").map_or(15.0, |v| v.parse().unwrap());
    let noise: f64 = std::env::var("QUADRIG_NOISE").map_or(0.2, |v| v.parse().unwrap());
    let markers: Option<usize> = std::env::var("QUADRIG_MARKERS")
        .ok()
        .map(|v| v.parse().unwrap());
    let mut cases: Vec<(String, FitOptions)> = vec![(
        "rigid".into(),
        FitOptions {
            model: Model::Rigid,
            ..Default::default()
        },
    )];
    for r in regs.split(',') {
        let reg = if r == "auto" {
            quadrig::fit::Regularization::Auto
        } else {
            quadrig::fit::Regularization::Fixed(r.parse().unwrap())
        };
        cases.push((
            format!("quad {r}"),
            FitOptions {
                regularization: reg,
                ..Default::default()
            },
        ));
    }
    for (kind, root) in [(ChainKind::Leg, "pelvis"), (ChainKind::Arm, "thorax")] {
        for (name, o) in &cases {
            let mut per: Vec<f64> = Vec::new();
            let mut wrong = 0;
            let mut axis = 0.0;
            for seed in 0..10 {
                let c = synthetic_chain(&ChainOptions {
                    kind,
                    frames: 300,
                    soft_tissue_mm: soft,
                    noise_mm: noise,
                    seed,
                    markers_per_segment: markers,
                    ..Default::default()
                })
                .unwrap();
                let tp = true_parents(&c);
                let b = fit_opts(&c, root, o.clone(), true_types(&c), Some(&tp));
                let e = errors(&c, &b);
                if per.is_empty() {
                    per = vec![0.0; e.centre.len()];
                }
                for (q, (_, v)) in e.centre.iter().enumerate() {
                    per[q] += v / 10.0;
                }
                axis += e.axis.iter().map(|a| a.1).sum::<f64>() / 10.0;
                let ba = fit_opts(&c, root, o.clone(), JointTypes::Auto, Some(&tp));
                for t in &c.joints {
                    let j = ba.joint_of_child(&t.child).unwrap();
                    if j.kind != t.kind {
                        wrong += 1;
                    }
                }
            }
            println!(
                "{kind:?} soft {soft} noise {noise} {name}: centre errors {per:.2?} mean {:.2} mm, hinge axis {axis:.2} deg, misclassified {wrong}/20",
                per.iter().sum::<f64>() / per.len() as f64
            );
        }
    }
}
