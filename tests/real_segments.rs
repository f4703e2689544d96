//! Segment accuracy on the shared real files. Issue: "on every segment with
//! at least 4 markers of the shared files: quadratic error below weighted
//! error; report the numbers". Segment maps: tests/data/segments/*.json.
//!
//! Speed: the test fits every segment four times (rigid, weighted,
//! quadratic principal, quadratic optimal). To stay fast, files longer than
//! `MAX_FRAMES` frames are subsampled to every k-th frame (k = ceil(F /
//! MAX_FRAMES)); `cargo run --release --features eval --example evaluate` runs all frames.
//! Run with `--nocapture` to see the table.

mod common;

use quadrig::eval::accuracy::{evaluate_segment, format_rows, subsample};
use quadrig::eval::segments::SegmentMap;

const MAX_FRAMES: usize = 300;

#[test]
fn quadratic_below_weighted_on_every_real_segment() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/segments");
    let maps = SegmentMap::load_dir(&dir).unwrap();
    assert!(maps.len() >= 10, "expected the maps of all shared files");
    let mut rows = Vec::new();
    for map in &maps {
        let cap = quadrig::io::read(common::data(&map.file)).unwrap();
        let stride = cap.frames().div_ceil(MAX_FRAMES);
        for (name, cols) in map.columns(&cap).unwrap() {
            if cols.len() < 4 {
                continue;
            }
            let p = subsample(&cap.positions.select(&cols), stride);
            rows.push(evaluate_segment(map.file_name(), &name, &p).unwrap());
        }
    }
    println!("{}", format_rows(&rows));
    assert!(
        rows.len() >= 30,
        "only {} segments with >= 4 markers",
        rows.len()
    );
    let bad: Vec<String> = rows
        .iter()
        .filter(|r| {
            r.quadratic_principal.partial_cmp(&r.weighted) != Some(std::cmp::Ordering::Less)
        })
        .map(|r| {
            format!(
                "{} {}: quadratic {:.4} % >= weighted {:.4} %",
                r.file, r.segment, r.quadratic_principal, r.weighted
            )
        })
        .collect();
    assert!(
        bad.is_empty(),
        "quadratic not below weighted:\n{}",
        bad.join("\n")
    );
    // Control: the rigid 8-marker box of ezc3d_vicon_upperlimb. Every model
    // must reproduce a rigid object almost exactly (bound: 1 % error).
    let bx = rows
        .iter()
        .find(|r| r.file == "ezc3d_vicon_upperlimb.c3d" && r.segment == "box")
        .expect("box control segment");
    for (m, e) in [
        ("rigid", bx.rigid),
        ("weighted", bx.weighted),
        ("quadratic principal", bx.quadratic_principal),
        ("quadratic optimal", bx.quadratic_optimal),
    ] {
        assert!(e < 1.0, "rigid box: {m} error {e:.3} %");
    }
}
