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
    /// The head is at the parent's tail at every frame (Blender's
    /// `use_connect`; the bone then has no location channel). False for
    /// the per-segment rigs, whose bones each move on their own.
    pub connected: bool,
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

impl Rig {
    /// Pose of bone `b` at frame `i` relative to its parent's pose,
    /// `parent_pose⁻¹ · pose` (a glTF node's local transform); the pose
    /// itself for a root bone.
    pub fn local_pose(&self, b: usize, i: usize) -> Isometry3<f64> {
        let bone = &self.bones[b];
        match bone.parent {
            Some(p) => self.bones[p].pose[i].inverse() * bone.pose[i],
            None => bone.pose[i],
        }
    }

    /// Blender's pose-bone basis (its location and rotation channels) of
    /// bone `b` at frame `i`. Blender composes
    /// `pose = parent_pose · (parent_rest⁻¹ · rest) · basis`, so
    /// `basis = (parent_rest⁻¹ · rest)⁻¹ · parent_pose⁻¹ · pose`.
    pub fn blender_basis(&self, b: usize, i: usize) -> Isometry3<f64> {
        let bone = &self.bones[b];
        let rest_local = match bone.parent {
            Some(p) => self.bones[p].rest.inverse() * bone.rest,
            None => bone.rest,
        };
        rest_local.inverse() * self.local_pose(b, i)
    }

    /// `blender_basis` over all frames as (location, quaternion w x y z),
    /// with consecutive quaternions kept on the same hemisphere so that
    /// interpolation between keys never takes the long way round.
    pub fn blender_basis_series(&self, b: usize) -> (Vec<[f64; 3]>, Vec<[f64; 4]>) {
        let mut loc = Vec::with_capacity(self.frames);
        let mut rot: Vec<[f64; 4]> = Vec::with_capacity(self.frames);
        for i in 0..self.frames {
            let m = self.blender_basis(b, i);
            let q = m.rotation.quaternion();
            let mut w = [q.w, q.i, q.j, q.k];
            if let Some(prev) = rot.last() {
                let dot: f64 = prev.iter().zip(&w).map(|(a, b)| a * b).sum();
                if dot < 0.0 {
                    w.iter_mut().for_each(|v| *v = -*v);
                }
            }
            loc.push([m.translation.x, m.translation.y, m.translation.z]);
            rot.push(w);
        }
        (loc, rot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn iso(t: [f64; 3], axis: [f64; 3], angle: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_scaled_axis(Vector3::from(axis).normalize() * angle),
        )
    }

    fn bone(
        name: &str,
        parent: Option<usize>,
        rest: Isometry3<f64>,
        pose: Vec<Isometry3<f64>>,
    ) -> RigBone {
        RigBone {
            name: name.into(),
            parent,
            head: rest.translation.vector,
            tail: rest * nalgebra::Point3::new(0.0, 1.0, 0.0).coords,
            rest,
            pose,
            joint: "universal".into(),
            connected: false,
        }
    }

    #[test]
    fn blender_basis_recomposes_the_pose() {
        let rest0 = iso([0.1, 0.2, 0.3], [1.0, 2.0, 0.5], 0.7);
        let rest1 = iso([0.5, -0.2, 1.0], [0.3, -1.0, 0.2], -1.1);
        let pose0: Vec<_> = (0..4)
            .map(|i| iso([i as f64, 0.0, 0.5], [0.0, 1.0, 1.0], 0.3 * i as f64))
            .collect();
        let pose1: Vec<_> = (0..4)
            .map(|i| iso([0.2, i as f64, 0.1], [1.0, 0.0, 1.0], 2.9 + 0.2 * i as f64))
            .collect();
        let rig = Rig {
            name: "t".into(),
            rate: 100.0,
            frames: 4,
            unit_to_metres: 1.0,
            bones: vec![
                bone("a", None, rest0, pose0),
                bone("b", Some(0), rest1, pose1),
            ],
            meshes: vec![],
        };
        for i in 0..4 {
            for b in 0..2 {
                let basis = rig.blender_basis(b, i);
                let recomposed = match rig.bones[b].parent {
                    Some(p) => {
                        rig.bones[p].pose[i]
                            * (rig.bones[p].rest.inverse() * rig.bones[b].rest)
                            * basis
                    }
                    None => rig.bones[b].rest * basis,
                };
                assert!(
                    (recomposed.to_homogeneous() - rig.bones[b].pose[i].to_homogeneous()).norm()
                        < 1e-12
                );
            }
        }
        let (_, q) = rig.blender_basis_series(1);
        for w in q.windows(2) {
            assert!(w[0].iter().zip(&w[1]).map(|(a, b)| a * b).sum::<f64>() >= 0.0);
        }
    }
}
