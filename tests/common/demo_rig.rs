//! A small hand-built [`Rig`] for the exporter tests (a fixture, not in the
//! library): a three-bone chain (pelvis → thigh → shank) in millimetres, Z
//! up, with non-trivial
//! rest and per-frame poses, two boxed meshes (triangles) and one point
//! mesh, shape keys with non-trivial weights and a stretched mesh.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use quadrig::rig::{Rig, RigBone, RigMesh, ShapeKey};

fn iso(t: [f64; 3], axis: [f64; 3], angle: f64) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(Vector3::from(axis));
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_axis_angle(&axis, angle),
    )
}

/// Eight corners of a box of half-sizes `h` centred at the origin, and its
/// twelve triangles (outward winding).
fn cuboid(h: [f64; 3]) -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let v = (0..8)
        .map(|i| {
            Vector3::new(
                if i & 1 == 0 { -h[0] } else { h[0] },
                if i & 2 == 0 { -h[1] } else { h[1] },
                if i & 4 == 0 { -h[2] } else { h[2] },
            )
        })
        .collect();
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (v, f)
}

/// `n` shape keys over `nv` vertices with smooth, distinct deltas (mm).
fn keys(tag: &str, n: usize, nv: usize) -> Vec<ShapeKey> {
    (0..n)
        .map(|k| ShapeKey {
            name: format!("{tag}_key{k}"),
            deltas: (0..nv)
                .map(|v| {
                    let a = (k * 7 + v * 3) as f64;
                    Vector3::new(
                        8.0 * (0.9 * a).sin(),
                        6.0 * (1.3 * a).cos(),
                        5.0 * (0.4 * a + 1.0).sin(),
                    )
                })
                .collect(),
            min: -2.0,
            max: 2.0,
        })
        .collect()
}

fn weights(frames: usize, n: usize, phase: f64) -> Vec<f64> {
    (0..frames)
        .flat_map(|i| (0..n).map(move |k| 0.3 + 0.9 * (0.21 * i as f64 + phase + k as f64).sin()))
        .collect()
}

// Long on purpose: a literal fixture, the rig's bones, meshes and keys
// written out one after the other.
/// The demo rig with `frames` frames at 100 Hz.
#[allow(dead_code)]
pub fn demo_rig(frames: usize) -> Rig {
    let t = |i: usize| i as f64 * 0.17;
    let rest = [
        iso([30.0, -20.0, 1000.0], [0.2, 0.1, 1.0], 0.4),
        iso([110.0, 10.0, 960.0], [1.0, 0.3, -0.2], 2.9),
        iso([120.0, 40.0, 540.0], [0.9, -0.2, 0.1], 3.3),
    ];
    let parents = [None, Some(0), Some(1)];
    let names = ["pelvis", "thigh_r", "shank_r"];
    // Poses: rest relative transforms perturbed by frame-dependent rotations,
    // the root also translating.
    let mut poses: [Vec<Isometry3<f64>>; 3] = Default::default();
    for i in 0..frames {
        let root = iso(
            [5.0 * t(i), 40.0 * t(i).sin(), 15.0 * (2.0 * t(i)).cos()],
            [0.1, 0.3, 1.0],
            0.3 * t(i).sin(),
        ) * rest[0];
        let thigh = root
            * (rest[0].inverse() * rest[1])
            * iso([0.0, 0.0, 0.0], [1.0, 0.2, 0.1], 0.6 * (1.1 * t(i)).sin());
        let shank = thigh
            * (rest[1].inverse() * rest[2])
            * iso(
                [0.0, 2.0 * t(i).sin(), 0.0],
                [1.0, 0.0, 0.0],
                0.8 * (0.9 * t(i) + 0.5).sin().abs(),
            );
        poses[0].push(root);
        poses[1].push(thigh);
        poses[2].push(shank);
    }
    let bones = (0..3)
        .map(|b| RigBone {
            name: names[b].into(),
            parent: parents[b],
            head: rest[b].translation.vector,
            tail: rest[b] * nalgebra::Point3::new(0.0, 400.0, 0.0).coords,
            rest: rest[b],
            pose: poses[b].clone(),
            joint: ["root", "universal", "hinge"][b].into(),
            connected: false,
        })
        .collect();

    let (pv, pf) = cuboid([120.0, 80.0, 60.0]);
    let (tv, tf) = cuboid([60.0, 200.0, 55.0]);
    let point_v: Vec<Vector3<f64>> = (0..5)
        .map(|v| {
            Vector3::new(
                40.0 * (v as f64).cos(),
                35.0 * v as f64,
                30.0 * (v as f64).sin(),
            )
        })
        .collect();
    let meshes = vec![
        RigMesh {
            name: "pelvis_mesh".into(),
            bone: 0,
            offset: iso([10.0, 30.0, -5.0], [0.0, 1.0, 0.3], 0.7),
            marker_labels: (0..8).map(|v| format!("P{v}")).collect(),
            keys: keys("pelvis", 2, pv.len()),
            vertices: pv,
            faces: pf,
            weights: weights(frames, 2, 0.0),
            stretch: None,
        },
        RigMesh {
            name: "thigh_mesh".into(),
            bone: 1,
            offset: iso([-8.0, 210.0, 12.0], [0.4, 0.2, 1.0], -1.1),
            marker_labels: (0..8).map(|v| format!("T{v}")).collect(),
            keys: keys("thigh", 3, tv.len()),
            vertices: tv,
            faces: tf,
            weights: weights(frames, 3, 1.3),
            stretch: Some(
                (0..frames)
                    .map(|i| 1.0 + 0.15 * (0.3 * i as f64).sin())
                    .collect(),
            ),
        },
        RigMesh {
            name: "shank_markers".into(),
            bone: 2,
            offset: iso([5.0, 180.0, -20.0], [1.0, 1.0, 0.0], 0.5),
            marker_labels: (0..5).map(|v| format!("S{v}")).collect(),
            keys: keys("shank", 1, point_v.len()),
            vertices: point_v,
            faces: Vec::new(),
            weights: weights(frames, 1, 2.1),
            stretch: None,
        },
    ];
    Rig {
        name: "demo".into(),
        rate: 100.0,
        frames,
        unit_to_metres: 0.001,
        bones,
        meshes,
    }
}
