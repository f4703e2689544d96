//! Parameters of the articulated fit: their layout (which column of the
//! per-frame and shared blocks each one is), the state and how a step is
//! applied to it.
//!
//! Per frame i (eliminated by Schur): the root's translation (3) and
//! rotation increment (3), then each joint's dofs in bone order —
//! spherical 3 (q ← q·exp(δ), δ in the bone's frame), hinge 1 (θ),
//! hinge2 2 (θ1, θ2). Shared: each non-root bone's offset (3, its joint
//! centre in the parent's frame), every marker's offset in its bone's
//! frame (3), and each hinge's axis (2: a ← exp(B δ) a, B a tangent basis
//! of a). A hinge2's second axis stays where the initialisation put it.
//!
//! **Joint laxity** (optional, `Layout::with_laxity`): every hinge and
//! hinge2 joint (knees, elbows) also has a per-frame translation d_b(i) of
//! its centre in the parent's frame (3 more frame columns after its
//! rotation dofs), p_b =
//! p_parent + R_parent (o_b + d_b), held toward 0 by the linear per-frame
//! prior rows w·d_b (`Layout::laxity_weight`): an elastic joint in place
//! of the ideal one (the "knee joint stiffness" of Richard, Cappozzo &
//! Dumas 2016 in multi-body kinematic optimisation, here isotropic and
//! translational). w → ∞ is the ideal joint; w → 0 frees the joint's
//! centre (the bone still turns about its hinge axes relative to its
//! parent, but its centre follows its own markers). Spherical
//! joints stay ideal: a ball and socket (hip, glenohumeral) turns about a
//! fixed centre, while a hinge is the simplification of condyles that
//! roll and glide, whose instantaneous centre moves with flexion. Measured
//! on the bone pins with the laxity on every joint too (`docs/bonepins.md`,
//! "Joint laxity"): the shoulders' ideal joints were better.
//!
//! **Centre translation with flexion** (optional,
//! `Layout::with_flexion_translation`): a hinge / hinge2 joint's centre
//! moves with its flexion angle θ, o_b(θ) = o_b + A_b1 θ + A_b2 θ² (A_b1,
//! A_b2 shared 3-vectors in the parent's frame, 6 joint columns), as the
//! knee of OpenSim's gait models translates the tibia by functions of the
//! knee angle (after Yamaguchi & Zajac 1989: the condyles roll and glide,
//! so the instantaneous centre moves). Unlike the laxity above it is one
//! path for the whole take, not a per-frame freedom. A ridge prior on A
//! (`fit`) keeps it at 0 where the flexion range does not determine it.
//!
//! Column order of the shared block: every bone's offset and axis first
//! (columns 0..n_joint, "joint columns"), then the marker offsets grouped
//! by bone with the bones in depth-first preorder, so that every
//! subtree's markers are one contiguous range (the sparse Schur
//! elimination of `problem` writes them as blocks).

use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};

/// A bone's joint as the solver parametrises it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Root,
    Spherical,
    Hinge,
    Hinge2,
}

impl Kind {
    pub fn frame_dofs(self) -> usize {
        match self {
            Kind::Root => 6,
            Kind::Spherical => 3,
            Kind::Hinge => 1,
            Kind::Hinge2 => 2,
        }
    }
    pub fn has_axis(self) -> bool {
        matches!(self, Kind::Hinge | Kind::Hinge2)
    }
}

/// Columns of one bone's parameters.
#[derive(Clone, Debug)]
pub struct BoneLayout {
    pub kind: Kind,
    pub parent: Option<usize>,
    /// First per-frame column.
    pub frame_col: usize,
    /// First shared column of the offset (non-root bones).
    pub offset_col: Option<usize>,
    /// First shared column of the hinge axis (2 columns).
    pub axis_col: Option<usize>,
    /// First per-frame column of the joint's laxity translation (3
    /// columns, after the rotation dofs; module docs, "Joint laxity").
    pub lax_col: Option<usize>,
    /// First shared column of the centre's path with flexion, A_b1 then
    /// A_b2 (6 joint columns; module docs, "Centre translation with
    /// flexion").
    pub flex_col: Option<usize>,
}

impl BoneLayout {
    /// Per-frame columns of this bone: its joint's dofs and its laxity.
    pub fn frame_dofs(&self) -> usize {
        self.kind.frame_dofs() + 3 * self.lax_col.is_some() as usize
    }
}

/// Every column of the problem.
#[derive(Clone, Debug)]
pub struct Layout {
    pub bones: Vec<BoneLayout>,
    /// Per attached marker: its bone, its column in the take, the first
    /// shared column of its offset.
    pub marker_bone: Vec<usize>,
    pub marker_column: Vec<usize>,
    pub marker_col: Vec<usize>,
    /// Per-frame block size N and shared size ns.
    pub n_frame: usize,
    pub n_shared: usize,
    /// Shared columns of the bone offsets and hinge axes: 0..n_joint (the
    /// marker offsets follow).
    pub n_joint: usize,
    /// Weight w of the laxity prior rows w·d_b (0 without laxity).
    pub laxity_weight: f64,
}

impl Layout {
    pub fn new(kinds: &[Kind], parents: &[Option<usize>], markers: &[(usize, usize)]) -> Layout {
        Layout::build(kinds, parents, markers, None, false)
    }

    /// The same bones and markers with every hinge and hinge2 joint's
    /// centre moving with its flexion (module docs, "Centre translation
    /// with flexion"), and the laxity of `self`.
    pub fn with_flexion_translation(&self) -> Layout {
        let (kinds, parents, markers) = self.parts();
        let lax = self.lax().then_some(self.laxity_weight);
        Layout::build(&kinds, &parents, &markers, lax, true)
    }

    /// Whether any joint centre moves with its flexion.
    pub fn flexes(&self) -> bool {
        self.bones.iter().any(|b| b.flex_col.is_some())
    }

    /// The joint kinds, parents and (bone, column) of every marker.
    #[allow(clippy::type_complexity)]
    fn parts(&self) -> (Vec<Kind>, Vec<Option<usize>>, Vec<(usize, usize)>) {
        let kinds = self.bones.iter().map(|b| b.kind).collect();
        let parents = self.bones.iter().map(|b| b.parent).collect();
        let markers = self
            .marker_bone
            .iter()
            .copied()
            .zip(self.marker_column.iter().copied())
            .collect();
        (kinds, parents, markers)
    }

    /// The same bones and markers with every hinge and hinge2 joint lax,
    /// its prior of weight `weight` (module docs, "Joint laxity").
    pub fn with_laxity(&self, weight: f64) -> Layout {
        let (kinds, parents, markers) = self.parts();
        Layout::build(&kinds, &parents, &markers, Some(weight), self.flexes())
    }

    /// Whether any joint is lax.
    pub fn lax(&self) -> bool {
        self.bones.iter().any(|b| b.lax_col.is_some())
    }

    fn build(
        kinds: &[Kind],
        parents: &[Option<usize>],
        markers: &[(usize, usize)],
        laxity: Option<f64>,
        flexion: bool,
    ) -> Layout {
        let (mut nf, mut ns) = (0, 0);
        let mut bones = Vec::with_capacity(kinds.len());
        for (b, &kind) in kinds.iter().enumerate() {
            let frame_col = nf;
            nf += kind.frame_dofs();
            let lax_col = (laxity.is_some() && kind.has_axis()).then(|| {
                nf += 3;
                nf - 3
            });
            let offset_col = parents[b].map(|_| {
                ns += 3;
                ns - 3
            });
            let axis_col = kind.has_axis().then(|| {
                ns += 2;
                ns - 2
            });
            let flex_col = (flexion && kind.has_axis()).then(|| {
                ns += 6;
                ns - 6
            });
            bones.push(BoneLayout {
                kind,
                parent: parents[b],
                frame_col,
                offset_col,
                axis_col,
                lax_col,
                flex_col,
            });
        }
        // Marker columns grouped by bone, bones in depth-first preorder
        // (then marker order): every subtree's markers are one contiguous
        // range of the shared block, which the sparse elimination
        // (`problem`) relies on.
        let n_joint = ns;
        let mut marker_col = vec![0; markers.len()];
        for b in preorder(parents) {
            for (k, m) in markers.iter().enumerate() {
                if m.0 == b {
                    marker_col[k] = ns;
                    ns += 3;
                }
            }
        }
        Layout {
            bones,
            marker_bone: markers.iter().map(|m| m.0).collect(),
            marker_column: markers.iter().map(|m| m.1).collect(),
            marker_col,
            n_frame: nf,
            n_shared: ns,
            n_joint,
            laxity_weight: laxity.unwrap_or(0.0),
        }
    }
}

/// The bones in depth-first preorder from the roots (children in index
/// order): every subtree is a contiguous run.
pub fn preorder(parents: &[Option<usize>]) -> Vec<usize> {
    let mut out = Vec::with_capacity(parents.len());
    let mut stack: Vec<usize> = (0..parents.len())
        .rev()
        .filter(|&b| parents[b].is_none())
        .collect();
    while let Some(b) = stack.pop() {
        out.push(b);
        stack.extend((0..parents.len()).rev().filter(|&c| parents[c] == Some(b)));
    }
    out
}

/// Constant parameters.
#[derive(Clone, Debug)]
pub struct Shared {
    pub offsets: Vec<Vector3<f64>>,
    pub markers: Vec<Vector3<f64>>,
    /// Hinge axis / hinge2 flexion axis per bone (unused for others).
    pub axes: Vec<Unit<Vector3<f64>>>,
    /// Hinge2 second axis per bone (fixed).
    pub seconds: Vec<Unit<Vector3<f64>>>,
    /// Per bone, the centre's path with flexion [A_b1, A_b2] (module
    /// docs); zero, and unused, where the joint has no `flex_col`.
    pub flexion: Vec<[Vector3<f64>; 2]>,
}

impl Shared {
    /// Bone b's offset from its parent's origin at flexion angle θ (module
    /// docs, "Centre translation with flexion").
    pub fn offset_at(&self, l: &Layout, b: usize, theta: f64) -> Vector3<f64> {
        match l.bones[b].flex_col {
            Some(_) => {
                let [a1, a2] = self.flexion[b];
                self.offsets[b] + a1 * theta + a2 * (theta * theta)
            }
            None => self.offsets[b],
        }
    }
}

/// Per-frame parameters, `[i * bones + b]`.
#[derive(Clone, Debug)]
pub struct Frames {
    pub bones: usize,
    pub quats: Vec<UnitQuaternion<f64>>,
    pub angles: Vec<[f64; 2]>,
    pub root: Vec<Vector3<f64>>,
    /// Joint laxity translations d_b(i) in the parent's frame, `[i * bones
    /// + b]`; empty without laxity (module docs, "Joint laxity").
    pub lax: Vec<Vector3<f64>>,
}

impl Frames {
    /// Bone b's laxity translation at frame i (zero without laxity).
    pub fn lax_at(&self, i: usize, b: usize) -> Vector3<f64> {
        self.lax
            .get(i * self.bones + b)
            .copied()
            .unwrap_or_else(Vector3::zeros)
    }
}

#[derive(Clone, Debug)]
pub struct BodyState {
    pub frames: Frames,
    pub shared: Shared,
}

/// A deterministic orthonormal tangent basis (3×2 as two columns) of a.
pub fn tangent_basis(a: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let k = a.iamin();
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    let b1 = a.cross(&e).normalize();
    (b1, a.cross(&b1))
}

/// Bone b's local rotation at frame i.
pub fn local_rotation(l: &Layout, x: &BodyState, i: usize, b: usize) -> Matrix3<f64> {
    let k = i * x.frames.bones + b;
    match l.bones[b].kind {
        Kind::Root | Kind::Spherical => *x.frames.quats[k].to_rotation_matrix().matrix(),
        Kind::Hinge => rot(&x.shared.axes[b], x.frames.angles[k][0]),
        Kind::Hinge2 => {
            rot(&x.shared.axes[b], x.frames.angles[k][0])
                * rot(&x.shared.seconds[b], x.frames.angles[k][1])
        }
    }
}

pub fn rot(a: &Unit<Vector3<f64>>, angle: f64) -> Matrix3<f64> {
    *nalgebra::Rotation3::from_axis_angle(a, angle).matrix()
}

/// x ⊞ δ: `df` the per-frame steps (frames × N), `ds` the shared step.
pub fn apply_step(l: &Layout, x: &BodyState, df: &[f64], ds: &[f64]) -> BodyState {
    let mut y = x.clone();
    let nb = l.bones.len();
    for (i, d) in df.chunks(l.n_frame).enumerate() {
        for (b, bl) in l.bones.iter().enumerate() {
            let c = bl.frame_col;
            let k = i * nb + b;
            match bl.kind {
                Kind::Root => {
                    y.frames.root[i] += Vector3::new(d[c], d[c + 1], d[c + 2]);
                    let w = Vector3::new(d[c + 3], d[c + 4], d[c + 5]);
                    y.frames.quats[k] = x.frames.quats[k] * UnitQuaternion::from_scaled_axis(w);
                }
                Kind::Spherical => {
                    let w = Vector3::new(d[c], d[c + 1], d[c + 2]);
                    y.frames.quats[k] = x.frames.quats[k] * UnitQuaternion::from_scaled_axis(w);
                }
                Kind::Hinge => y.frames.angles[k][0] += d[c],
                Kind::Hinge2 => {
                    y.frames.angles[k][0] += d[c];
                    y.frames.angles[k][1] += d[c + 1];
                }
            }
            if let Some(c) = bl.lax_col {
                y.frames.lax[k] += Vector3::new(d[c], d[c + 1], d[c + 2]);
            }
        }
    }
    for (b, bl) in l.bones.iter().enumerate() {
        if let Some(c) = bl.offset_col {
            y.shared.offsets[b] += Vector3::new(ds[c], ds[c + 1], ds[c + 2]);
        }
        if let Some(c) = bl.flex_col {
            for (j, a) in y.shared.flexion[b].iter_mut().enumerate() {
                *a += Vector3::new(ds[c + 3 * j], ds[c + 3 * j + 1], ds[c + 3 * j + 2]);
            }
        }
        if let Some(c) = bl.axis_col {
            let (b1, b2) = tangent_basis(&x.shared.axes[b]);
            let w = b1 * ds[c] + b2 * ds[c + 1];
            y.shared.axes[b] = UnitQuaternion::from_scaled_axis(w) * x.shared.axes[b];
        }
    }
    for (k, &c) in l.marker_col.iter().enumerate() {
        y.shared.markers[k] += Vector3::new(ds[c], ds[c + 1], ds[c + 2]);
    }
    y
}
