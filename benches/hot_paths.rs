//! Criterion benches of the hot paths (not part of the test suite):
//! `cargo bench --bench hot_paths`.
//!
//! - the rigid and weighted stages (`FitOptions { model: Rigid / Weighted }`),
//! - one Levenberg–Marquardt iteration of the quadratic stage (linearisation,
//!   Schur reduction, back-substitution, trial cost): the fit module exposes
//!   no single-iteration entry point, so the benches time `fit_segment` with
//!   `max_iterations = 1` and `2`; their difference is one iteration,
//! - the whole default quadratic fit with `frame = principal` and `optimal`
//!   (the local-frame search's cost, issue 14),
//! - the C3D reader on the CMU take (2,751 frames, 41 markers),
//! - the whole-body articulated fit (`kinematic::fit_articulated`, issue
//!   17) on the synthetic humanoid (15 bones, 39 markers, 500 frames) with
//!   `max_iterations = 1` and `3`: their difference is two LM iterations
//!   (sparse Schur step, back-substitution, trial cost); the 1-iteration
//!   time is mostly the initialisation.
//!
//! Data: the paper's cube (156 points, d = 0.3, noise-free), 500 frames.
use criterion::{criterion_group, criterion_main, Criterion};
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model};
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn cube() -> quadrig::markers::Positions {
    synthetic_cube(&CubeOptions {
        frames: 500,
        deformation: 0.3,
        seed: 0,
        ..Default::default()
    })
    .positions
}

fn options(model: Model, max_iterations: usize) -> FitOptions {
    FitOptions {
        model,
        frame: LocalFrame::First,
        max_iterations,
        ..Default::default()
    }
}

fn fit_stages(c: &mut Criterion) {
    let p = cube();
    let mut g = c.benchmark_group("cube_500x156");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    let cases = [
        ("rigid", options(Model::Rigid, 0)),
        ("weighted", options(Model::Weighted, 0)),
        ("quadratic_1_iteration", options(Model::Quadratic, 1)),
        ("quadratic_2_iterations", options(Model::Quadratic, 2)),
    ];
    for (name, o) in cases {
        g.bench_function(name, |b| {
            b.iter(|| fit_segment(black_box(&p), &o).expect("fit"))
        });
    }
    g.finish();
}

/// The local frame's cost (issue 14): the default quadratic fit of the
/// paper's case to convergence with `frame = principal` and `optimal`.
fn local_frame(c: &mut Criterion) {
    let p = cube();
    let mut g = c.benchmark_group("cube_500x156_frame");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(10));
    for (name, frame) in [
        ("principal", LocalFrame::Principal),
        ("optimal", LocalFrame::Optimal),
    ] {
        let o = FitOptions {
            frame,
            ..Default::default()
        };
        g.bench_function(name, |b| {
            b.iter(|| fit_segment(black_box(&p), &o).expect("fit"))
        });
    }
    g.finish();
}

/// The shared data folder: $QUADRIG_SHARED, ../shared beside the repository,
/// or /work/shared.
fn shared() -> PathBuf {
    if let Ok(s) = std::env::var("QUADRIG_SHARED") {
        return PathBuf::from(s);
    }
    let beside = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    if beside.join("data").is_dir() {
        beside
    } else {
        PathBuf::from("/work/shared")
    }
}

fn reader(c: &mut Criterion) {
    let path = shared().join("data/c3d/cmu_01_01.c3d");
    if !path.is_file() {
        eprintln!(
            "skipping the C3D reader bench: {} not found",
            path.display()
        );
        return;
    }
    let mut g = c.benchmark_group("io");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    g.bench_function("read_cmu_01_01_c3d", |b| {
        b.iter(|| quadrig::io::read(black_box(&path)).expect("read"))
    });
    g.finish();
}

/// The whole-body fit (issue 17): humanoid, 500 frames, 1 and 3 iterations.
fn body_fit(c: &mut Criterion) {
    use quadrig::kinematic::{fit_articulated, ArticulatedOptions};
    use quadrig::synth::humanoid::{synthetic_humanoid, HumanoidOptions};
    let h = synthetic_humanoid(&HumanoidOptions {
        frames: 500,
        gaps: 10,
        ..Default::default()
    })
    .expect("humanoid");
    let mut g = c.benchmark_group("body_humanoid_500");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5));
    for iterations in [1, 3] {
        let o = ArticulatedOptions {
            max_iterations: iterations,
            ..Default::default()
        };
        g.bench_function(format!("{iterations}_iterations"), |b| {
            b.iter(|| fit_articulated(black_box(&h.positions), &h.spec, &o, None).expect("fit"))
        });
    }
    g.finish();
}

criterion_group!(benches, fit_stages, local_frame, reader, body_fit);
criterion_main!(benches);
