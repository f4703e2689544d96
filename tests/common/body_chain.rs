//! A synthetic chain fitted as `quadrig.fit_body(method="body", segments=…,
//! parents=…)` fits it (the chain's segment map, default options, so the
//! soft-tissue shape keys of `SoftTissueOptions::shape_keys`), for the body
//! rig's shape-key and Bind Character tests.

use nalgebra::Vector3;
use quadrig::body::BodyOptions;
use quadrig::body_skeleton::{fit_body_skeleton, SkeletonBody};
use quadrig::kinematic::{ArticulatedOptions, SoftTissueOptions};
use quadrig::markers::Positions;
use quadrig::progress::FitProgress;
use quadrig::segments::skeletons::BodySource;
use quadrig::segments::SegmentMap;
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions, SyntheticChain};

/// The bind and body-rig tests' chain: 200 frames, 15 mm of soft tissue,
/// 0.1 mm noise, seed 4.
#[allow(dead_code)]
pub fn soft_chain(kind: ChainKind) -> SyntheticChain {
    synthetic_chain(&ChainOptions {
        kind,
        frames: 200,
        soft_tissue_mm: 15.0,
        noise_mm: 0.1,
        seed: 4,
        ..Default::default()
    })
    .unwrap()
}

/// The chain fitted as one skeleton; `soft`: the shape keys' half-step
/// (the default), else the rigid body alone.
#[allow(dead_code)]
pub fn fit_chain(c: &SyntheticChain, soft: bool) -> SkeletonBody {
    let groups = c
        .segments
        .iter()
        .cloned()
        .zip(c.markers.iter().cloned())
        .collect();
    let pairs = c
        .parents
        .iter()
        .enumerate()
        .filter_map(|(s, p)| p.map(|p| (c.segments[p].clone(), c.segments[s].clone())))
        .collect();
    let map = SegmentMap::from_parts(groups, pairs, "segments").unwrap();
    let options = BodyOptions::default();
    let articulated = ArticulatedOptions {
        soft_tissue: if soft {
            SoftTissueOptions::shape_keys(&options.fit)
        } else {
            None
        },
        ..Default::default()
    };
    fit_body_skeleton(
        &c.positions,
        &c.labels,
        BodySource::Map(&map, "segments"),
        &options,
        &articulated,
        &FitProgress::new(),
    )
    .unwrap()
}

/// Capture size: the diagonal of the box of every visible sample.
#[allow(dead_code)]
pub fn capture_size(p: &Positions) -> f64 {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for f in 0..p.frames() {
        for m in 0..p.markers() {
            if let Some(x) = p.get(f, m) {
                lo = lo.inf(&x);
                hi = hi.sup(&x);
            }
        }
    }
    (hi - lo).norm()
}
