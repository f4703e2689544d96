//! glTF 2.0 writer for a [`Rig`]: one skin, one mesh per rig mesh with one
//! morph target per shape key, and one animation with every frame.
//!
//! # Layout
//!
//! Nodes, in this order:
//! - one node per bone (`0..B`), parented as `RigBone::parent`;
//! - one leaf joint per mesh (`B..B+M`), child of the mesh's bone, whose
//!   local transform is `offset` and whose animated scale is
//!   `(1, 1, stretch_i)`; being a leaf, the non-uniform scale never reaches
//!   another node;
//! - one node per mesh (`B+M..B+2M`), at the scene root with no transform (a
//!   skinned mesh's own transform is ignored by glTF), carrying the mesh and
//!   the skin.
//!
//! - only when several bones have no parent: one common root node
//!   (`B+2M`), parent of the root bones, carrying the axis rotation (glTF
//!   requires a skin's joints to share a root).
//!
//! The skin's joints are the bone nodes then the leaf joints (joint index =
//! node index), then the common root if there is one. Every vertex of mesh
//! `m` is bound 100 % to its leaf joint.
//!
//! # Units and axes
//!
//! glTF is metres and +Y up. Lengths are multiplied by `unit_to_metres`; for
//! a Z-up capture ([`UpAxis::Z`]) the root bone node (or the common root)
//! also carries the rotation of −90° about X, `(x, y, z) → (x, z, −y)`, so
//! the conversion happens once, above the whole hierarchy. With `C` that rotation and `s` the unit scale,
//! a bone's glTF world transform is `G_b = C · S(s) · pose(b) · S(1/s)`, a
//! rigid motion (translations in metres), and a leaf joint's is
//! `G_b · S(s)·offset·S(1/s) · diag(1, 1, stretch)`.
//!
//! # Exactness
//!
//! Vertices and morph deltas are stored in the rest pose (in glTF world
//! coordinates: `G_leaf,rest · s·v` and `R_leaf,rest · s·δ`), and every
//! inverse bind matrix is the inverse of its joint's rest world transform, as
//! the spec defines them (Blender's importer builds the armature's rest pose
//! from them). glTF's skinning then gives, at frame i,
//!
//! ```text
//! G_leaf,i · G_leaf,rest⁻¹ · (G_leaf,rest · s·v + Σ_k w_ik R_leaf,rest · s·δ_k)
//!   = C · s · pose_i(bone) · offset · diag(1, 1, stretch_i) · (v + Σ_k w_ik δ_k)
//! ```
//!
//! which is `RigMesh::evaluate` in metres and Y-up; only f32 rounding is lost.

use std::path::Path;

use gltf_json as json;
use json::accessor::{ComponentType, Type};
use json::animation::{Interpolation, Property};
use json::buffer::Target;
use json::mesh::{Mode, Semantic};
use json::validation::{Checked, USize64};
use json::Index;
use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3};

use super::gltf_buffer::{glb, BinBuilder, Layout};
use crate::io::atomic::{write_atomic, write_atomic_all};
use crate::rig::{Rig, RigMesh};
use crate::{Error, Result};

/// The capture's up axis; glTF output is always +Y up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// +Z up (Vicon, C3D usual): rotated by −90° about X, (x, y, z) → (x, z, −y).
    #[default]
    Z,
    /// +Y up: axes kept as they are.
    Y,
}

impl UpAxis {
    /// "Z" or "Y" (`FromStr` takes exactly these: `crate::names`).
    pub fn as_str(self) -> &'static str {
        match self {
            UpAxis::Z => "Z",
            UpAxis::Y => "Y",
        }
    }
}

crate::names::named!(UpAxis, "up axis", [UpAxis::Z, UpAxis::Y]);

impl UpAxis {
    /// Rotation taking capture axes to glTF's Y-up axes.
    pub fn to_y_up(self) -> UnitQuaternion<f64> {
        match self {
            UpAxis::Z => {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
            }
            UpAxis::Y => UnitQuaternion::identity(),
        }
    }
}

#[derive(Clone, Debug, Default)]
pub struct GltfOptions {
    /// Up axis of the capture the rig was built from.
    pub up_axis: UpAxis,
}

/// Write `rig` to `path`: binary `.glb`, or `.gltf` with its buffer in a
/// `.bin` file of the same stem next to it (chosen by the extension).
/// Files are written atomically (`crate::io::atomic`): on failure the files
/// that were there before are left as they were.
pub fn write(rig: &Rig, path: &Path, options: &GltfOptions) -> Result<()> {
    binary_by_extension(path)?;
    let (root, bin) = build(rig, options)?;
    write_document(path, root, bin)
}

/// True for `.glb`, false for `.gltf`, else an error naming the path.
fn binary_by_extension(path: &Path) -> Result<bool> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
    {
        Some(e) if e == "glb" => Ok(true),
        Some(e) if e == "gltf" => Ok(false),
        _ => Err(Error::invalid(format!(
            "{}: glTF output needs a .glb or .gltf extension",
            path.display()
        ))),
    }
}

/// Write a built document (`build`, `build_with`) to `path` as `.glb`, or
/// `.gltf` + `.bin`, by its extension, atomically.
pub(super) fn write_document(path: &Path, mut root: json::Root, bin: Vec<u8>) -> Result<()> {
    if binary_by_extension(path)? {
        let text = root
            .to_vec()
            .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
        let bytes = glb(&text, &bin);
        if u32::try_from(bytes.len()).is_err() {
            return Err(Error::invalid(format!(
                "{}: {} bytes exceed the 4 GiB GLB limit",
                path.display(),
                bytes.len()
            )));
        }
        write_atomic(path, &bytes)
    } else {
        let bin_path = path.with_extension("bin");
        let bin_name = bin_path
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| Error::invalid(format!("{}: file name is not UTF-8", path.display())))?;
        root.buffers[0].uri = Some(uri_escape(bin_name));
        let text = root
            .to_vec_pretty()
            .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
        write_atomic_all(&[(&bin_path, &bin), (path, &text)])
    }
}

/// Percent-encode everything but RFC 3986 unreserved characters.
fn uri_escape(name: &str) -> String {
    name.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

// Long on purpose: a flat list of independent checks, one per field the
// writer indexes, each with its own message.
/// Check every length and value the writer relies on, naming what is wrong.
fn check(rig: &Rig) -> Result<()> {
    let bad = |m: String| Err(Error::invalid(format!("rig {:?}: {m}", rig.name)));
    if !(rig.rate.is_finite() && rig.rate > 0.0) {
        return bad(format!("frame rate {} is not positive", rig.rate));
    }
    if !(rig.unit_to_metres.is_finite() && rig.unit_to_metres > 0.0) {
        return bad(format!(
            "unit_to_metres {} is not positive",
            rig.unit_to_metres
        ));
    }
    if rig.bones.is_empty() {
        return bad("no bones".into());
    }
    let iso_ok = |p: &Isometry3<f64>| {
        p.translation.vector.iter().all(|v| v.is_finite())
            && p.rotation.coords.iter().all(|v| v.is_finite())
    };
    for (b, bone) in rig.bones.iter().enumerate() {
        if let Some(p) = bone.parent {
            if p >= b {
                return bad(format!(
                    "bone {:?}: parent {p} does not come before it",
                    bone.name
                ));
            }
        }
        if bone.pose.len() != rig.frames {
            return bad(format!(
                "bone {:?}: {} poses for {} frames",
                bone.name,
                bone.pose.len(),
                rig.frames
            ));
        }
        if !iso_ok(&bone.rest) {
            return bad(format!("bone {:?}: rest pose is not finite", bone.name));
        }
        if let Some(i) = bone.pose.iter().position(|p| !iso_ok(p)) {
            return bad(format!(
                "bone {:?}: pose at frame {i} is not finite",
                bone.name
            ));
        }
    }
    for mesh in &rig.meshes {
        let name = &mesh.name;
        let nv = mesh.vertices.len();
        let nk = mesh.keys.len();
        if mesh.bone >= rig.bones.len() {
            return bad(format!("mesh {name:?}: bone {} does not exist", mesh.bone));
        }
        if nv == 0 {
            return bad(format!("mesh {name:?}: no vertices"));
        }
        if !iso_ok(&mesh.offset) {
            return bad(format!("mesh {name:?}: offset is not finite"));
        }
        if let Some(v) = mesh
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return bad(format!("mesh {name:?}: vertex {v} is not finite"));
        }
        if let Some(f) = mesh
            .faces
            .iter()
            .position(|f| f.iter().any(|&i| i as usize >= nv))
        {
            return bad(format!(
                "mesh {name:?}: face {f} indexes past {nv} vertices"
            ));
        }
        for key in &mesh.keys {
            if key.deltas.len() != nv {
                return bad(format!(
                    "mesh {name:?}, key {:?}: {} deltas for {nv} vertices",
                    key.name,
                    key.deltas.len()
                ));
            }
            if let Some(v) = key
                .deltas
                .iter()
                .position(|d| !d.iter().all(|c| c.is_finite()))
            {
                return bad(format!(
                    "mesh {name:?}, key {:?}: delta {v} is not finite",
                    key.name
                ));
            }
        }
        if mesh.weights.len() != rig.frames * nk {
            return bad(format!(
                "mesh {name:?}: {} weights for {} frames × {nk} keys",
                mesh.weights.len(),
                rig.frames
            ));
        }
        if let Some(i) = mesh.weights.iter().position(|w| !w.is_finite()) {
            return bad(format!(
                "mesh {name:?}: weight at frame {} is not finite",
                i / nk.max(1)
            ));
        }
        if let Some(st) = &mesh.stretch {
            if st.len() != rig.frames {
                return bad(format!(
                    "mesh {name:?}: {} stretch values for {} frames",
                    st.len(),
                    rig.frames
                ));
            }
            if let Some(i) = st.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
                return bad(format!(
                    "mesh {name:?}: stretch {} at frame {i} is not positive",
                    st[i]
                ));
            }
        }
    }
    Ok(())
}

/// Isometry with its translation converted to metres.
fn metres(iso: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(iso.translation.vector * s), iso.rotation)
}

/// glTF world transform of every bone for one pose (`pose(b)` per bone).
fn bone_globals(
    rig: &Rig,
    c: &UnitQuaternion<f64>,
    pose: impl Fn(usize) -> Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let s = rig.unit_to_metres;
    let c = Isometry3::from_parts(Translation3::identity(), *c);
    (0..rig.bones.len())
        .map(|b| c * metres(&pose(b), s))
        .collect()
}

/// Local transform of every bone node given the bones' glTF world transforms.
/// With `above` (the axis rotation held by a common root node), root bones
/// are local to that node.
fn bone_locals(
    rig: &Rig,
    globals: &[Isometry3<f64>],
    above: Option<&UnitQuaternion<f64>>,
) -> Vec<Isometry3<f64>> {
    rig.bones
        .iter()
        .enumerate()
        .map(|(b, bone)| match bone.parent {
            Some(p) => globals[p].inverse() * globals[b],
            None => match above {
                Some(c) => {
                    Isometry3::from_parts(Translation3::identity(), c.inverse()) * globals[b]
                }
                None => globals[b],
            },
        })
        .collect()
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Unit quaternion as glTF [x, y, z, w], renormalised in f32.
fn quat_f32(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let c = q.coords;
    let mut r = [c.x as f32, c.y as f32, c.z as f32, c.w as f32];
    let n = r.iter().map(|v| v * v).sum::<f32>().sqrt();
    r.iter_mut().for_each(|v| *v /= n);
    r
}

fn node(name: &str) -> json::Node {
    json::Node {
        name: Some(name.to_string()),
        ..Default::default()
    }
}

fn set_trs(n: &mut json::Node, iso: &Isometry3<f64>) {
    n.translation = Some(f32x3(&iso.translation.vector));
    n.rotation = Some(json::scene::UnitQuaternion(quat_f32(&iso.rotation)));
}

fn vec_layout(type_: Type, target: Option<Target>, min_max: bool) -> Layout {
    Layout {
        component: ComponentType::F32,
        type_,
        target,
        min_max,
    }
}

/// Build the JSON document and its binary buffer.
fn build(rig: &Rig, options: &GltfOptions) -> Result<(json::Root, Vec<u8>)> {
    build_with(rig, options, false)
}

// Long on purpose: the glTF document assembled in the order of the spec's
// top-level arrays (scene, nodes, skin, meshes, animation), each step
// reading the indices the previous ones made.
/// `build`, with the common root node (a static joint carrying the axis
/// rotation) also when there is one root bone if `common_root` (the bound
/// character binds its unweighted vertices to it, `gltf_bound`).
pub(super) fn build_with(
    rig: &Rig,
    options: &GltfOptions,
    common_root: bool,
) -> Result<(json::Root, Vec<u8>)> {
    check(rig)?;
    let s = rig.unit_to_metres;
    let c = options.up_axis.to_y_up();
    let nb = rig.bones.len();
    let nm = rig.meshes.len();
    // glTF needs the joints under one root: with several root bones a
    // common root node (also a joint) carries the axis rotation.
    let roots: Vec<usize> = (0..nb).filter(|&b| rig.bones[b].parent.is_none()).collect();
    let common = (roots.len() > 1 || common_root).then_some(c);
    let root_node = nb + 2 * nm;
    let joints = nb + nm + usize::from(common.is_some());
    if joints > u16::MAX as usize {
        return Err(Error::invalid(format!(
            "rig {:?}: {joints} joints exceed 65535",
            rig.name
        )));
    }
    let mut root = json::Root {
        asset: json::Asset {
            copyright: None,
            extensions: None,
            extras: Default::default(),
            generator: Some(format!("quadrig {}", crate::version())),
            min_version: None,
            version: "2.0".into(),
        },
        ..Default::default()
    };
    let mut bin = BinBuilder::default();

    // Rest pose.
    let rest_g = bone_globals(rig, &c, |b| rig.bones[b].rest);
    let rest_l = bone_locals(rig, &rest_g, common.as_ref());
    let offsets: Vec<Isometry3<f64>> = rig.meshes.iter().map(|m| metres(&m.offset, s)).collect();
    let leaf_rest_g: Vec<Isometry3<f64>> = rig
        .meshes
        .iter()
        .zip(&offsets)
        .map(|(m, o)| rest_g[m.bone] * o)
        .collect();

    // Nodes: bones, leaf joints, mesh nodes.
    for (b, bone) in rig.bones.iter().enumerate() {
        let mut n = node(&bone.name);
        set_trs(&mut n, &rest_l[b]);
        root.nodes.push(n);
    }
    for (m, mesh) in rig.meshes.iter().enumerate() {
        let mut n = node(&format!("{}_joint", mesh.name));
        set_trs(&mut n, &offsets[m]);
        root.nodes.push(n);
    }
    let mut children: Vec<Vec<Index<json::Node>>> = vec![Vec::new(); nb];
    for (b, bone) in rig.bones.iter().enumerate() {
        if let Some(p) = bone.parent {
            children[p].push(Index::new(b as u32));
        }
    }
    for (m, mesh) in rig.meshes.iter().enumerate() {
        children[mesh.bone].push(Index::new((nb + m) as u32));
    }
    for (b, ch) in children.into_iter().enumerate() {
        if !ch.is_empty() {
            root.nodes[b].children = Some(ch);
        }
    }

    // Skin: joints = bone nodes then leaf joints; IBM = inverse rest world.
    let common_g: Vec<Isometry3<f64>> = common
        .iter()
        .map(|c| Isometry3::from_parts(Translation3::identity(), *c))
        .collect();
    let ibm: Vec<f32> = rest_g
        .iter()
        .chain(&leaf_rest_g)
        .chain(&common_g)
        .flat_map(|g| {
            let m: Matrix4<f64> = g.inverse().to_homogeneous();
            m.as_slice().iter().map(|&v| v as f32).collect::<Vec<_>>()
        })
        .collect();
    let ibm = bin.floats(&mut root, &ibm, 16, vec_layout(Type::Mat4, None, false));
    let skin = root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm),
        joints: (0..nb + nm)
            .chain(common.map(|_| root_node))
            .map(|j| Index::new(j as u32))
            .collect(),
        name: Some(format!("{}_skin", rig.name)),
        skeleton: Some(Index::new(match common {
            Some(_) => root_node,
            None => roots[0],
        } as u32)),
    });

    // Meshes and their nodes.
    let joint_type = if joints <= u8::MAX as usize + 1 {
        ComponentType::U8
    } else {
        ComponentType::U16
    };
    for (m, mesh) in rig.meshes.iter().enumerate() {
        let gmesh = push_mesh(
            &mut root,
            &mut bin,
            mesh,
            &leaf_rest_g[m],
            s,
            (nb + m) as u32,
            joint_type,
        )?;
        let mut n = node(&mesh.name);
        n.mesh = Some(gmesh);
        n.skin = Some(skin);
        root.nodes.push(n);
    }

    let top: Vec<usize> = match common {
        Some(c) => {
            let mut n = node(&format!("{}_root", rig.name));
            n.rotation = Some(json::scene::UnitQuaternion(quat_f32(&c)));
            n.children = Some(roots.iter().map(|&b| Index::new(b as u32)).collect());
            root.nodes.push(n);
            vec![root_node]
        }
        None => roots,
    };

    if rig.frames > 0 {
        animation(rig, &c, common.as_ref(), &mut root, &mut bin);
    }

    let scene_nodes: Vec<Index<json::Node>> = top
        .iter()
        .map(|&b| Index::new(b as u32))
        .chain((0..nm).map(|m| Index::new((nb + nm + m) as u32)))
        .collect();
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some(rig.name.clone()),
        nodes: scene_nodes,
    });
    root.scene = Some(scene);
    root.buffers.push(json::Buffer {
        byte_length: USize64::from(bin.data.len()),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    Ok((root, bin.data))
}

// Long on purpose: one mesh's accessors in the order glTF lays them out
// (positions, joints/weights, one morph target per key, indices).
/// Push the glTF mesh of `mesh`: rest-pose positions (`g` = its leaf joint's
/// rest world transform, `s` = unit scale), all bound to joint `joint`, one
/// morph target per key, triangles or points.
fn push_mesh(
    root: &mut json::Root,
    bin: &mut BinBuilder,
    mesh: &RigMesh,
    g: &Isometry3<f64>,
    s: f64,
    joint: u32,
    joint_type: ComponentType,
) -> Result<Index<json::Mesh>> {
    let nv = mesh.vertices.len();
    let pos: Vec<f32> = mesh
        .vertices
        .iter()
        .flat_map(|v| f32x3(&(g * nalgebra::Point3::from(v * s)).coords))
        .collect();
    let pos = bin.floats(
        root,
        &pos,
        3,
        vec_layout(Type::Vec3, Some(Target::ArrayBuffer), true),
    );
    let jv: Vec<u32> = (0..nv).flat_map(|_| [joint, 0, 0, 0]).collect();
    let jacc = bin.uints(
        root,
        &jv,
        4,
        Layout {
            component: joint_type,
            type_: Type::Vec4,
            target: Some(Target::ArrayBuffer),
            min_max: false,
        },
    );
    let wv: Vec<f32> = (0..nv).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect();
    let wacc = bin.floats(
        root,
        &wv,
        4,
        vec_layout(Type::Vec4, Some(Target::ArrayBuffer), false),
    );
    let targets: Vec<json::mesh::MorphTarget> = mesh
        .keys
        .iter()
        .map(|key| {
            let d: Vec<f32> = key
                .deltas
                .iter()
                .flat_map(|d| f32x3(&(g.rotation * (d * s))))
                .collect();
            json::mesh::MorphTarget {
                positions: Some(bin.floats(
                    root,
                    &d,
                    3,
                    vec_layout(Type::Vec3, Some(Target::ArrayBuffer), true),
                )),
                normals: None,
                tangents: None,
            }
        })
        .collect();
    let indices = if mesh.faces.is_empty() {
        None
    } else {
        let idx: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
        let component = if nv <= u16::MAX as usize {
            ComponentType::U16
        } else {
            ComponentType::U32
        };
        Some(bin.uints(
            root,
            &idx,
            1,
            Layout {
                component,
                type_: Type::Scalar,
                target: Some(Target::ElementArrayBuffer),
                min_max: false,
            },
        ))
    };
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Checked::Valid(Semantic::Positions), pos);
    attributes.insert(Checked::Valid(Semantic::Joints(0)), jacc);
    attributes.insert(Checked::Valid(Semantic::Weights(0)), wacc);
    let has_keys = !mesh.keys.is_empty();
    let names: Vec<&str> = mesh.keys.iter().map(|k| k.name.as_str()).collect();
    let extras = if has_keys {
        Some(
            serde_json::value::to_raw_value(&serde_json::json!({ "targetNames": names }))
                .map_err(|e| Error::invalid(format!("mesh {:?}: {e}", mesh.name)))?,
        )
    } else {
        None
    };
    Ok(root.push(json::Mesh {
        extensions: None,
        extras,
        name: Some(mesh.name.clone()),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices,
            material: None,
            mode: Checked::Valid(if mesh.faces.is_empty() {
                Mode::Points
            } else {
                Mode::Triangles
            }),
            targets: has_keys.then_some(targets),
        }],
        weights: has_keys.then(|| vec![0.0; mesh.keys.len()]),
    }))
}

// Long on purpose: one sampler/channel pair per animated property, in the
// order of the nodes they target.
/// One animation named after the rig: translation and rotation of every bone
/// node, scale of the leaf joints of stretched meshes, morph weights of
/// meshes with keys; one key per frame at time frame / rate, LINEAR.
fn animation(
    rig: &Rig,
    c: &UnitQuaternion<f64>,
    common: Option<&UnitQuaternion<f64>>,
    root: &mut json::Root,
    bin: &mut BinBuilder,
) {
    let nb = rig.bones.len();
    let nm = rig.meshes.len();
    let times: Vec<f32> = (0..rig.frames)
        .map(|i| (i as f64 / rig.rate) as f32)
        .collect();
    let input = bin.floats(root, &times, 1, vec_layout(Type::Scalar, None, true));

    // Per-frame local transforms of the bone nodes.
    let mut trans = vec![Vec::with_capacity(rig.frames * 3); nb];
    let mut rots = vec![Vec::with_capacity(rig.frames * 4); nb];
    let mut prev: Vec<Option<[f32; 4]>> = vec![None; nb];
    for i in 0..rig.frames {
        let g = bone_globals(rig, c, |b| rig.bones[b].pose[i]);
        for (b, l) in bone_locals(rig, &g, common).iter().enumerate() {
            trans[b].extend_from_slice(&f32x3(&l.translation.vector));
            let mut q = quat_f32(&l.rotation);
            if let Some(p) = prev[b] {
                if p.iter().zip(&q).map(|(a, b)| a * b).sum::<f32>() < 0.0 {
                    q.iter_mut().for_each(|v| *v = -*v);
                }
            }
            prev[b] = Some(q);
            rots[b].extend_from_slice(&q);
        }
    }

    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    let mut add = |root: &mut json::Root,
                   bin: &mut BinBuilder,
                   node: usize,
                   path: Property,
                   values: &[f32],
                   type_: Type,
                   width: usize| {
        let output = bin.floats(root, values, width, vec_layout(type_, None, false));
        let sampler = Index::new(samplers.len() as u32);
        samplers.push(json::animation::Sampler {
            extensions: None,
            extras: Default::default(),
            input,
            interpolation: Checked::Valid(Interpolation::Linear),
            output,
        });
        channels.push(json::animation::Channel {
            sampler,
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node: Index::new(node as u32),
                path: Checked::Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    };
    for b in 0..nb {
        add(
            root,
            bin,
            b,
            Property::Translation,
            &trans[b],
            Type::Vec3,
            3,
        );
        add(root, bin, b, Property::Rotation, &rots[b], Type::Vec4, 4);
    }
    for (m, mesh) in rig.meshes.iter().enumerate() {
        if let Some(st) = &mesh.stretch {
            let v: Vec<f32> = st.iter().flat_map(|&z| [1.0, 1.0, z as f32]).collect();
            add(root, bin, nb + m, Property::Scale, &v, Type::Vec3, 3);
        }
        if !mesh.keys.is_empty() {
            let w: Vec<f32> = mesh.weights.iter().map(|&w| w as f32).collect();
            add(
                root,
                bin,
                nb + nm + m,
                Property::MorphTargetWeights,
                &w,
                Type::Scalar,
                1,
            );
        }
    }
    root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some(rig.name.clone()),
        samplers,
    });
}
