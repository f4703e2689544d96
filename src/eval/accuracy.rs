//! Per-segment accuracy of the rigid (Sec. 2.1), weighted (Sec. 2.3) and
//! quadratic (Sec. 3) models on real data, with the quadratic model in the
//! principal and the optimal local frame.

use crate::error::Result;
use crate::fit::{fit_segment, FitOptions, LocalFrame, Model, SegmentFit};
use crate::markers::Positions;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct SegmentRow {
    pub file: String,
    pub segment: String,
    pub markers: usize,
    /// Frames fitted (after subsampling).
    pub frames: usize,
    /// Missing samples, percent of frames × markers.
    pub missing_percent: f64,
    pub rigid: f64,
    pub weighted: f64,
    pub quadratic_principal: f64,
    pub quadratic_optimal: f64,
    /// Wall time of the principal / optimal quadratic fits (seconds).
    pub seconds_principal: f64,
    pub seconds_optimal: f64,
    pub converged_principal: bool,
    pub converged_optimal: bool,
}

/// Every `stride`-th frame (stride 1: all).
pub fn subsample(p: &Positions, stride: usize) -> Positions {
    let stride = stride.max(1);
    let frames: Vec<usize> = (0..p.frames()).step_by(stride).collect();
    let mut out = Positions::missing(frames.len(), p.markers());
    for (g, &f) in frames.iter().enumerate() {
        for j in 0..p.markers() {
            out.set(g, j, p.get(f, j));
        }
    }
    out
}

pub fn missing_percent(p: &Positions) -> f64 {
    let n = (p.frames() * p.markers()).max(1) as f64;
    let miss = (0..p.frames())
        .flat_map(|f| (0..p.markers()).map(move |j| (f, j)))
        .filter(|&(f, j)| !p.is_visible(f, j))
        .count();
    100.0 * miss as f64 / n
}

/// Fit with `model` and `frame`, other options default (volume on,
/// bound 0.5). Returns the fit and its wall time.
pub fn timed_fit(p: &Positions, model: Model, frame: LocalFrame) -> Result<(SegmentFit, f64)> {
    let opts = FitOptions {
        model,
        frame,
        ..FitOptions::default()
    };
    let t = Instant::now();
    let fit = fit_segment(p, &opts)?;
    Ok((fit, t.elapsed().as_secs_f64()))
}

/// The four fits of one segment's marker columns.
pub fn evaluate_segment(file: &str, segment: &str, p: &Positions) -> Result<SegmentRow> {
    let named = |e: crate::Error| match e {
        crate::Error::InvalidInput(m) => {
            crate::Error::InvalidInput(format!("{file}: segment {segment:?}: {m}"))
        }
        crate::Error::Unsolvable(m) => {
            crate::Error::Unsolvable(format!("{file}: segment {segment:?}: {m}"))
        }
        other => other,
    };
    let (r, _) = timed_fit(p, Model::Rigid, LocalFrame::Principal).map_err(named)?;
    let (w, _) = timed_fit(p, Model::Weighted, LocalFrame::Principal).map_err(named)?;
    let (qp, tp) = timed_fit(p, Model::Quadratic, LocalFrame::Principal).map_err(named)?;
    let (qo, to) = timed_fit(p, Model::Quadratic, LocalFrame::Optimal).map_err(named)?;
    Ok(SegmentRow {
        file: file.to_string(),
        segment: segment.to_string(),
        markers: p.markers(),
        frames: p.frames(),
        missing_percent: missing_percent(p),
        rigid: r.error_percent,
        weighted: w.error_percent,
        quadratic_principal: qp.error_percent,
        quadratic_optimal: qo.error_percent,
        seconds_principal: tp,
        seconds_optimal: to,
        converged_principal: qp.converged,
        converged_optimal: qo.converged,
    })
}

/// The table of `evaluate_segment` rows (fixed-width text).
pub fn format_rows(rows: &[SegmentRow]) -> String {
    let mut s = format!(
        "{:<38} {:<10} {:>3} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7}\n",
        "file",
        "segment",
        "mk",
        "frames",
        "miss%",
        "rigid%",
        "wtd%",
        "quadP%",
        "quadO%",
        "O-P",
        "tP s",
        "tO s"
    );
    for r in rows {
        let flag = |c: bool| if c { ' ' } else { '*' };
        s += &format!(
            "{:<38} {:<10} {:>3} {:>6} {:>6.1} {:>8.3} {:>8.3} {:>7.3}{} {:>7.3}{} {:>+8.3} {:>7.2} {:>7.2}\n",
            r.file,
            r.segment,
            r.markers,
            r.frames,
            r.missing_percent,
            r.rigid,
            r.weighted,
            r.quadratic_principal,
            flag(r.converged_principal),
            r.quadratic_optimal,
            flag(r.converged_optimal),
            r.quadratic_optimal - r.quadratic_principal,
            r.seconds_principal,
            r.seconds_optimal
        );
    }
    s += "(* = LM stopped at max_iterations without meeting a tolerance)\n";
    s
}
