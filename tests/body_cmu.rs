//! The whole-body fit (default options) of CMU 01_01 (41 markers, 2751
//! frames at 120 Hz; ~20 s): its knees stay on their markers
//! (`kinematic::init`, "the prior's anchor"; `kinematic::drift`) and the
//! fit converges within the default iteration limit (`kinematic::coarse`).
//! Measured 22 Dec 2026 (`examples/body_speed --cmu`): before the split
//! prior the left knee, placed 55 mm from LKNE by the knee rule, ended
//! 177 mm from it (shanks 568 / 457 mm; the markers' LKNE–LANK 428.8 mm,
//! RKNE–RANK 432.2); now no drift warning, shanks 486 / 465 mm. Before the
//! coarse stage's own budget the LM stopped at its limit (coarse 50, full
//! 44 iterations); now by the function tolerance (151 + 20). The shoulders
//! are asymmetric (`kinematic::symmetry`): a fit that makes them match
//! makes the last test fail, and then it is the test to change.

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
    sk.bones
        .iter()
        .find(|b| b.name == bone)
        .unwrap_or_else(|| panic!("no bone {bone}"))
        .offset
        .norm()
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

#[test]
fn cmu_shoulders_are_named_as_asymmetric_and_nothing_else() {
    let fit = fitted();
    let sym = warnings_with(fit, SYMMETRY_MARK);
    println!("{sym:#?}");
    // The left shoulder (SCoRE on a planar arm swing) lands in another
    // basin than the right one (`kinematic::symmetry` docs): 511 / 418 mm.
    assert_eq!(sym.len(), 1, "{sym:#?}");
    assert!(
        sym[0].starts_with("bones L_upper_arm / R_upper_arm:"),
        "{}",
        sym[0]
    );
}
