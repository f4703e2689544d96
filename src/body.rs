//! A whole body: segment fits (in parallel), the skeleton tree and the
//! joints between parent and child segments (paper Sec. 2.2 applied to the
//! rigid component of each segment's fit, Sec. 3 intro).

use crate::error::{Error, Result};
use crate::fit::{fit_segment_with, FitOptions, SegmentFit};
use crate::joints::{
    build_tree, estimate_joint, Joint, JointChoice, JointKind, JointOptions, TreeEdge,
};
use crate::markers::Positions;
pub use crate::progress::{FitProgress, Stage};
use crate::segments::{self, Method, MIN_MARKERS};
use rayon::prelude::*;
use std::collections::HashMap;

/// How markers are grouped into segments.
#[derive(Clone, Debug)]
pub enum SegmentSpec {
    /// `R_thigh_M01` → segment `R_thigh` (`crate::segments::prefix`: the
    /// part before the last `_`). Labels without a prefix, markers never
    /// present and groups under `MIN_MARKERS` are skipped with a warning.
    Prefix,
    /// Segment name → its marker labels, in this order.
    Explicit(Vec<(String, Vec<String>)>),
}

/// Joint model per joint.
#[derive(Clone, Debug, Default)]
pub enum JointTypes {
    #[default]
    Auto,
    /// Key: the child segment's name or `"parent-child"`; joints not listed
    /// are chosen automatically.
    Forced(Vec<(String, JointKind)>),
}

#[derive(Clone, Debug, Default)]
pub struct BodyOptions {
    pub fit: FitOptions,
    pub joints: JointOptions,
    /// Root segment; None: chosen by the tree (see `crate::joints::tree`).
    pub root: Option<String>,
}

#[derive(Clone, Debug)]
pub struct Body {
    /// Segments in the order of the specification (prefix: of first
    /// appearance in the labels).
    pub segments: Vec<(String, SegmentFit)>,
    /// Marker labels of each segment, in the order of its rest shape.
    pub markers: Vec<Vec<String>>,
    /// Parent index of each segment (None for roots).
    pub parents: Vec<Option<usize>>,
    /// One joint per tree edge, parents first.
    pub joints: Vec<Joint>,
    /// Tree edges with their pairwise universal residuals.
    pub edges: Vec<TreeEdge>,
    pub root: String,
    pub warnings: Vec<String>,
}

impl Body {
    pub fn segment_index(&self, name: &str) -> Option<usize> {
        self.segments.iter().position(|(n, _)| n == name)
    }
    /// (parent, child) names, parents first.
    pub fn tree(&self) -> Vec<(String, String)> {
        self.joints
            .iter()
            .map(|j| (j.parent.clone(), j.child.clone()))
            .collect()
    }
    /// Joint whose child is the given segment.
    pub fn joint_of_child(&self, child: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.child == child)
    }
    pub fn frames(&self) -> usize {
        self.segments.first().map_or(0, |s| s.1.motion.frames())
    }
}

/// Largest distance of a rest-shape marker from the rest-shape centroid.
pub fn segment_size(fit: &SegmentFit) -> f64 {
    let n = fit.rest_shape.len().max(1) as f64;
    let c = fit.rest_shape.iter().sum::<nalgebra::Vector3<f64>>() / n;
    fit.rest_shape
        .iter()
        .map(|p| (p - c).norm())
        .fold(0.0, f64::max)
}

/// Fit a body with default joint options and an automatic root.
pub fn fit_body(
    positions: &Positions,
    labels: &[String],
    segments: SegmentSpec,
    parents: Option<&[(String, String)]>,
    joint_types: JointTypes,
    options: &FitOptions,
) -> Result<Body> {
    let opts = BodyOptions {
        fit: options.clone(),
        ..Default::default()
    };
    fit_body_with(positions, labels, segments, parents, joint_types, &opts)
}

/// A segment's name, marker column indices and labels.
type Group = (String, Vec<usize>, Vec<String>);

/// Group labels into segments. `present[i]`: marker i is present in some
/// frame (by prefix, markers never present are skipped with a warning).
fn resolve_segments(
    labels: &[String],
    present: &[bool],
    spec: SegmentSpec,
    warnings: &mut Vec<String>,
) -> Result<Vec<Group>> {
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, l) in labels.iter().enumerate() {
        if let Some(j) = seen.insert(l.as_str(), i) {
            return Err(Error::invalid(format!(
                "marker label {l:?} appears twice (columns {j} and {i})"
            )));
        }
    }
    let groups: Vec<Group> = match spec {
        SegmentSpec::Prefix => {
            // The one prefix rule and its small-group skip (`crate::segments`).
            let seg = segments::segment(labels, Some(present), Method::Prefix, None)?;
            warnings.extend(seg.warnings);
            seg.segments
                .into_iter()
                .map(|(name, ls)| {
                    let idx = ls.iter().map(|l| seen[l.as_str()]).collect();
                    (name, idx, ls)
                })
                .collect()
        }
        SegmentSpec::Explicit(list) => {
            let mut owner: HashMap<&str, &str> = HashMap::new();
            let mut out = Vec::new();
            for (name, ls) in &list {
                if out
                    .iter()
                    .any(|g: &(String, Vec<usize>, Vec<String>)| &g.0 == name)
                {
                    return Err(Error::invalid(format!("segment {name:?} is given twice")));
                }
                let mut idx = Vec::with_capacity(ls.len());
                for l in ls {
                    let Some(&i) = seen.get(l.as_str()) else {
                        return Err(Error::invalid(format!(
                            "segment {name:?}: unknown marker label {l:?}"
                        )));
                    };
                    if let Some(other) = owner.insert(l.as_str(), name.as_str()) {
                        return Err(Error::invalid(format!(
                            "marker {l:?} is in two segments ({other:?} and {name:?})"
                        )));
                    }
                    idx.push(i);
                }
                out.push((name.clone(), idx, ls.clone()));
            }
            out
        }
    };
    if groups.is_empty() {
        return Err(Error::invalid(
            "no segments: the body needs at least one segment",
        ));
    }
    for (name, idx, _) in &groups {
        if idx.len() < MIN_MARKERS {
            return Err(Error::invalid(format!(
                "segment {name:?} has {} marker(s); a segment needs at least {MIN_MARKERS}",
                idx.len()
            )));
        }
    }
    Ok(groups)
}

/// How many outlier samples of the segment were excluded, naming the first
/// few (marker label, frame, residual in capture units).
fn outlier_warning(name: &str, fit: &SegmentFit, labels: &[String]) -> Option<String> {
    const SHOWN: usize = 5;
    if fit.outliers.is_empty() {
        return None;
    }
    let first: Vec<String> = fit
        .outliers
        .iter()
        .take(SHOWN)
        .map(|o| {
            format!(
                "{} at frame {} ({}, residual {:.1})",
                labels[o.marker],
                o.frame,
                o.reason.as_str(),
                o.residual
            )
        })
        .collect();
    let more = fit.outliers.len().saturating_sub(SHOWN);
    Some(format!(
        "segment {name:?}: {} outlier sample(s) excluded from the fit: {}{}",
        fit.outliers.len(),
        first.join(", "),
        if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        }
    ))
}

fn with_segment(e: Error, name: &str) -> Error {
    match e {
        Error::InvalidInput(m) => Error::InvalidInput(format!("segment {name:?}: {m}")),
        Error::Unsolvable(m) => Error::Unsolvable(format!("segment {name:?}: {m}")),
        other => other,
    }
}

/// Fit a body: segments in parallel, then the tree and its joints.
/// `parents`: (parent, child) segment-name pairs (the order of `Body::tree`),
/// or None for the automatic tree (`crate::joints::tree`).
pub fn fit_body_with(
    positions: &Positions,
    labels: &[String],
    segments: SegmentSpec,
    parents: Option<&[(String, String)]>,
    joint_types: JointTypes,
    options: &BodyOptions,
) -> Result<Body> {
    let progress = FitProgress::new();
    fit_body_observed(
        positions,
        labels,
        segments,
        parents,
        joint_types,
        options,
        &progress,
    )
}

/// As `fit_body_with`, reporting into `progress` (segments, LM iterations,
/// joints, stage) and stopping with `Error::Cancelled` soon after
/// `progress.cancel()`: segments not yet begun are skipped, running ones
/// stop after their current LM iteration (rigid and weighted stages run to
/// their end), and the flag is checked again before the tree and before each
/// joint. A cancel that arrives after the last joint does not discard the
/// finished body.
pub fn fit_body_observed(
    positions: &Positions,
    labels: &[String],
    segments: SegmentSpec,
    parents: Option<&[(String, String)]>,
    joint_types: JointTypes,
    options: &BodyOptions,
    progress: &FitProgress,
) -> Result<Body> {
    let out = fit_body_stages(
        positions,
        labels,
        segments,
        parents,
        joint_types,
        options,
        progress,
    );
    progress.finish(&out);
    out
}

/// `Err(Cancelled)` once the fit was asked to stop.
fn check_cancel(progress: &FitProgress) -> Result<()> {
    if progress.is_cancelled() {
        Err(Error::Cancelled)
    } else {
        Ok(())
    }
}

fn fit_body_stages(
    positions: &Positions,
    labels: &[String],
    segments: SegmentSpec,
    parents: Option<&[(String, String)]>,
    joint_types: JointTypes,
    options: &BodyOptions,
    progress: &FitProgress,
) -> Result<Body> {
    if labels.len() != positions.markers() {
        return Err(Error::invalid(format!(
            "{} labels for {} marker columns",
            labels.len(),
            positions.markers()
        )));
    }
    if positions.frames() == 0 {
        return Err(Error::invalid("positions have no frames"));
    }
    let mut warnings = Vec::new();
    let present = positions.seen_columns();
    let groups = resolve_segments(labels, &present, segments, &mut warnings)?;
    let fits = fit_segments(positions, &groups, options, progress)?;
    progress.set_stage(Stage::Tree);
    let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    for ((name, fit), group) in names.iter().zip(&fits).zip(&groups) {
        warnings.extend(segment_warnings(name, fit, &group.2));
    }
    let motions: Vec<&crate::motion::RigidMotion> = fits.iter().map(|f| &f.motion).collect();
    let sizes: Vec<f64> = fits.iter().map(segment_size).collect();
    let tree = build_tree(
        &names,
        &motions,
        &sizes,
        parents,
        options.root.as_deref(),
        &options.joints,
    )?;
    warnings.extend(tree.warnings.iter().cloned());
    check_cancel(progress)?;
    let forced = forced_joint_types(&joint_types, &tree, &names)?;
    progress.set_stage(Stage::Joints);
    progress.set_joints_total(tree.edges.len());
    let joints: Vec<Joint> = tree
        .edges
        .par_iter()
        .map(|e| {
            check_cancel(progress)?;
            let choice = forced
                .get(&(e.parent, e.child))
                .map_or(JointChoice::Auto, |k| JointChoice::Forced(*k));
            estimate_joint(
                &names[e.parent],
                motions[e.parent],
                &names[e.child],
                motions[e.child],
                choice,
                &options.joints,
            )
            .inspect(|_| progress.joint_done())
        })
        .collect::<Result<Vec<_>>>()?;
    for j in &joints {
        warnings.extend(j.warnings.iter().cloned());
    }
    let root = names[tree.root].clone();
    Ok(Body {
        segments: names.into_iter().zip(fits).collect(),
        markers: groups.into_iter().map(|g| g.2).collect(),
        parents: tree.parents,
        joints,
        edges: tree.edges,
        root,
        warnings,
    })
}

/// Fit every segment in parallel, reporting into `progress`; a cancelled
/// fit reports the cancel whichever segment failed first.
fn fit_segments(
    positions: &Positions,
    groups: &[(String, Vec<usize>, Vec<String>)],
    options: &BodyOptions,
    progress: &FitProgress,
) -> Result<Vec<SegmentFit>> {
    progress.begin(groups.len());
    check_cancel(progress)?;
    let fits = groups
        .par_iter()
        .map(|(name, idx, _)| {
            // A segment not begun before the cancel is never begun.
            check_cancel(progress)?;
            progress.segment_started(name);
            let fit = fit_segment_with(&positions.select(idx), &options.fit, &|_, _| {
                progress.iteration()
            })
            .map_err(|e| with_segment(e, name))?;
            progress.segment_done();
            Ok(fit)
        })
        .collect::<Result<Vec<SegmentFit>>>();
    check_cancel(progress)?;
    fits
}

/// The warnings of one segment's fit: excluded outliers, unsolved frames.
fn segment_warnings(name: &str, fit: &SegmentFit, markers: &[String]) -> Vec<String> {
    let mut out: Vec<String> = outlier_warning(name, fit, markers).into_iter().collect();
    if !fit.unsolved_frames.is_empty() {
        out.push(format!(
            "segment {name:?}: {} frame(s) without 3 visible markers (first: {})",
            fit.unsolved_frames.len(),
            fit.unsolved_frames[0]
        ));
    }
    out
}

/// The joint types the caller forced, by tree edge (parent, child); a key
/// that names no joint of the tree is an error listing the joints.
fn forced_joint_types(
    joint_types: &JointTypes,
    tree: &crate::joints::tree::Tree,
    names: &[String],
) -> Result<HashMap<(usize, usize), JointKind>> {
    let mut forced = HashMap::new();
    let JointTypes::Forced(list) = joint_types else {
        return Ok(forced);
    };
    for (key, kind) in list {
        let hit = tree.edges.iter().find(|e| {
            names[e.child] == *key || format!("{}-{}", names[e.parent], names[e.child]) == *key
        });
        let Some(e) = hit else {
            let known: Vec<String> = tree
                .edges
                .iter()
                .map(|e| {
                    format!(
                        "{} ({}-{})",
                        names[e.child], names[e.parent], names[e.child]
                    )
                })
                .collect();
            return Err(Error::invalid(format!(
                "joint type given for {key:?}, which is not a joint of the tree (joints: {})",
                known.join(", ")
            )));
        };
        forced.insert((e.parent, e.child), *kind);
    }
    Ok(forced)
}
