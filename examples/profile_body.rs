//! Where the time of a full-body fit goes: the CMU 01_01 take with the
//! benchmark's segment map, each stage timed (per segment: rigid, weighted,
//! quadratic; then the tree and the joints).
//!
//! `cargo run --release --features eval --example profile_body [-- --model quadratic]`

mod common;

use quadrig::body::{fit_body, JointTypes, SegmentSpec};
use quadrig::fit::{fit_segment, FitOptions, Model};
use std::time::Instant;

fn main() -> quadrig::Result<()> {
    let path = quadrig::eval::shared_data_dir().join("c3d/cmu_01_01.c3d");
    let t = Instant::now();
    let cap = quadrig::io::read(&path)?;
    println!("read {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let labels: Vec<String> = cap
        .labels
        .iter()
        .map(|l| quadrig::io::split_subject(l).1.to_string())
        .collect();
    let spec = common::cmu_segments();
    let per_segment = std::env::args().any(|a| a == "--segments");
    if per_segment {
        for (name, marks) in &spec {
            let idx: Vec<usize> = marks
                .iter()
                .map(|m| labels.iter().position(|l| l == m).expect("marker"))
                .collect();
            let p = cap.positions.select(&idx);
            let mut row = format!("{name:>10}");
            for model in [Model::Rigid, Model::Weighted, Model::Quadratic] {
                let o = FitOptions {
                    model,
                    ..Default::default()
                };
                let t = Instant::now();
                let f = fit_segment(&p, &o)?;
                row += &format!(
                    "  {}: {:7.3} s {:3} it {:6.3} %",
                    model.as_str(),
                    t.elapsed().as_secs_f64(),
                    f.iterations,
                    f.error_percent
                );
            }
            println!("{row}");
            if std::env::var("QR_DEBUG").is_ok() {
                let f = fit_segment(&p, &FitOptions::default())?;
                for it in &f.summary.iterations {
                    eprintln!(
                        "  {:3} cost {:.6e} step {:.2e} damp {:.1e} bounds {} acc {}",
                        it.iteration,
                        it.cost,
                        it.step_norm,
                        it.damping,
                        it.bounds_active,
                        it.accepted
                    );
                }
            }
        }
    }
    let only: Option<String> = std::env::args().skip_while(|a| a != "--only").nth(1);
    for model in [Model::Rigid, Model::Weighted, Model::Quadratic] {
        if only.as_deref().is_some_and(|m| m != model.as_str()) {
            continue;
        }
        let tol: f64 = std::env::var("QR_TOL")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(FitOptions::default().tolerance);
        let o = FitOptions {
            model,
            tolerance: tol,
            ..Default::default()
        };
        let t = Instant::now();
        let body = fit_body(
            &cap.positions,
            &labels,
            SegmentSpec::Explicit(spec.clone()),
            None,
            JointTypes::Auto,
            &o,
        )?;
        println!(
            "fit_body {:>9}: {:.3} s, {} joints",
            model.as_str(),
            t.elapsed().as_secs_f64(),
            body.joints.len()
        );
        for (n, f) in &body.segments {
            print!("{n}:{}it {:.4}%  ", f.iterations, f.error_percent);
        }
        println!();
        for j in &body.joints {
            print!(
                "{}-{} {:?} {:.2}mm; ",
                j.parent, j.child, j.kind, j.residual
            );
        }
        println!();
    }
    Ok(())
}
