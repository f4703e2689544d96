//! A small BVH reader: the subset [`super::bvh`] writes and most tools
//! write (a root with 3 position and 3 rotation channels, joints with 3
//! rotation channels in any order, `End Site`s), read back as an
//! [`Animation`] in the file's own axes and units. It exists so that the
//! writer's round trip is checked against an independent parse.
//!
//! Bones come in file order (depth first). Every joint is read as
//! spherical (BVH does not say which joints are hinges); a bone's tail is
//! its `End Site`, else its first child's offset. The root's position
//! channels are its position (its `OFFSET` is not added, as Blender's
//! importer reads them; the writer's root `OFFSET` is 0 0 0 so either
//! reading agrees). Errors name the file, the line and the joint.

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};

use super::euler::axis_rotation;
use crate::kinematic::{Animation, Bone, Dof, Skeleton};
use crate::{Error, Result};

/// A BVH file read: the animation and its frame time (seconds).
#[derive(Clone, Debug)]
pub struct Bvh {
    pub animation: Animation,
    pub frame_time: f64,
}

/// Read the BVH file at `path`.
pub fn read(path: &Path) -> Result<Bvh> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse(&text, path)
}

/// One channel of a joint: a position (axis) or a rotation (axis).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Channel {
    Position(usize),
    Rotation(usize),
}

struct Tokens<'a> {
    items: Vec<(usize, &'a str)>,
    at: usize,
    path: &'a Path,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, path: &'a Path) -> Self {
        let items = text
            .lines()
            .enumerate()
            .flat_map(|(n, l)| l.split_whitespace().map(move |t| (n + 1, t)))
            .collect();
        Tokens { items, at: 0, path }
    }
    fn line(&self) -> usize {
        self.items
            .get(self.at)
            .or(self.items.last())
            .map_or(1, |t| t.0)
    }
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::format(self.path, format!("line {}: {msg}", self.line()))
    }
    fn next(&mut self, what: &str) -> Result<&'a str> {
        let t = self
            .items
            .get(self.at)
            .map(|t| t.1)
            .ok_or_else(|| self.err(format!("file ends where {what} was expected")))?;
        self.at += 1;
        Ok(t)
    }
    fn peek(&self) -> Option<&'a str> {
        self.items.get(self.at).map(|t| t.1)
    }
    fn expect(&mut self, word: &str, context: &str) -> Result<()> {
        let t = self.next(word)?;
        if t.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            self.at -= 1;
            Err(self.err(format!("{context}: expected {word:?}, found {t:?}")))
        }
    }
    fn number(&mut self, context: &str) -> Result<f64> {
        let t = self.next(&format!("a number ({context})"))?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => {
                self.at -= 1;
                Err(self.err(format!("{context}: {t:?} is not a finite number")))
            }
        }
    }
    fn vector(&mut self, context: &str) -> Result<Vector3<f64>> {
        Ok(Vector3::new(
            self.number(context)?,
            self.number(context)?,
            self.number(context)?,
        ))
    }
}

/// A joint as parsed: bone fields and channels.
struct Joint {
    name: String,
    parent: Option<usize>,
    offset: Vector3<f64>,
    tail: Option<Vector3<f64>>,
    channels: Vec<Channel>,
}

fn channel(tokens: &mut Tokens<'_>, joint: &str) -> Result<Channel> {
    let t = tokens.next("a channel name")?;
    let lower = t.to_ascii_lowercase();
    let axis = match lower.chars().next() {
        Some('x') => 0,
        Some('y') => 1,
        Some('z') => 2,
        _ => 3,
    };
    match (lower.get(1..).unwrap_or(""), axis) {
        ("position", a) if a < 3 => Ok(Channel::Position(a)),
        ("rotation", a) if a < 3 => Ok(Channel::Rotation(a)),
        _ => {
            tokens.at -= 1;
            Err(tokens.err(format!("joint {joint:?}: unknown channel {t:?}")))
        }
    }
}

/// Check a joint's channels: the root 3 positions and 3 rotations, the
/// others 3 rotations, each axis once.
fn check_channels(tokens: &Tokens<'_>, j: &Joint) -> Result<()> {
    let rot: Vec<usize> = j
        .channels
        .iter()
        .filter_map(|c| match c {
            Channel::Rotation(a) => Some(*a),
            _ => None,
        })
        .collect();
    let pos: Vec<usize> = j
        .channels
        .iter()
        .filter_map(|c| match c {
            Channel::Position(a) => Some(*a),
            _ => None,
        })
        .collect();
    let distinct = |v: &[usize]| v.len() == 3 && v.iter().fold(0u8, |m, a| m | 1 << a) == 7;
    let pos_ok = if j.parent.is_none() {
        distinct(&pos)
    } else {
        pos.is_empty()
    };
    if !distinct(&rot) || !pos_ok {
        let want = if j.parent.is_none() {
            "3 position and 3 rotation channels"
        } else {
            "3 rotation channels (position channels are only read on the root)"
        };
        return Err(tokens.err(format!("joint {:?}: expected {want}", j.name)));
    }
    Ok(())
}

/// One `ROOT`/`JOINT` header to its opening brace, OFFSET and CHANNELS.
fn joint_header(tokens: &mut Tokens<'_>, parent: Option<usize>) -> Result<Joint> {
    let name = tokens.next("a joint name")?.to_string();
    tokens.expect("{", &format!("joint {name:?}"))?;
    tokens.expect("OFFSET", &format!("joint {name:?}"))?;
    let offset = tokens.vector(&format!("joint {name:?} OFFSET"))?;
    tokens.expect("CHANNELS", &format!("joint {name:?}"))?;
    let n = tokens.number(&format!("joint {name:?} CHANNELS"))?;
    if !(n.fract() == 0.0 && (0.0..=6.0).contains(&n)) {
        tokens.at -= 1;
        return Err(tokens.err(format!("joint {name:?}: bad channel count {n}")));
    }
    let mut j = Joint {
        name,
        parent,
        offset,
        tail: None,
        channels: Vec::new(),
    };
    for _ in 0..n as usize {
        let c = channel(tokens, &j.name)?;
        j.channels.push(c);
    }
    check_channels(tokens, &j)?;
    Ok(j)
}

/// The HIERARCHY section: joints in file order (parents first).
fn hierarchy(tokens: &mut Tokens<'_>) -> Result<Vec<Joint>> {
    tokens.expect("HIERARCHY", "start of file")?;
    tokens.expect("ROOT", "HIERARCHY")?;
    let mut joints = vec![joint_header(tokens, None)?];
    let mut open = vec![0usize];
    while let Some(&cur) = open.last() {
        let t = tokens.next("JOINT, End Site or '}'")?;
        match t.to_ascii_uppercase().as_str() {
            "JOINT" => {
                joints.push(joint_header(tokens, Some(cur))?);
                open.push(joints.len() - 1);
            }
            "END" => {
                let ctx = format!("End Site of {:?}", joints[cur].name);
                tokens.expect("Site", &ctx)?;
                tokens.expect("{", &ctx)?;
                tokens.expect("OFFSET", &ctx)?;
                joints[cur].tail = Some(tokens.vector(&ctx)?);
                tokens.expect("}", &ctx)?;
            }
            "}" => {
                open.pop();
            }
            _ => {
                tokens.at -= 1;
                return Err(tokens.err(format!(
                    "in joint {:?}: expected JOINT, End Site or '}}', found {t:?}",
                    joints[cur].name
                )));
            }
        }
    }
    Ok(joints)
}

fn skeleton(joints: &[Joint]) -> Skeleton {
    let bones = joints
        .iter()
        .enumerate()
        .map(|(b, j)| {
            let first_child = joints.iter().find(|c| c.parent == Some(b));
            Bone {
                name: j.name.clone(),
                parent: j.parent,
                dof: if j.parent.is_none() {
                    Dof::Free
                } else {
                    Dof::Spherical
                },
                offset: if j.parent.is_none() {
                    Vector3::zeros()
                } else {
                    j.offset
                },
                tail: j
                    .tail
                    .or(first_child.map(|c| c.offset))
                    .unwrap_or_else(Vector3::zeros),
            }
        })
        .collect();
    Skeleton { bones }
}

/// Parse BVH `text`; `path` names the file in errors.
pub fn parse(text: &str, path: &Path) -> Result<Bvh> {
    let mut tokens = Tokens::new(text, path);
    let joints = hierarchy(&mut tokens)?;
    let sk = skeleton(&joints);
    sk.validate()
        .map_err(|e| Error::format(path, e.to_string()))?;
    tokens.expect("MOTION", "after HIERARCHY")?;
    tokens.expect("Frames:", "MOTION")?;
    let n = tokens.number("Frames:")?;
    if !(n >= 0.0 && n.fract() == 0.0) {
        tokens.at -= 1;
        return Err(tokens.err(format!("frame count {n} is not a whole number")));
    }
    let frames = n as usize;
    tokens.expect("Frame", "MOTION")?;
    tokens.expect("Time:", "MOTION")?;
    let frame_time = tokens.number("Frame Time:")?;
    if frame_time <= 0.0 {
        tokens.at -= 1;
        return Err(tokens.err(format!("frame time {frame_time} is not positive")));
    }
    let nb = joints.len();
    let mut rotations = Vec::with_capacity(frames * nb);
    let mut root = Vec::with_capacity(frames);
    for i in 0..frames {
        for j in &joints {
            let mut q = UnitQuaternion::identity();
            let mut t = Vector3::zeros();
            for ch in &j.channels {
                let ctx = format!("frame {i}, joint {:?}", j.name);
                let v = tokens.number(&ctx)?;
                match *ch {
                    Channel::Position(a) => t[a] += v,
                    Channel::Rotation(a) => q *= axis_rotation(a, v.to_radians()),
                }
            }
            if j.parent.is_none() {
                root.push(t);
            }
            rotations.push(q);
        }
    }
    if let Some(t) = tokens.peek() {
        return Err(tokens.err(format!(
            "{t:?} after the {frames} frames the header announces"
        )));
    }
    let animation = Animation::new(sk, rotations, root, vec![true; frames])
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(Bvh {
        animation,
        frame_time,
    })
}
