//! Joints of a real file against reference points stored in the file (a gait
//! model's hip and knee centres), and the automatic tree's topology.

use super::joint_compare::{axis_vs_points, centre_vs_points, CentreComparison};
use super::segments::SegmentMap;
use crate::body::{fit_body, fit_body_with, Body, BodyOptions, JointTypes};
use crate::capture::Capture;
use crate::error::{Error, Result};
use crate::fit::{FitOptions, Model};
use crate::joints::JointKind;

/// One joint compared with one reference point.
#[derive(Clone, Debug)]
pub struct PointRow {
    pub model: Model,
    /// "hip centre" (universal centre vs point) or "knee axis" (point to
    /// hinge axis line).
    pub what: String,
    pub joint: String,
    pub reference: String,
    pub cmp: CentreComparison,
}

/// A joint of `body` (by child) compared with the file's point `label`:
/// centre distance for a universal joint, distance to the axis line for a
/// hinge.
pub fn compare_joint(
    body: &Body,
    model: Model,
    capture: &Capture,
    child: &str,
    label: &str,
) -> Result<PointRow> {
    let j = body
        .joint_of_child(child)
        .ok_or_else(|| Error::invalid(format!("no joint with child {child:?}")))?;
    let col = capture
        .index_of(label)
        .ok_or_else(|| Error::invalid(format!("{}: no point {label:?}", capture.source)))?;
    let motion = |n: &str| {
        body.segment_index(n)
            .map(|k| &body.segments[k].1.motion)
            .ok_or_else(|| Error::invalid(format!("no segment {n:?}")))
    };
    let (p, c) = (motion(&j.parent)?, motion(&j.child)?);
    let (what, cmp) = match j.kind {
        JointKind::Universal => ("centre", centre_vs_points(j, p, c, &capture.positions, col)),
        JointKind::Hinge => (
            "axis",
            axis_vs_points(j, p, c, &capture.positions, col)
                .ok_or_else(|| Error::invalid("hinge without an axis"))?,
        ),
    };
    Ok(PointRow {
        model,
        what: what.to_string(),
        joint: j.name(),
        reference: label.to_string(),
        cmp,
    })
}

/// Fit the body of `map` with its parents and the given joint kinds.
pub fn fit_map_body(
    capture: &Capture,
    map: &SegmentMap,
    model: Model,
    kinds: &[(&str, JointKind)],
) -> Result<Body> {
    let opts = BodyOptions {
        fit: FitOptions {
            model,
            ..FitOptions::default()
        },
        ..BodyOptions::default()
    };
    fit_body_with(
        &capture.positions,
        &capture.labels,
        map.spec(),
        map.parents.as_deref(),
        JointTypes::Forced(kinds.iter().map(|(c, k)| (c.to_string(), *k)).collect()),
        &opts,
    )
}

/// Undirected edge set (sorted pairs) of a list of (parent, child) pairs.
pub fn undirected(edges: &[(String, String)]) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = edges
        .iter()
        .map(|(a, b)| {
            if a <= b {
                (a.clone(), b.clone())
            } else {
                (b.clone(), a.clone())
            }
        })
        .collect();
    v.sort();
    v
}

/// The automatic tree (no parents, default joint options) of `map`'s
/// segments fitted with `model` (other fit options default): the body and
/// the expected edges of the map (undirected, sorted; compare with
/// `undirected(&body.tree())`).
pub fn auto_tree(
    capture: &Capture,
    map: &SegmentMap,
    model: Model,
) -> Result<(Body, Vec<(String, String)>)> {
    let body = fit_body(
        &capture.positions,
        &capture.labels,
        map.spec(),
        None,
        JointTypes::Auto,
        &FitOptions {
            model,
            ..FitOptions::default()
        },
    )?;
    let expected = undirected(map.parents.as_deref().unwrap_or(&[]));
    Ok((body, expected))
}

pub fn format_points(rows: &[PointRow]) -> String {
    let mut s = format!(
        "{:<10} {:<7} {:<18} {:<14} {:>9} {:>9} {:>6}\n",
        "model", "what", "joint", "reference", "mean mm", "max mm", "frames"
    );
    for r in rows {
        s += &format!(
            "{:<10} {:<7} {:<18} {:<14} {:>9.2} {:>9.2} {:>6}\n",
            format!("{:?}", r.model),
            r.what,
            r.joint,
            r.reference,
            r.cmp.mean,
            r.cmp.max,
            r.cmp.frames
        );
    }
    s
}

/// For each expected (parent, child) edge: the universal residual, the
/// larger segment size and their ratio (what the automatic tree tests
/// against `max_relative_residual`), the frames in common and the relative
/// rotation spread.
pub fn diagnose_edges(body: &Body, expected: &[(String, String)]) -> Vec<String> {
    let opts = crate::joints::JointOptions::default();
    expected
        .iter()
        .filter_map(|(a, b)| {
            let (ia, ib) = (body.segment_index(a)?, body.segment_index(b)?);
            let (fa, fb) = (&body.segments[ia].1, &body.segments[ib].1);
            let j = crate::joints::estimate_joint(
                a,
                &fa.motion,
                b,
                &fb.motion,
                crate::joints::JointChoice::Forced(JointKind::Universal),
                &opts,
            );
            let size = crate::body::segment_size(fa).max(crate::body::segment_size(fb));
            Some(match j {
                Ok(j) => format!(
                    "{a}-{b}: residual {:.2}, size {:.1}, relative {:.3} (max {}), frames {}, rotation {:.1}°",
                    j.residual,
                    size,
                    j.residual / size,
                    opts.max_relative_residual,
                    j.frames_used,
                    j.rotation_deg
                ),
                Err(e) => format!("{a}-{b}: {e}"),
            })
        })
        .collect()
}
