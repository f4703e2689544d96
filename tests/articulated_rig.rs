//! The connected rig of an animated skeleton (`rig_build::articulated`):
//! bones on their joints at every frame, connection flags, rotation-only
//! Blender basis below the root, marker meshes, and its glTF (node
//! hierarchy with local TRS per frame) re-read to the same joint positions
//! and clean under the Khronos validator.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use quadrig::export::gltf::{write, GltfOptions, UpAxis};
use quadrig::rig_build::build_articulated_rig;

#[path = "common/articulated.rs"]
mod articulated;
use articulated::{animation, body_size, markers};

fn out(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

#[test]
fn bones_sit_on_the_joints_at_every_frame() {
    let anim = animation(25);
    let rig = build_articulated_rig(&anim, &markers(), "body", 100.0, 0.001).unwrap();
    let size = body_size(&anim);
    let names: Vec<&str> = rig.bones.iter().map(|b| b.name.as_str()).collect();
    let connected: Vec<&str> = rig
        .bones
        .iter()
        .filter(|b| b.connected)
        .map(|b| b.name.as_str())
        .collect();
    // The hips and the arms start away from their parent's tail.
    assert_eq!(
        connected,
        [
            "spine",
            "chest",
            "head",
            "forearm_l",
            "shank_r",
            "foot_r",
            "shank_l"
        ],
        "{names:?}"
    );
    let joints: Vec<&str> = rig.bones.iter().map(|b| b.joint.as_str()).collect();
    assert_eq!(joints[0], "root");
    assert_eq!(joints[8], "hinge"); // knee axis x ⟂ the shank (−z)
    assert_eq!(joints[5], "hinge"); // elbow axis y ⟂ the forearm (−x)
    assert_eq!(joints[11], "universal"); // two-dof knee
    for i in 0..anim.frames() {
        let p = anim.joint_positions(i);
        for (b, bone) in rig.bones.iter().enumerate() {
            let pose = &bone.pose[i];
            assert!((pose.translation.vector - p[b]).norm() < 1e-12 * size);
            let tail_world = pose * Point3::new(0.0, (bone.tail - bone.head).norm(), 0.0);
            let want = anim.world_poses(i)[b] * Point3::from(anim.skeleton.bones[b].tail);
            assert!(
                (tail_world - want).norm() < 1e-9 * size,
                "{} frame {i}",
                bone.name
            );
            if bone.connected {
                let parent = &rig.bones[bone.parent.unwrap()];
                let ptail =
                    parent.pose[i] * Point3::new(0.0, (parent.tail - parent.head).norm(), 0.0);
                assert!((ptail.coords - p[b]).norm() < 1e-9 * size, "{}", bone.name);
            }
            // Below the root the Blender basis is a pure rotation.
            let basis = rig.blender_basis(b, i);
            if bone.parent.is_some() {
                assert!(
                    basis.translation.vector.norm() < 1e-9 * size,
                    "{}",
                    bone.name
                );
            }
        }
        // Marker meshes follow their bones rigidly.
        let want = anim.marker_positions(i, &markers());
        let mut got = Vec::new();
        for m in 0..rig.meshes.len() {
            got.extend(rig.evaluate_mesh(m, i));
        }
        let mut want_by_mesh = Vec::new();
        for mesh in &rig.meshes {
            for label in &mesh.marker_labels {
                let k = markers().iter().position(|m| &m.label == label).unwrap();
                want_by_mesh.push(want[k]);
            }
        }
        for (a, b) in got.iter().zip(&want_by_mesh) {
            assert!((a - b).norm() < 1e-9 * size);
        }
    }
    // Hinge bones' x axis is the hinge axis (the Limit Rotation convention).
    let x = rig.bones[8].rest.rotation * Vector3::x();
    assert!((x - Vector3::x()).norm() < 1e-12);
    assert_eq!(rig.meshes.len(), 5);
    assert_eq!(rig.meshes[0].faces.len(), 4); // 4 pelvis markers: a tetrahedron
}

#[test]
fn bad_input_is_an_error() {
    let anim = animation(3);
    let mut m = markers();
    m[0].bone = 40;
    let e = build_articulated_rig(&anim, &m, "b", 100.0, 1.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("'M0_0'") && e.contains("40"), "{e}");
    let mut zero = animation(3);
    zero.skeleton.bones[3].tail = Vector3::zeros();
    let e = build_articulated_rig(&zero, &[], "b", 100.0, 1.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("'head'") && e.contains("zero length"), "{e}");
    let mut nan = animation(3);
    nan.root_translation[1].x = f64::NAN;
    let e = build_articulated_rig(&nan, &[], "b", 100.0, 1.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 1"), "{e}");
    assert!(build_articulated_rig(&anim, &[], "b", 0.0, 1.0).is_err());
}

/// World transform of every node at key `i` of the file's one animation.
fn gltf_world(path: &Path, i: usize) -> (Vec<String>, Vec<Option<usize>>, Vec<Isometry3<f64>>) {
    let g = gltf::Gltf::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let blob = g.blob.clone().unwrap();
    let doc = g.document;
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut local: Vec<Isometry3<f64>> = nodes
        .iter()
        .map(|n| {
            let (t, r, _) = n.transform().decomposed();
            iso(&t, &r)
        })
        .collect();
    let anim = doc.animations().next().unwrap();
    for ch in anim.channels() {
        let r = ch.reader(|_| Some(&blob[..]));
        let n = ch.target().node().index();
        let l = &mut local[n];
        match r.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Translations(mut it) => {
                let t = it.nth(i).unwrap();
                *l = iso(
                    &t,
                    &[
                        l.rotation.i as f32,
                        l.rotation.j as f32,
                        l.rotation.k as f32,
                        l.rotation.w as f32,
                    ],
                );
            }
            gltf::animation::util::ReadOutputs::Rotations(it) => {
                let q = it.into_f32().nth(i).unwrap();
                let t = l.translation.vector;
                *l = iso(&[t.x as f32, t.y as f32, t.z as f32], &q);
            }
            _ => {}
        }
    }
    let mut parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let mut world = local.clone();
    // Parents may come after children in node order: resolve by depth.
    for (n, w) in world.iter_mut().enumerate() {
        let mut p = parent[n];
        while let Some(k) = p {
            *w = local[k] * *w;
            p = parent[k];
        }
    }
    let names = nodes
        .iter()
        .map(|n| n.name().unwrap_or("").to_string())
        .collect();
    (names, parent, world)
}

fn iso(t: &[f32; 3], r: &[f32; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0] as f64, t[1] as f64, t[2] as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r[3] as f64,
            r[0] as f64,
            r[1] as f64,
            r[2] as f64,
        )),
    )
}

#[test]
fn gltf_has_the_hierarchy_and_the_joint_positions() {
    let anim = animation(12);
    let u = 0.001;
    let rig = build_articulated_rig(&anim, &markers(), "body", 100.0, u).unwrap();
    let path = out("articulated.glb");
    write(&rig, &path, &GltfOptions { up_axis: UpAxis::Z }).unwrap();
    let c = UpAxis::Z.to_y_up();
    let size = body_size(&anim) * u;
    let mut worst: f64 = 0.0;
    for i in 0..anim.frames() {
        let (names, parent, world) = gltf_world(&path, i);
        let p = anim.joint_positions(i);
        for (b, bone) in anim.skeleton.bones.iter().enumerate() {
            let n = names.iter().position(|x| x == &bone.name).unwrap();
            let want_parent = bone.parent.map(|q| anim.skeleton.bones[q].name.clone());
            assert_eq!(parent[n].map(|k| names[k].clone()), want_parent);
            worst = worst.max((world[n].translation.vector - c * p[b] * u).norm() / size);
        }
    }
    // f32 in the file: 1e-6 of the body size.
    assert!(worst < 1e-6, "relative error {worst:e}");
    let report = validate(&path);
    let issues = &report["issues"];
    assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
    assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
    // Without markers there are no meshes: the skin is unused, still valid.
    let bare = build_articulated_rig(&anim, &[], "bare", 100.0, u).unwrap();
    let path = out("articulated_bare.glb");
    write(&bare, &path, &GltfOptions::default()).unwrap();
    let issues = &validate(&path)["issues"];
    assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
    assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
}

fn validate(path: &Path) -> serde_json::Value {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gltf");
    if !dir.join("node_modules/gltf-validator").exists() {
        let st = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund"])
            .current_dir(&dir)
            .status();
        assert!(st.map(|s| s.success()).unwrap_or(false), "npm ci failed");
    }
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
