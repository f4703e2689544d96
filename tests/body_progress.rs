//! fit_body_observed: progress counts and a cancel from another thread.

use quadrig::body::{fit_body_observed, BodyOptions, FitProgress, JointTypes, SegmentSpec, Stage};
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions, SyntheticChain};
use quadrig::Error;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Two legs (5 segments) with soft tissue: the quadratic LM takes many
/// iterations per segment.
fn legs(frames: usize) -> SyntheticChain {
    synthetic_chain(&ChainOptions {
        kind: ChainKind::TwoLegs,
        frames,
        soft_tissue_mm: 12.0,
        noise_mm: 0.3,
        seed: 11,
        ..Default::default()
    })
    .unwrap()
}

fn fit(c: &SyntheticChain, p: &FitProgress) -> quadrig::Result<quadrig::body::Body> {
    fit_body_observed(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &BodyOptions::default(),
        p,
    )
}

#[test]
fn progress_reaches_the_totals_and_fraction_is_monotone() {
    let c = legs(300);
    let p = Arc::new(FitProgress::new());
    assert_eq!((p.stage(), p.fraction()), (Stage::Idle, 0.0));
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = {
        let (p, stop) = (p.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut seen = Vec::new();
            while !stop.load(Ordering::SeqCst) {
                seen.push((p.fraction(), p.segments_done(), p.iterations()));
                std::thread::sleep(Duration::from_micros(200));
            }
            seen
        })
    };
    let body = fit(&c, &p).unwrap();
    stop.store(true, Ordering::SeqCst);
    let seen = watcher.join().unwrap();
    assert_eq!(p.segments_total(), 5);
    assert_eq!(p.segments_started(), 5);
    assert_eq!(p.segments_done(), 5);
    assert_eq!(p.joints_total(), body.joints.len());
    assert_eq!(p.joints_done(), body.joints.len());
    assert_eq!(p.stage(), Stage::Done);
    assert_eq!(p.fraction(), 1.0);
    // Every LM iteration of every segment was counted.
    let lm: usize = body.segments.iter().map(|s| s.1.iterations).sum();
    assert!(lm > 0);
    assert_eq!(p.iterations(), lm);
    assert!(seen.len() > 1);
    for w in seen.windows(2) {
        assert!(w[1].0 >= w[0].0, "fraction went back: {w:?}");
        assert!(
            w[1].1 >= w[0].1 && w[1].2 >= w[0].2,
            "counter went back: {w:?}"
        );
    }
    assert!(seen.iter().all(|s| (0.0..=1.0).contains(&s.0)));
}

#[test]
fn cancel_from_another_thread_stops_the_fit() {
    let c = Arc::new(legs(800));
    // The uncancelled amount of work, for comparison.
    let full = FitProgress::new();
    let t0 = std::time::Instant::now();
    fit(&c, &full).unwrap();
    let full_time = t0.elapsed();
    let full_iterations = full.iterations();

    let p = Arc::new(FitProgress::new());
    let worker = {
        let (c, p) = (c.clone(), p.clone());
        std::thread::spawn(move || fit(&c, &p))
    };
    // Cancel as soon as the LM has begun somewhere (an event, not a time).
    while p.iterations() == 0 && !worker.is_finished() {
        std::thread::yield_now();
    }
    p.cancel();
    let t_cancel = std::time::Instant::now();
    let at_cancel = p.iterations();
    let started_at_cancel = p.segments_started();
    let done_at_cancel = p.segments_done();
    let out = worker.join().unwrap();
    // Reported, not asserted (no timing assertions in tests).
    eprintln!(
        "uncancelled fit {full_time:?}; returned {:?} after the cancel",
        t_cancel.elapsed()
    );
    assert!(
        matches!(out, Err(Error::Cancelled)),
        "{:?}",
        out.map(|_| ())
    );
    assert_eq!(p.stage(), Stage::Cancelled);
    eprintln!(
        "cancelled at {at_cancel} iterations ({done_at_cancel} segments done); stopped at {} \
         iterations, {} of {} segments done, {} begun; uncancelled: {full_iterations}",
        p.iterations(),
        p.segments_done(),
        p.segments_total(),
        p.segments_started()
    );
    assert!(p.segments_done() < p.segments_total());
    // Segments not begun at the cancel are never begun (a worker may have
    // passed its check just before it), and each segment still running
    // stops after at most one more LM iteration.
    assert!(p.segments_started() <= started_at_cancel + rayon::current_num_threads());
    let running = p.segments_started() - done_at_cancel;
    assert!(
        p.iterations() <= at_cancel + running,
        "{} iterations after the cancel at {at_cancel} ({running} segments running)",
        p.iterations()
    );
    assert!(
        2 * p.iterations() < full_iterations,
        "{} of {full_iterations} iterations",
        p.iterations()
    );
}

#[test]
fn cancel_before_the_start_fits_nothing() {
    let c = legs(50);
    let p = FitProgress::new();
    p.cancel();
    assert!(matches!(fit(&c, &p), Err(Error::Cancelled)));
    assert_eq!((p.segments_total(), p.segments_started()), (5, 0));
    assert_eq!(p.stage(), Stage::Cancelled);
    // Bad input is still reported as such, cancelled or not.
    let bad = fit_body_observed(
        &c.positions,
        &c.labels[1..],
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &BodyOptions::default(),
        &p,
    );
    assert!(matches!(bad, Err(Error::InvalidInput(_))));
    assert_eq!(p.stage(), Stage::Failed);
}
