//! Rigid vs weighted error (%) on every segment (>= 3 markers) of the shared
//! real files, plus the weighted fit's relative bone-motion error on the
//! bone-pin file (rigid vs weighted).
//!
//! `cargo run --release --features eval --example weighted_table [-- --stride N]`

mod common;

use quadrig::eval::relative::relative_motion_errors;
use quadrig::eval::truth::read_truth_poses;
use quadrig::eval::{accuracy, segment_map_dir, segments::SegmentMap, shared_data_dir};
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model};
use std::time::Instant;

fn main() {
    common::run_example(run);
}

fn run() -> quadrig::Result<()> {
    let stride = common::stride_from_args();
    let data = shared_data_dir();
    let maps = SegmentMap::load_dir(&segment_map_dir())?;
    let t0 = Instant::now();
    println!(
        "{:<38} {:<14} {:>3} {:>6} {:>6} {:>8} {:>8} {:>6}",
        "file", "segment", "mk", "frames", "miss%", "rigid%", "wtd%", "w/r"
    );
    let opts = |model| FitOptions {
        model,
        frame: LocalFrame::Principal,
        ..FitOptions::default()
    };
    for map in &maps {
        let cap = quadrig::io::read(data.join(&map.file))?;
        for (name, cols) in map.columns(&cap)? {
            if cols.len() < 3 {
                continue;
            }
            let p = accuracy::subsample(&cap.positions.select(&cols), stride);
            let (r, w) = match (
                fit_segment(&p, &opts(Model::Rigid)),
                fit_segment(&p, &opts(Model::Weighted)),
            ) {
                (Ok(r), Ok(w)) => (r.error_percent, w.error_percent),
                (Err(e), _) | (_, Err(e)) => {
                    println!("{:<38} {:<14} error: {e}", map.file_name(), name);
                    continue;
                }
            };
            println!(
                "{:<38} {:<14} {:>3} {:>6} {:>6.1} {:>8.3} {:>8.3} {:>6.2}",
                map.file_name(),
                name,
                cols.len(),
                p.frames(),
                accuracy::missing_percent(&p),
                r,
                w,
                w / r
            );
        }
    }
    println!("table {:.1} s", t0.elapsed().as_secs_f64());

    println!("\n== bone pins (sta_OTTAWA_walking): relative motion vs the bone, mean / max");
    let map = SegmentMap::load(&segment_map_dir().join("sta_OTTAWA_walking.json"))?;
    let cap = quadrig::io::read(data.join(&map.file))?;
    let truth = read_truth_poses(&data.join("groundtruth/sta_OTTAWA_walking_truth_poses.csv"))?;
    for (name, cols) in map.columns(&cap)? {
        let Some((_, t)) = truth.iter().find(|(n, _)| *n == name) else {
            continue;
        };
        let p = cap.positions.select(&cols);
        for model in [Model::Rigid, Model::Weighted] {
            let f = fit_segment(&p, &opts(model))?;
            let e = relative_motion_errors(&f.motion, t)?;
            println!(
                "{name:<8} {model:<8?} rotation {:.3}° / {:.3}°  translation {:.3} / {:.3} mm",
                e.mean_rotation_deg, e.max_rotation_deg, e.mean_translation, e.max_translation
            );
        }
    }
    Ok(())
}
