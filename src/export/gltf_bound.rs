//! glTF 2.0 writer for a bound character ([`crate::bind::Bound`]): the
//! rig's bones as the skin's joints (the skeleton of `gltf::build` with no
//! rig meshes), one mesh whose vertices are the bound basis, skinned with
//! the vertex's segment weights to the segments' bones, one morph target
//! per shape key, and the bone and morph-weight animation.
//!
//! Exactness: with C the axis rotation and s the unit scale, positions are
//! `C·s·b` and morph deltas `C·s·offset_k` (glTF world at rest), inverse
//! bind matrices the inverses of the bones' rest world transforms
//! `G_b,rest`, so glTF skinning gives at frame i
//!
//! ```text
//! Σ_s w_s G_s,i G_s,rest⁻¹ C s (b + Σ_k values_ik offset_k)
//!   = C s Σ_s w_s A_s,i (b + Σ_k values_ik offset_k)
//! ```
//!
//! which is `Bound::evaluate` in metres and Y-up (f32 rounding aside).
//! Vertices with no weight are bound to a static common root joint (the
//! axis-rotation node of `gltf::build`, forced then), so they stay at rest.
//! More than 4 influences use further JOINTS_n / WEIGHTS_n sets. Morph
//! targets are sparse accessors over each key's segment region (a key
//! displaces only the vertices its segment weights), so the file grows
//! with the regions, not with keys × vertices.

use std::path::Path;

use gltf_json as json;
use json::accessor::{ComponentType, GenericComponentType, IndexComponentType, Type};
use json::animation::{Interpolation, Property};
use json::buffer::Target;
use json::mesh::{Mode, Semantic};
use json::validation::{Checked, USize64};
use json::Index;
use nalgebra::Vector3;

use super::gltf::{build_with, write_document, GltfOptions};
use super::gltf_buffer::{BinBuilder, Layout};
use crate::bind::Bound;
use crate::rig::Rig;
use crate::{Error, Result};

/// What the written file is called and scaled by (the bound rig's own
/// values when None).
#[derive(Clone, Debug, Default)]
pub struct BoundGltfOptions {
    pub gltf: GltfOptions,
    pub name: Option<String>,
    pub rate: Option<f64>,
    pub unit_to_metres: Option<f64>,
    /// Triangles (vertex indices); none: the mesh is written as points.
    pub faces: Vec<[u32; 3]>,
}

/// Write `bound` to `path` (`.glb`, or `.gltf` + `.bin`), atomically.
pub fn write_bound(bound: &Bound, path: &Path, options: &BoundGltfOptions) -> Result<()> {
    let (root, bin) = build_bound(bound, options)?;
    write_document(path, root, bin)
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn layout(component: ComponentType, type_: Type, target: Option<Target>) -> Layout {
    Layout {
        component,
        type_,
        target,
        min_max: false,
    }
}

/// A VEC3 float accessor of `count` zeros but for `indices` (strictly
/// increasing) which take `values`; min/max over the whole accessor.
fn sparse_vec3(
    root: &mut json::Root,
    bin: &mut BinBuilder,
    count: usize,
    indices: &[u32],
    values: &[[f32; 3]],
) -> Index<json::Accessor> {
    let mut lo = [0.0f32; 3];
    let mut hi = [0.0f32; 3];
    if indices.len() == count {
        lo = [f32::INFINITY; 3];
        hi = [f32::NEG_INFINITY; 3];
    }
    for v in values {
        for c in 0..3 {
            lo[c] = lo[c].min(v[c]);
            hi[c] = hi[c].max(v[c]);
        }
    }
    let ibytes: Vec<u8> = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
    let vbytes: Vec<u8> = values
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let iview = bin.view(root, &ibytes, None);
    let vview = bin.view(root, &vbytes, None);
    root.push(json::Accessor {
        buffer_view: None,
        byte_offset: None,
        count: USize64::from(count),
        component_type: Checked::Valid(GenericComponentType(ComponentType::F32)),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(Type::Vec3),
        min: Some(serde_json::json!(lo)),
        max: Some(serde_json::json!(hi)),
        name: None,
        normalized: false,
        sparse: Some(json::accessor::sparse::Sparse {
            count: USize64::from(indices.len()),
            indices: json::accessor::sparse::Indices {
                buffer_view: iview,
                byte_offset: USize64(0),
                component_type: Checked::Valid(IndexComponentType(ComponentType::U32)),
                extensions: None,
                extras: Default::default(),
            },
            values: json::accessor::sparse::Values {
                buffer_view: vview,
                byte_offset: USize64(0),
                extensions: None,
                extras: Default::default(),
            },
            extensions: None,
            extras: Default::default(),
        }),
    })
}

/// JOINTS_n / WEIGHTS_n sets: per vertex its (joint, weight) pairs in sets
/// of 4; unweighted vertices go 100 % to `static_joint`.
fn skin_sets(bound: &Bound, static_joint: Option<u32>) -> (Vec<Vec<u32>>, Vec<Vec<f32>>) {
    let most = bound
        .influences
        .iter()
        .map(Vec::len)
        .max()
        .unwrap_or(1)
        .max(1);
    let sets = most.div_ceil(4);
    let nv = bound.vertices();
    let mut joints = vec![Vec::with_capacity(nv * 4); sets];
    let mut weights = vec![Vec::with_capacity(nv * 4); sets];
    for inf in &bound.influences {
        let pairs: Vec<(u32, f32)> = if inf.is_empty() {
            vec![(static_joint.unwrap_or(0), 1.0)]
        } else {
            inf.iter()
                .map(|&(s, w)| (bound.segments[s].bone as u32, w as f32))
                .collect()
        };
        for set in 0..sets {
            for slot in 0..4 {
                let (j, w) = pairs.get(set * 4 + slot).copied().unwrap_or((0, 0.0));
                joints[set].push(j);
                weights[set].push(w);
            }
        }
    }
    (joints, weights)
}

// Long on purpose: the character's mesh assembled in glTF's order
// (positions, skin sets, sparse morph targets, indices, node, animation
// channel), each step using the accessors the previous one made.
/// The document: `gltf::build_with` for the skeleton, then the character.
fn build_bound(bound: &Bound, options: &BoundGltfOptions) -> Result<(json::Root, Vec<u8>)> {
    let nv = bound.vertices();
    if let Some(f) = options
        .faces
        .iter()
        .position(|f| f.iter().any(|&i| i as usize >= nv))
    {
        return Err(Error::invalid(format!(
            "faces: face {f} indexes past the {nv} vertices"
        )));
    }
    let rig = Rig {
        name: options
            .name
            .clone()
            .unwrap_or_else(|| bound.rig.name.clone()),
        rate: options.rate.unwrap_or(bound.rig.rate),
        unit_to_metres: options.unit_to_metres.unwrap_or(bound.rig.unit_to_metres),
        ..bound.rig.clone()
    };
    let unweighted = bound.influences.iter().any(Vec::is_empty);
    let (mut root, data) = build_with(&rig, &options.gltf, unweighted)?;
    let mut bin = BinBuilder { data };
    let nb = rig.bones.len();
    let s = rig.unit_to_metres;
    let c = options.gltf.up_axis.to_y_up();
    // With a common root it is node nb and the last joint (index nb).
    let common = root.nodes.len() > nb;
    let static_joint = common.then_some(nb as u32);

    let pos: Vec<f32> = bound
        .basis
        .iter()
        .flat_map(|b| f32x3(&(c * (b * s))))
        .collect();
    let pos = bin.floats(
        &mut root,
        &pos,
        3,
        Layout {
            min_max: true,
            ..layout(ComponentType::F32, Type::Vec3, Some(Target::ArrayBuffer))
        },
    );
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Checked::Valid(Semantic::Positions), pos);
    let joint_count = nb + usize::from(common);
    let jtype = if joint_count <= 256 {
        ComponentType::U8
    } else {
        ComponentType::U16
    };
    let (jsets, wsets) = skin_sets(bound, static_joint);
    for (set, (j, w)) in jsets.iter().zip(&wsets).enumerate() {
        let ja = bin.uints(
            &mut root,
            j,
            4,
            layout(jtype, Type::Vec4, Some(Target::ArrayBuffer)),
        );
        let wa = bin.floats(
            &mut root,
            w,
            4,
            layout(ComponentType::F32, Type::Vec4, Some(Target::ArrayBuffer)),
        );
        attributes.insert(Checked::Valid(Semantic::Joints(set as u32)), ja);
        attributes.insert(Checked::Valid(Semantic::Weights(set as u32)), wa);
    }
    let mut targets = Vec::new();
    for seg in &bound.segments {
        for k in 0..seg.key_names.len() {
            let vals: Vec<[f32; 3]> = (0..seg.region.len())
                .map(|p| {
                    let o = Vector3::new(
                        seg.offsets[(k, 3 * p)],
                        seg.offsets[(k, 3 * p + 1)],
                        seg.offsets[(k, 3 * p + 2)],
                    );
                    f32x3(&(c * (o * s)))
                })
                .collect();
            targets.push(json::mesh::MorphTarget {
                positions: Some(sparse_vec3(&mut root, &mut bin, nv, &seg.region, &vals)),
                normals: None,
                tangents: None,
            });
        }
    }
    let indices = (!options.faces.is_empty()).then(|| {
        let idx: Vec<u32> = options.faces.iter().flatten().copied().collect();
        let component = if nv <= u16::MAX as usize {
            ComponentType::U16
        } else {
            ComponentType::U32
        };
        bin.uints(
            &mut root,
            &idx,
            1,
            layout(component, Type::Scalar, Some(Target::ElementArrayBuffer)),
        )
    });
    let names = bound.key_names();
    let nk = names.len();
    let extras = (nk > 0)
        .then(|| serde_json::value::to_raw_value(&serde_json::json!({ "targetNames": names })))
        .transpose()
        .map_err(|e| Error::invalid(format!("bound character: {e}")))?;
    let mesh = root.push(json::Mesh {
        extensions: None,
        extras,
        name: Some(format!("{}_character", rig.name)),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices,
            material: None,
            mode: Checked::Valid(if options.faces.is_empty() {
                Mode::Points
            } else {
                Mode::Triangles
            }),
            targets: (nk > 0).then_some(targets),
        }],
        weights: (nk > 0).then(|| vec![0.0; nk]),
    });
    let node = root.push(json::Node {
        name: Some(format!("{}_character", rig.name)),
        mesh: Some(mesh),
        skin: Some(Index::new(0)),
        ..Default::default()
    });
    if let Some(scene) = root.scenes.first_mut() {
        scene.nodes.push(node);
    }
    if nk > 0 && rig.frames > 0 {
        let values = bound.values();
        let w: Vec<f32> = values.iter().map(|&v| v as f32).collect();
        let output = bin.floats(
            &mut root,
            &w,
            1,
            layout(ComponentType::F32, Type::Scalar, None),
        );
        if let Some(anim) = root.animations.first_mut() {
            let input = anim.samplers[0].input;
            let sampler = Index::new(anim.samplers.len() as u32);
            anim.samplers.push(json::animation::Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Checked::Valid(Interpolation::Linear),
                output,
            });
            anim.channels.push(json::animation::Channel {
                sampler,
                target: json::animation::Target {
                    extensions: None,
                    extras: Default::default(),
                    node,
                    path: Checked::Valid(Property::MorphTargetWeights),
                },
                extensions: None,
                extras: Default::default(),
            });
        }
    }
    root.buffers[0].byte_length = USize64::from(bin.data.len());
    Ok((root, bin.data))
}
