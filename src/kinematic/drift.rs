//! A warning when the fit carries a joint centre placed by a joint-marker
//! rule (`joint_width`: the knee medial of KNE, the wrist between WRA and
//! WRB, …) far from the markers it was placed from (issue #17: never a rig
//! with a silently wrong limb).
//!
//! The rule's centre is held by weak priors (`init`, "the prior's
//! anchor"); where they leave a direction free the fit can slide along it.
//! Measured 22 Dec 2026 on CMU 01_01 (`examples/body_speed --cmu`) before
//! `init` split the prior of a centre under a held origin: the left knee,
//! placed 55 mm from LKNE's offset in the thigh, ended 176 mm from it (its
//! shank 568 mm against the right's 457), the right knee moved 20 mm, the
//! wrists 5; this warning named the left knee. With the split prior no
//! joint of CMU 01_01, the Vicon CGM walk or the humanoid seeds 1–3 is
//! warned (`tests/body_cmu.rs`, `tests/body_cgm.rs`,
//! `tests/body_articulated.rs`).
//! The rule's own uncertainty is ±10–15 % of a joint width (≈ 10 mm at
//! the knee), so a move of more than `DRIFT_WARN_MM`, half a knee's width,
//! is the fit sliding along a direction the motion does not fix.
//!
//! **SCoRE centres beside a joint marker** (22 Dec 2026, session 14): an
//! elbow that SCoRE places, next to ELB, is not moved by a rule
//! (`JointMarker::slides_score_centre`) and no prior holds it to ELB
//! (`Init::score_columns`); where the take hardly flexes the elbow the
//! fit can carry it off. CMU 01_01's first 300 frames: SCoRE puts the
//! left elbow 14 mm from LELB's offset, the fit 288 mm (the reweighted
//! default; 110 unweighted), so the forearm comes out 461 mm against the
//! right's 333; the first 400 / 600 / 1000 frames: 190 / 176 / 39 mm (126
//! / 164 / 86 unweighted), the whole take 23. These are checked the same
//! way (`PlacedBy::Score`), but by how much farther from the markers
//! the centre ends than SCoRE put it: SCoRE's own place can be off and the
//! fit corrects it (the humanoid's seed 1: 46 mm from LELB at the start,
//! 36 in the fit, a 55 mm move). A prior holding them to ELB, as the rule
//! centres are held, was tried and not kept: at weight 0.1 × the marker
//! prior's it brought the 300-frame elbow to 44 mm but the humanoid's
//! (10 seeds, reweighted) worst length went 2.75 → 3.72 % and its bone
//! pose 0.78° → 1.12°; at 0.01 the humanoid was unchanged (2.82 %) and the
//! elbow 139 mm.
//!
//! The measure is in the parent's frame, where both the centre (the bone
//! offset o_b) and the markers (their offsets m_k) are constant: the change
//! of o_b − mean(m_k) from the initial state to the fit. A shoulder's rule
//! marker (SHO) is on the upper arm itself (`joint_width`, "shoulder"):
//! there the measure is the centre relative to SHO in the upper arm's
//! frame, −m_SHO (CMU 01_01, 22 Dec 2026: 25.1 / 24.7 mm, not named).

use crate::kinematic::init::{markers_at_columns, mean_offset};
use crate::kinematic::params::{BodyState, Layout};
use crate::kinematic::skeleton::BodySpec;
use nalgebra::Vector3;

/// The words every drift warning carries (what callers and tests match).
pub const DRIFT_MARK: &str = "from where the initialisation put it";

/// What placed the centres a `drift_warnings` call checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlacedBy {
    /// A joint-marker rule (`Init::rule_columns`).
    Rule,
    /// SCoRE/SARA, with joint markers beside the centre that no prior
    /// holds it to (`Init::score_columns`).
    Score,
}

/// A rule's centre moved farther than this from its joint markers (mm):
/// half a knee's width (module docs).
pub const DRIFT_WARN_MM: f64 = 50.0;

/// Per bone: its centre relative to the mean of the parent's joint
/// markers `columns[b]` (take columns: `Init::rule_columns` or
/// `Init::score_columns`), in the parent's frame; None where there are
/// none.
pub fn relative_to_markers(
    layout: &Layout,
    state: &BodyState,
    columns: &[Vec<usize>],
) -> Vec<Option<Vector3<f64>>> {
    columns
        .iter()
        .enumerate()
        .map(|(b, cols)| {
            let p = layout.bones[b].parent?;
            if let Some(mean) = mean_offset(state, &markers_at_columns(layout, p, cols)) {
                return Some(state.shared.offsets[b] - mean);
            }
            // The shoulder's rule marker (SHO) is on the bone itself: the
            // centre (its origin) relative to it in the bone's frame.
            mean_offset(state, &markers_at_columns(layout, b, cols)).map(|m| -m)
        })
        .collect()
}

/// One warning per joint whose centre moved more than `DRIFT_WARN_MM`
/// relative to its markers `columns[b]` (a rule's centre), or ended that
/// much farther from them (a SCoRE centre), between `before` and `after`
/// (`relative_to_markers` of the initial and the fitted state).
pub fn drift_warnings(
    spec: &BodySpec,
    columns: &[Vec<usize>],
    placed_by: PlacedBy,
    before: &[Option<Vector3<f64>>],
    after: &[Option<Vector3<f64>>],
    mm_per_unit: f64,
) -> Vec<String> {
    let by = match placed_by {
        PlacedBy::Rule => "by the joint-marker rule",
        PlacedBy::Score => "by SCoRE; that much farther from the markers",
    };
    let mut out = Vec::new();
    for (b, (v0, v1)) in before.iter().zip(after).enumerate() {
        let (Some(v0), Some(v1), Some(p)) = (v0, v1, spec.bones[b].parent) else {
            continue;
        };
        // A rule's centre: how far it moved relative to its markers. A
        // SCoRE centre's initial place may be off and the fit corrects it
        // (the humanoid's seed 1: its left elbow 46 mm from LELB at the
        // start, 36 mm in the fit, a 55 mm move): how much farther from
        // the markers it ended.
        let moved = match placed_by {
            PlacedBy::Rule => (v1 - v0).norm(),
            PlacedBy::Score => v1.norm() - v0.norm(),
        } * mm_per_unit;
        if moved <= DRIFT_WARN_MM {
            continue;
        }
        let labels: Vec<&str> = columns[b]
            .iter()
            .map(|&c| spec.labels[c].as_str())
            .collect();
        out.push(format!(
            "joint {}-{}: the fit moved the centre {moved:.0} mm {DRIFT_MARK} ({by}) \
             relative to {} (now {:.0} mm from {}, {:.0} mm after the \
             initialisation; more than {DRIFT_WARN_MM:.0} mm): the motion does not fix it, \
             check this joint and the bone lengths beside it",
            spec.bones[p].name,
            spec.bones[b].name,
            labels.join(" + "),
            v1.norm() * mm_per_unit,
            if labels.len() > 1 { "their mean" } else { "it" },
            v0.norm() * mm_per_unit,
        ));
    }
    out
}
