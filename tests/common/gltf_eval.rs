//! A glTF file evaluated from the file alone (node hierarchy, LINEAR
//! animation sampling, morph targets incl. sparse accessors, skinning with
//! every JOINTS_n/WEIGHTS_n set), and the Khronos validator. The one glTF
//! evaluator of the tests: `tests/gltf_export.rs` (rigs) and `tests/bind.rs`
//! (bound characters) include it with `#[path]`.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use gltf::animation::util::ReadOutputs;
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

pub struct Loaded {
    pub doc: gltf::Document,
    pub bin: Vec<u8>,
}

pub fn load(path: &Path) -> Loaded {
    let bytes = std::fs::read(path).unwrap();
    let g = gltf::Gltf::from_slice(&bytes).unwrap();
    let bin = match g.blob {
        Some(b) => b,
        None => {
            let buf = g.document.buffers().next().unwrap();
            match buf.source() {
                gltf::buffer::Source::Uri(uri) => std::fs::read(path.with_file_name(uri)).unwrap(),
                gltf::buffer::Source::Bin => panic!("no blob"),
            }
        }
    };
    Loaded {
        doc: g.document,
        bin,
    }
}

fn sample(times: &[f32], values: &[Vec<f64>], t: f64, rotation: bool) -> Vec<f64> {
    let n = times.len();
    if t <= times[0] as f64 {
        return values[0].clone();
    }
    if t >= times[n - 1] as f64 {
        return values[n - 1].clone();
    }
    let k = times
        .windows(2)
        .position(|w| (w[0] as f64) <= t && t <= w[1] as f64)
        .unwrap();
    let (t0, t1) = (times[k] as f64, times[k + 1] as f64);
    let u = (t - t0) / (t1 - t0);
    if rotation {
        let q =
            |v: &Vec<f64>| UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]));
        let r = q(&values[k]).slerp(&q(&values[k + 1]), u);
        vec![r.i, r.j, r.k, r.w]
    } else {
        values[k]
            .iter()
            .zip(&values[k + 1])
            .map(|(a, b)| a + u * (b - a))
            .collect()
    }
}

fn trs(t: &[f64], r: &[f64], s: &[f64]) -> Matrix4<f64> {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
    Matrix4::new_translation(&Vector3::new(t[0], t[1], t[2]))
        * q.to_homogeneous()
        * Matrix4::new_nonuniform_scaling(&Vector3::new(s[0], s[1], s[2]))
}

/// Positions of every vertex of every skinned mesh node at time `t`.
pub fn positions(f: &Loaded, t: f64) -> Vec<Vec<Vector3<f64>>> {
    let get = |_: gltf::Buffer| Some(&f.bin[..]);
    let n = f.doc.nodes().count();
    let to64 = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    let mut local: Vec<[Vec<f64>; 3]> = f
        .doc
        .nodes()
        .map(|node| {
            let (t, r, s) = node.transform().decomposed();
            [to64(&t), to64(&r), to64(&s)]
        })
        .collect();
    let mut weights: Vec<Option<Vec<f64>>> = f
        .doc
        .nodes()
        .map(|node| node.mesh().and_then(|m| m.weights()).map(to64))
        .collect();
    for anim in f.doc.animations() {
        for ch in anim.channels() {
            let r = ch.reader(get);
            let times: Vec<f32> = r.read_inputs().unwrap().collect();
            let node = ch.target().node().index();
            match r.read_outputs().unwrap() {
                ReadOutputs::Translations(it) => {
                    let v: Vec<Vec<f64>> = it.map(|x| to64(&x)).collect();
                    local[node][0] = sample(&times, &v, t, false);
                }
                ReadOutputs::Rotations(it) => {
                    let v: Vec<Vec<f64>> = it.into_f32().map(|x| to64(&x)).collect();
                    local[node][1] = sample(&times, &v, t, true);
                }
                ReadOutputs::Scales(it) => {
                    let v: Vec<Vec<f64>> = it.map(|x| to64(&x)).collect();
                    local[node][2] = sample(&times, &v, t, false);
                }
                ReadOutputs::MorphTargetWeights(it) => {
                    let all: Vec<f64> = it.into_f32().map(|x| x as f64).collect();
                    let nk = all.len() / times.len();
                    let v: Vec<Vec<f64>> = all.chunks(nk).map(|c| c.to_vec()).collect();
                    weights[node] = Some(sample(&times, &v, t, false));
                }
            }
        }
    }
    let mut world = vec![None; n];
    let mut stack: Vec<(usize, Matrix4<f64>)> = f
        .doc
        .default_scene()
        .unwrap()
        .nodes()
        .map(|nd| (nd.index(), Matrix4::identity()))
        .collect();
    while let Some((i, parent)) = stack.pop() {
        let m = parent * trs(&local[i][0], &local[i][1], &local[i][2]);
        world[i] = Some(m);
        for c in f.doc.nodes().nth(i).unwrap().children() {
            stack.push((c.index(), m));
        }
    }
    let mut result = Vec::new();
    for node in f.doc.nodes() {
        let (Some(mesh), Some(skin)) = (node.mesh(), node.skin()) else {
            continue;
        };
        let ibm: Vec<Matrix4<f64>> = skin
            .reader(get)
            .read_inverse_bind_matrices()
            .unwrap()
            .map(|m| Matrix4::from_fn(|r, c| m[c][r] as f64))
            .collect();
        let joint_mats: Vec<Matrix4<f64>> = skin
            .joints()
            .enumerate()
            .map(|(j, nd)| world[nd.index()].unwrap() * ibm[j])
            .collect();
        let prim = mesh.primitives().next().unwrap();
        let r = prim.reader(get);
        let mut pos: Vec<Vector3<f64>> = r
            .read_positions()
            .unwrap()
            .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect();
        let w = weights[node.index()].clone().unwrap_or_default();
        for (k, (tp, _, _)) in r.read_morph_targets().enumerate() {
            for (p, d) in pos.iter_mut().zip(tp.unwrap()) {
                *p += Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64) * w[k];
            }
        }
        let mut blend = vec![Matrix4::zeros(); pos.len()];
        let mut set = 0;
        while let (Some(js), Some(ws)) = (r.read_joints(set), r.read_weights(set)) {
            for (v, (j, wt)) in js.into_u16().zip(ws.into_f32()).enumerate() {
                for c in 0..4 {
                    blend[v] += joint_mats[j[c] as usize] * wt[c] as f64;
                }
            }
            set += 1;
        }
        let skinned = pos
            .iter()
            .zip(&blend)
            .map(|(p, m)| (m * Vector4::new(p.x, p.y, p.z, 1.0)).xyz())
            .collect();
        result.push(skinned);
    }
    result
}

/// `tests/gltf` with its node_modules installed (`npm ci` once if missing).
fn validator_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gltf");
        if !dir.join("node_modules/gltf-validator").exists() {
            let st = Command::new("npm")
                .arg("ci")
                .arg("--no-audit")
                .arg("--no-fund")
                .current_dir(&dir)
                .status();
            assert!(
                st.map(|s| s.success()).unwrap_or(false),
                "npm ci failed in {}",
                dir.display()
            );
        }
        dir
    })
}

/// The Khronos validator's report of a file.
pub fn validate(path: &Path) -> serde_json::Value {
    let dir = validator_dir();
    let o = Command::new("node")
        .arg(dir.join("validate.mjs"))
        .arg(path)
        .output()
        .expect("run node");
    assert!(
        o.status.success(),
        "validator: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}
