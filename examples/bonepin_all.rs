//! Every shared bone-pin / fluoroscopy take (`groundtruth/`, MANIFEST.md):
//! per segment with ≥ 3 skin markers and a true pose, the mean relative-
//! motion error against the bone (degrees, mm; `eval::relative`) of
//! per-frame least-squares rigid (Kabsch on the markers visible in that
//! frame, against the first complete frame) beside quadrig's rigid,
//! weighted and quadratic fits (default options), and the quadratic fit with
//! `frame = optimal` (last column). Parameters are the same
//! for every take; the last lines average per lab and over all segments.
//!
//! `cargo run --release --features eval --example bonepin_all`

use quadrig::eval::bonepin::{kabsch_motion, load_take, take_paths};
use quadrig::eval::relative::relative_motion_errors;
use quadrig::eval::shared_data_dir;
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model};
use std::collections::BTreeMap;

fn main() -> quadrig::Result<()> {
    let dir = shared_data_dir().join("groundtruth");
    let takes = take_paths(&dir, None)?;
    let methods = ["kabsch", "rigid", "weighted", "quadratic", "optimal"];
    println!(
        "{:<28} {:<10} {:>3} {:>5}  {}",
        "take",
        "segment",
        "mk",
        "frm",
        methods.map(|m| format!("{m:>16}")).join("")
    );
    // lab -> method -> (sum deg, sum mm, n)
    let mut labs: BTreeMap<String, BTreeMap<&str, (f64, f64, usize)>> = BTreeMap::new();
    for take in &takes {
        let t = load_take(take)?;
        let (stem, lab) = (&t.stem, &t.lab);
        for (seg, idx) in &t.segments {
            let Some(bone) = t.truth_of(seg) else {
                continue;
            };
            let pos = t.positions.select(idx);
            let mut cells = Vec::new();
            for m in methods {
                let motion = match m {
                    "kabsch" => kabsch_motion(&pos),
                    _ => {
                        let model = match m {
                            "rigid" => Model::Rigid,
                            "weighted" => Model::Weighted,
                            _ => Model::Quadratic,
                        };
                        let opts = FitOptions {
                            model,
                            frame: if m == "optimal" {
                                LocalFrame::Optimal
                            } else {
                                FitOptions::default().frame
                            },
                            ..Default::default()
                        };
                        fit_segment(&pos, &opts)?.motion
                    }
                };
                let e = relative_motion_errors(&motion, bone)?;
                let acc = labs
                    .entry(lab.clone())
                    .or_default()
                    .entry(m)
                    .or_insert((0.0, 0.0, 0));
                acc.0 += e.mean_rotation_deg;
                acc.1 += e.mean_translation;
                acc.2 += 1;
                cells.push(format!(
                    "{:>16}",
                    format!("{:.2}° {:.2}", e.mean_rotation_deg, e.mean_translation)
                ));
            }
            println!(
                "{:<28} {:<10} {:>3} {:>5}  {}",
                stem.trim_start_matches("sta_"),
                seg,
                idx.len(),
                pos.frames(),
                cells.join("")
            );
        }
    }
    println!("\nmean over segments, per lab (deg mm):");
    let mut all: BTreeMap<&str, (f64, f64, usize)> = BTreeMap::new();
    for (lab, per) in &labs {
        let row: Vec<String> = methods
            .iter()
            .map(|m| {
                let (d, t, n) = per[m];
                let a = all.entry(m).or_insert((0.0, 0.0, 0));
                a.0 += d;
                a.1 += t;
                a.2 += n;
                format!(
                    "{:>16}",
                    format!("{:.2}° {:.2}", d / n as f64, t / n as f64)
                )
            })
            .collect();
        println!(
            "{:<28} {:>3} segs       {}",
            lab,
            per["kabsch"].2,
            row.join("")
        );
    }
    let row: Vec<String> = methods
        .iter()
        .map(|m| {
            let (d, t, n) = all[m];
            format!(
                "{:>16}",
                format!("{:.2}° {:.2}", d / n as f64, t / n as f64)
            )
        })
        .collect();
    println!(
        "{:<28} {:>3} segs       {}",
        "all",
        all["kabsch"].2,
        row.join("")
    );
    Ok(())
}
