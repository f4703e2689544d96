//! The whole-body fit (default options) of CMU 01_01 (41 markers, 2751
//! frames at 120 Hz; ~20 s): the drift warning of `kinematic::drift` on the
//! joint it is for. Measured 22 Dec 2026 (`examples/body_speed --cmu`):
//! the left knee, placed 55 mm from LKNE by the knee rule, ends 177 mm
//! from it (its shank 568 mm against the right's 457); the right knee
//! moves 20 mm, the wrists 5 mm. A fit that keeps the left knee on its
//! marker makes the first test fail: then it is the test to change.

mod common;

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

fn drift(fit: &ArticulatedFit) -> Vec<&String> {
    fit.warnings
        .iter()
        .filter(|w| w.contains("joint-marker rule"))
        .collect()
}

#[test]
fn cmu_left_knee_sliding_off_lkne_is_warned_with_its_numbers() {
    let fit = fitted();
    let d = drift(fit);
    println!("{d:#?}");
    let left = d
        .iter()
        .find(|w| w.starts_with("joint L_thigh-L_shank:"))
        .unwrap_or_else(|| panic!("no drift warning on the left knee: {:#?}", fit.warnings));
    assert!(left.contains("LKNE"), "{left}");
    // "now N mm from it": the centre's distance from LKNE's offset.
    let now: f64 = left
        .split("now ")
        .nth(1)
        .and_then(|s| s.split(" mm").next())
        .and_then(|s| s.parse().ok())
        .expect("distance in the warning");
    assert!(now > 100.0, "{left}");
}

#[test]
fn cmu_right_knee_and_wrists_are_not_warned() {
    let fit = fitted();
    for w in drift(fit) {
        assert!(w.starts_with("joint L_thigh-L_shank:"), "{w}");
    }
}
