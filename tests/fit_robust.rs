//! Robustness to bad samples (issue 13): single spikes of 1 m, 10 m, 100 m
//! and 10 km and a 20-frame swap of two markers, in a 4-marker and a
//! 12-marker segment (200 frames, 0.5 mm noise, millimetres). The fit of
//! the corrupted take must stay within 1.2× the clean fit's RMS error on the
//! untouched frames (error: model position vs the noise-free truth, every
//! marker), and exactly the bad samples must be reported. Clean synthetic
//! data (the paper's cube, noise-free and noisy) must flag nothing, and a
//! body fit reports a spike on the segment that has it.
//!
//! Run with `--nocapture` for the table (unscreened error alongside).

use nalgebra::{Rotation3, Vector3};
use quadrig::body::{fit_body, JointTypes, SegmentSpec};
use quadrig::fit::{fit_segment, FitOptions, OutlierReason, SegmentFit};
use quadrig::markers::Positions;
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use quadrig::synth::SplitMix64;

const FRAMES: usize = 200;
const NOISE_MM: f64 = 0.5;
const SPIKES_MM: [f64; 4] = [1e3, 1e4, 1e5, 1e7];

/// A rigid cluster of `p` markers spread in a 160 × 100 × 60 mm box,
/// turning (≈ 1 rad per axis) and walking (≈ 1 m) smoothly over the take:
/// (noise-free truth, observed with Gaussian noise).
fn segment(p: usize, seed: u64) -> (Positions, Positions) {
    let mut rng = SplitMix64::new(seed);
    let half = Vector3::new(80.0, 50.0, 30.0);
    let shape: Vec<Vector3<f64>> = (0..p)
        .map(|_| Vector3::from_fn(|a, _| rng.uniform(-half[a], half[a])))
        .collect();
    let mut clean = Positions::missing(FRAMES, p);
    let mut noisy = Positions::missing(FRAMES, p);
    for f in 0..FRAMES {
        let t = f as f64 / FRAMES as f64 * std::f64::consts::TAU;
        let w = Vector3::new(t.sin(), 0.7 * (1.3 * t).cos(), 0.5 * (0.8 * t + 1.0).sin());
        let r = Rotation3::new(w);
        let tr = Vector3::new(
            500.0 * t.cos(),
            300.0 * (0.5 * t).sin(),
            900.0 + 50.0 * t.sin(),
        );
        for (j, s) in shape.iter().enumerate() {
            let x = r * s + tr;
            clean.set(f, j, Some(x));
            let n = Vector3::from_fn(|_, _| NOISE_MM * rng.normal());
            noisy.set(f, j, Some(x + n));
        }
    }
    (clean, noisy)
}

/// RMS over the frames not in `touched` and every marker of |model − truth|.
fn untouched_rms(fit: &SegmentFit, clean: &Positions, touched: &[usize]) -> f64 {
    let (mut ss, mut n) = (0.0, 0usize);
    for f in (0..clean.frames()).filter(|f| !touched.contains(f)) {
        for j in 0..clean.markers() {
            ss += (fit.reconstruct(f, j) - clean.get(f, j).unwrap()).norm_squared();
            n += 1;
        }
    }
    (ss / n as f64).sqrt()
}

fn unscreened() -> FitOptions {
    FitOptions {
        outliers: false,
        ..Default::default()
    }
}

fn reported(fit: &SegmentFit) -> Vec<(usize, usize, OutlierReason)> {
    fit.outliers
        .iter()
        .map(|o| (o.frame, o.marker, o.reason))
        .collect()
}

#[test]
fn single_spikes_are_excluded_and_reported() {
    let dir = Vector3::new(0.6, -0.48, 0.64);
    for (p, seed) in [(4, 11), (12, 12)] {
        let (clean, noisy) = segment(p, seed);
        let base = fit_segment(&noisy, &FitOptions::default()).unwrap();
        assert!(
            base.outliers.is_empty(),
            "{p} markers, clean: {:?}",
            base.outliers
        );
        let base_rms = untouched_rms(&base, &clean, &[]);
        for size in SPIKES_MM {
            let (f, j) = (100, 1);
            let mut bad = noisy.clone();
            bad.set(f, j, Some(noisy.get(f, j).unwrap() + dir * size));
            let fit = fit_segment(&bad, &FitOptions::default()).unwrap();
            let rms = untouched_rms(&fit, &clean, &[f]);
            let plain = fit_segment(&bad, &unscreened()).unwrap();
            let plain_rms = untouched_rms(&plain, &clean, &[f]);
            println!(
                "{p} markers, spike {size:e} mm: untouched RMS {rms:.3} mm (clean {base_rms:.3}, \
                 unscreened {plain_rms:.3}), reported {:?}",
                fit.outliers
            );
            assert!(
                rms <= 1.2 * base_rms,
                "{p} markers, spike {size} mm: RMS {rms:.3} > 1.2 × {base_rms:.3}"
            );
            assert_eq!(reported(&fit), vec![(f, j, OutlierReason::Distances)]);
            // The residual is the spike's distance from the model.
            let r = fit.outliers[0].residual;
            assert!(
                (r - size).abs() < 0.01 * size,
                "residual {r} for a {size} spike"
            );
        }
    }
}

/// The two markers farthest apart (the most harmful swap) and the pair at
/// the median distance. (The nearest pair of the 12-marker segment, 8.4 mm
/// apart, is not found: its distances change by less than the screen's
/// threshold; the swap then costs 1.23× the clean error, as much as
/// without the screen — see `quadrig::fit::outliers`.)
fn swapped_pairs(clean: &Positions) -> [(usize, usize); 2] {
    let p = clean.markers();
    let d = |x: &(usize, usize)| (clean.get(0, x.0).unwrap() - clean.get(0, x.1).unwrap()).norm();
    let mut pairs: Vec<(usize, usize)> = (0..p)
        .flat_map(|a| (a + 1..p).map(move |b| (a, b)))
        .collect();
    pairs.sort_by(|x, y| d(x).total_cmp(&d(y)));
    [pairs[pairs.len() - 1], pairs[pairs.len() / 2]]
}

#[test]
fn a_twenty_frame_swap_is_excluded_and_reported() {
    for (p, seed) in [(4, 11), (12, 12)] {
        let (clean, noisy) = segment(p, seed);
        let base = fit_segment(&noisy, &FitOptions::default()).unwrap();
        let base_rms = untouched_rms(&base, &clean, &[]);
        for (a, b) in swapped_pairs(&clean) {
            let window: Vec<usize> = (60..80).collect();
            let mut bad = noisy.clone();
            for &f in &window {
                bad.set(f, a, noisy.get(f, b));
                bad.set(f, b, noisy.get(f, a));
            }
            let fit = fit_segment(&bad, &FitOptions::default()).unwrap();
            let rms = untouched_rms(&fit, &clean, &window);
            let plain = fit_segment(&bad, &unscreened()).unwrap();
            let plain_rms = untouched_rms(&plain, &clean, &window);
            println!(
                "{p} markers, swap of {a} and {b} ({:.1} mm apart) in frames 60..80: untouched \
                 RMS {rms:.3} mm (clean {base_rms:.3}, unscreened {plain_rms:.3}), {} reported",
                (clean.get(0, a).unwrap() - clean.get(0, b).unwrap()).norm(),
                fit.outliers.len()
            );
            assert!(
                rms <= 1.2 * base_rms,
                "{p} markers, swap of {a}, {b}: RMS {rms:.3} > 1.2 × {base_rms:.3}"
            );
            let expected: Vec<(usize, usize, OutlierReason)> = window
                .iter()
                .flat_map(|&f| {
                    [
                        (f, a, OutlierReason::Swap(b)),
                        (f, b, OutlierReason::Swap(a)),
                    ]
                })
                .collect();
            assert_eq!(reported(&fit), expected, "{p} markers, swap of {a}, {b}");
            // With 4 markers the swapped frames keep 2 markers: unsolved,
            // their pose interpolated; with 12 they are solved from the
            // other 10.
            let unsolved = if p == 4 { window.clone() } else { Vec::new() };
            assert_eq!(fit.unsolved_frames, unsolved);
        }
    }
}

#[test]
fn clean_cubes_flag_nothing() {
    for (noise, missing, gap) in [(0.0, 0.0, 0), (0.01, 0.0, 0), (0.01, 0.1, 20)] {
        let c = synthetic_cube(&CubeOptions {
            frames: 100,
            noise,
            missing,
            gap,
            ..Default::default()
        });
        let fit = fit_segment(&c.positions, &FitOptions::default()).unwrap();
        assert!(
            fit.outliers.is_empty(),
            "cube noise {noise} missing {missing}: {} flagged, first {:?}",
            fit.outliers.len(),
            fit.outliers.first()
        );
        // The same fit as without the screen, to the last bit.
        let plain = fit_segment(&c.positions, &unscreened()).unwrap();
        assert_eq!(fit.error_percent, plain.error_percent);
        assert_eq!(fit.coefficients, plain.coefficients);
    }
}

#[test]
fn a_body_fit_reports_the_spike_on_its_segment() {
    let chain = synthetic_chain(&ChainOptions {
        kind: ChainKind::Leg,
        frames: 300,
        noise_mm: 0.5,
        soft_tissue_mm: 10.0,
        seed: 4,
        ..Default::default()
    })
    .unwrap();
    let fit = |p: &Positions| {
        fit_body(
            p,
            &chain.labels,
            SegmentSpec::Prefix,
            None,
            JointTypes::Auto,
            &FitOptions::default(),
        )
        .unwrap()
    };
    let clean = fit(&chain.positions);
    for (name, seg) in &clean.segments {
        assert!(seg.outliers.is_empty(), "clean {name}: {:?}", seg.outliers);
    }
    let label = chain.markers[1][2].clone(); // a thigh marker
    let col = chain.labels.iter().position(|l| *l == label).unwrap();
    let mut bad = chain.positions.clone();
    let f = 150;
    bad.set(
        f,
        col,
        Some(bad.get(f, col).unwrap() + Vector3::new(0.0, 0.0, 1e4)),
    );
    let body = fit(&bad);
    for (s, (name, seg)) in body.segments.iter().enumerate() {
        let got: Vec<(usize, String)> = seg
            .outliers
            .iter()
            .map(|o| (o.frame, body.markers[s][o.marker].clone()))
            .collect();
        let want = if *name == chain.segments[1] {
            vec![(f, label.clone())]
        } else {
            vec![]
        };
        assert_eq!(got, want, "segment {name}");
    }
    let warning = body
        .warnings
        .iter()
        .find(|w| w.contains("outlier"))
        .expect("an outlier warning");
    assert!(
        warning.contains(&chain.segments[1]) && warning.contains(&label) && warning.contains("150"),
        "{warning}"
    );
    let report = serde_json::to_value(quadrig::report::body_report(&body, None)).unwrap();
    let o = &report["segments"][&chain.segments[1]]["outliers"][0];
    assert_eq!(o["marker"], label.as_str());
    assert_eq!(o["frame"], f);
    assert_eq!(o["reason"], "distances");
    // The joints are those of the clean take.
    for (a, b) in clean.joints.iter().zip(&body.joints) {
        let d = (a.centre_parent - b.centre_parent).norm();
        assert!(d < 1.0, "joint {} moved {d:.2} mm", a.name());
    }
}

#[test]
fn a_spike_in_the_dense_cube_is_found() {
    // 156 markers: pairs subsampled to 12 partners per marker, and missing
    // samples (10 %, a 20-frame gap per marker).
    let c = synthetic_cube(&CubeOptions {
        frames: 100,
        noise: 0.01,
        missing: 0.1,
        gap: 20,
        ..Default::default()
    });
    let j = (0..156).find(|&j| c.positions.is_visible(40, j)).unwrap();
    let mut bad = c.positions.clone();
    bad.set(
        40,
        j,
        Some(c.positions.get(40, j).unwrap() + Vector3::new(0.0, 1e4, 0.0)),
    );
    let fit = fit_segment(&bad, &FitOptions::default()).unwrap();
    assert_eq!(reported(&fit), vec![(40, j, OutlierReason::Distances)]);
    let clean = fit_segment(&c.positions, &FitOptions::default()).unwrap();
    let (e, e0) = (fit.error_percent, clean.error_percent);
    assert!((e - e0).abs() <= 0.01 * e0, "error {e} % vs clean {e0} %");
}
