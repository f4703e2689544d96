//! glTF export: structure, numeric reproduction of `Rig::evaluate_mesh`
//! through glTF's own skinning and morphing (re-read with the `gltf` crate:
//! `common/gltf_eval.rs`, the evaluator `tests/bind.rs` uses too), and the
//! Khronos validator.

use std::path::{Path, PathBuf};

use gltf::animation::util::ReadOutputs;
use gltf::animation::Property;
use nalgebra::Vector3;
#[path = "common/demo_rig.rs"]
mod demo_rig;
use demo_rig::demo_rig;
#[path = "common/gltf_eval.rs"]
mod gltf_eval;
use gltf_eval::{load, positions as gltf_positions, validate};
use quadrig::export::gltf::{write, GltfOptions, UpAxis};
use quadrig::rig::Rig;

fn out(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// `Rig::evaluate_mesh` in metres and glTF axes.
fn expected(rig: &Rig, up: UpAxis, i: usize) -> Vec<Vec<Vector3<f64>>> {
    let c = up.to_y_up();
    (0..rig.meshes.len())
        .map(|m| {
            rig.evaluate_mesh(m, i)
                .iter()
                .map(|p| c * (p * rig.unit_to_metres))
                .collect()
        })
        .collect()
}

/// Largest reproduction error over `frames`, relative to the rig's extent.
fn reproduction_error(rig: &Rig, path: &Path, up: UpAxis, frames: &[usize]) -> f64 {
    let f = load(path);
    let mut worst: f64 = 0.0;
    for &i in frames {
        let want = expected(rig, up, i);
        let got = gltf_positions(&f, i as f64 / rig.rate);
        assert_eq!(got.len(), want.len());
        let all: Vec<&Vector3<f64>> = want.iter().flatten().collect();
        let lo = all
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |a, p| a.inf(p));
        let hi = all
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
        let size = (hi - lo).norm();
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.len(), w.len());
            for (a, b) in g.iter().zip(w) {
                worst = worst.max((a - b).norm() / size);
            }
        }
    }
    worst
}

#[test]
fn structure_matches_rig() {
    let rig = demo_rig(12);
    let path = out("structure.glb");
    write(&rig, &path, &GltfOptions::default()).unwrap();
    let f = load(&path);
    let (nb, nm) = (rig.bones.len(), rig.meshes.len());
    assert_eq!(f.doc.nodes().count(), nb + 2 * nm);
    let skins: Vec<_> = f.doc.skins().collect();
    assert_eq!(skins.len(), 1);
    let joints: Vec<usize> = skins[0].joints().map(|n| n.index()).collect();
    assert_eq!(joints, (0..nb + nm).collect::<Vec<_>>());
    assert_eq!(skins[0].skeleton().map(|n| n.index()), Some(0));
    // Bone hierarchy follows `parent`; leaf joints hang under their bone.
    for (b, bone) in rig.bones.iter().enumerate() {
        let node = f.doc.nodes().nth(b).unwrap();
        assert_eq!(node.name(), Some(bone.name.as_str()));
        for c in node.children() {
            let ci = c.index();
            if ci < nb {
                assert_eq!(rig.bones[ci].parent, Some(b));
            } else {
                assert_eq!(rig.meshes[ci - nb].bone, b);
                assert_eq!(c.children().count(), 0);
            }
        }
    }
    let meshes: Vec<_> = f.doc.meshes().collect();
    assert_eq!(meshes.len(), nm);
    for (gm, rm) in meshes.iter().zip(&rig.meshes) {
        assert_eq!(gm.name(), Some(rm.name.as_str()));
        let prim = gm.primitives().next().unwrap();
        assert_eq!(prim.morph_targets().count(), rm.keys.len());
        let extras: serde_json::Value =
            serde_json::from_str(gm.extras().as_ref().unwrap().get()).unwrap();
        let names: Vec<&str> = extras["targetNames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(
            names,
            rm.keys.iter().map(|k| k.name.as_str()).collect::<Vec<_>>()
        );
        assert_eq!(
            gm.weights().unwrap(),
            vec![0.0f32; rm.keys.len()].as_slice()
        );
        if rm.faces.is_empty() {
            assert_eq!(prim.mode(), gltf::mesh::Mode::Points);
            assert!(prim.indices().is_none());
        } else {
            assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
            assert_eq!(prim.indices().unwrap().count(), rm.faces.len() * 3);
        }
    }
    let anims: Vec<_> = f.doc.animations().collect();
    assert_eq!(anims.len(), 1);
    assert_eq!(anims[0].name(), Some("demo"));
    let count = |p: Property| {
        anims[0]
            .channels()
            .filter(|c| c.target().property() == p)
            .count()
    };
    assert_eq!(count(Property::Translation), nb);
    assert_eq!(count(Property::Rotation), nb);
    assert_eq!(
        count(Property::Scale),
        rig.meshes.iter().filter(|m| m.stretch.is_some()).count()
    );
    assert_eq!(
        count(Property::MorphTargetWeights),
        rig.meshes.iter().filter(|m| !m.keys.is_empty()).count()
    );
    // Rotations: unit and sign-continuous; inputs at frame / rate.
    let get = |_: gltf::Buffer| Some(&f.bin[..]);
    for ch in anims[0].channels() {
        let r = ch.reader(get);
        let times: Vec<f32> = r.read_inputs().unwrap().collect();
        assert_eq!(times.len(), rig.frames);
        for (i, t) in times.iter().enumerate() {
            assert_eq!(*t, (i as f64 / rig.rate) as f32);
        }
        if let ReadOutputs::Rotations(it) = r.read_outputs().unwrap() {
            let q: Vec<[f32; 4]> = it.into_f32().collect();
            for w in q.windows(2) {
                let dot: f32 = w[0].iter().zip(&w[1]).map(|(a, b)| a * b).sum();
                assert!(dot >= 0.0, "rotation sign flips between keys");
            }
            for x in &q {
                let n: f32 = x.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn skinning_reproduces_rig_evaluate() {
    let rig = demo_rig(40);
    let frames = [0, 1, 7, 19, 33, 39];
    for up in [UpAxis::Z, UpAxis::Y] {
        for ext in ["glb", "gltf"] {
            let path = out(&format!("repro_{up:?}.{ext}"));
            write(&rig, &path, &GltfOptions { up_axis: up }).unwrap();
            let err = reproduction_error(&rig, &path, up, &frames);
            println!("{up:?} .{ext}: max error / rig size = {err:.3e}");
            assert!(err < 1e-6, "{up:?} .{ext}: relative error {err:e}");
        }
    }
}

#[test]
fn error_is_detected_when_the_rig_changes() {
    // The comparison can fail: a file written from one rig does not
    // reproduce a rig whose weights differ.
    let rig = demo_rig(10);
    let path = out("mismatch.glb");
    write(&rig, &path, &GltfOptions::default()).unwrap();
    let mut other = rig.clone();
    other.meshes[1].weights[5 * 3 + 1] += 0.5;
    assert!(reproduction_error(&other, &path, UpAxis::Z, &[5]) > 1e-4);
    let mut other = rig.clone();
    other.meshes[1].stretch.as_mut().unwrap()[5] *= 1.05;
    assert!(reproduction_error(&other, &path, UpAxis::Z, &[5]) > 1e-4);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let rig = demo_rig(5);
    let opts = GltfOptions::default();
    let e = write(&rig, &out("x.obj"), &opts).unwrap_err().to_string();
    assert!(e.contains("x.obj"), "{e}");
    let mut r = rig.clone();
    r.bones[1].pose.pop();
    let e = write(&r, &out("bad.glb"), &opts).unwrap_err().to_string();
    assert!(e.contains("thigh_r") && e.contains("4 poses"), "{e}");
    let mut r = rig.clone();
    r.meshes[0].keys[1].deltas.pop();
    assert!(write(&r, &out("bad.glb"), &opts)
        .unwrap_err()
        .to_string()
        .contains("pelvis_key1"));
    let mut r = rig.clone();
    r.meshes[0].faces[3][1] = 99;
    assert!(write(&r, &out("bad.glb"), &opts)
        .unwrap_err()
        .to_string()
        .contains("face 3"));
    let mut r = rig.clone();
    r.meshes[1].stretch.as_mut().unwrap()[2] = f64::NAN;
    assert!(write(&r, &out("bad.glb"), &opts)
        .unwrap_err()
        .to_string()
        .contains("frame 2"));
    let mut r = rig.clone();
    r.meshes[2].vertices[1].x = f64::INFINITY;
    assert!(write(&r, &out("bad.glb"), &opts)
        .unwrap_err()
        .to_string()
        .contains("vertex 1"));
    let mut r = rig;
    r.rate = 0.0;
    assert!(write(&r, &out("bad.glb"), &opts).is_err());
    assert!("q".parse::<UpAxis>().is_err());
    assert!("y".parse::<UpAxis>().is_err()); // one spelling (crate::names)
    assert_eq!("Y".parse::<UpAxis>().unwrap(), UpAxis::Y);
}

#[test]
fn khronos_validator_is_clean() {
    let rig = demo_rig(30);
    for up in [UpAxis::Z, UpAxis::Y] {
        for ext in ["glb", "gltf"] {
            let path = out(&format!("validate_{up:?}.{ext}"));
            write(&rig, &path, &GltfOptions { up_axis: up }).unwrap();
            let report = validate(&path);
            let issues = &report["issues"];
            println!(
                "{}: errors {} warnings {} infos {} hints {} ({} bytes)",
                path.display(),
                issues["numErrors"],
                issues["numWarnings"],
                issues["numInfos"],
                issues["numHints"],
                std::fs::metadata(&path).unwrap().len()
            );
            assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
            assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
            assert_eq!(issues["numInfos"], 0, "{:#}", issues["messages"]);
        }
    }
}

#[test]
fn khronos_validator_sees_a_broken_file() {
    // The clean report above means something: the validator reads both the
    // JSON and the external .bin, and flags a wrong POSITION bound.
    let rig = demo_rig(4);
    let path = out("broken.gltf");
    write(&rig, &path, &GltfOptions::default()).unwrap();
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let pos = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize;
    doc["accessors"][pos]["max"][0] = serde_json::json!(123.0);
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let report = validate(&path);
    assert!(
        report["issues"]["numErrors"].as_u64().unwrap() > 0,
        "{report:#}"
    );
    assert_eq!(report["info"]["resources"][0]["storage"], "external");
}

#[test]
fn variants_validate_and_reproduce() {
    // Two root bones, a bone without mesh, a mesh without keys or faces, a
    // single frame and no frames at all.
    let mut rig = demo_rig(6);
    let mut extra = rig.bones[0].clone();
    extra.name = "prop".into();
    extra.parent = None;
    for p in &mut extra.pose {
        p.translation.vector.x += 300.0;
    }
    rig.bones.push(extra);
    let mut plain = rig.meshes[2].clone();
    plain.name = "prop_points".into();
    plain.bone = 3;
    plain.keys.clear();
    plain.weights.clear();
    rig.meshes.push(plain);
    rig.bones.push({
        let mut b = rig.bones[2].clone();
        b.name = "foot_r".into();
        b.parent = Some(2);
        b
    });
    for frames in [6, 1, 0] {
        let mut r = rig.clone();
        r.frames = frames;
        for b in &mut r.bones {
            b.pose.truncate(frames);
        }
        for m in &mut r.meshes {
            m.weights.truncate(frames * m.keys.len());
            if let Some(s) = &mut m.stretch {
                s.truncate(frames);
            }
        }
        let path = out(&format!("variant_{frames}.glb"));
        write(&r, &path, &GltfOptions::default()).unwrap();
        let issues = &validate(&path)["issues"];
        assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
        assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
        assert_eq!(issues["numInfos"], 0, "{:#}", issues["messages"]);
        let f = load(&path);
        // A common root node (also a joint) above the two root bones.
        let (nb, nm) = (r.bones.len(), r.meshes.len());
        assert_eq!(f.doc.nodes().count(), nb + 2 * nm + 1);
        let skin = f.doc.skins().next().unwrap();
        assert_eq!(skin.skeleton().map(|n| n.index()), Some(nb + 2 * nm));
        assert_eq!(skin.joints().count(), nb + nm + 1);
        assert_eq!(f.doc.animations().count(), usize::from(frames > 0));
        if frames > 0 {
            let err = reproduction_error(&r, &path, UpAxis::Z, &(0..frames).collect::<Vec<_>>());
            assert!(err < 1e-6, "{frames} frames: relative error {err:e}");
        } else {
            // Unanimated, the file shows the rest pose: rest · offset · v.
            let c = UpAxis::Z.to_y_up();
            let got = gltf_positions(&f, 0.0);
            for (g, m) in got.iter().zip(&r.meshes) {
                let rest = r.bones[m.bone].rest * m.offset;
                for (a, v) in g.iter().zip(&m.vertices) {
                    let want = c * ((rest * nalgebra::Point3::from(*v)).coords * r.unit_to_metres);
                    assert!((a - want).norm() < 1e-6, "rest vertex {a} vs {want}");
                }
            }
        }
    }
}
