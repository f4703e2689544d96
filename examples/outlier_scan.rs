//! Margins of the outlier screen (`quadrig::fit::outliers`) on the shared
//! real captures: per segment the distance-screen margin (flags when > 1),
//! the samples flagged, and the largest residual of the unscreened
//! quadratic and rigid fits relative to the segment's RMS radius (the
//! residual screen needs > RESIDUAL_FLOOR and > K_RESIDUAL × the marker's
//! median residual).
//!
//! `cargo run --release --features eval --example outlier_scan`

use quadrig::eval::segments::SegmentMap;
use quadrig::fit::{fit_segment, outliers, FitOptions, Model};
use quadrig::markers::Positions;
use std::path::PathBuf;

fn shared() -> PathBuf {
    std::env::var_os("QUADRIG_SHARED").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
        PathBuf::from,
    )
}

/// Largest residual / scale and largest residual / marker median.
fn residual_ratios(p: &Positions, model: Model) -> Option<(f64, f64)> {
    let o = FitOptions {
        model,
        outliers: false,
        ..Default::default()
    };
    let fit = fit_segment(p, &o).ok()?;
    let (mut by_scale, mut by_median) = (0.0f64, 0.0f64);
    for j in 0..p.markers() {
        let mut r: Vec<f64> = (0..p.frames())
            .filter(|&f| fit.motion.valid[f])
            .filter_map(|f| Some((p.get(f, j)? - fit.reconstruct(f, j)).norm()))
            .collect();
        if r.is_empty() {
            continue;
        }
        r.sort_by(f64::total_cmp);
        let (med, max) = (r[r.len() / 2], r[r.len() - 1]);
        by_scale = by_scale.max(max / fit.scale);
        by_median = by_median.max(max / med.max(1e-300));
    }
    Some((by_scale, by_median))
}

/// Runs of consecutive flagged frames per marker, with the sample's jump
/// from its previous and to its next frame (mm / capture units).
fn print_runs(p: &Positions, flagged: &[(usize, usize, outliers::OutlierReason)]) {
    let mut by: Vec<(usize, usize, outliers::OutlierReason)> = flagged.to_vec();
    by.sort_by_key(|x| (x.1, x.0));
    let mut i = 0;
    while i < by.len() {
        let (f0, j, why) = by[i];
        let mut k = i;
        while k + 1 < by.len() && by[k + 1].1 == j && by[k + 1].0 == by[k].0 + 1 {
            k += 1;
        }
        let f1 = by[k].0;
        let jump = |a: usize, b: usize| match (p.get(a, j), p.get(b, j)) {
            (Some(x), Some(y)) => format!("{:.1}", (x - y).norm()),
            _ => "-".into(),
        };
        let before = if f0 > 0 { jump(f0 - 1, f0) } else { "-".into() };
        let after = if f1 + 1 < p.frames() {
            jump(f1, f1 + 1)
        } else {
            "-".into()
        };
        // Largest (over the run) of the smallest |d - median| to the others.
        let med = |a: usize, b: usize| {
            let mut d: Vec<f64> = (0..p.frames())
                .filter_map(|f| Some((p.get(f, a)? - p.get(f, b)?).norm()))
                .collect();
            d.sort_by(f64::total_cmp);
            d[d.len() / 2]
        };
        let meds: Vec<f64> = (0..p.markers())
            .map(|k| if k == j { 0.0 } else { med(j, k) })
            .collect();
        let mut dev = 0.0f64;
        for f in f0..=f1 {
            let mut v: Vec<f64> = (0..p.markers())
                .filter(|&k| k != j)
                .filter_map(|k| Some(((p.get(f, j)? - p.get(f, k)?).norm() - meds[k]).abs()))
                .collect();
            v.sort_by(f64::total_cmp);
            dev = dev.max(v[0]);
        }
        let mut all: Vec<f64> = meds.iter().copied().filter(|&m| m > 0.0).collect();
        all.sort_by(f64::total_cmp);
        println!(
            "    marker {j} frames {f0}..={f1} {why:?}: jump in {before}, out {after}; \
             smallest distance change {dev:.1} (its median distances {:.0}..{:.0})",
            all[0],
            all[all.len() - 1]
        );
        i = k + 1;
    }
}

fn main() {
    let mut takes: Vec<(String, Vec<(String, Positions)>)> = Vec::new();
    let maps = SegmentMap::load_dir(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/segments"),
    )
    .unwrap();
    for map in &maps {
        let cap = quadrig::io::read(shared().join("data").join(&map.file)).unwrap();
        let segs = map
            .columns(&cap)
            .unwrap()
            .into_iter()
            .map(|(n, c)| (n, cap.positions.select(&c)))
            .collect();
        takes.push((map.file_name().to_string(), segs));
    }
    let gt = shared().join("data/groundtruth");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&gt)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.ends_with(".trc") && !n.contains("truth")
        })
        .collect();
    files.sort();
    for path in files {
        let cap = quadrig::io::read(&path).unwrap();
        let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
        for (i, l) in cap.labels.iter().enumerate() {
            let Some(k) = l.rfind('_') else { continue };
            let name = &l[..k];
            match groups.iter_mut().find(|g| g.0 == name) {
                Some(g) => g.1.push(i),
                None => groups.push((name.to_string(), vec![i])),
            }
        }
        let segs = groups
            .into_iter()
            .filter(|g| g.1.len() >= 3)
            .map(|(n, c)| (n, cap.positions.select(&c)))
            .collect();
        takes.push((
            path.file_name().unwrap().to_string_lossy().to_string(),
            segs,
        ));
    }
    println!("| take | segment | P | F | distance margin | flagged (fits rigid, weighted, quadratic: all/residual) | quadratic max r/scale, r/median | rigid max r/scale, r/median |");
    println!("|---|---|---|---|---|---|---|---|");
    for (take, segs) in &takes {
        for (name, p) in segs {
            if p.markers() < 3 {
                continue;
            }
            let stride: usize = std::env::var("STRIDE")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1);
            let sub = quadrig::eval::accuracy::subsample(p, stride);
            let p = &sub;
            let per_model: Vec<String> = [Model::Rigid, Model::Weighted, Model::Quadratic]
                .into_iter()
                .map(|model| {
                    let o = FitOptions {
                        model,
                        ..Default::default()
                    };
                    fit_segment(p, &o).map_or("-".into(), |f| {
                        if std::env::var_os("DETAIL").is_some() && !f.outliers.is_empty() {
                            println!("  {} fit:", model.as_str());
                            let v: Vec<_> = f
                                .outliers
                                .iter()
                                .map(|o| (o.frame, o.marker, o.reason))
                                .collect();
                            print_runs(p, &v);
                            for o in &f.outliers {
                                println!("    {o:?} scale {:.1}", f.scale);
                            }
                        }
                        let res = f
                            .outliers
                            .iter()
                            .filter(|o| o.reason == outliers::OutlierReason::Residual)
                            .count();
                        format!("{}/{res}", f.outliers.len())
                    })
                })
                .collect();
            let m = outliers::distance_margin(p);
            let flagged = outliers::distance_screen(p);
            let q = residual_ratios(p, Model::Quadratic);
            let r = residual_ratios(p, Model::Rigid);
            let fmt = |x: Option<(f64, f64)>| {
                x.map_or("-".to_string(), |(a, b)| format!("{a:.3}, {b:.1}"))
            };
            if std::env::var_os("DETAIL").is_some() && !flagged.is_empty() {
                print_runs(p, &flagged);
            }
            println!(
                "| {take} | {name} | {} | {} | {m:.3} | {} ({}) | {} | {} |",
                p.markers(),
                p.frames(),
                flagged.len(),
                per_model.join(", "),
                fmt(q),
                fmt(r)
            );
        }
    }
}
