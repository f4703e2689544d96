//! fit_body: segment specifications, errors, and the automatic tree.

use quadrig::body::{fit_body, fit_body_with, BodyOptions, JointTypes, SegmentSpec};
use quadrig::fit::{FitOptions, Model};
use quadrig::joints::{JointKind, JointOptions};
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions, SyntheticChain};
use std::collections::BTreeSet;

fn chain(kind: ChainKind, seed: u64, soft: f64) -> SyntheticChain {
    synthetic_chain(&ChainOptions {
        kind,
        frames: 250,
        soft_tissue_mm: soft,
        noise_mm: 0.3,
        seed,
        ..Default::default()
    })
    .unwrap()
}

/// The tree and the errors do not depend on the segment model: rigid fits
/// keep these tests fast.
fn rigid() -> FitOptions {
    FitOptions {
        model: Model::Rigid,
        ..Default::default()
    }
}

fn true_edges(c: &SyntheticChain) -> BTreeSet<(String, String)> {
    c.joints
        .iter()
        .map(|j| (j.parent.clone(), j.child.clone()))
        .collect()
}

#[test]
fn automatic_tree_matches_the_chains() {
    for seed in 1..=3 {
        for soft in [0.0, 15.0] {
            for (kind, root) in [
                (ChainKind::Leg, "pelvis"),
                (ChainKind::Arm, "thorax"),
                (ChainKind::TwoLegs, "pelvis"),
            ] {
                let c = chain(kind, seed, soft);
                let body = fit_body_with(
                    &c.positions,
                    &c.labels,
                    SegmentSpec::Prefix,
                    None,
                    JointTypes::Auto,
                    &BodyOptions {
                        fit: rigid(),
                        root: Some(root.into()),
                        ..Default::default()
                    },
                )
                .unwrap();
                let got: BTreeSet<(String, String)> = body.tree().into_iter().collect();
                assert_eq!(got, true_edges(&c), "{kind:?} seed {seed} soft {soft}");
                assert_eq!(body.root, root);
                // Parents first.
                for (k, j) in body.joints.iter().enumerate() {
                    assert!(
                        j.parent == body.root
                            || body.joints[..k].iter().any(|p| p.child == j.parent),
                        "{kind:?}: joint {} listed before its parent's joint",
                        j.name()
                    );
                }
                for e in &body.edges {
                    assert!(e.relative < 0.25 && e.residual.is_finite());
                }
            }
        }
    }
}

#[test]
fn automatic_root_of_two_legs_is_the_pelvis() {
    for seed in 1..=3 {
        let c = chain(ChainKind::TwoLegs, seed, 0.0);
        let body = by_prefix(&c.positions, &c.labels);
        assert_eq!(body.root, "pelvis", "seed {seed}");
        assert_eq!(
            body.tree().into_iter().collect::<BTreeSet<_>>(),
            true_edges(&c)
        );
        let kinds: Vec<(&str, JointKind)> = body
            .joints
            .iter()
            .map(|j| (j.child.as_str(), j.kind))
            .collect();
        for (child, kind) in kinds {
            let want = if child.ends_with("shank") {
                JointKind::Hinge
            } else {
                JointKind::Universal
            };
            assert_eq!(kind, want, "seed {seed} {child}");
        }
    }
}

#[test]
fn explicit_segments_and_parents() {
    let c = chain(ChainKind::Leg, 2, 0.0);
    // Explicit segments under other names, explicit parents.
    let spec: Vec<(String, Vec<String>)> = c
        .segments
        .iter()
        .zip(&c.markers)
        .map(|(s, m)| (format!("seg_{s}"), m.clone()))
        .collect();
    let parents = vec![
        ("seg_pelvis".to_string(), "seg_thigh".to_string()),
        ("seg_thigh".to_string(), "seg_shank".to_string()),
    ];
    let body = fit_body(
        &c.positions,
        &c.labels,
        SegmentSpec::Explicit(spec.clone()),
        Some(&parents),
        JointTypes::Auto,
        &rigid(),
    )
    .unwrap();
    assert_eq!(body.root, "seg_pelvis");
    assert_eq!(
        body.tree(),
        vec![
            ("seg_pelvis".to_string(), "seg_thigh".to_string()),
            ("seg_thigh".to_string(), "seg_shank".to_string())
        ]
    );
    assert_eq!(body.markers[1], c.markers[1]);
    // A wrong but explicit tree is obeyed, and its joint shows a residual.
    let wrong = vec![
        ("seg_pelvis".to_string(), "seg_shank".to_string()),
        ("seg_pelvis".to_string(), "seg_thigh".to_string()),
    ];
    let body = fit_body(
        &c.positions,
        &c.labels,
        SegmentSpec::Explicit(spec),
        Some(&wrong),
        JointTypes::Auto,
        &rigid(),
    )
    .unwrap();
    let j = body.joint_of_child("seg_shank").unwrap();
    assert_eq!(j.parent, "seg_pelvis");
    assert!(j.residual > 20.0, "residual {}", j.residual);
}

/// Rigid fit of segments found by label prefix (must succeed).
fn by_prefix(positions: &quadrig::markers::Positions, labels: &[String]) -> quadrig::body::Body {
    fit_body(
        positions,
        labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &rigid(),
    )
    .unwrap()
}

fn err(
    c: &SyntheticChain,
    labels: &[String],
    spec: SegmentSpec,
    parents: Option<&[(String, String)]>,
) -> String {
    fit_body(
        &c.positions,
        labels,
        spec,
        parents,
        JointTypes::Auto,
        &rigid(),
    )
    .unwrap_err()
    .to_string()
}

#[test]
fn clear_errors() {
    let c = chain(ChainKind::Leg, 1, 0.0);
    let seg =
        |name: &str, ls: &[&str]| (name.to_string(), ls.iter().map(|s| s.to_string()).collect());
    let e = err(
        &c,
        &c.labels,
        SegmentSpec::Explicit(vec![seg("a", &["pelvis_M01", "nope", "pelvis_M02"])]),
        None,
    );
    assert!(e.contains("unknown marker label \"nope\""), "{e}");
    let e = err(
        &c,
        &c.labels,
        SegmentSpec::Explicit(vec![seg("tiny", &["pelvis_M01", "pelvis_M02"])]),
        None,
    );
    assert!(e.contains("\"tiny\"") && e.contains("at least 3"), "{e}");
    let e = err(&c, &c.labels, SegmentSpec::Explicit(vec![]), None);
    assert!(e.contains("no segments"), "{e}");
    let e = err(&c, &c.labels[1..], SegmentSpec::Prefix, None);
    assert!(e.contains("labels for"), "{e}");
    // A prefix group with 2 markers is skipped with a warning naming it
    // (found, not asked for); the rest is fitted.
    let mut labels = c.labels.clone();
    labels[0] = "hand_M01".into();
    labels[1] = "hand_M02".into();
    let body = by_prefix(&c.positions, &labels);
    assert!(body.segment_index("hand").is_none());
    assert!(body.segment_index("thigh").is_some());
    assert!(
        body.warnings
            .iter()
            .any(|w| w.contains("fewer than 3") && w.contains("hand (hand_M01, hand_M02)")),
        "{:?}",
        body.warnings
    );
    // A marker never present is skipped by prefix, with a warning.
    let mut pos = c.positions.clone();
    let k = c.labels.iter().position(|l| l == "thigh_M01").unwrap();
    for f in 0..pos.frames() {
        pos.set(f, k, None);
    }
    let body = by_prefix(&pos, &c.labels);
    let thigh = body.segment_index("thigh").unwrap();
    assert!(!body.markers[thigh].contains(&"thigh_M01".to_string()));
    assert!(
        body.warnings
            .iter()
            .any(|w| w.contains("never present skipped: thigh_M01")),
        "{:?}",
        body.warnings
    );
    // No label with a prefix: the error says what the convention is.
    let bare: Vec<String> = (0..c.labels.len()).map(|i| format!("M{i}")).collect();
    let e = err(&c, &bare, SegmentSpec::Prefix, None);
    assert!(
        e.contains("no segments") && e.contains("R_thigh_M01"),
        "{e}"
    );
    // Duplicate labels, duplicate membership, bad parents.
    let mut dup = c.labels.clone();
    dup[1] = dup[0].clone();
    assert!(err(&c, &dup, SegmentSpec::Prefix, None).contains("appears twice"));
    let e = err(
        &c,
        &c.labels,
        SegmentSpec::Explicit(vec![
            seg("a", &["pelvis_M01", "pelvis_M02", "pelvis_M03"]),
            seg("b", &["pelvis_M03", "thigh_M01", "thigh_M02"]),
        ]),
        None,
    );
    assert!(e.contains("two segments"), "{e}");
    let cyc = vec![
        ("thigh".to_string(), "shank".to_string()),
        ("shank".to_string(), "thigh".to_string()),
    ];
    assert!(err(&c, &c.labels, SegmentSpec::Prefix, Some(&cyc)).contains("cycle"));
    let unk = vec![("thigh".to_string(), "torso".to_string())];
    assert!(err(&c, &c.labels, SegmentSpec::Prefix, Some(&unk)).contains("\"torso\""));
}

#[test]
fn unprefixed_labels_are_skipped_with_a_warning() {
    let c = chain(ChainKind::Leg, 4, 0.0);
    let mut labels = c.labels.clone();
    let n = labels.len();
    labels[n - 1] = "LASI".into();
    let body = by_prefix(&c.positions, &labels);
    assert!(
        body.warnings.iter().any(|w| w.contains("LASI")),
        "{:?}",
        body.warnings
    );
    assert_eq!(body.segments.len(), 3);
}

#[test]
fn implausible_links_join_with_a_warning_or_leave_extra_roots() {
    let c = chain(ChainKind::TwoLegs, 2, 0.0);
    let run = |joints: JointOptions| {
        fit_body_with(
            &c.positions,
            &c.labels,
            SegmentSpec::Prefix,
            None,
            JointTypes::Auto,
            &BodyOptions {
                fit: rigid(),
                joints,
                root: Some("pelvis".into()),
            },
        )
        .unwrap()
    };
    // Every pair implausible: the best links still give the true tree.
    let b = run(JointOptions {
        max_relative_residual: 1e-12,
        ..Default::default()
    });
    assert_eq!(
        b.tree().into_iter().collect::<BTreeSet<_>>(),
        true_edges(&c)
    );
    let joined = b
        .warnings
        .iter()
        .filter(|w| w.contains("joined although"))
        .count();
    assert_eq!(joined, 4, "{:?}", b.warnings);
    // No pair rotates enough: every segment is its own root.
    let b = run(JointOptions {
        min_rotation_deg: 1000.0,
        ..Default::default()
    });
    assert!(b.joints.is_empty());
    assert_eq!(b.root, "pelvis");
    assert!(b.parents.iter().all(|p| p.is_none()));
    assert!(
        b.warnings.iter().any(|w| w.contains("not connected")),
        "{:?}",
        b.warnings
    );
    // The rig of such a body has five root bones, pelvis first.
    let rig = quadrig::rig_build::build_rig(&b, "x", 100.0, 1e-3).unwrap();
    assert_eq!(rig.bones[0].name, "pelvis");
    assert!(rig.bones.iter().all(|bone| bone.parent.is_none()));
}

/// Parents that leave segments unconnected: a forest, the others roots,
/// with a warning that says why (a marker set without the limbs between).
#[test]
fn partial_parents_leave_the_rest_as_roots() {
    let c = chain(ChainKind::Leg, 3, 0.0);
    let parents = vec![("pelvis".to_string(), "thigh".to_string())];
    let body = fit_body(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        Some(&parents),
        JointTypes::Auto,
        &rigid(),
    )
    .unwrap();
    assert_eq!(
        body.tree(),
        vec![("pelvis".to_string(), "thigh".to_string())]
    );
    assert_eq!(body.joints.len(), 1);
    let shank = body.segment_index("shank").unwrap();
    assert_eq!(body.parents[shank], None);
    assert!(
        body.warnings
            .iter()
            .any(|w| w.contains("extra root(s) shank") && w.contains("parents given")),
        "{:?}",
        body.warnings
    );
}
