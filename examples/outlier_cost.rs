//! Cost of the outlier screen (`FitOptions.outliers`) on clean data: the
//! paper's cube (156 points, 500 frames, d = 0.3, noise-free, quadratic,
//! frame "first") and the CMU 01_01 body (the map of `profile_body` and
//! BENCH.md, quadratic, automatic tree), best of `REPEAT` runs with the
//! screen off and on, interleaved.
//!
//! `cargo run --release --features eval --example outlier_cost`

mod common;

use quadrig::body::{fit_body, JointTypes, SegmentSpec};
use quadrig::fit::{fit_segment, outliers, FitOptions, LocalFrame};
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use std::time::Instant;

const REPEAT: usize = 7;

/// Best wall time (s) of `f` with the screen off and on.
fn best(mut f: impl FnMut(bool) -> String) -> [(f64, String); 2] {
    let mut out = [
        (f64::INFINITY, String::new()),
        (f64::INFINITY, String::new()),
    ];
    for _ in 0..REPEAT {
        for (k, on) in [false, true].into_iter().enumerate() {
            let t = Instant::now();
            let what = f(on);
            let dt = t.elapsed().as_secs_f64();
            if dt < out[k].0 {
                out[k] = (dt, what);
            }
        }
    }
    out
}

fn main() -> quadrig::Result<()> {
    let cube = synthetic_cube(&CubeOptions::default());
    let t = Instant::now();
    let flagged = outliers::distance_screen(&cube.positions).len();
    println!(
        "cube distance screen alone: {:.1} ms, {flagged} flagged",
        t.elapsed().as_secs_f64() * 1e3
    );
    let [off, on] = best(|screen| {
        let o = FitOptions {
            frame: LocalFrame::First,
            outliers: screen,
            ..Default::default()
        };
        let fit = fit_segment(&cube.positions, &o).unwrap();
        format!(
            "error {:.4e} %, {} outliers",
            fit.error_percent,
            fit.outliers.len()
        )
    });
    println!(
        "cube 500x156 quadratic: off {:.3} s ({}), on {:.3} s ({}), +{:.1} %",
        off.0,
        off.1,
        on.0,
        on.1,
        100.0 * (on.0 / off.0 - 1.0)
    );

    let cap = quadrig::io::read(quadrig::eval::shared_data_dir().join("c3d/cmu_01_01.c3d"))?;
    let labels: Vec<String> = cap
        .labels
        .iter()
        .map(|l| quadrig::io::split_subject(l).1.to_string())
        .collect();
    let spec = common::cmu_segments();
    let columns: Vec<Vec<usize>> = spec
        .iter()
        .map(|(_, m)| {
            m.iter()
                .map(|x| labels.iter().position(|l| l == x).expect("marker"))
                .collect()
        })
        .collect();
    let t = Instant::now();
    let flagged: usize = columns
        .iter()
        .map(|c| outliers::distance_screen(&cap.positions.select(c)).len())
        .sum();
    println!(
        "CMU distance screens alone (11 segments, incl. column selection): {:.1} ms, {flagged} flagged",
        t.elapsed().as_secs_f64() * 1e3
    );
    let [off, on] = best(|screen| {
        let o = FitOptions {
            outliers: screen,
            ..Default::default()
        };
        let body = fit_body(
            &cap.positions,
            &labels,
            SegmentSpec::Explicit(spec.clone()),
            None,
            JointTypes::Auto,
            &o,
        )
        .unwrap();
        let n: Vec<String> = body
            .segments
            .iter()
            .filter(|s| !s.1.outliers.is_empty())
            .map(|(name, s)| format!("{name} {}", s.outliers.len()))
            .collect();
        format!(
            "outliers: {}",
            if n.is_empty() {
                "none".into()
            } else {
                n.join(", ")
            }
        )
    });
    println!(
        "CMU 01_01 body quadratic: off {:.3} s ({}), on {:.3} s ({}), +{:.1} %",
        off.0,
        off.1,
        on.0,
        on.1,
        100.0 * (on.0 / off.0 - 1.0)
    );
    Ok(())
}
