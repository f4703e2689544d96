//! Bind Character (#15): carry the fitted soft tissue onto any mesh.
//!
//! The quadratic model is a field over each segment's local frame
//! (`field`), so it can be evaluated at any vertex. A mesh given in world
//! coordinates at a rest frame r, with per-vertex segment weights w_s
//! (rows sum to 1, or all 0 for a vertex that is not deformed), becomes:
//!
//! * **basis** b (armature rest space): with A_s,i = pose_i(bone_s) ·
//!   rest(bone_s)⁻¹ (bone_s the rig bone carrying segment s's mesh,
//!   `crate::rig`), b = (Σ_s w_s A_s,r)⁻¹ v, so that linear-blend skinning
//!   at frame r gives v back;
//! * **exact keys**, one per coefficient and segment (Γ33 included, value
//!   Γ33 − 1, so that values stay linear under the volume constraint):
//!   offset_k(v) = w_s(v) · a_s(v) · R_T,s φ_k(x_s(v)), value c_ik −
//!   c_rigid,k, with T_s = rest(bone_s) · offset_s the segment's local
//!   frame at rest (rotation R_T,s) and x_s(v) = T_s⁻¹ b its local point;
//! * or **compressed keys** (`compress`): per segment the principal
//!   components of those keys' per-frame displacement, keeping `energy`.
//!
//! At frame i the character is Σ_s w_s A_s,i (b + Σ_k values_ik offset_k)
//! (`Bound::evaluate`: shape keys, then the armature). For a vertex of one
//! segment s this is R_i [Γ_i Ω_i Λ_i] s̃(x) + t_i exactly when a_s = 1 (the
//! model at x = M_s,r⁻¹ v, M the segment's rigid motion: A_s,i T_s = M_s,i),
//! so a vertex placed at a rest-shape marker (M_s,r s_j) follows the core's
//! reconstruction of that marker. Blended vertices carry each segment's
//! displacement with the blended transform, as shape keys before an
//! armature modifier do.
//!
//! **Far field** (`attenuate`): a_s(v) = falloff outside the markers' box ·
//! min(1, L_s / max_i |d_s,i|), so that no vertex moves more than the
//! largest marker displacement L_s of its segments (exact keys; compressed
//! keys within their residual). Measured (`tests/bind.rs`, synthetic leg,
//! 15 mm soft tissue, L = 0.27 / 2.90 / 7.93 mm for pelvis / thigh / shank;
//! per segment a cylinder of 1.5× the markers' radius and twice their
//! length): unattenuated the largest vertex displacement reaches 3.66 L_s,
//! attenuated 1.000 L_s, with the marker vertices still exact (8e-16 of
//! the capture size). Compressed keys approximate the attenuated field, so
//! they may pass L_s by their residual: 1.011 L_s at energy 0.99 and 0.9,
//! 1.003 L_s at 0.999 on the same mesh (`tests/python/test_bind.py` setup).
//!
//! **Body rigs** (`fit_body(method="body")`): the same code binds to the
//! whole-body fit with its bones as the segments (`rig_build::body_soft`:
//! a deforming bone is a `SegmentFit` in its local marker frame whose
//! model is the rigid body plus the bone's soft tissue; the others are
//! rigid, and a bone with no markers, having no mesh, is carried by its
//! rig bone). Measured on the same leg fitted that way (`tests/bind.rs`,
//! 19 Dec 2026): marker vertices follow the body model within 7.7e-16 of
//! the capture size; L = 0.79 / 3.47 / 4.76 mm, unattenuated 3.84 L_s,
//! attenuated 1.000 L_s; energy 0.99 keeps 7 / 4 / 2 keys (residual
//! 9.0e-3 / 9.2e-3 / 4.5e-3).
//!
//! Speed (`scripts/bench_bind.py`): a 50,000-vertex mesh on the CMU 01_01
//! body (2,751 frames, 11 segments) binds in 1.9–2.5 s (compressed, 44
//! keys) and 1.6–2.5 s (exact, 198 keys) on 2 cores shared with a load
//! average of 10; 2.4 s on one thread (16 Dec 2026, without the heat map,
//! then a second call). With the heat map inside (18 Dec 2026, 20,000
//! vertices, one thread, back to back): compressed 0.84–0.91 s against
//! 0.37–0.47 s for `bind` plus 0.45–0.47 s for the separate
//! `max_displacement` before (the same scan, moved), exact 0.54–0.71 s
//! against 0.40–0.44 s plus a scan of its own before.
//!
//! Cost: the clamp needs max_i |d_s,i(v)| over every frame, evaluated as
//! blocked matrix products (`field::frame_max`) in parallel. The heat map
//! (`Bound::peak`, `Bound::max_displacement`: each vertex's largest
//! displacement over the take, the keys as made) is computed once, inside
//! `bind`: a one-segment vertex with exact keys takes a_s times its clamp
//! peak (weight 1, rotations keep lengths: no second scan); every other
//! weighted vertex (blended, or compressed keys) one frame scan of its
//! segments' keys, which have few columns (44 for 11 segments on CMU
//! 01_01) against the 18 per segment of the clamp scan. Splitting the clamp
//! scan by displacement component (each φ_k has one non-zero component:
//! 18 multiply-adds per frame and point instead of 54) was tried on 18 Dec
//! 2026 and was 2.3× slower (20,000 vertices on CMU 01_01, one thread: exact
//! bind 1.88 s against 0.81 s): with inner dimensions of 5–7 nalgebra's
//! blocked product is bound by its per-tile overhead, not the multiply-adds.

pub mod attenuate;
pub mod compress;
pub mod field;

use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, Vector3};
use rayon::prelude::*;

use crate::body::Body;
use crate::error::{Error, Result};
use crate::fit::COEFFICIENT_NAMES;
use crate::rig::Rig;
use attenuate::Extent;
use field::{deformable, deviations, field_matrix, frame_max, marker_limit, BLOCK};

/// How keys are made.
#[derive(Clone, Debug)]
pub struct BindOptions {
    /// Principal components per segment instead of the 18 exact keys.
    pub compress: bool,
    /// Share of the displacement energy the compressed keys keep, in (0, 1].
    pub energy: f64,
    /// The far-field rule (`attenuate`).
    pub attenuate: bool,
}

impl Default for BindOptions {
    fn default() -> Self {
        BindOptions {
            compress: true,
            energy: 0.99,
            attenuate: true,
        }
    }
}

/// Weights rows must sum to 1 within this (then they are renormalised, as
/// Blender's armature modifier does).
pub const WEIGHT_SUM_TOLERANCE: f64 = 1e-4;

/// One segment's part of a binding.
#[derive(Clone, Debug)]
pub struct SegmentBinding {
    pub name: String,
    /// Rig bone carrying the segment.
    pub bone: usize,
    /// Vertices with a positive weight for this segment, ascending.
    pub region: Vec<u32>,
    /// Key names, `"<segment>:<coefficient>"` or `"<segment>:pcNN"`.
    pub key_names: Vec<String>,
    /// K_s × 3n: each key's rest-space offsets over the region (column
    /// 3p + c for region vertex p).
    pub offsets: DMatrix<f64>,
    /// F × K_s: the keys' values per frame.
    pub values: DMatrix<f64>,
    /// Relative energy the compressed keys leave out (0 for exact keys).
    pub residual: f64,
    /// Largest model displacement of the segment's markers over the take.
    pub limit: f64,
    /// a_s per region vertex (1 without the far-field rule).
    pub attenuation: Vec<f64>,
    /// Per region vertex, a_s · max_i |d_s,i|: the largest displacement of
    /// the segment's exact field there, attenuated, at weight 1.
    pub peaks: Vec<f64>,
}

/// A mesh bound to a fitted body (module docs).
#[derive(Clone, Debug)]
pub struct Bound {
    pub segments: Vec<SegmentBinding>,
    /// Rest-space vertices.
    pub basis: Vec<Vector3<f64>>,
    /// Per vertex (segment, weight), weights summing to 1; empty: not deformed.
    pub influences: Vec<Vec<(usize, f64)>>,
    pub rest_frame: usize,
    pub frames: usize,
    /// The rig's bones (no meshes): rest and pose of every bone.
    pub rig: Rig,
    /// Per vertex, the largest |displacement| over the take (rest space,
    /// the keys as made): `max_displacement`, computed by `bind`.
    pub peak: Vec<f64>,
}

/// Validate the weights (finite, ≥ 0, rows summing to 1 or all 0) and
/// return them sparse and renormalised.
fn influences(weights: &[f64], nv: usize, ns: usize) -> Result<Vec<Vec<(usize, f64)>>> {
    if weights.len() != nv * ns {
        return Err(Error::invalid(format!(
            "weights: expected {nv} × {ns} values (vertices × segments), got {}",
            weights.len()
        )));
    }
    let mut out = Vec::with_capacity(nv);
    for v in 0..nv {
        let row = &weights[v * ns..(v + 1) * ns];
        if let Some(s) = row.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(Error::invalid(format!(
                "weights: vertex {v}, segment {s}: {} is not a finite non-negative weight",
                row[s]
            )));
        }
        let sum: f64 = row.iter().sum();
        if sum == 0.0 {
            out.push(Vec::new());
            continue;
        }
        if (sum - 1.0).abs() > WEIGHT_SUM_TOLERANCE {
            return Err(Error::invalid(format!(
                "weights: row {v} sums to {sum}, expected 1 (or all 0 for a vertex that is not deformed)"
            )));
        }
        out.push(
            row.iter()
                .enumerate()
                .filter(|(_, w)| **w > 0.0)
                .map(|(s, w)| (s, w / sum))
                .collect(),
        );
    }
    Ok(out)
}

/// Per segment: (rig bone, T_s = rest · offset). A segment without a mesh
/// (a body rig's bone with no markers, `rig_build::body_soft`: rigid, no
/// keys) is carried by the bone of its name, T_s its rest frame.
fn segment_frames(body: &Body, rig: &Rig) -> Result<Vec<(usize, Isometry3<f64>)>> {
    if rig.frames != body.frames() {
        return Err(Error::invalid(format!(
            "rig has {} frames, body {}",
            rig.frames,
            body.frames()
        )));
    }
    body.segments
        .iter()
        .map(|(name, fit)| {
            if let Some(mesh) = rig.meshes.iter().find(|m| &m.name == name) {
                return Ok((mesh.bone, rig.bones[mesh.bone].rest * mesh.offset));
            }
            match rig.bones.iter().position(|b| &b.name == name) {
                Some(b) if fit.rest_shape.is_empty() => Ok((b, rig.bones[b].rest)),
                _ => Err(Error::invalid(format!(
                    "rig has no mesh for segment {name:?}"
                ))),
            }
        })
        .collect()
}

/// A_s,i = pose_i · rest⁻¹ of a bone.
fn skin_matrix(rig: &Rig, bone: usize, i: usize) -> Isometry3<f64> {
    let b = &rig.bones[bone];
    b.pose[i] * b.rest.inverse()
}

/// Linear part and translation of Σ_s w_s A_s,i.
fn blend(
    rig: &Rig,
    bones: &[usize],
    inf: &[(usize, f64)],
    i: usize,
) -> (Matrix3<f64>, Vector3<f64>) {
    let mut l = Matrix3::zeros();
    let mut t = Vector3::zeros();
    for &(s, w) in inf {
        let a = skin_matrix(rig, bones[s], i);
        l += a.rotation.to_rotation_matrix().matrix() * w;
        t += a.translation.vector * w;
    }
    (l, t)
}

/// b = (Σ_s w_s A_s,r)⁻¹ v for every vertex (v itself when not deformed).
fn rest_basis(
    rig: &Rig,
    bones: &[usize],
    vertices: &[Vector3<f64>],
    inf: &[Vec<(usize, f64)>],
    r: usize,
) -> Result<Vec<Vector3<f64>>> {
    vertices
        .par_iter()
        .zip(inf)
        .enumerate()
        .map(|(v, (p, inf))| {
            if inf.is_empty() {
                return Ok(*p);
            }
            let (l, t) = blend(rig, bones, inf, r);
            l.try_inverse().map(|li| li * (p - t)).ok_or_else(|| {
                Error::invalid(format!(
                    "weights: vertex {v}: the blend of its segments' transforms at the rest frame is singular"
                ))
            })
        })
        .collect()
}

/// Fail when no vertex lies within one extent radius of any segment's
/// markers, naming the nearest.
fn check_near(
    body: &Body,
    frames: &[(usize, Isometry3<f64>)],
    basis: &[Vector3<f64>],
) -> Result<()> {
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for (s, (_, fit)) in body.segments.iter().enumerate() {
        let e = Extent::of(fit);
        let inv = frames[s].1.inverse();
        for (v, b) in basis.iter().enumerate() {
            let rel = e.outside(&(inv * Point3::from(*b)).coords) / e.radius;
            if rel < 1.0 {
                return Ok(());
            }
            if rel < best.0 {
                best = (rel, s, v);
            }
        }
    }
    let (rel, s, v) = best;
    Err(Error::invalid(format!(
        "vertices: no vertex lies within reach of any segment (the nearest, vertex {v}, is {:.2} extent radii outside segment {:?}'s markers; place the mesh over the rig at the rest frame)",
        rel, body.segments[s].0
    )))
}

/// Keys of one segment (module docs); `region` non-empty.
fn segment_keys(
    body: &Body,
    s: usize,
    frame: &Isometry3<f64>,
    basis: &[Vector3<f64>],
    inf: &[Vec<(usize, f64)>],
    region: &[u32],
    options: &BindOptions,
) -> SegmentBinding {
    let (name, fit) = &body.segments[s];
    let dev = deviations(fit);
    let limit = marker_limit(fit, &dev);
    let nf = dev.nrows();
    let bone = 0;
    let empty = |attenuation: Vec<f64>| SegmentBinding {
        name: name.clone(),
        bone,
        region: region.to_vec(),
        key_names: Vec::new(),
        offsets: DMatrix::zeros(0, 3 * region.len()),
        values: DMatrix::zeros(nf, 0),
        residual: 0.0,
        limit,
        peaks: vec![0.0; attenuation.len()],
        attenuation,
    };
    if region.is_empty() || !deformable(fit) {
        return empty(vec![1.0; region.len()]);
    }
    let inv = frame.inverse();
    let local: Vec<Vector3<f64>> = region
        .iter()
        .map(|&v| (inv * Point3::from(basis[v as usize])).coords)
        .collect();
    let (a, peaks) = if options.attenuate {
        let e = Extent::of(fit);
        let fall: Vec<f64> = local.iter().map(|x| e.falloff(x)).collect();
        let (a, m) = attenuate::factors(fit, &dev, limit, &local, &fall);
        let peaks = a.iter().zip(&m).map(|(a, m)| a * m).collect();
        (a, peaks)
    } else {
        let all: Vec<usize> = (0..local.len()).collect();
        (
            vec![1.0; local.len()],
            attenuate::peaks_at(fit, &dev, &local, &all),
        )
    };
    let weight = |p: usize| {
        inf[region[p] as usize]
            .iter()
            .find(|(t, _)| *t == s)
            .map_or(0.0, |(_, w)| *w)
    };
    let rot = frame.rotation;
    let exact = field_matrix(fit, &local, |p, phi| rot * phi * (weight(p) * a[p]));
    let (offsets, values, residual, key_names) = if options.compress {
        let c = compress::compress(&exact, &dev, options.energy);
        let names = (0..c.values.ncols())
            .map(|j| format!("{name}:pc{:02}", j + 1))
            .collect();
        (c.offsets, c.values, c.residual, names)
    } else {
        let names = COEFFICIENT_NAMES
            .iter()
            .map(|c| format!("{name}:{c}"))
            .collect();
        (exact, dev, 0.0, names)
    };
    SegmentBinding {
        key_names,
        offsets,
        values,
        residual,
        attenuation: a,
        peaks,
        ..empty(Vec::new())
    }
}

/// Per vertex, the largest |Σ_s displacement| over the take (`Bound::peak`):
/// for a one-segment vertex with exact keys the segment's own peak
/// (`SegmentBinding::peaks`, weight 1, rotations keep lengths), for every
/// other weighted vertex the frame scan of its segments' keys
/// (`field::frame_max`, blocks of `BLOCK` vertices in parallel).
fn vertex_peaks(
    segments: &[SegmentBinding],
    inf: &[Vec<(usize, f64)>],
    frames: usize,
    exact: bool,
) -> Vec<f64> {
    let mut peak = vec![0.0; inf.len()];
    if exact {
        for seg in segments {
            for (p, &v) in seg.region.iter().enumerate() {
                if inf[v as usize].len() == 1 {
                    peak[v as usize] = seg.peaks[p];
                }
            }
        }
    }
    let need: Vec<u32> = (0..inf.len())
        .filter(|&v| match inf[v].len() {
            0 => false,
            1 => !exact,
            _ => true,
        })
        .map(|v| v as u32)
        .collect();
    let got: Vec<f64> = need
        .par_chunks(BLOCK)
        .flat_map_iter(|chunk| {
            let mut touched: Vec<usize> = chunk
                .iter()
                .flat_map(|&v| inf[v as usize].iter().map(|&(s, _)| s))
                .collect();
            touched.sort_unstable();
            touched.dedup();
            let mut owned = Vec::new();
            for s in touched {
                let seg = &segments[s];
                let k = seg.key_names.len();
                if k == 0 {
                    continue;
                }
                let pos: Vec<Option<usize>> = chunk
                    .iter()
                    .map(|v| seg.region.binary_search(v).ok())
                    .collect();
                let o = DMatrix::from_fn(k, 3 * chunk.len(), |q, col| match pos[col / 3] {
                    Some(p) => seg.offsets[(q, 3 * p + col % 3)],
                    None => 0.0,
                });
                owned.push((&seg.values, o));
            }
            let terms: Vec<(&DMatrix<f64>, &DMatrix<f64>)> =
                owned.iter().map(|(v, o)| (*v, o)).collect();
            frame_max(&terms, frames, chunk.len())
        })
        .collect();
    for (&v, m) in need.iter().zip(got) {
        peak[v as usize] = m;
    }
    peak
}

/// Bind a mesh (module docs). `vertices`: world coordinates at
/// `rest_frame`; `weights`: V × S row-major, S = the body's segments in
/// order. `progress(fraction)` is called on the calling thread after each
/// segment; returning false stops with `Error::Cancelled`.
pub fn bind(
    body: &Body,
    rig: &Rig,
    vertices: &[Vector3<f64>],
    weights: &[f64],
    rest_frame: usize,
    options: &BindOptions,
    progress: &dyn Fn(f64) -> bool,
) -> Result<Bound> {
    bind_with(
        body, rig, vertices, weights, rest_frame, options, progress, true,
    )
}

/// `bind`, with the per-vertex peaks (`Bound::peak`) only when `peaks`.
#[allow(clippy::too_many_arguments)]
fn bind_with(
    body: &Body,
    rig: &Rig,
    vertices: &[Vector3<f64>],
    weights: &[f64],
    rest_frame: usize,
    options: &BindOptions,
    progress: &dyn Fn(f64) -> bool,
    peaks: bool,
) -> Result<Bound> {
    if !(options.energy > 0.0 && options.energy <= 1.0) {
        return Err(Error::invalid(format!(
            "energy: expected a share in (0, 1], got {}",
            options.energy
        )));
    }
    let ns = body.segments.len();
    let nf = body.frames();
    if vertices.is_empty() {
        return Err(Error::invalid("vertices: the mesh has no vertices"));
    }
    if let Some(v) = vertices
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(Error::invalid(format!(
            "vertices: vertex {v} is not finite ({}, {}, {})",
            vertices[v].x, vertices[v].y, vertices[v].z
        )));
    }
    if rest_frame >= nf {
        return Err(Error::invalid(format!(
            "rest_frame: {rest_frame} is out of range (the take has {nf} frames)"
        )));
    }
    let inf = influences(weights, vertices.len(), ns)?;
    if inf.iter().all(|i| i.is_empty()) {
        return Err(Error::invalid(
            "weights: every row is 0, no vertex is weighted to a segment",
        ));
    }
    let frames = segment_frames(body, rig)?;
    let bones: Vec<usize> = frames.iter().map(|f| f.0).collect();
    let basis = rest_basis(rig, &bones, vertices, &inf, rest_frame)?;
    check_near(body, &frames, &basis)?;
    let mut regions = vec![Vec::new(); ns];
    for (v, row) in inf.iter().enumerate() {
        for &(s, _) in row {
            regions[s].push(v as u32);
        }
    }
    let mut segments = Vec::with_capacity(ns);
    for s in 0..ns {
        let mut seg = segment_keys(body, s, &frames[s].1, &basis, &inf, &regions[s], options);
        seg.bone = bones[s];
        segments.push(seg);
        if !progress((s + 1) as f64 / ns as f64) {
            return Err(Error::Cancelled);
        }
    }
    let peak = if peaks {
        vertex_peaks(&segments, &inf, nf, !options.compress)
    } else {
        Vec::new()
    };
    Ok(Bound {
        segments,
        basis,
        peak,
        influences: inf,
        rest_frame,
        frames: nf,
        rig: Rig {
            name: rig.name.clone(),
            rate: rig.rate,
            frames: rig.frames,
            unit_to_metres: rig.unit_to_metres,
            bones: rig.bones.clone(),
            meshes: Vec::new(),
        },
    })
}

impl Bound {
    pub fn vertices(&self) -> usize {
        self.basis.len()
    }
    /// Key names, segment by segment.
    pub fn key_names(&self) -> Vec<String> {
        self.segments
            .iter()
            .flat_map(|s| s.key_names.iter().cloned())
            .collect()
    }
    /// Segment index of every key.
    pub fn key_segments(&self) -> Vec<usize> {
        self.segments
            .iter()
            .enumerate()
            .flat_map(|(s, b)| std::iter::repeat(s).take(b.key_names.len()))
            .collect()
    }
    pub fn key_count(&self) -> usize {
        self.segments.iter().map(|s| s.key_names.len()).sum()
    }
    /// F × K values, row-major.
    pub fn values(&self) -> Vec<f64> {
        let nk = self.key_count();
        let mut out = vec![0.0; self.frames * nk];
        let mut k0 = 0;
        for seg in &self.segments {
            for k in 0..seg.key_names.len() {
                for i in 0..self.frames {
                    out[i * nk + k0 + k] = seg.values[(i, k)];
                }
            }
            k0 += seg.key_names.len();
        }
        out
    }
    /// K × V × 3 offsets (rest space) as f32, zero outside each key's region.
    pub fn offsets_f32(&self) -> Vec<f32> {
        let nv = self.vertices();
        let mut out = vec![0.0f32; self.key_count() * nv * 3];
        let mut k0 = 0;
        for seg in &self.segments {
            for k in 0..seg.key_names.len() {
                let row = &mut out[(k0 + k) * nv * 3..(k0 + k + 1) * nv * 3];
                for (p, &v) in seg.region.iter().enumerate() {
                    for c in 0..3 {
                        row[v as usize * 3 + c] = seg.offsets[(k, 3 * p + c)] as f32;
                    }
                }
            }
            k0 += seg.key_names.len();
        }
        out
    }
    /// `Σ_k values[frame, k] · offsets[k]` (rest space).
    pub fn displacement(&self, frame: usize) -> Vec<Vector3<f64>> {
        let mut out = vec![Vector3::zeros(); self.vertices()];
        for seg in &self.segments {
            let vals = seg.values.row(frame);
            let d = vals * &seg.offsets;
            for (p, &v) in seg.region.iter().enumerate() {
                out[v as usize] += Vector3::new(d[3 * p], d[3 * p + 1], d[3 * p + 2]);
            }
        }
        out
    }
    fn bones(&self) -> Vec<usize> {
        self.segments.iter().map(|s| s.bone).collect()
    }
    /// World position of every vertex at `frame`: Σ_s w_s A_s,i (b + displacement).
    pub fn evaluate(&self, frame: usize) -> Vec<Vector3<f64>> {
        let bones = self.bones();
        let d = self.displacement(frame);
        self.basis
            .iter()
            .zip(&d)
            .zip(&self.influences)
            .map(|((b, d), inf)| {
                if inf.is_empty() {
                    return b + d;
                }
                let (l, t) = blend(&self.rig, &bones, inf, frame);
                l * (b + d) + t
            })
            .collect()
    }
    /// The soft-tissue displacement in world axes at `frame`: the blended
    /// linear part of the skinning applied to `displacement`.
    pub fn world_displacement(&self, frame: usize) -> Vec<Vector3<f64>> {
        let bones = self.bones();
        self.displacement(frame)
            .iter()
            .zip(&self.influences)
            .map(|(d, inf)| {
                if inf.is_empty() {
                    return *d;
                }
                blend(&self.rig, &bones, inf, frame).0 * d
            })
            .collect()
    }
    /// Largest |displacement| of every vertex over the take (rest space),
    /// as computed by `bind` (`peak`; empty for `deformation_at`'s own binds).
    pub fn max_displacement(&self) -> Vec<f64> {
        self.peak.clone()
    }
}

/// The soft-tissue displacement field at arbitrary points (world
/// coordinates at `rest_frame`, segment weights as for `bind`), in world
/// axes, at each of `frames`: F × P, frame-major. Exact keys; the same
/// field `bind` carries onto a mesh.
#[allow(clippy::too_many_arguments)]
pub fn deformation_at(
    body: &Body,
    rig: &Rig,
    points: &[Vector3<f64>],
    weights: &[f64],
    rest_frame: usize,
    frames: &[usize],
    attenuate: bool,
) -> Result<Vec<Vector3<f64>>> {
    let nf = body.frames();
    if let Some(f) = frames.iter().find(|&&f| f >= nf) {
        return Err(Error::invalid(format!(
            "frames: {f} is out of range (the take has {nf} frames)"
        )));
    }
    let options = BindOptions {
        compress: false,
        energy: 1.0,
        attenuate,
    };
    let b = bind_with(
        body,
        rig,
        points,
        weights,
        rest_frame,
        &options,
        &|_| true,
        false,
    )
    .map_err(|e| match e {
        Error::InvalidInput(m) => Error::InvalidInput(
            m.replacen("vertices:", "points:", 1)
                .replacen("weights:", "segment_weights:", 1),
        ),
        other => other,
    })?;
    Ok(frames
        .iter()
        .flat_map(|&f| b.world_displacement(f))
        .collect())
}
