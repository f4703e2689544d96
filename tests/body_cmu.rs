//! The whole-body fit (default options) of CMU 01_01 (41 markers, 2751
//! frames at 120 Hz; ~20 s): its knees stay on their markers
//! (`kinematic::init`, "the prior's anchor"; `kinematic::drift`) and the
//! fit converges within the default iteration limit (`kinematic::coarse`).
//! Measured 22 Dec 2026 (`examples/body_speed --cmu`): before the split
//! prior the left knee, placed 55 mm from LKNE by the knee rule, ended
//! 177 mm from it (shanks 568 / 457 mm; the markers' LKNE–LANK 428.8 mm,
//! RKNE–RANK 432.2); now no drift warning, shanks 486 / 465 mm. Before the
//! coarse stage's own budget the LM stopped at its limit (coarse 50, full
//! 44 iterations); now by the function tolerance (151 + 20; with the
//! shoulder rule 91 + 29). The shoulders were asymmetric
//! (`kinematic::symmetry` named the upper arms, 511 / 418 mm) until the
//! shoulder rule (`kinematic::init`, "the shoulder"): now 464 / 451 mm,
//! shanks 486 / 461 mm.

mod common;

use quadrig::kinematic::drift::DRIFT_MARK;
use quadrig::kinematic::symmetry::SYMMETRY_MARK;
use quadrig::kinematic::{fit_articulated, ArticulatedFit, ArticulatedOptions};
use quadrig::segments::skeletons::{resolve, BodySource};
use std::sync::OnceLock;

fn fitted() -> &'static ArticulatedFit {
    static FIT: OnceLock<ArticulatedFit> = OnceLock::new();
    FIT.get_or_init(|| {
        let cap = quadrig::io::read(common::data("c3d/cmu_01_01.c3d")).unwrap();
        let present: Vec<bool> = (0..cap.positions.markers())
            .map(|k| (0..cap.positions.frames()).any(|f| cap.positions.get(f, k).is_some()))
            .collect();
        let body = resolve(&cap.labels, Some(&present), BodySource::Auto).unwrap();
        let options = ArticulatedOptions {
            mm_per_unit: cap.units.to_metres() * 1000.0,
            ..Default::default()
        };
        fit_articulated(&cap.positions, &body.spec, &options, None).unwrap()
    })
}

fn length(fit: &ArticulatedFit, bone: &str) -> f64 {
    let sk = &fit.animation.skeleton;
    let b = sk
        .index_of(bone)
        .unwrap_or_else(|| panic!("no bone {bone}"));
    sk.bones[b].offset.norm()
}

/// The fit's warnings that carry `mark`.
fn warnings_with<'a>(fit: &'a ArticulatedFit, mark: &str) -> Vec<&'a String> {
    fit.warnings.iter().filter(|w| w.contains(mark)).collect()
}

#[test]
fn cmu_knees_stay_on_their_markers_and_the_shanks_match() {
    let fit = fitted();
    let drift = warnings_with(fit, DRIFT_MARK);
    assert!(drift.is_empty(), "{drift:#?}");
    // The shank is the foot's offset from the knee (mm: the take is in mm).
    let (l, r) = (length(fit, "L_foot"), length(fit, "R_foot"));
    println!("shanks {l:.1} / {r:.1} mm");
    assert!((l - r).abs() < 40.0, "shanks {l:.1} / {r:.1} mm");
}

#[test]
fn cmu_fit_converges_within_the_default_limit() {
    let fit = fitted();
    let s = &fit.summary;
    let coarse = fit.coarse.as_ref().expect("a coarse stage on 2751 frames");
    println!(
        "coarse {} iterations ({}), full {} ({})",
        coarse.iterations.len(),
        coarse.termination.as_str(),
        s.iterations.len(),
        s.termination.as_str()
    );
    assert!(s.converged(), "{}", s.message);
}

/// The fitted shoulder's distance from its acromion marker: the norm of
/// SHO's offset in the upper arm (mm: the take is in mm).
fn from_acromion(fit: &ArticulatedFit, bone: &str, label: &str) -> f64 {
    let sk = &fit.animation.skeleton;
    let b = sk
        .index_of(bone)
        .unwrap_or_else(|| panic!("no bone {bone}"));
    fit.markers
        .iter()
        .find(|m| m.bone == b && m.label.ends_with(label))
        .unwrap_or_else(|| panic!("no {label} on {bone}"))
        .offset
        .norm()
}

#[test]
fn cmu_shoulders_sit_below_the_acromion_and_match() {
    // Before the shoulder rule (`kinematic::init`, "the shoulder") the left
    // shoulder (SCoRE on a near-planar arm swing) ended 18 mm from LSHO and
    // the right (SCoRE degenerate: the thorax's marker nearest the arm)
    // 129 mm from RSHO, 511 / 418 mm from the thorax origin, and
    // `kinematic::symmetry` named the upper arms. Measured 22 Dec 2026:
    // 47.0 / 45.5 mm from LSHO / RSHO (the rule put them 54.5 / 59.7 mm),
    // 463.9 / 450.6 mm from the thorax origin (2.9 % apart).
    let fit = fitted();
    let sym = warnings_with(fit, SYMMETRY_MARK);
    assert!(sym.is_empty(), "{sym:#?}");
    let (l, r) = (length(fit, "L_upper_arm"), length(fit, "R_upper_arm"));
    let (dl, dr) = (
        from_acromion(fit, "L_upper_arm", "LSHO"),
        from_acromion(fit, "R_upper_arm", "RSHO"),
    );
    println!("shoulders {l:.1} / {r:.1} mm from the thorax origin, {dl:.1} / {dr:.1} mm from SHO");
    assert!((l - r).abs() / l.max(r) < 0.08, "{l:.1} / {r:.1} mm");
    for d in [dl, dr] {
        assert!((35.0..65.0).contains(&d), "{dl:.1} / {dr:.1} mm from SHO");
    }
}

/// CMU 01_01's first 300 frames (default options): the left elbow, which
/// SCoRE places 14 mm from LELB's offset in the upper arm and no prior
/// holds there, is carried 290 mm away by the fit (110 mm unweighted;
/// measured 22 Dec 2026, session 14); the drift warning names that joint
/// and no other. On the whole take it stays (no warning, above).
#[test]
fn a_score_elbow_the_fit_carries_off_is_named() {
    let cap = quadrig::io::read(common::data("c3d/cmu_01_01.c3d")).unwrap();
    let n = 300;
    let nm = cap.positions.markers();
    let first =
        quadrig::markers::Positions::new(n, nm, cap.positions.as_slice()[..n * nm * 3].to_vec())
            .unwrap();
    let present: Vec<bool> = (0..nm)
        .map(|k| (0..n).any(|f| first.get(f, k).is_some()))
        .collect();
    let body = resolve(&cap.labels, Some(&present), BodySource::Auto).unwrap();
    let options = ArticulatedOptions {
        mm_per_unit: cap.units.to_metres() * 1000.0,
        ..Default::default()
    };
    let fit = fit_articulated(&first, &body.spec, &options, None).unwrap();
    let drift = warnings_with(&fit, DRIFT_MARK);
    println!("{drift:#?}");
    assert_eq!(drift.len(), 1, "{drift:#?}");
    assert!(
        drift[0].starts_with("joint L_upper_arm-L_forearm:")
            && drift[0].contains("(by SCoRE; that much farther from the markers) relative to LELB"),
        "{}",
        drift[0]
    );
}
