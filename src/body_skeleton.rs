//! `fit_body(method="body")`: the whole-body path (issue #17).
//!
//! 1. The take's skeleton: a full-body marker set (`crate::segments::
//!    skeletons`, detected or named) or a segment map with parents, as a
//!    `BodySpec` — every bone of the set, also those with 1–2 markers.
//! 2. The per-segment fits of every bone with at least `MIN_MARKERS`
//!    markers (`crate::body`: the same report, joints and shape-key meshes
//!    as `method="segments"`), so both methods can be compared on one take.
//! 3. The articulated skeleton over the whole take
//!    (`crate::kinematic::fit::fit_articulated`): constant bone and marker
//!    offsets, per-frame joint rotations and root translation.
//!
//! Measured on this machine (16 Dec 2026, rigid bones): bone pins, 26
//! segments, 4.83° / 9.78 mm against per-frame Kabsch 4.90° / 10.24 mm
//! (`docs/bonepins.md`); CMU 01_01 (15 bones) is slow (82.7 s, LM at its
//! iteration limit), which is why `segments` stays the default.

use crate::body::{fit_body_observed, Body, BodyOptions, JointTypes, SegmentSpec};
use crate::error::{Error, Result};
use crate::kinematic::fit::{fit_articulated, ArticulatedFit, ArticulatedOptions};
use crate::markers::Positions;
use crate::progress::FitProgress;
use crate::segments::skeletons::{resolve, BodyResolution, BodySource};
use crate::segments::MIN_MARKERS;

/// How `fit_body` fits a take. Spelled "segments" and "body".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BodyMethod {
    /// Every segment on its own, then joints between them (the paper).
    #[default]
    Segments,
    /// One articulated skeleton over the whole take.
    Body,
}

impl BodyMethod {
    pub fn as_str(self) -> &'static str {
        match self {
            BodyMethod::Segments => "segments",
            BodyMethod::Body => "body",
        }
    }
}

crate::names::named!(
    BodyMethod,
    "body method",
    [BodyMethod::Segments, BodyMethod::Body]
);

/// A whole-body fit: the per-segment body, the articulated skeleton and
/// where the skeleton came from.
#[derive(Clone, Debug)]
pub struct SkeletonBody {
    pub body: Body,
    pub fit: ArticulatedFit,
    pub resolution: BodyResolution,
}

/// Fit `positions` (columns labelled `labels`) as one skeleton from
/// `source` (module docs). Progress and cancel as `fit_body_observed`; the
/// articulated fit counts as one more segment of LM iterations.
pub fn fit_body_skeleton(
    positions: &Positions,
    labels: &[String],
    source: BodySource,
    options: &BodyOptions,
    articulated: &ArticulatedOptions,
    progress: &FitProgress,
) -> Result<SkeletonBody> {
    let out = stages(positions, labels, source, options, articulated, progress);
    progress.finish(&out);
    out
}

fn stages(
    positions: &Positions,
    labels: &[String],
    source: BodySource,
    options: &BodyOptions,
    articulated: &ArticulatedOptions,
    progress: &FitProgress,
) -> Result<SkeletonBody> {
    if labels.len() != positions.markers() {
        return Err(Error::invalid(format!(
            "{} labels for {} marker columns",
            labels.len(),
            positions.markers()
        )));
    }
    let present: Vec<bool> = (0..positions.markers())
        .map(|p| (0..positions.frames()).any(|f| positions.is_visible(f, p)))
        .collect();
    let resolution = resolve(labels, Some(&present), source)?;
    let spec = &resolution.spec;
    let groups: Vec<(String, Vec<String>)> = spec
        .bones
        .iter()
        .filter(|b| b.markers.len() >= MIN_MARKERS)
        .map(|b| {
            let names = b.markers.iter().map(|&c| labels[c].clone()).collect();
            (b.name.clone(), names)
        })
        .collect();
    if groups.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no bone has {MIN_MARKERS} markers or more, so nothing anchors the skeleton",
            resolution.source
        )));
    }
    let mut body = fit_body_observed(
        positions,
        labels,
        SegmentSpec::Explicit(groups),
        None,
        JointTypes::Auto,
        options,
        progress,
    )?;
    if progress.is_cancelled() {
        return Err(Error::Cancelled);
    }
    let fit = fit_in_mm(positions, spec, articulated, progress)?;
    body.warnings.extend(resolution.warnings.iter().cloned());
    body.warnings.extend(fit.warnings.iter().cloned());
    Ok(SkeletonBody {
        body,
        fit,
        resolution,
    })
}

/// The articulated fit on the take scaled to millimetres, its lengths
/// scaled back: the solver's tolerances, damping and priors are set for
/// millimetre data (measured: the same humanoid in metres, rounded to f32
/// as Blender's keyed empties store it, stopped with the damping exploded
/// after a few iterations; in millimetres it converges).
fn fit_in_mm(
    positions: &Positions,
    spec: &crate::kinematic::BodySpec,
    options: &ArticulatedOptions,
    progress: &FitProgress,
) -> Result<ArticulatedFit> {
    options.validate()?;
    let s = options.mm_per_unit;
    if s == 1.0 {
        return fit_articulated(positions, spec, options, Some(progress));
    }
    let mm = ArticulatedOptions {
        mm_per_unit: 1.0,
        ..options.clone()
    };
    let mut fit = fit_articulated(&positions.scaled(s), spec, &mm, Some(progress))?;
    let back = 1.0 / s;
    for bone in &mut fit.animation.skeleton.bones {
        bone.offset *= back;
        bone.tail *= back;
    }
    for t in &mut fit.animation.root_translation {
        *t *= back;
    }
    for m in &mut fit.markers {
        m.offset *= back;
    }
    for r in fit.marker_rms.iter_mut().chain(fit.bone_rms.iter_mut()) {
        *r *= back;
    }
    if let Some(soft) = &mut fit.soft_tissue {
        soft.scale_lengths(back);
    }
    Ok(fit)
}
