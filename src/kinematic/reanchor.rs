//! The joint-marker rules again, in the fitted skeleton (EXPERIMENT).
//!
//! `init` places knee, ankle, elbow and wrist centres by the joint-marker
//! rules (`joint_width`) in the initial tracks, with the initial hinge
//! axes, and the fit's marker priors hold each centre at that rule's
//! offset from its joint markers. The rules lean on the axes and on the
//! parent's proximal centre, which the fit moves. `reanchor_rules` applies
//! each rule again in the fitted parent frame (its markers' fitted
//! offsets, the fitted axes, its origin, the proximal centre) and moves
//! the prior's target there.

use crate::kinematic::init::{descendant_markers, RulePrior};
use crate::kinematic::joint_width::{centre_from_joint_markers, JointSite, JointWidths};
use crate::kinematic::params::{BodyState, Layout};
use crate::kinematic::problem::{pose, Prior, Ref};
use crate::kinematic::BodySpec;
use crate::markers::Positions;
use nalgebra::Vector3;

/// Bone b's rule centre in its parent's fitted frame, None where the rule
/// does not apply there.
fn rule_in_fit(
    pos: &Positions,
    spec: &BodySpec,
    layout: &Layout,
    x: &BodyState,
    b: usize,
    mm_per_unit: f64,
    widths: &JointWidths,
) -> Option<Vector3<f64>> {
    let p = layout.bones[b].parent?;
    let nm = layout.marker_bone.len();
    let attached = |bone: usize, col: usize| {
        (0..nm).find(|&k| layout.marker_bone[k] == bone && layout.marker_column[k] == col)
    };
    let (mut cols, mut pts) = (Vec::new(), Vec::new());
    for &col in &spec.bones[p].markers {
        if let Some(k) = attached(p, col) {
            cols.push(col);
            pts.push(x.shared.markers[k]);
        }
    }
    let child = if spec.bones[b].markers.is_empty() {
        descendant_markers(spec, b)
    } else {
        spec.bones[b].markers.clone()
    };
    let step = (pos.frames() / 200).max(1);
    let (mut target, mut nt) = (Vector3::zeros(), 0usize);
    let (mut mid, mut nmid) = (Vector3::zeros(), 0usize);
    for i in (0..pos.frames()).step_by(step) {
        let q = pose(layout, x, i);
        let rt = q.r[p].transpose();
        mid += rt * (q.p[0] - q.p[p]);
        nmid += 1;
        for &col in &child {
            if let Some(y) = pos.get(i, col) {
                target += rt * (y - q.p[p]);
                nt += 1;
            }
        }
    }
    if nt == 0 || pts.is_empty() {
        return None;
    }
    let target = target / nt as f64;
    let nearest = (0..pts.len()).min_by(|&i, &j| {
        (pts[i] - target)
            .norm()
            .total_cmp(&(pts[j] - target).norm())
    })?;
    let axis = |c: usize| {
        layout.bones[c]
            .kind
            .has_axis()
            .then(|| x.shared.axes[c].into_inner())
    };
    let site = JointSite {
        markers: &pts,
        columns: &cols,
        nearest,
        origin: Vector3::zeros(),
        child_axis: axis(b),
        parent_axis: axis(p),
        // The medial side: the fitted centre's (the midline's sign rule is
        // fragile with a tilted axis: seed 3's ankles went lateral).
        midline: if std::env::var("QUADRIG_REANCHOR_MIDLINE").is_ok() {
            mid / nmid as f64
        } else {
            x.shared.offsets[b]
        },
        mm_per_unit,
        widths,
    };
    if std::env::var("QUADRIG_REANCHOR_PRINT").is_ok() {
        eprintln!(
            "site {}: m {:?} nearest {} child_axis {:?} parent_axis {:?} midline {:?} offset {:?}",
            spec.bones[b].name,
            pts[nearest].as_slice(),
            spec.labels[cols[nearest]],
            site.child_axis.map(|a| a.as_slice().to_vec()),
            site.parent_axis.map(|a| a.as_slice().to_vec()),
            site.midline.as_slice(),
            x.shared.offsets[b].as_slice()
        );
    }
    centre_from_joint_markers(spec, &site)
}

/// Move every rule prior's target to its rule applied in the fitted state
/// x (module docs): target = P (rule − mean of its anchors' offsets), P
/// the prior's projection of o_b. Returns how many moved.
pub fn reanchor_rules(
    pos: &Positions,
    spec: &BodySpec,
    layout: &Layout,
    x: &BodyState,
    priors: &mut [Prior],
    rules: &[RulePrior],
    mm_per_unit: f64,
    widths: &JointWidths,
) -> usize {
    let mut moved = 0;
    for r in rules {
        let Some(rule) = rule_in_fit(pos, spec, layout, x, r.bone, mm_per_unit, widths) else {
            continue;
        };
        let p = layout.bones[r.bone].parent.expect("non-root");
        let ks = crate::kinematic::init::markers_at_columns(layout, p, &r.anchors);
        let mean = crate::kinematic::init::mean_offset(x, &ks).unwrap_or_else(Vector3::zeros);
        let prior = &mut priors[r.prior];
        let Some(project) = prior
            .terms
            .iter()
            .find(|(t, _)| matches!(t, Ref::Offset(b) if *b == r.bone))
            .map(|(_, m)| *m)
        else {
            continue;
        };
        if std::env::var("QUADRIG_REANCHOR_PRINT").is_ok() {
            eprintln!(
                "bone {} anchors {:?}: rule {:?} offset {:?} old target {:?} new {:?}",
                spec.bones[r.bone].name,
                r.anchors,
                rule.as_slice(),
                x.shared.offsets[r.bone].as_slice(),
                prior.target.as_slice(),
                (project * (rule - mean)).as_slice()
            );
        }
        prior.target = project * (rule - mean);
        moved += 1;
    }
    moved
}
