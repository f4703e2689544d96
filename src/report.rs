//! A JSON-serialisable summary of a body fit: what the command line writes
//! as `report.json`, what the add-on stores on the rig and shows in its
//! panel, and what `Body.to_dict()` returns in Python. Numbers only, no
//! per-frame arrays (those are in the fits themselves).

use crate::body::Body;
use crate::capture::Units;
use crate::fit::{coefficient_bounds, Model, OutlierReason, COEFFICIENT_NAMES};
use serde_json::{json, Value};

/// Finite floats as numbers, NaN and infinities as null (JSON has neither).
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Value {
    json!([num(v.x), num(v.y), num(v.z)])
}

/// The report of `body`; `units` (when known) adds residuals in mm.
pub fn body_report(body: &Body, units: Option<Units>) -> Value {
    let to_mm = units.map(|u| u.to_metres() * 1000.0);
    let mut segments = serde_json::Map::new();
    for (i, (name, fit)) in body.segments.iter().enumerate() {
        // Range each deformation entry took over the take, and how often it
        // sat on a bound: the first thing to look at when a fit looks off.
        let mut coefficients = serde_json::Map::new();
        if fit.model == Model::Quadratic {
            for (k, cname) in COEFFICIENT_NAMES.iter().enumerate() {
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
                coefficients.insert(
                    cname.to_string(),
                    json!({"min": num(lo), "max": num(hi), "frames_at_bound": at_bound}),
                );
            }
        }
        let outliers: Vec<Value> = fit
            .outliers
            .iter()
            .map(|o| {
                json!({
                    "marker": body.markers[i][o.marker],
                    "frame": o.frame,
                    "residual": num(o.residual),
                    "residual_mm": to_mm.map(|s| num(o.residual * s)),
                    "reason": o.reason.as_str(),
                    "swapped_with": match o.reason {
                        OutlierReason::Swap(k) => Some(&body.markers[i][k]),
                        _ => None,
                    },
                })
            })
            .collect();
        segments.insert(
            name.clone(),
            json!({
                "model": fit.model.as_str(),
                "markers": body.markers[i],
                "frames": fit.coefficients.len(),
                "error_percent": num(fit.error_percent),
                "iterations": fit.iterations,
                "converged": fit.converged,
                "unsolved_frames": fit.unsolved_frames,
                "outliers": outliers,
                "scale": num(fit.scale),
                "coefficients": coefficients,
            }),
        );
    }
    let joints: Vec<Value> = body
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name(),
                "parent": j.parent,
                "child": j.child,
                "kind": j.kind.as_str(),
                "forced": j.forced,
                "centre_parent": vec3(&j.centre_parent),
                "centre_child": vec3(&j.centre_child),
                "axis_parent": j.axis_parent.as_ref().map(vec3),
                "axis_child": j.axis_child.as_ref().map(vec3),
                "residual": num(j.residual),
                "residual_mm": to_mm.map(|s| num(j.residual * s)),
                "off_axis_deg": num(j.off_axis_deg),
                "rotation_deg": num(j.rotation_deg),
                "conditioning": num(j.conditioning),
                "frames_used": j.frames_used,
                "degenerate": j.degenerate,
                "warnings": j.warnings,
            })
        })
        .collect();
    let edges: Vec<Value> = body
        .edges
        .iter()
        .map(|e| {
            json!({
                "parent": body.segments[e.parent].0,
                "child": body.segments[e.child].0,
                "residual": num(e.residual),
                "relative": num(e.relative),
            })
        })
        .collect();
    json!({
        "segments": segments,
        "segment_names": body.segments.iter().map(|s| s.0.clone()).collect::<Vec<_>>(),
        "joints": joints,
        "root": body.root,
        "tree": body.tree(),
        "edges": edges,
        "warnings": body.warnings,
        "units": units.map(|u| u.as_str()),
    })
}
