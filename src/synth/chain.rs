//! Synthetic articulated chains with known joints: pelvis–thigh–shank (leg),
//! thorax–upper arm–forearm (arm) and a pelvis carrying two legs.
//!
//! Every segment has an anatomical frame: origin at its proximal joint centre
//! (the root: its own centre), long axis along −y, hinge axes along +x.
//! Proximal joints of the first limb segment are universal (hip, shoulder:
//! three smooth random angles), the distal ones hinges (knee, elbow: one
//! angle about +x, which is positive in flexion so that the true axis matches
//! the sign convention of `crate::joints`). Lengths are millimetres.
//!
//! Soft tissue (optional): each limb segment's markers move in the segment
//! frame by `soft_tissue_mm · g · δ(p)`, where `g ∈ [0, 1]` grows with the
//! angle of the segment's hinge (the knee drives thigh and shank, the elbow
//! upper arm and forearm: muscle bulging) and `δ` is a fixed smooth field,
//! mostly quadratic in the local coordinates (90 % quadratic, 10 % sine),
//! normalised to 1 at its largest marker displacement.

use crate::error::{Error, Result};
use crate::joints::JointKind;
use crate::kinematic::skeleton::{BodySpec, BoneSpec, JointModel};
use crate::markers::Positions;
use crate::motion::RigidMotion;
use crate::synth::rng::SplitMix64;
use nalgebra::{Matrix3, Rotation3, Vector3};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChainKind {
    /// pelvis – thigh – shank
    Leg,
    /// thorax – upper_arm – forearm
    Arm,
    /// pelvis – L_thigh – L_shank and pelvis – R_thigh – R_shank
    TwoLegs,
}

impl ChainKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ChainKind::Leg => "leg",
            ChainKind::Arm => "arm",
            ChainKind::TwoLegs => "legs",
        }
    }
}

crate::names::named!(
    ChainKind,
    "synthetic chain kind",
    [ChainKind::Leg, ChainKind::Arm, ChainKind::TwoLegs]
);

#[derive(Clone, Debug)]
pub struct ChainOptions {
    pub kind: ChainKind,
    pub frames: usize,
    /// Frames per second (sets the time scale of the joint angles).
    pub rate: f64,
    /// Largest soft-tissue displacement (mm), reached at the largest hinge
    /// angle; 0 for rigid segments.
    pub soft_tissue_mm: f64,
    /// Standard deviation of Gaussian noise added to every coordinate (mm).
    pub noise_mm: f64,
    pub seed: u64,
    /// Markers per segment; None: random in 4..=8.
    pub markers_per_segment: Option<usize>,
}

impl Default for ChainOptions {
    fn default() -> Self {
        ChainOptions {
            kind: ChainKind::Leg,
            frames: 400,
            rate: 100.0,
            soft_tissue_mm: 0.0,
            noise_mm: 0.0,
            seed: 1,
            markers_per_segment: None,
        }
    }
}

/// A true joint of the generated chain.
#[derive(Clone, Debug)]
pub struct TrueJoint {
    pub parent: String,
    pub child: String,
    pub kind: JointKind,
    /// Joint centre in the parent's / child's anatomical frame.
    pub centre_parent: Vector3<f64>,
    pub centre_child: Vector3<f64>,
    /// Hinge axis (unit) in the parent's / child's anatomical frame.
    pub axis_parent: Option<Vector3<f64>>,
    pub axis_child: Option<Vector3<f64>>,
    /// World centre per frame.
    pub centre_world: Vec<Vector3<f64>>,
    /// World hinge axis per frame.
    pub axis_world: Option<Vec<Vector3<f64>>>,
}

#[derive(Clone, Debug)]
pub struct SyntheticChain {
    pub positions: Positions,
    /// `"<segment>_M01"`, ... (segment prefix, then the marker number).
    pub labels: Vec<String>,
    pub segments: Vec<String>,
    /// Parent segment index of each segment (None for the root).
    pub parents: Vec<Option<usize>>,
    /// Labels of each segment's markers.
    pub markers: Vec<Vec<String>>,
    /// True motion of each segment's anatomical frame.
    pub motions: Vec<RigidMotion>,
    pub joints: Vec<TrueJoint>,
}

/// Shape of a segment for marker placement.
#[derive(Clone, Copy, Debug)]
enum Shape {
    /// Box around the origin with these half extents.
    Block(Vector3<f64>),
    /// Cylinder of this length (along −y from the origin) and radius.
    Limb { length: f64, radius: f64 },
}

/// Range of one joint angle: centre ± amplitude (degrees).
#[derive(Clone, Copy, Debug)]
struct Range {
    centre: f64,
    amplitude: f64,
}

#[derive(Clone, Debug)]
struct SegDef {
    name: String,
    parent: Option<usize>,
    /// Joint centre in the parent's anatomical frame.
    joint_in_parent: Vector3<f64>,
    kind: JointKind,
    /// Universal: flexion (x), abduction (z), rotation (y). Hinge: [angle].
    ranges: Vec<Range>,
    shape: Shape,
    /// Index of the hinge whose angle drives this segment's soft tissue.
    soft_driver: Option<usize>,
}

fn r(centre: f64, amplitude: f64) -> Range {
    Range { centre, amplitude }
}

fn leg(defs: &mut Vec<SegDef>, pelvis: usize, side: &str, hip: Vector3<f64>) {
    let thigh = defs.len();
    let shank = thigh + 1;
    defs.push(SegDef {
        name: format!("{side}thigh"),
        parent: Some(pelvis),
        joint_in_parent: hip,
        kind: JointKind::Universal,
        ranges: vec![r(20.0, 35.0), r(0.0, 20.0), r(0.0, 18.0)],
        shape: Shape::Limb {
            length: 420.0,
            radius: 65.0,
        },
        soft_driver: Some(shank),
    });
    defs.push(SegDef {
        name: format!("{side}shank"),
        parent: Some(thigh),
        joint_in_parent: Vector3::new(0.0, -420.0, 0.0),
        kind: JointKind::Hinge,
        ranges: vec![r(45.0, 40.0)],
        shape: Shape::Limb {
            length: 400.0,
            radius: 45.0,
        },
        soft_driver: Some(shank),
    });
}

fn definitions(kind: ChainKind) -> Vec<SegDef> {
    let mut defs = Vec::new();
    match kind {
        ChainKind::Leg | ChainKind::TwoLegs => {
            defs.push(SegDef {
                name: "pelvis".into(),
                parent: None,
                joint_in_parent: Vector3::zeros(),
                kind: JointKind::Universal,
                ranges: vec![r(0.0, 8.0), r(0.0, 6.0), r(0.0, 10.0)],
                shape: Shape::Block(Vector3::new(130.0, 60.0, 90.0)),
                soft_driver: None,
            });
            if kind == ChainKind::Leg {
                leg(&mut defs, 0, "", Vector3::new(85.0, -70.0, 20.0));
            } else {
                leg(&mut defs, 0, "L_", Vector3::new(85.0, -70.0, 20.0));
                leg(&mut defs, 0, "R_", Vector3::new(-85.0, -70.0, 20.0));
            }
        }
        ChainKind::Arm => {
            defs.push(SegDef {
                name: "thorax".into(),
                parent: None,
                joint_in_parent: Vector3::zeros(),
                kind: JointKind::Universal,
                ranges: vec![r(0.0, 10.0), r(0.0, 8.0), r(0.0, 15.0)],
                shape: Shape::Block(Vector3::new(150.0, 200.0, 100.0)),
                soft_driver: None,
            });
            defs.push(SegDef {
                name: "upper_arm".into(),
                parent: Some(0),
                joint_in_parent: Vector3::new(180.0, 170.0, 0.0),
                kind: JointKind::Universal,
                ranges: vec![r(30.0, 45.0), r(30.0, 25.0), r(0.0, 25.0)],
                shape: Shape::Limb {
                    length: 300.0,
                    radius: 45.0,
                },
                soft_driver: Some(2),
            });
            defs.push(SegDef {
                name: "forearm".into(),
                parent: Some(1),
                joint_in_parent: Vector3::new(0.0, -300.0, 0.0),
                kind: JointKind::Hinge,
                ranges: vec![r(70.0, 55.0)],
                shape: Shape::Limb {
                    length: 260.0,
                    radius: 35.0,
                },
                soft_driver: Some(2),
            });
        }
    }
    defs
}

/// A smooth random signal in [−1, 1] over the frames (sum of three
/// sinusoids, rescaled so that it reaches both ends).
pub(crate) fn smooth_signal(rng: &mut SplitMix64, frames: usize, rate: f64) -> Vec<f64> {
    let comps: Vec<(f64, f64, f64)> = (0..3)
        .map(|_| {
            (
                rng.uniform(0.3, 1.0),
                rng.uniform(0.15, 1.1),
                rng.uniform(0.0, std::f64::consts::TAU),
            )
        })
        .collect();
    let raw: Vec<f64> = (0..frames)
        .map(|f| {
            let t = f as f64 / rate;
            comps
                .iter()
                .map(|(a, fr, ph)| a * (std::f64::consts::TAU * fr * t + ph).sin())
                .sum()
        })
        .collect();
    let lo = raw.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = raw.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let span = (hi - lo).max(1e-12);
    raw.iter().map(|v| 2.0 * (v - lo) / span - 1.0).collect()
}

fn marker_layout(rng: &mut SplitMix64, shape: Shape, count: usize) -> Vec<Vector3<f64>> {
    match shape {
        Shape::Block(h) => (0..count)
            .map(|k| {
                // Spread over the faces: alternate sides in x and z.
                let sx = if k % 2 == 0 { 1.0 } else { -1.0 };
                let sz = if (k / 2) % 2 == 0 { 1.0 } else { -1.0 };
                Vector3::new(
                    sx * h.x * rng.uniform(0.5, 1.0),
                    h.y * rng.uniform(-1.0, 1.0),
                    sz * h.z * rng.uniform(0.5, 1.0),
                )
            })
            .collect(),
        Shape::Limb { length, radius } => (0..count)
            .map(|k| {
                // Markers spiral around the limb so they are never collinear.
                let a = std::f64::consts::TAU * (k as f64 / count as f64) + rng.uniform(-0.4, 0.4);
                let y = -length * (0.1 + 0.8 * (k as f64 + rng.uniform(0.0, 1.0)) / count as f64);
                let rad = radius * rng.uniform(0.95, 1.1);
                Vector3::new(rad * a.cos(), y, rad * a.sin())
            })
            .collect(),
    }
}

/// Entries of the quadratic basis the soft-tissue field uses (row, column
/// of s̃ = [x y z x² y² z² xy yz zx]).
const FIELD_TERMS: [(usize, usize); 12] = [
    (0, 4),
    (0, 5),
    (1, 3),
    (1, 5),
    (2, 3),
    (2, 4),
    (0, 6),
    (1, 7),
    (2, 8),
    (0, 1),
    (1, 2),
    (0, 0),
];

/// A fixed smooth displacement field over one segment (module docs),
/// normalised to 1 at its largest marker displacement. Shared with
/// `crate::synth::humanoid`.
pub(crate) struct SoftField {
    centre: Vector3<f64>,
    half: f64,
    coef: Vec<f64>,
    sine: Vector3<f64>,
    norm: f64,
}

impl SoftField {
    pub(crate) fn new(rng: &mut SplitMix64, markers: &[Vector3<f64>]) -> SoftField {
        Self::with_support(rng, markers, markers)
    }

    /// The field centred and scaled on `support` (a segment's markers, and
    /// for a segment of 1–2 markers its joint centres too, so the field is
    /// not degenerate), normalised on `markers`.
    pub(crate) fn with_support(
        rng: &mut SplitMix64,
        support: &[Vector3<f64>],
        markers: &[Vector3<f64>],
    ) -> SoftField {
        let centre = support.iter().sum::<Vector3<f64>>() / support.len() as f64;
        let half = support
            .iter()
            .map(|m| (m - centre).norm())
            .fold(0.0, f64::max)
            .max(1e-9);
        let coef = FIELD_TERMS.iter().map(|_| rng.uniform(-1.0, 1.0)).collect();
        let sine = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        );
        let mut f = SoftField {
            centre,
            half,
            coef,
            sine,
            norm: 1.0,
        };
        let largest = markers.iter().map(|m| f.raw(m).norm()).fold(0.0, f64::max);
        f.norm = largest.max(1e-12);
        f
    }

    fn raw(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let q = (p - self.centre) / self.half;
        let s = crate::fit::basis(&q);
        let mut d = Vector3::zeros();
        for (c, &(row, col)) in self.coef.iter().zip(FIELD_TERMS.iter()) {
            d[row] += c * s[col];
        }
        let wave = Vector3::new((2.0 * q.y).sin(), (2.0 * q.z).sin(), (2.0 * q.x).sin());
        d * 0.9 + self.sine.component_mul(&wave) * 0.1
    }

    pub(crate) fn at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.raw(p) / self.norm
    }
}

fn rotation_from(kind: JointKind, angles_deg: &[f64]) -> Matrix3<f64> {
    let a: Vec<f64> = angles_deg.iter().map(|d| d.to_radians()).collect();
    match kind {
        JointKind::Hinge => *Rotation3::from_axis_angle(&Vector3::x_axis(), a[0]).matrix(),
        JointKind::Universal => {
            let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), a[0]);
            let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), a[1]);
            let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), a[2]);
            *(rx * rz * ry).matrix()
        }
    }
}

impl SyntheticChain {
    /// The chain as a body spec for `kinematic::fit_articulated`: one bone
    /// per segment (same names, parents and markers), bone s with joint
    /// model `joint(s)`.
    pub fn body_spec(&self, joint: impl Fn(usize) -> JointModel) -> BodySpec {
        let bones = self
            .segments
            .iter()
            .enumerate()
            .map(|(s, name)| BoneSpec {
                name: name.clone(),
                parent: self.parents[s],
                joint: joint(s),
                markers: self.markers[s]
                    .iter()
                    .map(|l| self.labels.iter().position(|x| x == l).unwrap())
                    .collect(),
            })
            .collect();
        BodySpec {
            bones,
            labels: self.labels.clone(),
        }
    }
}

// Long on purpose: the generator follows the recipe of the module docs
// step by step (bones, markers, motion, soft tissue, noise, gaps).
/// Generate a chain (see the module docs).
pub fn synthetic_chain(options: &ChainOptions) -> Result<SyntheticChain> {
    if options.frames < 2 {
        return Err(Error::invalid(format!(
            "synthetic chain needs at least 2 frames, got {}",
            options.frames
        )));
    }
    if !(options.rate > 0.0 && options.rate.is_finite()) {
        return Err(Error::invalid(format!(
            "synthetic chain rate must be positive, got {}",
            options.rate
        )));
    }
    if !(options.soft_tissue_mm >= 0.0 && options.noise_mm >= 0.0) {
        return Err(Error::invalid(
            "soft_tissue_mm and noise must be non-negative",
        ));
    }
    if let Some(m) = options.markers_per_segment {
        if !(3..=64).contains(&m) {
            return Err(Error::invalid(format!(
                "markers_per_segment must be in 3..=64, got {m}"
            )));
        }
    }
    let nf = options.frames;
    let mut rng = SplitMix64::new(options.seed);
    let defs = definitions(options.kind);
    let ns = defs.len();
    // At most 8 markers a segment when the count is random.
    let most = ns * options.markers_per_segment.unwrap_or(8);
    super::check_size("synthetic chain", nf, most)?;

    // Markers (anatomical frames) and soft-tissue fields.
    let mut local: Vec<Vec<Vector3<f64>>> = Vec::with_capacity(ns);
    let mut fields: Vec<Option<SoftField>> = Vec::with_capacity(ns);
    for d in &defs {
        let count = options
            .markers_per_segment
            .unwrap_or_else(|| rng.range_inclusive(4, 8));
        let m = marker_layout(&mut rng, d.shape, count);
        fields.push(d.soft_driver.map(|_| SoftField::new(&mut rng, &m)));
        local.push(m);
    }

    // Joint angles per segment, per frame.
    let angles: Vec<Vec<Vec<f64>>> = defs
        .iter()
        .map(|d| {
            d.ranges
                .iter()
                .map(|rg| {
                    smooth_signal(&mut rng, nf, options.rate)
                        .iter()
                        .map(|s| rg.centre + rg.amplitude * s)
                        .collect()
                })
                .collect()
        })
        .collect();

    // Root translation: a slow walk with some sway.
    let sway: Vec<Vec<f64>> = (0..3)
        .map(|_| smooth_signal(&mut rng, nf, options.rate))
        .collect();

    let mut motions: Vec<RigidMotion> = (0..ns)
        .map(|_| RigidMotion {
            rotations: Vec::with_capacity(nf),
            translations: Vec::with_capacity(nf),
            valid: vec![true; nf],
        })
        .collect();
    for f in 0..nf {
        for (s, d) in defs.iter().enumerate() {
            let a: Vec<f64> = angles[s].iter().map(|v| v[f]).collect();
            let rel = rotation_from(d.kind, &a);
            let (rot, trans) = match d.parent {
                None => {
                    let t = f as f64 / options.rate;
                    let tr = Vector3::new(
                        300.0 * t + 40.0 * sway[0][f],
                        950.0 + 30.0 * sway[1][f],
                        60.0 * sway[2][f],
                    );
                    (rel, tr)
                }
                Some(p) => {
                    let (rp, tp) = (motions[p].rotations[f], motions[p].translations[f]);
                    (rp * rel, rp * d.joint_in_parent + tp)
                }
            };
            motions[s].rotations.push(rot);
            motions[s].translations.push(trans);
        }
    }

    // Marker trajectories.
    let total: usize = local.iter().map(|m| m.len()).sum();
    let mut positions = Positions::missing(nf, total);
    let mut labels = Vec::with_capacity(total);
    let mut markers = Vec::with_capacity(ns);
    for (s, d) in defs.iter().enumerate() {
        let names: Vec<String> = (0..local[s].len())
            .map(|k| format!("{}_M{:02}", d.name, k + 1))
            .collect();
        labels.extend(names.iter().cloned());
        markers.push(names);
    }
    #[allow(clippy::needless_range_loop)] // f indexes several per-frame arrays
    for f in 0..nf {
        let mut col = 0;
        for (s, d) in defs.iter().enumerate() {
            let g = d.soft_driver.map_or(0.0, |h| {
                let rg = defs[h].ranges[0];
                let lo = rg.centre - rg.amplitude;
                ((angles[h][0][f] - lo) / (2.0 * rg.amplitude)).clamp(0.0, 1.0)
            });
            for p in &local[s] {
                let mut q = *p;
                if let Some(field) = &fields[s] {
                    q += field.at(p) * (options.soft_tissue_mm * g);
                }
                let mut w = motions[s].apply(f, &q);
                if options.noise_mm > 0.0 {
                    w += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * options.noise_mm;
                }
                positions.set(f, col, Some(w));
                col += 1;
            }
        }
    }

    let joints = defs
        .iter()
        .enumerate()
        .filter_map(|(s, d)| d.parent.map(|p| (s, p, d)))
        .map(|(s, p, d)| {
            let centre_world = (0..nf)
                .map(|f| motions[s].translations[f])
                .collect::<Vec<_>>();
            let hinge = d.kind == JointKind::Hinge;
            TrueJoint {
                parent: defs[p].name.clone(),
                child: d.name.clone(),
                kind: d.kind,
                centre_parent: d.joint_in_parent,
                centre_child: Vector3::zeros(),
                axis_parent: hinge.then(Vector3::x),
                axis_child: hinge.then(Vector3::x),
                centre_world,
                axis_world: hinge.then(|| {
                    (0..nf)
                        .map(|f| motions[s].rotations[f] * Vector3::x())
                        .collect()
                }),
            }
        })
        .collect();

    Ok(SyntheticChain {
        positions,
        labels,
        segments: defs.iter().map(|d| d.name.clone()).collect(),
        parents: defs.iter().map(|d| d.parent).collect(),
        markers,
        motions,
        joints,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_is_consistent_and_deterministic() {
        let o = ChainOptions {
            frames: 50,
            ..Default::default()
        };
        let a = synthetic_chain(&o).unwrap();
        let b = synthetic_chain(&o).unwrap();
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.segments, vec!["pelvis", "thigh", "shank"]);
        for m in &a.markers {
            assert!((4..=8).contains(&m.len()));
        }
        // Without soft tissue and noise the joint centre is fixed in both.
        for j in &a.joints {
            let p = a.segments.iter().position(|s| *s == j.parent).unwrap();
            let c = a.segments.iter().position(|s| *s == j.child).unwrap();
            for f in 0..50 {
                let wp = a.motions[p].apply(f, &j.centre_parent);
                let wc = a.motions[c].apply(f, &j.centre_child);
                assert!((wp - wc).norm() < 1e-9);
                assert!((wp - j.centre_world[f]).norm() < 1e-9);
            }
        }
        let c = synthetic_chain(&ChainOptions { seed: 2, ..o }).unwrap();
        assert_ne!(a.positions, c.positions);
    }

    #[test]
    fn soft_tissue_amplitude_is_bounded() {
        let o = ChainOptions {
            frames: 200,
            soft_tissue_mm: 15.0,
            ..Default::default()
        };
        let soft = synthetic_chain(&o).unwrap();
        let rigid = synthetic_chain(&ChainOptions {
            soft_tissue_mm: 0.0,
            ..o
        })
        .unwrap();
        let mut largest: f64 = 0.0;
        for f in 0..200 {
            for p in 0..soft.positions.markers() {
                let d = soft.positions.get(f, p).unwrap() - rigid.positions.get(f, p).unwrap();
                largest = largest.max(d.norm());
            }
        }
        assert!(
            largest <= 15.0 + 1e-9 && largest > 10.0,
            "largest {largest}"
        );
    }
}
