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
//! (`docs/bonepins.md`); CMU 01_01 (15 bones) was slow then (82.7 s, LM at
//! its iteration limit), which is why `segments` stayed the default.
//!
//! **The default, `auto`** (`BodyMethod::resolve`, since 22 Dec 2026):
//! `body` where the labels follow a full-body marker set
//! (`skeletons::detect`) and no segments were given, else `segments`. On
//! those takes the segments path has no limbs to give (CMU 01_01: 7
//! segments, no thighs, shanks or arms; the articulated fit 15 bones in
//! 4.4–5.2 s), and on the synthetic Plug-in Gait humanoid its centres are
//! 6.6 mm off on average, the pose 32 % / 44 % below Kabsch
//! (`kinematic::fit`). Other takes (a cube, the bone-pin clusters, a
//! segment map without a full-body set) keep the paper's per-segment path.

use crate::body::{fit_body_observed, Body, BodyOptions, JointTypes, SegmentSpec};
use crate::error::{Error, Result};
use crate::kinematic::fit::{fit_articulated, ArticulatedFit, ArticulatedOptions};
use crate::markers::Positions;
use crate::progress::FitProgress;
use crate::segments::skeletons::{detect, resolve, BodyResolution, BodySource};
use crate::segments::MIN_MARKERS;

/// How `fit_body` fits a take. Spelled "auto", "segments" and "body".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BodyMethod {
    /// `Body` on a full-body marker set, else `Segments` (`resolve`).
    #[default]
    Auto,
    /// Every segment on its own, then joints between them (the paper).
    Segments,
    /// One articulated skeleton over the whole take.
    Body,
}

impl BodyMethod {
    pub fn as_str(self) -> &'static str {
        match self {
            BodyMethod::Auto => "auto",
            BodyMethod::Segments => "segments",
            BodyMethod::Body => "body",
        }
    }

    /// The method that fits a take with `labels` (`present[i]`: column i
    /// is seen in some frame; None: all are): `Auto` is `Body` where the
    /// labels follow a full-body marker set (`skeletons::detect`) and
    /// `segments_given` is false (the caller's own segments are fitted as
    /// segments unless it asks for `Body`), else `Segments` (module docs).
    /// The one rule of Python's `fit_body`, the CLI and the add-on.
    pub fn resolve(
        self,
        labels: &[String],
        present: Option<&[bool]>,
        segments_given: bool,
    ) -> Result<BodyMethod> {
        Ok(match self {
            BodyMethod::Auto if !segments_given && detect(labels, present)?.is_some() => {
                BodyMethod::Body
            }
            BodyMethod::Auto => BodyMethod::Segments,
            m => m,
        })
    }
}

crate::names::named!(
    BodyMethod,
    "body method",
    [BodyMethod::Auto, BodyMethod::Segments, BodyMethod::Body]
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
    let present = positions.seen_columns();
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
    // The per-segment joints are the skeleton's between fitted bones (a
    // foot's shank with 2 markers is not fitted: the foot is a root there).
    // Left to the motion, the tree joined bones no joint joins (CMU 01_01:
    // pelvis -> L_foot, 109 mm residual; L_foot -> R_foot).
    let fitted = |b: usize| spec.bones[b].markers.len() >= MIN_MARKERS;
    let pairs: Vec<(String, String)> = (0..spec.bones.len())
        .filter(|&b| fitted(b))
        .filter_map(|b| {
            let p = spec.bones[b].parent.filter(|&p| fitted(p))?;
            Some((spec.bones[p].name.clone(), spec.bones[b].name.clone()))
        })
        .collect();
    let mut body = fit_body_observed(
        positions,
        labels,
        SegmentSpec::Explicit(groups),
        Some(&pairs),
        JointTypes::Auto,
        options,
        progress,
    )?;
    if progress.is_cancelled() {
        return Err(Error::Cancelled);
    }
    // The articulated skeleton connects what the per-segment tree cannot.
    body.warnings
        .retain(|w| !w.starts_with(crate::joints::tree::NOT_CONNECTED));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::humanoid::{synthetic_humanoid, HumanoidOptions};

    fn humanoid_labels() -> Vec<String> {
        synthetic_humanoid(&HumanoidOptions {
            frames: 10,
            gaps: 0,
            ..Default::default()
        })
        .unwrap()
        .labels
    }

    #[test]
    fn auto_is_body_on_a_full_body_marker_set_only() {
        let pig = humanoid_labels();
        let auto = BodyMethod::Auto;
        assert_eq!(auto.resolve(&pig, None, false).unwrap(), BodyMethod::Body);
        // The caller's own segments stay segments.
        assert_eq!(
            auto.resolve(&pig, None, true).unwrap(),
            BodyMethod::Segments
        );
        // Prefix-labelled segments (no full-body set): the paper's path.
        let cube: Vec<String> = (0..8).map(|i| format!("cube_M{i:02}")).collect();
        assert_eq!(
            auto.resolve(&cube, None, false).unwrap(),
            BodyMethod::Segments
        );
        // A full-body set of which most columns are never seen is none.
        let seen: Vec<bool> = (0..pig.len()).map(|i| i < 4).collect();
        assert_eq!(
            auto.resolve(&pig, Some(&seen), false).unwrap(),
            BodyMethod::Segments
        );
        // Given methods are kept.
        for m in [BodyMethod::Segments, BodyMethod::Body] {
            assert_eq!(m.resolve(&cube, None, false).unwrap(), m);
            assert_eq!(m.resolve(&pig, None, true).unwrap(), m);
        }
    }
}
