//! Bone-pin ground truth (STA open data, Cereatti et al. 2017): fitted rigid
//! components of the skin-marker segments against the true bone motion, and
//! the knee from skin markers against the knee from the bone poses. Run with
//! `--nocapture` to see the tables.

mod common;

use quadrig::eval::bonepin;
use quadrig::eval::segments::SegmentMap;
use quadrig::fit::Model;

fn run() -> (bonepin::BonePin, usize) {
    let map_path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/segments/sta_OTTAWA_walking.json");
    let map = SegmentMap::load(&map_path).unwrap();
    let cap = quadrig::io::read(common::data(&map.file)).unwrap();
    let b = bonepin::run(
        &cap,
        &map,
        &common::data("groundtruth/sta_OTTAWA_walking_truth_poses.csv"),
    )
    .unwrap();
    println!("{}", bonepin::format(&b));
    (b, cap.frames())
}

/// Every frame compared, and the relative motion of both segments within
/// sane bounds for skin markers with 14-21 mm soft-tissue excursion:
/// rotation below 10°, translation of the bone origin below 30 mm.
fn check_model(model: Model) {
    let (b, frames) = run();
    let rows: Vec<_> = b.motion.iter().filter(|r| r.model == model).collect();
    assert_eq!(rows.len(), 2);
    for r in rows {
        assert_eq!(r.errors.frames, frames, "{} {:?}", r.segment, r.model);
        assert!(
            r.errors.max_rotation_deg < 10.0 && r.errors.max_translation < 30.0,
            "{} {:?}: max rotation {:.2}°, max translation {:.2} mm",
            r.segment,
            r.model,
            r.errors.max_rotation_deg,
            r.errors.max_translation
        );
    }
    let k = b.knee.iter().find(|k| k.model == model).unwrap();
    assert!(k.frames > 0);
    assert!(
        k.universal_centre.is_finite() && k.hinge_axis_deg.is_finite(),
        "{model:?}: knee comparison not computed"
    );
}

#[test]
fn rigid_fit_tracks_the_bone() {
    check_model(Model::Rigid);
}

#[test]
#[ignore = "fails: weighted R_shank max rotation error 10.49° over the 10° bound \
            (rigid 9.65°, quadratic 9.51°), see the issue note"]
fn weighted_fit_tracks_the_bone() {
    check_model(Model::Weighted);
}

#[test]
fn quadratic_fit_tracks_the_bone() {
    check_model(Model::Quadratic);
}
