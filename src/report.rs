//! What a fit looks like outside the core, as `Serialize` views: one
//! definition that the command line writes as `report.json`, the add-on
//! stores on the rig and shows in its panel, and the Python module returns
//! from `Body.to_dict()`, `Joint.to_dict()` and `SegmentFit.to_dict()`
//! (through pythonize), so the keys and values are the same everywhere.
//!
//! * `BodyReport`: numbers only, no per-frame arrays — per segment
//!   (`SegmentReport`) error, iterations, coefficient ranges; joints
//!   (`JointReport`) with residuals; tree edges; warnings; units.
//! * `FitExport`: one segment fit in full, per-frame arrays included.
//!
//! Non-finite numbers are written as null (JSON has neither NaN nor
//! infinities): `Num`.

use std::collections::BTreeMap;

use crate::body::Body;
use crate::capture::Units;
use crate::fit::{
    coefficient_bounds, LocalFrame, Model, Outlier, OutlierReason, Regularization, SegmentFit,
    Summary, Termination, COEFFICIENT_NAMES,
};
use crate::joints::{Joint, JointKind};
use nalgebra::{Matrix3, Vector3};
use serde::{Serialize, Serializer};

/// A number, null when not finite.
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f64(self.0)
        } else {
            s.serialize_none()
        }
    }
}

fn vec3(v: &Vector3<f64>) -> [Num; 3] {
    [Num(v.x), Num(v.y), Num(v.z)]
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|a| [0, 1, 2].map(|b| m[(a, b)]))
}

/// Range one deformation entry took over the take and how many frames sat
/// on a bound: the first thing to look at when a fit looks off.
#[derive(Serialize)]
pub struct CoefficientRange {
    pub min: Num,
    pub max: Num,
    pub frames_at_bound: usize,
}

fn coefficient_ranges(fit: &SegmentFit) -> BTreeMap<&'static str, CoefficientRange> {
    let mut out = BTreeMap::new();
    if fit.model != Model::Quadratic {
        return out;
    }
    for (k, name) in COEFFICIENT_NAMES.iter().enumerate() {
        let vals = fit.coefficients.iter().map(|c| c[k]);
        let (lo, hi) = vals
            .clone()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let (blo, bhi) = coefficient_bounds(k, fit.options.bound);
        let at_bound = vals
            .filter(|v| (v - blo).abs() < 1e-9 || (v - bhi).abs() < 1e-9)
            .count();
        out.insert(
            *name,
            CoefficientRange {
                min: Num(lo),
                max: Num(hi),
                frames_at_bound: at_bound,
            },
        );
    }
    out
}

/// One segment of `BodyReport`.
#[derive(Serialize)]
pub struct SegmentReport<'a> {
    pub model: Model,
    pub markers: &'a [String],
    pub frames: usize,
    pub error_percent: Num,
    pub iterations: usize,
    pub converged: bool,
    /// Why the LM stopped (`solver::Termination`, snake_case) and the
    /// solver's message; "not_run" for the rigid and weighted models.
    pub termination: Termination,
    pub message: &'a str,
    pub unsolved_frames: &'a [usize],
    /// Samples the outlier screen excluded (`fit::outliers`).
    pub outliers: Vec<OutlierReport<'a>>,
    pub scale: Num,
    /// Empty unless the model is quadratic.
    pub coefficients: BTreeMap<&'static str, CoefficientRange>,
}

impl<'a> SegmentReport<'a> {
    pub fn new(fit: &'a SegmentFit, markers: &'a [String], units: Option<Units>) -> Self {
        SegmentReport {
            model: fit.model,
            markers,
            frames: fit.coefficients.len(),
            error_percent: Num(fit.error_percent),
            iterations: fit.iterations,
            converged: fit.converged,
            termination: fit.summary.termination,
            message: &fit.summary.message,
            unsolved_frames: &fit.unsolved_frames,
            outliers: fit
                .outliers
                .iter()
                .map(|o| OutlierReport::new(o, markers, units))
                .collect(),
            scale: Num(fit.scale),
            coefficients: coefficient_ranges(fit),
        }
    }
}

/// One excluded sample: the marker's label, the frame, its distance to the
/// final model (capture units, and mm when the units are known), why it was
/// excluded ("distances", "swap", "residual") and, for a swap, the other
/// marker.
#[derive(Serialize)]
pub struct OutlierReport<'a> {
    pub marker: &'a str,
    pub frame: usize,
    pub residual: Num,
    pub residual_mm: Option<Num>,
    pub reason: &'static str,
    pub swapped_with: Option<&'a str>,
}

impl<'a> OutlierReport<'a> {
    pub fn new(o: &Outlier, markers: &'a [String], units: Option<Units>) -> Self {
        OutlierReport {
            marker: &markers[o.marker],
            frame: o.frame,
            residual: Num(o.residual),
            residual_mm: units.map(|u| Num(o.residual * u.to_metres() * 1000.0)),
            reason: o.reason.as_str(),
            swapped_with: match o.reason {
                OutlierReason::Swap(k) => Some(&markers[k]),
                _ => None,
            },
        }
    }
}

/// One joint: the report's entry, and `Joint.to_dict()` in Python (which
/// adds the per-frame `centre_world`).
#[derive(Serialize)]
pub struct JointReport<'a> {
    pub name: String,
    pub parent: &'a str,
    pub child: &'a str,
    pub kind: JointKind,
    pub forced: bool,
    pub centre_parent: [Num; 3],
    pub centre_child: [Num; 3],
    pub axis_parent: Option<[Num; 3]>,
    pub axis_child: Option<[Num; 3]>,
    pub residual: Num,
    /// The residual in mm when the capture units are known, else null.
    pub residual_mm: Option<Num>,
    pub off_axis_deg: Num,
    pub rotation_deg: Num,
    pub conditioning: Num,
    pub frames_used: usize,
    pub degenerate: bool,
    pub warnings: &'a [String],
    /// World centre per frame (null where unknown); left out of the report.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub centre_world: Option<Vec<[Num; 3]>>,
}

impl<'a> JointReport<'a> {
    /// Without `centre_world`; `units` (when known) adds `residual_mm`.
    pub fn new(j: &'a Joint, units: Option<Units>) -> Self {
        JointReport {
            name: j.name(),
            parent: &j.parent,
            child: &j.child,
            kind: j.kind,
            forced: j.forced,
            centre_parent: vec3(&j.centre_parent),
            centre_child: vec3(&j.centre_child),
            axis_parent: j.axis_parent.as_ref().map(vec3),
            axis_child: j.axis_child.as_ref().map(vec3),
            residual: Num(j.residual),
            residual_mm: units.map(|u| Num(j.residual * u.to_metres() * 1000.0)),
            off_axis_deg: Num(j.off_axis_deg),
            rotation_deg: Num(j.rotation_deg),
            conditioning: Num(j.conditioning),
            frames_used: j.frames_used,
            degenerate: j.degenerate,
            warnings: &j.warnings,
            centre_world: None,
        }
    }
    /// With the per-frame world centre.
    pub fn with_centres(mut self, j: &Joint) -> Self {
        self.centre_world = Some(j.centre_world.iter().map(vec3).collect());
        self
    }
}

/// A tree edge with its pairwise universal residual.
#[derive(Serialize)]
pub struct EdgeReport<'a> {
    pub parent: &'a str,
    pub child: &'a str,
    pub residual: Num,
    pub relative: Num,
}

/// The report of a body fit (`body_report`).
#[derive(Serialize)]
pub struct BodyReport<'a> {
    /// By name (sorted, as JSON objects are read back).
    pub segments: BTreeMap<&'a str, SegmentReport<'a>>,
    pub segment_names: Vec<&'a str>,
    pub joints: Vec<JointReport<'a>>,
    pub root: &'a str,
    /// (parent, child) pairs, parents first.
    pub tree: Vec<(String, String)>,
    pub edges: Vec<EdgeReport<'a>>,
    pub warnings: &'a [String],
    pub units: Option<Units>,
}

/// The report of `body`; `units` (when known) adds residuals in mm.
pub fn body_report(body: &Body, units: Option<Units>) -> BodyReport<'_> {
    let name = |i: usize| body.segments[i].0.as_str();
    BodyReport {
        segments: body
            .segments
            .iter()
            .zip(&body.markers)
            .map(|((n, fit), m)| (n.as_str(), SegmentReport::new(fit, m, units)))
            .collect(),
        segment_names: body.segments.iter().map(|s| s.0.as_str()).collect(),
        joints: body
            .joints
            .iter()
            .map(|j| JointReport::new(j, units))
            .collect(),
        root: &body.root,
        tree: body.tree(),
        edges: body
            .edges
            .iter()
            .map(|e| EdgeReport {
                parent: name(e.parent),
                child: name(e.child),
                residual: Num(e.residual),
                relative: Num(e.relative),
            })
            .collect(),
        warnings: &body.warnings,
        units,
    }
}

/// `Regularization` as the Python API spells it: "auto" or the number ρ.
#[derive(Serialize)]
#[serde(untagged)]
pub enum RegularizationView {
    Auto(&'static str),
    Fixed(f64),
}

impl From<Regularization> for RegularizationView {
    fn from(r: Regularization) -> Self {
        match r {
            Regularization::Auto => RegularizationView::Auto("auto"),
            Regularization::Fixed(v) => RegularizationView::Fixed(v),
        }
    }
}

/// One segment fit in full: options, per-frame motion and coefficients
/// (`COEFFICIENT_NAMES` order), rest shape, error, LM summary.
#[derive(Serialize)]
pub struct FitExport<'a> {
    pub model: Model,
    pub frame: LocalFrame,
    pub volume: bool,
    pub bound: f64,
    pub regularization: RegularizationView,
    /// (F, 3, 3), row-major, local → capture.
    pub rotations: Vec<[[f64; 3]; 3]>,
    pub translations: Vec<[f64; 3]>,
    pub valid: &'a [bool],
    pub rest_shape: Vec<[f64; 3]>,
    pub scale: f64,
    pub coefficients: &'a [[f64; 18]],
    pub coefficient_names: &'static [&'static str; 18],
    pub error_percent: Num,
    pub iterations: usize,
    pub converged: bool,
    pub unsolved_frames: &'a [usize],
    /// The solver summary: termination, message, initial and final cost,
    /// per-iteration rows.
    pub summary: &'a Summary,
}

impl<'a> FitExport<'a> {
    pub fn new(f: &'a SegmentFit) -> Self {
        let v3 = |v: &[Vector3<f64>]| v.iter().map(|x| [x.x, x.y, x.z]).collect();
        FitExport {
            model: f.model,
            frame: f.options.frame,
            volume: f.options.volume,
            bound: f.options.bound,
            regularization: f.options.regularization.into(),
            rotations: f.motion.rotations.iter().map(rows).collect(),
            translations: v3(&f.motion.translations),
            valid: &f.motion.valid,
            rest_shape: v3(&f.rest_shape),
            scale: f.scale,
            coefficients: &f.coefficients,
            coefficient_names: &COEFFICIENT_NAMES,
            error_percent: Num(f.error_percent),
            iterations: f.iterations,
            converged: f.converged,
            unsolved_frames: &f.unsolved_frames,
            summary: &f.summary,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_numbers_are_null() {
        let v = serde_json::to_value([Num(1.5), Num(f64::NAN), Num(f64::INFINITY)]).unwrap();
        assert_eq!(v, serde_json::json!([1.5, null, null]));
    }

    #[test]
    fn body_report_of_a_leg() {
        use crate::body::{fit_body, JointTypes, SegmentSpec};
        use crate::fit::FitOptions;
        use crate::synth::chain::{synthetic_chain, ChainOptions};
        let c = synthetic_chain(&ChainOptions {
            frames: 80,
            noise_mm: 0.2,
            ..Default::default()
        })
        .unwrap();
        let options = FitOptions {
            model: Model::Rigid,
            ..Default::default()
        };
        // (parent, child) pairs, as `Body::tree` gives them back.
        let pairs = [("pelvis", "thigh"), ("thigh", "shank")].map(|(p, c)| (p.into(), c.into()));
        let body = fit_body(
            &c.positions,
            &c.labels,
            SegmentSpec::Prefix,
            Some(&pairs),
            JointTypes::Auto,
            &options,
        )
        .unwrap();
        let r = serde_json::to_value(body_report(&body, Some(Units::Millimetres))).unwrap();
        assert_eq!(r["units"], "mm");
        assert_eq!(
            r["tree"],
            serde_json::json!([["pelvis", "thigh"], ["thigh", "shank"]])
        );
        let segments = r["segments"].as_object().unwrap();
        assert_eq!(segments.len(), 3);
        assert_eq!(segments["thigh"]["model"], "rigid");
        assert_eq!(segments["thigh"]["frames"], 80);
        let knee = &r["joints"][1];
        assert_eq!(
            (&knee["name"], &knee["kind"]),
            (&"thigh-shank".into(), &"hinge".into())
        );
        assert_eq!(knee["residual_mm"], knee["residual"]); // mm data
        assert!(knee.get("centre_world").is_none());
        let with = serde_json::to_value(
            JointReport::new(&body.joints[1], None).with_centres(&body.joints[1]),
        )
        .unwrap();
        assert_eq!(with["centre_world"].as_array().unwrap().len(), 80);
        assert!(with["residual_mm"].is_null());
    }

    #[test]
    fn regularization_is_auto_or_the_number() {
        let a = serde_json::to_value(RegularizationView::from(Regularization::Auto)).unwrap();
        let f =
            serde_json::to_value(RegularizationView::from(Regularization::Fixed(0.25))).unwrap();
        assert_eq!((a, f), (serde_json::json!("auto"), serde_json::json!(0.25)));
    }
}
