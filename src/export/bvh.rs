//! BVH (Biovision hierarchy) writer for an [`Animation`], the interchange
//! animators and retargeting tools read.
//!
//! # What is written
//!
//! `HIERARCHY`: the skeleton depth first, `ROOT` for bone 0 and `JOINT` for
//! the others, each with `OFFSET` = `Bone::offset` (its joint centre in the
//! parent's frame; the root's is 0 0 0, its position being the channels)
//! and an `End Site` at `Bone::tail` for every bone without children. The
//! root has 6 channels, `Xposition Yposition Zposition` then three rotation
//! channels; every other joint has the three rotation channels only (its
//! offset is constant: bones stay attached). `MOTION`: one line per frame,
//! the channels in hierarchy order, rotations in degrees; `Frame Time` =
//! 1 / rate. Frames not determined by the data (`Animation::valid` false)
//! are written as they are, interpolated: BVH has no way to mark them.
//!
//! # Conventions
//!
//! A BVH joint's transform is `Trans(OFFSET + position) · R_a · R_b · R_c`
//! for rotation channels `a b c` (`super::euler`), composed down the
//! hierarchy, with every joint frame parallel to the file's axes at zero
//! rotation: exactly the contract's `T_b = T_parent · Trans(offset_b) ·
//! Rot(q_b)` (`crate::kinematic::skeleton`), so rotations are written as
//! they are, decomposed in [`BvhOptions::order`] (default Biovision's ZXY).
//!
//! Axes and units. BVH tools expect +Y up. With `C` the rotation taking the
//! capture's axes to Y-up (`UpAxis::to_y_up`, the one glTF uses: for Z-up
//! `(x, y, z) → (x, z, −y)`) and `s` = [`BvhOptions::scale`], the file holds
//! offsets `s·C·offset`, end sites `s·C·tail`, root positions `s·C·t` and
//! rotations `C·q·C⁻¹`, so that every joint of the file is at `s·C·p` where
//! the animation has it at `p`. Blender's BVH importer with its defaults
//! (forward −Z, up Y) maps the file back to Z-up capture axes.
//!
//! Numbers are written in Rust's shortest round-trip form (never an
//! exponent), so reading the file back (`super::bvh_read`) gives the joint
//! positions to rounding (tests/bvh.rs: 1e-9 relative).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::euler::{to_euler, EulerOrder};
use super::gltf::UpAxis;
use crate::io::atomic::write_atomic;
use crate::kinematic::Animation;
use crate::{Error, Result};

/// How an animation is written as BVH.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhOptions {
    /// Up axis of the capture; the file is always +Y up.
    pub up_axis: UpAxis,
    /// File units per capture unit (e.g. 0.1 for a mm capture written in cm).
    pub scale: f64,
    /// Frames per second (`Frame Time` = 1 / rate).
    pub rate: f64,
    /// Order of every joint's rotation channels.
    pub order: EulerOrder,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            up_axis: UpAxis::Z,
            scale: 1.0,
            rate: 100.0,
            order: EulerOrder::Zxy,
        }
    }
}

/// Write `anim` to `path` as BVH, atomically (`crate::io::atomic`): on any
/// error the file that was there before is left as it was.
pub fn write(anim: &Animation, path: &Path, options: &BvhOptions) -> Result<()> {
    let text = to_string(anim, options)?;
    write_atomic(path, text.as_bytes())
}

/// The BVH text of `anim` (module docs).
pub fn to_string(anim: &Animation, options: &BvhOptions) -> Result<String> {
    check(anim, options)?;
    let order = depth_first(anim);
    let mut out = String::with_capacity(64 * anim.bones() + 16 * anim.rotations.len());
    out.push_str("HIERARCHY\n");
    hierarchy(anim, options, &mut out);
    motion(anim, options, &order, &mut out);
    Ok(out)
}

fn bad(msg: String) -> Result<()> {
    Err(Error::invalid(format!("BVH: {msg}")))
}

/// Check the options and every number the writer uses, naming the bone and
/// frame of the first bad one.
fn check(anim: &Animation, options: &BvhOptions) -> Result<()> {
    if !(options.scale.is_finite() && options.scale > 0.0) {
        return bad(format!("scale {} is not a positive number", options.scale));
    }
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return bad(format!("frame rate {} is not positive", options.rate));
    }
    anim.check()?;
    for bone in &anim.skeleton.bones {
        let name = &bone.name;
        if name
            .chars()
            .any(|c| c.is_whitespace() || c == '{' || c == '}')
        {
            return bad(format!(
                "bone name {name:?} has white space or a brace, which BVH cannot hold"
            ));
        }
    }
    Ok(())
}

/// Bones in depth-first order (children in index order): the order of the
/// HIERARCHY blocks and of the MOTION channels.
fn depth_first(anim: &Animation) -> Vec<usize> {
    let sk = &anim.skeleton;
    let mut order = Vec::with_capacity(sk.bones.len());
    let mut stack = vec![0];
    while let Some(b) = stack.pop() {
        order.push(b);
        stack.extend(sk.children(b).into_iter().rev());
    }
    order
}

fn vec_text(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn channels(order: EulerOrder) -> String {
    order
        .axes()
        .iter()
        .map(|&a| format!("{}rotation", ["X", "Y", "Z"][a]))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The HIERARCHY blocks, written without recursion (an explicit stack of
/// bones still to open, and closing braces when a subtree is done).
fn hierarchy(anim: &Animation, options: &BvhOptions, out: &mut String) {
    let sk = &anim.skeleton;
    let up = options.up_axis;
    let s = options.scale;
    let rot = channels(options.order);
    // (bone, depth) to open; None = close the block at this depth.
    let mut stack: Vec<(Option<usize>, usize)> = vec![(Some(0), 0)];
    while let Some((item, depth)) = stack.pop() {
        let pad = "\t".repeat(depth);
        let Some(b) = item else {
            let _ = writeln!(out, "{pad}}}");
            continue;
        };
        let bone = &sk.bones[b];
        let kind = if b == 0 { "ROOT" } else { "JOINT" };
        let _ = writeln!(out, "{pad}{kind} {}\n{pad}{{", bone.name);
        let offset = if b == 0 {
            Vector3::zeros()
        } else {
            up.vector_to_y_up(&bone.offset) * s
        };
        let _ = writeln!(out, "{pad}\tOFFSET {}", vec_text(&offset));
        if b == 0 {
            let _ = writeln!(out, "{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}");
        } else {
            let _ = writeln!(out, "{pad}\tCHANNELS 3 {rot}");
        }
        let children = sk.children(b);
        if children.is_empty() {
            let tail = up.vector_to_y_up(&bone.tail) * s;
            let _ = writeln!(
                out,
                "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {}\n{pad}\t}}",
                vec_text(&tail)
            );
        }
        stack.push((None, depth));
        for &ch in children.iter().rev() {
            stack.push((Some(ch), depth + 1));
        }
    }
}

fn motion(anim: &Animation, options: &BvhOptions, order: &[usize], out: &mut String) {
    let up = options.up_axis;
    let _ = writeln!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}",
        anim.frames(),
        1.0 / options.rate
    );
    let mut line: Vec<String> = Vec::with_capacity(3 * order.len() + 3);
    for i in 0..anim.frames() {
        line.clear();
        let t = up.vector_to_y_up(&anim.root_translation[i]) * options.scale;
        line.extend(t.iter().map(|v| v.to_string()));
        for &b in order {
            let q = up.rotation_to_y_up(anim.local_rotation(i, b));
            line.extend(
                to_euler(&q, options.order)
                    .iter()
                    .map(|a| a.to_degrees().to_string()),
            );
        }
        out.push_str(&line.join(" "));
        out.push('\n');
    }
}
