//! A renderer-neutral description of a fitted rig: bones with rest and
//! per-frame poses, and per-segment meshes whose shape keys are the
//! deformation modes of the quadratic model (paper eq. 19).
//!
//! Both writers, the Blender add-on (through the Python module) and the glTF
//! exporter, consume this one structure, so that all the math stays here and
//! the writers only copy numbers.
//!
//! Conventions: lengths in capture units and in the capture's own axes;
//! `unit_to_metres` converts. A vertex `v` of mesh `m` at frame `i` is, in
//! world coordinates,
//!
//! ```text
//! pose_i(bone) · offset · diag(1, 1, stretch_i) · (v + Σ_k weights[i][k] · deltas_k)
//! ```
//!
//! `stretch` carries Γ33 when the volume constraint Γ11Γ22Γ33 = 1 is on: Γ33
//! is then not a free entry, and factoring diag(1, 1, Γ33) out of
//! [Γ Ω Λ] on the left leaves 17 keys that stay linear (their third-row
//! weights are divided by Γ33).

use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct ShapeKey {
    pub name: String,
    /// Displacement of every vertex at weight 1, in the mesh frame.
    pub deltas: Vec<Vector3<f64>>,
    /// Slider range that covers the model bounds.
    pub min: f64,
    pub max: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct RigBone {
    pub name: String,
    /// Index into `Rig::bones`; parents come before their children.
    pub parent: Option<usize>,
    /// Rest pose, world: head, tail, and the bone frame (its y axis points
    /// head → tail, its x axis is the hinge axis for hinge joints).
    pub head: Vector3<f64>,
    pub tail: Vector3<f64>,
    pub rest: Isometry3<f64>,
    /// Bone frame → world at every frame.
    pub pose: Vec<Isometry3<f64>>,
    /// "root", "universal" or "hinge": the joint with the parent.
    pub joint: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct RigMesh {
    pub name: String,
    /// Index into `Rig::bones` of the bone that carries this mesh.
    pub bone: usize,
    /// Mesh frame (the segment's local frame) → bone frame; constant.
    pub offset: Isometry3<f64>,
    /// Basis shape: the rest-shape markers (then optional skin vertices).
    pub vertices: Vec<Vector3<f64>>,
    /// Marker label of each of the first `markers` vertices.
    pub marker_labels: Vec<String>,
    pub faces: Vec<[u32; 3]>,
    pub keys: Vec<ShapeKey>,
    /// `weights[i * keys.len() + k]`: value of key k at frame i.
    pub weights: Vec<f64>,
    /// Per-frame scale along the mesh frame's z axis (Γ33 under the volume
    /// constraint), or None.
    pub stretch: Option<Vec<f64>>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Rig {
    pub name: String,
    /// Frames per second.
    pub rate: f64,
    pub frames: usize,
    /// Metres per capture unit.
    pub unit_to_metres: f64,
    pub bones: Vec<RigBone>,
    pub meshes: Vec<RigMesh>,
}

impl RigMesh {
    /// World position of every vertex at frame `i`, given the pose of the
    /// mesh's bone (the formula in the module docs).
    pub fn evaluate(&self, bone_pose: &Isometry3<f64>, i: usize) -> Vec<Vector3<f64>> {
        let nk = self.keys.len();
        let w = &self.weights[i * nk..(i + 1) * nk];
        let sz = self.stretch.as_ref().map_or(1.0, |s| s[i]);
        self.vertices
            .iter()
            .enumerate()
            .map(|(v, base)| {
                let mut p = *base;
                for (k, key) in self.keys.iter().enumerate() {
                    p += key.deltas[v] * w[k];
                }
                p.z *= sz;
                (bone_pose * (self.offset * nalgebra::Point3::from(p))).coords
            })
            .collect()
    }
}

impl Rig {
    /// World positions of every vertex of mesh `m` at frame `i`.
    pub fn evaluate_mesh(&self, m: usize, i: usize) -> Vec<Vector3<f64>> {
        let mesh = &self.meshes[m];
        mesh.evaluate(&self.bones[mesh.bone].pose[i], i)
    }
}
