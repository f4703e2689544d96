//! A hand-built articulated body for the BVH and connected-rig tests (a
//! fixture, not in the library): 12 bones in a tree (pelvis → spine → chest
//! → head, two arms from the chest with hinged elbows, two legs from the
//! pelvis with a hinged knee and a two-dof knee), in millimetres, Z up,
//! with a moving root and known, time-varying local rotations.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use quadrig::kinematic::{Animation, Bone, Dof, MarkerAttach, Skeleton};

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// One row of the bone table: name, parent, joint, offset, tail.
type Row = (&'static str, Option<usize>, Dof, Vector3<f64>, Vector3<f64>);

// Long on purpose: a literal table of the 12 bones.
/// The skeleton: (name, parent, dof, offset, tail).
#[allow(dead_code)]
pub fn skeleton() -> Skeleton {
    let knee = Dof::Hinge {
        axis: Vector3::x_axis(),
    };
    let knee2 = Dof::Hinge2 {
        flex: Vector3::x_axis(),
        second: Vector3::y_axis(),
    };
    let elbow = Dof::Hinge {
        axis: Unit::new_normalize(v(0.0, 1.0, 0.0)),
    };
    let s = Dof::Spherical;
    let rows: Vec<Row> = vec![
        (
            "pelvis",
            None,
            Dof::Free,
            v(0.0, 0.0, 0.0),
            v(0.0, 0.0, 120.0),
        ),
        ("spine", Some(0), s, v(0.0, 0.0, 120.0), v(0.0, 10.0, 180.0)),
        ("chest", Some(1), s, v(0.0, 10.0, 180.0), v(0.0, 0.0, 200.0)),
        ("head", Some(2), s, v(0.0, 0.0, 200.0), v(0.0, 20.0, 220.0)),
        (
            "upperarm_l",
            Some(2),
            s,
            v(-180.0, 0.0, 160.0),
            v(-280.0, 0.0, 0.0),
        ),
        (
            "forearm_l",
            Some(4),
            elbow,
            v(-280.0, 0.0, 0.0),
            v(-250.0, 0.0, 0.0),
        ),
        (
            "upperarm_r",
            Some(2),
            s,
            v(180.0, 0.0, 160.0),
            v(280.0, 0.0, 0.0),
        ),
        (
            "thigh_r",
            Some(0),
            s,
            v(90.0, 0.0, -60.0),
            v(0.0, 0.0, -420.0),
        ),
        (
            "shank_r",
            Some(7),
            knee,
            v(0.0, 0.0, -420.0),
            v(0.0, 0.0, -400.0),
        ),
        (
            "foot_r",
            Some(8),
            s,
            v(0.0, 0.0, -400.0),
            v(0.0, 150.0, -40.0),
        ),
        (
            "thigh_l",
            Some(0),
            s,
            v(-90.0, 0.0, -60.0),
            v(0.0, 0.0, -420.0),
        ),
        (
            "shank_l",
            Some(10),
            knee2,
            v(0.0, 0.0, -420.0),
            v(0.0, 0.0, -400.0),
        ),
    ];
    Skeleton {
        bones: rows
            .into_iter()
            .map(|(name, parent, dof, offset, tail)| Bone {
                name: name.into(),
                parent,
                dof,
                offset,
                tail,
            })
            .collect(),
    }
}

/// Local rotation of bone b at frame i, following its joint model.
fn rotation(sk: &Skeleton, b: usize, i: usize) -> UnitQuaternion<f64> {
    let t = i as f64 * 0.13 + b as f64 * 0.7;
    match sk.bones[b].dof {
        Dof::Free | Dof::Spherical => UnitQuaternion::from_scaled_axis(v(
            0.6 * (t * 1.1).sin(),
            0.4 * (t * 0.7 + 0.3).cos(),
            0.9 * (t * 0.5).sin(),
        )),
        Dof::Hinge { axis } => UnitQuaternion::from_axis_angle(&axis, 0.2 + 1.1 * t.sin().abs()),
        Dof::Hinge2 { flex, second } => {
            UnitQuaternion::from_axis_angle(&flex, 0.9 * t.sin().abs())
                * UnitQuaternion::from_axis_angle(&second, 0.15 * t.cos())
        }
    }
}

/// The animation over `frames` frames: root walking along +x and bobbing.
#[allow(dead_code)]
pub fn animation(frames: usize) -> Animation {
    let sk = skeleton();
    let nb = sk.bones.len();
    let rotations = (0..frames)
        .flat_map(|i| (0..nb).map(move |b| (i, b)))
        .map(|(i, b)| rotation(&sk, b, i))
        .collect();
    let root = (0..frames)
        .map(|i| {
            v(
                12.0 * i as f64,
                30.0 * (0.2 * i as f64).sin(),
                950.0 + 20.0 * (0.4 * i as f64).cos(),
            )
        })
        .collect();
    let valid = (0..frames).map(|i| i % 7 != 3).collect();
    Animation::new(sk, rotations, root, valid).unwrap()
}

/// Three markers on each of the pelvis, thighs and shanks, one on the head.
#[allow(dead_code)]
pub fn markers() -> Vec<MarkerAttach> {
    let mut out = Vec::new();
    for (bone, n) in [(0usize, 4usize), (3, 1), (7, 3), (8, 3), (10, 3)] {
        for k in 0..n {
            let a = k as f64 * 2.1 + bone as f64;
            out.push(MarkerAttach {
                label: format!("M{bone}_{k}"),
                bone,
                offset: v(60.0 * a.cos(), 50.0 * a.sin(), -40.0 * k as f64 + 10.0),
            });
        }
    }
    out
}

/// Largest distance between two joint positions of the rest pose: the body
/// size that tolerances are relative to.
#[allow(dead_code)]
pub fn body_size(anim: &Animation) -> f64 {
    let p = anim.joint_positions(0);
    p.iter()
        .flat_map(|a| p.iter().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max)
}
