//! Weighted factorization (paper Sec. 2.3) on small clusters: 3 and 4
//! markers, soft tissue, one strongly deforming marker, gaps, and the 4-marker
//! thigh/shank clusters of a real file.
//!
//! Bounds asserted and why:
//! - error_percent (unweighted) of the weighted fit ≤ 1.5 × rigid on the
//!   synthetic chain segments (soft tissue on every marker, noise, gaps). The rigid fit minimises exactly this metric, so the
//!   weighted one is ≥ it; the weighted fit moves error onto the markers it
//!   trusts less. For one deforming marker among P taking all the error
//!   instead of sharing it, the ratio is about 1/√(1 − h) with h ≈ 6/(3P)
//!   the average leverage of a 6-dof pose: √2 for P = 4, √3 for P = 3, but
//!   with 3 markers the pose still needs the deforming one (rotation about
//!   the other two), so ~√2 there too; hence 1.5.
//! - ≤ 1.05 × rigid on rigid clusters with noise only (nearly equal
//!   weights).
//! - < 2 × rigid on the real 4-marker clusters (the task's acceptance bound).
//! - one deforming marker (the case the weights are for): the weighted rigid
//!   motion's mean rotation and translation errors against the bone are at
//!   most half the rigid fit's, and its error_percent is within 1.1 × that of
//!   the true motion and shape (it explains the data as the truth does; the
//!   ratio to rigid is then 1/√(1 − h) of that marker, up to ~1.7, which is
//!   why the 1.5 × rigid bound is not asserted there).

mod common;

use nalgebra::{Matrix3, Rotation3, Vector3};
use quadrig::eval::relative::{relative_motion_errors, MotionErrors};
use quadrig::eval::segments::SegmentMap;
use quadrig::fit::{fit_segment, FitOptions, LocalFrame, Model, SegmentFit};
use quadrig::markers::Positions;
use quadrig::motion::RigidMotion;
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
use quadrig::synth::SplitMix64;

fn fit(p: &Positions, model: Model) -> SegmentFit {
    let o = FitOptions {
        model,
        frame: LocalFrame::Principal,
        ..FitOptions::default()
    };
    fit_segment(p, &o).unwrap()
}

fn assert_rotations(f: &SegmentFit) {
    for (i, r) in f.motion.rotations.iter().enumerate() {
        assert!(
            (r.transpose() * r - Matrix3::identity()).norm() < 1e-9 && r.determinant() > 0.0,
            "frame {i}: not a rotation"
        );
    }
}

fn chain_segments(markers: usize, seed: u64, gaps: bool) {
    let c = synthetic_chain(&ChainOptions {
        kind: ChainKind::Leg,
        frames: 300,
        soft_tissue_mm: 15.0,
        noise_mm: 0.5,
        seed,
        markers_per_segment: Some(markers),
        ..ChainOptions::default()
    })
    .unwrap();
    for (seg, names) in c.segments.iter().zip(&c.markers) {
        let cols: Vec<usize> = names
            .iter()
            .map(|n| c.labels.iter().position(|l| l == n).unwrap())
            .collect();
        let mut p = c.positions.select(&cols);
        if gaps {
            // 10 % of the samples missing at random and a 40-frame gap.
            let mut rng = SplitMix64::new(seed + 100);
            for f in 0..p.frames() {
                for j in 0..p.markers() {
                    if rng.next_f64() < 0.1 || (j == 1 && (100..140).contains(&f)) {
                        p.set(f, j, None);
                    }
                }
            }
        }
        let r = fit(&p, Model::Rigid);
        let w = fit(&p, Model::Weighted);
        assert_rotations(&w);
        assert_eq!(r.unsolved_frames, w.unsolved_frames);
        println!(
            "chain seed {seed}, {markers} markers, gaps {gaps}, {seg}: {} unsolved frames, \
             rigid {:.3} %, weighted {:.3} %",
            w.unsolved_frames.len(),
            r.error_percent,
            w.error_percent
        );
        assert!(
            w.error_percent <= 1.5 * r.error_percent,
            "{seg} ({markers} markers): weighted {:.3} % > 1.5 × rigid {:.3} %",
            w.error_percent,
            r.error_percent
        );
    }
}

#[test]
fn chain_four_marker_segments() {
    for seed in [1, 2, 3] {
        chain_segments(4, seed, false);
    }
}

#[test]
fn chain_three_marker_segments() {
    for seed in [1, 2, 3] {
        chain_segments(3, seed, false);
    }
}

/// A random rigid cluster of `n` markers (radius ~80 mm) with smooth bone
/// motion, Gaussian noise, and marker `deform` (if any) moving by up to
/// `d` mm relative to the bone; optionally samples missing at random.
struct Cluster {
    positions: Positions,
    truth: RigidMotion,
    shape: Vec<Vector3<f64>>,
}

impl Cluster {
    /// error_percent of the true bone motion and rest shape (the deforming
    /// marker's excursion and the noise as residual), over the frames `fit`
    /// solved.
    fn truth_error(&self, fit: &SegmentFit) -> f64 {
        let p = &self.positions;
        let (mut num, mut den) = (0.0, 0.0);
        for f in (0..p.frames()).filter(|&f| fit.motion.valid[f]) {
            let vis: Vec<(usize, Vector3<f64>)> = (0..p.markers())
                .filter_map(|j| p.get(f, j).map(|w| (j, w)))
                .collect();
            let c = vis.iter().map(|v| v.1).sum::<Vector3<f64>>() / vis.len() as f64;
            for (j, w) in vis {
                num += (w - self.truth.apply(f, &self.shape[j])).norm_squared();
                den += (w - c).norm_squared();
            }
        }
        100.0 * (num / den).sqrt()
    }
}

fn cluster(
    n: usize,
    deform: Option<usize>,
    d: f64,
    noise: f64,
    missing: f64,
    seed: u64,
) -> Cluster {
    let frames = 300;
    let mut rng = SplitMix64::new(seed);
    let shape: Vec<Vector3<f64>> = (0..n)
        .map(|_| {
            Vector3::new(
                rng.uniform(-80.0, 80.0),
                rng.uniform(-80.0, 80.0),
                rng.uniform(-40.0, 40.0),
            )
        })
        .collect();
    let dir = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
    let phase = rng.uniform(0.0, 6.0);
    let mut p = Positions::missing(frames, n);
    let mut rotations = Vec::new();
    let mut translations = Vec::new();
    for f in 0..frames {
        let u = f as f64 / frames as f64;
        let r = *Rotation3::new(Vector3::new(
            1.2 * (2.0 * u).sin(),
            0.8 * (3.0 * u + 1.0).sin(),
            2.0 * u,
        ))
        .matrix();
        let t = Vector3::new(800.0 * u, 50.0 * (5.0 * u).sin(), 900.0);
        for (j, x) in shape.iter().enumerate() {
            if rng.next_f64() < missing {
                continue;
            }
            let mut y = *x;
            if deform == Some(j) {
                y += dir * d * (9.0 * u + phase).sin();
            }
            let e = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise;
            p.set(f, j, Some(r * y + t + e));
        }
        rotations.push(r);
        translations.push(t);
    }
    Cluster {
        positions: p,
        truth: RigidMotion {
            rotations,
            translations,
            valid: vec![true; frames],
        },
        shape,
    }
}

fn motion_errors(f: &SegmentFit, truth: &RigidMotion) -> MotionErrors {
    relative_motion_errors(&f.motion, truth).unwrap()
}

#[test]
fn one_deforming_marker_weighted_motion_tracks_the_bone() {
    let cases = [
        (4, 11, 0.0),
        (4, 12, 0.0),
        (4, 13, 0.0),
        (5, 14, 0.0),
        (6, 15, 0.0),
    ];
    for (n, seed, missing) in cases.into_iter().chain([(4, 16, 0.1), (5, 17, 0.1)]) {
        let c = cluster(n, Some(n - 1), 20.0, 0.3, missing, seed);
        let r = fit(&c.positions, Model::Rigid);
        let w = fit(&c.positions, Model::Weighted);
        assert_rotations(&w);
        let (er, ew) = (motion_errors(&r, &c.truth), motion_errors(&w, &c.truth));
        println!(
            "{n} markers, seed {seed}, missing {missing}: error % rigid {:.3} weighted {:.3} truth {:.3}; bone \
             rotation rigid {:.3}° weighted {:.3}°; translation rigid {:.3} mm weighted {:.3} mm",
            r.error_percent,
            w.error_percent,
            c.truth_error(&w),
            er.mean_rotation_deg,
            ew.mean_rotation_deg,
            er.mean_translation,
            ew.mean_translation
        );
        // Measured ratios 0.07–0.31; bound 0.5.
        assert!(
            ew.mean_rotation_deg <= 0.5 * er.mean_rotation_deg,
            "{n} markers: rotation {:.3}° vs rigid {:.3}°",
            ew.mean_rotation_deg,
            er.mean_rotation_deg
        );
        assert!(
            ew.mean_translation <= 0.5 * er.mean_translation,
            "{n} markers: translation {:.3} vs rigid {:.3}",
            ew.mean_translation,
            er.mean_translation
        );
        // The weighted fit explains the data about as well as the truth.
        let te = c.truth_error(&w);
        assert!(
            w.error_percent <= 1.1 * te,
            "{n} markers: weighted {:.3} % vs truth {te:.3} %",
            w.error_percent
        );
    }
}

#[test]
fn noise_only_cluster_weighted_equals_rigid() {
    for (n, seed) in [(3, 21), (4, 22), (5, 23)] {
        let c = cluster(n, None, 0.0, 0.5, 0.0, seed);
        let r = fit(&c.positions, Model::Rigid);
        let w = fit(&c.positions, Model::Weighted);
        println!(
            "noise only, {n} markers: rigid {:.4} % weighted {:.4} %",
            r.error_percent, w.error_percent
        );
        assert!(w.error_percent <= 1.05 * r.error_percent);
    }
}

#[test]
fn chain_segments_with_gaps() {
    for seed in [4, 5] {
        chain_segments(3, seed, true);
        chain_segments(4, seed, true);
    }
}

#[test]
fn real_four_marker_clusters_below_twice_rigid() {
    let map_path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/segments/qtm_walking_hybrid_1_1.json");
    let map = SegmentMap::load(&map_path).unwrap();
    let cap = quadrig::io::read(common::data(&map.file)).unwrap();
    let mut seen = 0;
    for (name, cols) in map.columns(&cap).unwrap() {
        if !(name.ends_with("thigh") || name.ends_with("shank")) {
            continue;
        }
        assert_eq!(cols.len(), 4, "{name}");
        let p = cap.positions.select(&cols);
        let r = fit(&p, Model::Rigid);
        let w = fit(&p, Model::Weighted);
        assert_rotations(&w);
        println!(
            "{} {name}: rigid {:.3} % weighted {:.3} %",
            map.file_name(),
            r.error_percent,
            w.error_percent
        );
        assert!(
            w.error_percent < 2.0 * r.error_percent,
            "{name}: weighted {:.3} % vs rigid {:.3} %",
            w.error_percent,
            r.error_percent
        );
        seen += 1;
    }
    assert_eq!(seen, 4, "expected the 4 thigh/shank clusters");
}
