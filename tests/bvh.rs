//! BVH export: write → read back (an independent parse) → forward
//! kinematics gives the animation's joint positions in the file's axes and
//! units; Euler edge cases; bad input is a clear error and leaves the
//! earlier file as it was.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use quadrig::export::bvh::{to_string, write, BvhOptions};
use quadrig::export::bvh_read::{parse, read};
use quadrig::export::euler::EulerOrder;
use quadrig::export::gltf::UpAxis;
use quadrig::kinematic::Animation;

#[path = "common/articulated.rs"]
mod articulated;
use articulated::{animation, body_size};

fn out(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// Largest distance, relative to the body size, between the joints (and
/// leaf tails) of `back` and those of `anim` mapped by `s·C`, matched by
/// bone name.
fn worst_error(anim: &Animation, back: &Animation, opts: &BvhOptions) -> f64 {
    let c = opts.up_axis.to_y_up();
    let size = body_size(anim) * opts.scale;
    let mut worst: f64 = 0.0;
    assert_eq!(back.frames(), anim.frames());
    assert_eq!(back.bones(), anim.bones());
    for i in 0..anim.frames() {
        let want = anim.world_poses(i);
        let got = back.world_poses(i);
        for (b, bone) in anim.skeleton.bones.iter().enumerate() {
            let k = back.skeleton.index_of(&bone.name).unwrap();
            assert_eq!(
                back.skeleton.bones[k]
                    .parent
                    .map(|p| &back.skeleton.bones[p].name),
                bone.parent.map(|p| &anim.skeleton.bones[p].name)
            );
            let w = c * want[b].translation.vector * opts.scale;
            worst = worst.max((got[k].translation.vector - w).norm() / size);
            if anim.skeleton.children(b).is_empty() {
                let wt = c * (want[b] * nalgebra::Point3::from(bone.tail)).coords * opts.scale;
                let gt = (got[k] * nalgebra::Point3::from(back.skeleton.bones[k].tail)).coords;
                worst = worst.max((gt - wt).norm() / size);
            }
        }
    }
    worst
}

#[test]
fn round_trip_gives_the_joint_positions() {
    let anim = animation(40);
    for up in [UpAxis::Z, UpAxis::Y] {
        for scale in [1.0, 0.001, 0.1] {
            for order in [
                EulerOrder::Zxy,
                EulerOrder::Xyz,
                EulerOrder::Zyx,
                EulerOrder::Yzx,
            ] {
                let opts = BvhOptions {
                    up_axis: up,
                    scale,
                    rate: 120.0,
                    order,
                };
                let path = out(&format!("rt_{up:?}_{scale}_{order:?}.bvh"));
                write(&anim, &path, &opts).unwrap();
                let back = read(&path).unwrap();
                assert!((back.frame_time - 1.0 / 120.0).abs() < 1e-15);
                let err = worst_error(&anim, &back.animation, &opts);
                assert!(
                    err < 1e-9,
                    "{up:?} {scale} {order:?}: relative error {err:e}"
                );
            }
        }
    }
}

#[test]
fn exact_axis_change_is_the_gltf_rotation() {
    let v = Vector3::new(0.3, -1.7, 2.9);
    let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -0.8, 1.9));
    for up in [UpAxis::Z, UpAxis::Y] {
        let c = up.to_y_up();
        assert!((up.vector_to_y_up(&v) - c * v).norm() < 1e-15);
        assert!(up.rotation_to_y_up(&q).angle_to(&(c * q * c.inverse())) < 1e-15);
    }
}

#[test]
fn file_layout_is_standard_bvh() {
    let anim = animation(3);
    let text = to_string(&anim, &BvhOptions::default()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "HIERARCHY");
    assert_eq!(lines[1], "ROOT pelvis");
    assert_eq!(lines[3].trim(), "OFFSET 0 0 0");
    assert_eq!(
        lines[4].trim(),
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    );
    assert_eq!(text.matches("JOINT ").count(), anim.bones() - 1);
    // One End Site per leaf: head, forearm_l, upperarm_r, foot_r, shank_l.
    assert_eq!(text.matches("End Site").count(), 5);
    assert_eq!(text.matches('{').count(), text.matches('}').count());
    // Z up → Y up: the spine's offset (0, 0, 120) is written (0, 120, -0).
    assert!(
        text.contains("JOINT spine\n\t{\n\t\tOFFSET 0 120 -0\n"),
        "{text}"
    );
    let motion = lines.iter().position(|l| *l == "MOTION").unwrap();
    assert_eq!(lines[motion + 1], "Frames: 3");
    assert_eq!(lines[motion + 2], "Frame Time: 0.01");
    let values: Vec<&str> = lines[motion + 3].split(' ').collect();
    assert_eq!(values.len(), 3 + 3 * anim.bones());
    assert_eq!(lines.len(), motion + 6);
}

#[test]
fn known_rotation_is_written_as_its_angle() {
    // A root turned 30° about capture z (Z up) is a 30° turn about file y,
    // which ZXY writes as the third (Yrotation) channel.
    let mut anim = animation(1);
    for q in anim.rotations.iter_mut() {
        *q = UnitQuaternion::identity();
    }
    anim.rotations[0] = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
    anim.root_translation[0] = Vector3::new(1.0, 2.0, 3.0);
    let text = to_string(&anim, &BvhOptions::default()).unwrap();
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(&last[..3], &[1.0, 3.0, -2.0]);
    assert!(last[3].abs() < 1e-12 && last[4].abs() < 1e-12);
    assert!((last[5] - 30.0).abs() < 1e-12, "{last:?}");
    assert!(last[6..].iter().all(|v| v.abs() < 1e-12));
}

#[test]
fn gimbal_lock_round_trips() {
    use std::f64::consts::FRAC_PI_2;
    // Every joint at ±90° about the order's middle axis (X for ZXY, in the
    // file's axes: Y up keeps them), plus turns about the other two.
    let mut anim = animation(6);
    let nb = anim.bones();
    for i in 0..6 {
        for b in 0..nb {
            let sign = if (i + b) % 2 == 0 { 1.0 } else { -1.0 };
            let eps = [0.0, 1e-9, 1e-13][i % 3];
            anim.rotations[i * nb + b] =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * b as f64)
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), sign * (FRAC_PI_2 - eps))
                    * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.2 * i as f64);
        }
    }
    let opts = BvhOptions {
        up_axis: UpAxis::Y,
        ..Default::default()
    };
    let back = parse(&to_string(&anim, &opts).unwrap(), Path::new("gimbal.bvh")).unwrap();
    let err = worst_error(&anim, &back.animation, &opts);
    assert!(err < 1e-9, "relative error {err:e}");
    for (q, r) in anim.rotations.iter().zip(&back.animation.rotations) {
        assert!(q.angle_to(r) < 1e-9, "{q:?} vs {r:?}");
    }
}

#[test]
fn bad_input_is_a_clear_error_and_keeps_the_old_file() {
    let path = out("bad_input.bvh");
    std::fs::write(&path, "earlier").unwrap();
    let opts = BvhOptions::default();
    let err =
        |anim: &Animation, opts: &BvhOptions| write(anim, &path, opts).unwrap_err().to_string();

    let mut nan = animation(5);
    let nb = nan.bones();
    nan.rotations[2 * nb + 8] =
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let e = err(&nan, &opts);
    assert!(e.contains("'shank_r'") && e.contains("frame 2"), "{e}");

    let mut empty = animation(2);
    empty.skeleton.bones.clear();
    empty.rotations.clear();
    assert!(err(&empty, &opts).contains("no bones"));

    let mut short = animation(4);
    short.rotations.pop();
    assert!(err(&short, &opts).contains("rotations"));

    let mut inf = animation(4);
    inf.root_translation[3].y = f64::INFINITY;
    assert!(err(&inf, &opts).contains("frame 3"));

    let mut spaced = animation(2);
    spaced.skeleton.bones[3].name = "the head".into();
    assert!(err(&spaced, &opts).contains("\"the head\""));

    let anim = animation(2);
    for (scale, rate) in [(0.0, 100.0), (f64::NAN, 100.0), (1.0, -5.0)] {
        let o = BvhOptions {
            scale,
            rate,
            ..opts
        };
        let e = err(&anim, &o);
        assert!(e.contains("scale") || e.contains("rate"), "{e}");
    }
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "earlier");
}

#[test]
fn reader_errors_name_line_and_joint() {
    let anim = animation(3);
    let text = to_string(&anim, &BvhOptions::default()).unwrap();
    let p = Path::new("x.bvh");
    let e = |t: &str| parse(t, p).unwrap_err().to_string();
    // Truncated motion: the last frame is short.
    let cut = &text[..text.trim_end().rfind(' ').unwrap()];
    let msg = e(cut);
    assert!(
        msg.starts_with("x.bvh: line") && msg.contains("frame 2"),
        "{msg}"
    );
    // A channel the reader does not know, on a named joint.
    let bad = text.replacen("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation", 1);
    let msg = e(&bad);
    assert!(msg.contains("\"spine\"") && msg.contains("line 9"), "{msg}");
    // Position channels on a joint.
    let bad = text.replacen(
        "CHANNELS 3 Zrotation Xrotation Yrotation",
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        1,
    );
    assert!(e(&bad).contains("\"spine\""));
    // A word where a number should be.
    let bad = text.replacen("OFFSET 0 120", "OFFSET 0 abc", 1);
    assert!(e(&bad).contains("\"abc\""));
    // More values than frames, and no MOTION at all.
    assert!(e(&format!("{text} 1.0")).contains("after the 3 frames"));
    let head = &text[..text.find("MOTION").unwrap()];
    assert!(e(head).contains("MOTION"));
    assert!(e("").contains("HIERARCHY"));
    // A non-ASCII channel name is an error, not a panic.
    assert!(e(&text.replacen("Zrotation", "éotation", 1)).contains("unknown channel"));
}
