//! Outlier screen (issue 13): samples far outside a segment's own
//! variation are found, excluded from the fit (they become missing, the
//! path every stage already handles) and reported in `SegmentFit.outliers`.
//!
//! Why a screen and not only a robust loss: the least-squares cost of eqs.
//! 3 and 25 lets one bad sample move every frame (a 10 m spike on one of
//! 800 samples: 38 mm RMS error on the untouched frames instead of 0.34),
//! and a 10 km spike already ruins the centroid registration of eq. 2 and
//! the normalisation of `data` before any fit runs. So the first stage
//! uses no fit at all:
//!
//! 1. **Distance screen** (before the fit). A rigid or mildly deforming
//!    segment keeps its inter-marker distances. For every marker pair
//!    (j, k) (all pairs up to `MAX_PARTNERS` + 1 markers; above that each
//!    marker is paired with `MAX_PARTNERS` markers spread over the index
//!    range, so the cost stays linear in P) the distance d_jk(f) is compared
//!    with its median over the take; the pair is *off* in frame f when
//!    |d_jk(f) − med_jk| > max(`K_DISTANCE` · 1.4826 · MAD_jk,
//!    `DISTANCE_FLOOR` · D), D the median of the pairs' median distances
//!    (the segment's size). A sample is an outlier when more than half of
//!    its pairs with the other visible markers of the frame are off: one
//!    bad marker puts all of its own pairs off but only one pair of every
//!    other marker. Markers are removed one at a time (the largest share
//!    of off pairs first) and the shares recounted, so two bad markers in a
//!    frame are both found. Before each removal, two markers with off
//!    pairs to third markers whose positions, exchanged, put fewer of
//!    their pairs off and only a minority are a **swap** and both are
//!    flagged: with 4 markers a swap
//!    puts 2 of 3 pairs off for every marker, or, when the two swapped
//!    markers are about equally far from a third, 2 of 3 for one unswapped
//!    marker only, and only the exchange tells which two are wrong.
//! 2. **Residual screen** (after the fit, a safety net for what the
//!    distance rule could not attribute, e.g. a frame of 3 visible markers
//!    with 2 bad ones): a visible sample of a solved frame whose residual to
//!    the fitted model exceeds both `RESIDUAL_FLOOR` · scale (the segment's
//!    RMS radius) and `K_RESIDUAL` × its marker's median residual is
//!    flagged, and the segment is fitted once more without it.
//!
//! Thresholds are fixed constants (never per take). `residual` of a
//! reported outlier is its distance (capture units) to the final fit's
//! model position of that marker in that frame.
//!
//! Measured (`cargo run --release --features eval --example outlier_scan`, every segment of
//! the 11 mapped shared captures and the 13 bone-pin takes, 114 segments):
//! the distance-screen margin (1 = flagged) of clean segments is at most
//! 0.91 (c3d.org eb015 R_shank; next 0.85 qtm L_shank, 0.83 eb015 R_thigh,
//! 0.72 qtm R_thigh, all others below 0.5), which set K_DISTANCE = 10 and
//! DISTANCE_FLOOR = 0.25 (at 8 and 0.2 the first three flagged 1–9 samples
//! each, every one with one of its three distances unchanged). Flagged, all verified as glitches
//! (the marker's distances to every other marker change by the amount
//! given, on segments that barely deform): eb015 pelvis PV3 frames
//! 168–171 (61 mm of 296–411 mm distances), eb015 L_foot LFT3 25–42 (39 mm
//! of 68–77 mm), CMU 01_01 head RFHD 995–1079 (43 mm of 133–182 mm, 85
//! samples), OpenSim dataWithNaNs L_foot LMT5 265–275 (jumps 96 mm in and
//! 104 mm out within a frame) and L_upperarm LMEL 415–426 (frozen while the
//! arm moves, 116 mm). The largest residual of an unscreened clean fit is
//! 0.30 × the RMS radius (quadratic) and 0.42 (rigid, eb015 R_shank) with
//! at most 25× the marker's median, hence RESIDUAL_FLOOR = 1 with
//! K_RESIDUAL = 10; it fires only in the weighted fit of eb015 R_shank
//! (RSK1 frames 163–166, 70 mm from the model, the marker jumping 73 mm
//! back into place after frame 166: a glitch the distance rule misses
//! because one of its three distances stayed put). The synthetic cubes
//! and chains of the test suite flag nothing.
//!
//! Not found: a swap of two markers closer than about the threshold (in
//! the 12-marker test segment, markers 8.4 mm apart: their distances move
//! by less than DISTANCE_FLOOR · D; the swap costs 1.23× the clean error,
//! as without the screen) and a bad sample in a frame of fewer than 3
//! visible markers. Cost on clean data: 7 ms for the paper's cube (156
//! points, 500 frames, 936 pairs), 2–3 % of its fit (BENCH.md).

use crate::error::{Error, Result};
use crate::fit::SegmentFit;
use crate::markers::Positions;
use nalgebra::{SVector, Vector3};
use serde::Serialize;
use std::borrow::Cow;

/// Partners per marker above which pairs are subsampled (12: all pairs up
/// to 13 markers; the paper's 156-point cube gets 936 pairs, not 12,090).
const MAX_PARTNERS: usize = 12;
/// A pair needs this many frames with both markers visible to be judged.
const MIN_COVISIBLE: usize = 5;
/// Off when beyond this many robust standard deviations of the pair's
/// distance over the take (see the module docs for the measured margins).
pub const K_DISTANCE: f64 = 10.0;
/// ... and beyond this fraction of the segment's size D.
pub const DISTANCE_FLOOR: f64 = 0.25;
/// Residual screen: beyond this fraction of the segment's RMS radius ...
pub const RESIDUAL_FLOOR: f64 = 1.0;
/// ... and this many times the marker's median residual.
pub const K_RESIDUAL: f64 = 10.0;
/// MAD → standard deviation of a Gaussian.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Why a sample was excluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum OutlierReason {
    /// Its distances to most other markers of the frame are off.
    Distances,
    /// Exchanged with this marker (same segment) in this frame.
    Swap(usize),
    /// Far from the fitted model (residual screen).
    Residual,
}

impl OutlierReason {
    /// "distances", "swap" or "residual", as the report and Python spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            OutlierReason::Distances => "distances",
            OutlierReason::Swap(_) => "swap",
            OutlierReason::Residual => "residual",
        }
    }
}

/// One excluded sample of a segment fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outlier {
    /// Marker index within the segment.
    pub marker: usize,
    pub frame: usize,
    /// Distance (capture units) from the sample to the final fit's model.
    pub residual: f64,
    pub reason: OutlierReason,
}

/// A pair of markers with the statistics of its distance over the take.
struct Pair {
    a: usize,
    b: usize,
    median: f64,
    threshold: f64,
}

/// Pairs judged: all of them for small segments, else each marker with
/// `MAX_PARTNERS` markers at index offsets ±i·P/(MAX_PARTNERS + 1).
fn pair_indices(p: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    if p <= MAX_PARTNERS + 1 {
        for a in 0..p {
            for b in a + 1..p {
                out.push((a, b));
            }
        }
        return out;
    }
    let half = MAX_PARTNERS / 2;
    for a in 0..p {
        for i in 1..=half {
            let b = (a + i * p / (MAX_PARTNERS + 1)) % p;
            out.push((a.min(b), a.max(b)));
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    let (_, m, _) = v.select_nth_unstable_by(n / 2, |x, y| x.total_cmp(y));
    *m
}

fn distance(pos: &Positions, f: usize, a: usize, b: usize) -> Option<f64> {
    Some((pos.get(f, a)? - pos.get(f, b)?).norm())
}

/// A pair's distance at frame f, rounded to f32 as the screen judges it
/// (relative 6e-8, exact enough against thresholds of a fraction of the
/// segment's size); None where a marker is missing.
fn pair_distance(pos: &Positions, f: usize, a: usize, b: usize) -> Option<f64> {
    distance(pos, f, a, b).map(|d| d as f32 as f64)
}

/// Median and threshold of every judged pair (pairs seen together in fewer
/// than `MIN_COVISIBLE` frames are left out). One pair's distances at a
/// time, so memory is one column of frames, not pairs × frames (at 50,000
/// frames × 40 markers the table of all pairs was 48 MB).
fn pair_statistics(pos: &Positions) -> Vec<Pair> {
    let nf = pos.frames();
    let idx = pair_indices(pos.markers());
    let mut pairs = Vec::new();
    let mut d = Vec::with_capacity(nf);
    for &(a, b) in &idx {
        d.clear();
        d.extend((0..nf).filter_map(|f| pair_distance(pos, f, a, b)));
        if d.len() < MIN_COVISIBLE {
            continue;
        }
        let med = median(&mut d);
        d.iter_mut().for_each(|x| *x = (*x - med).abs());
        let mad = median(&mut d);
        pairs.push(Pair {
            a,
            b,
            median: med,
            threshold: K_DISTANCE * MAD_TO_SIGMA * mad,
        });
    }
    let mut meds: Vec<f64> = pairs.iter().map(|p| p.median).collect();
    if !meds.is_empty() {
        let floor = DISTANCE_FLOOR * median(&mut meds);
        for p in pairs.iter_mut() {
            p.threshold = p.threshold.max(floor);
        }
    }
    pairs
}

/// Samples flagged by the distance screen, (frame, marker, reason), in
/// frame order.
pub fn distance_screen(pos: &Positions) -> Vec<(usize, usize, OutlierReason)> {
    let (np, nf) = (pos.markers(), pos.frames());
    let mut out = Vec::new();
    if np < 3 || nf == 0 {
        return out;
    }
    let pairs = pair_statistics(pos);
    // Frames with an off pair (the only ones that can flag anything).
    let mut hit = vec![false; nf];
    for p in &pairs {
        for (f, h) in hit.iter_mut().enumerate() {
            if let Some(d) = pair_distance(pos, f, p.a, p.b) {
                *h |= (d - p.median).abs() > p.threshold;
            }
        }
    }
    let mut of_marker: Vec<Vec<usize>> = vec![Vec::new(); np];
    for (i, p) in pairs.iter().enumerate() {
        of_marker[p.a].push(i);
        of_marker[p.b].push(i);
    }
    let mut frame = FrameCheck {
        pairs: &pairs,
        of_marker: &of_marker,
        pts: vec![None; np],
        removed: vec![false; np],
    };
    for f in (0..nf).filter(|&f| hit[f]) {
        for j in 0..np {
            frame.pts[j] = pos.get(f, j);
            frame.removed[j] = false;
        }
        for (j, reason) in frame.resolve() {
            out.push((f, j, reason));
        }
    }
    out
}

/// How close clean data come to the distance screen: the largest, over
/// frames and markers, of the ratio |d − median| / threshold that more
/// than half of the marker's pairs in that frame exceed (the screen flags
/// a sample when it is above 1). For measuring the thresholds' margin.
pub fn distance_margin(pos: &Positions) -> f64 {
    let np = pos.markers();
    if np < 3 || pos.frames() == 0 {
        return 0.0;
    }
    let pairs = pair_statistics(pos);
    let mut worst = 0.0f64;
    let mut e: Vec<Vec<f64>> = vec![Vec::new(); np];
    for f in 0..pos.frames() {
        e.iter_mut().for_each(Vec::clear);
        for p in &pairs {
            if let Some(d) = distance(pos, f, p.a, p.b) {
                let r = (d - p.median).abs() / p.threshold;
                e[p.a].push(r);
                e[p.b].push(r);
            }
        }
        for v in e.iter_mut().filter(|v| v.len() >= 2) {
            // More than half above x  <=>  the (n/2 + 1)-th largest above x.
            let k = v.len() / 2;
            v.sort_unstable_by(|x, y| y.total_cmp(x));
            worst = worst.max(v[k]);
        }
    }
    worst
}

/// One frame of the distance screen.
struct FrameCheck<'a> {
    pairs: &'a [Pair],
    of_marker: &'a [Vec<usize>],
    pts: Vec<Option<Vector3<f64>>>,
    removed: Vec<bool>,
}

impl FrameCheck<'_> {
    fn live(&self, j: usize) -> Option<Vector3<f64>> {
        if self.removed[j] {
            None
        } else {
            self.pts[j]
        }
    }

    /// (judged pairs, off pairs, summed excess) of marker j among the live
    /// markers, with marker j placed at `at`.
    fn share(&self, j: usize, at: Vector3<f64>, skip: usize) -> (usize, usize, f64) {
        let (mut n, mut off, mut excess) = (0, 0, 0.0);
        for &i in &self.of_marker[j] {
            let p = &self.pairs[i];
            let other = if p.a == j { p.b } else { p.a };
            if other == skip {
                continue;
            }
            let Some(q) = self.live(other) else { continue };
            let e = ((at - q).norm() - p.median).abs() / p.threshold;
            n += 1;
            if e > 1.0 {
                off += 1;
                excess += e;
            }
        }
        (n, off, excess)
    }

    fn majority_off(n: usize, off: usize) -> bool {
        n >= 2 && 2 * off > n
    }

    /// Remove bad markers one at a time until no live marker has most of
    /// its pairs off.
    fn resolve(&mut self) -> Vec<(usize, OutlierReason)> {
        let mut flagged = Vec::new();
        loop {
            let cands: Vec<(usize, usize, usize, f64)> = (0..self.pts.len())
                .filter_map(|j| {
                    let (n, off, ex) = self.share(j, self.live(j)?, usize::MAX);
                    Self::majority_off(n, off).then_some((j, n, off, ex))
                })
                .collect();
            if cands.is_empty() {
                return flagged;
            }
            if let Some((a, b)) = self.find_swap() {
                self.removed[a] = true;
                self.removed[b] = true;
                flagged.push((a, OutlierReason::Swap(b)));
                flagged.push((b, OutlierReason::Swap(a)));
                continue;
            }
            let worst = cands
                .iter()
                .max_by(|x, y| {
                    let (fx, fy) = (x.2 as f64 / x.1 as f64, y.2 as f64 / y.1 as f64);
                    fx.total_cmp(&fy).then(x.3.total_cmp(&y.3))
                })
                .map(|c| c.0)
                .unwrap_or(cands[0].0);
            self.removed[worst] = true;
            flagged.push((worst, OutlierReason::Distances));
        }
    }

    /// Two markers, both with off pairs to third markers, whose exchanged
    /// positions put fewer of their pairs off, and only a minority of them
    /// (the exchange removing the most off pairs). A swap of a and b turns
    /// d_al into d_bl and d_bl into d_al, so both pairs are off or neither
    /// is, and d_ab is unchanged.
    fn find_swap(&self) -> Option<(usize, usize)> {
        let touched: Vec<(usize, Vector3<f64>, usize, usize)> = (0..self.pts.len())
            .filter_map(|j| {
                let at = self.live(j)?;
                let (n, off, _) = self.share(j, at, usize::MAX);
                (off > 0).then_some((j, at, n, off))
            })
            .collect();
        let mut best: Option<(usize, (usize, usize))> = None;
        for (x, &(a, pa, ..)) in touched.iter().enumerate() {
            for &(b, pb, ..) in &touched[x + 1..] {
                let (na0, offa0, _) = self.share(a, pa, b);
                let (nb0, offb0, _) = self.share(b, pb, a);
                let (na, offa, _) = self.share(a, pb, b);
                let (nb, offb, _) = self.share(b, pa, a);
                let fixed = (offa0 + offb0).saturating_sub(offa + offb);
                // Both must have off pairs with third markers (d_ab itself
                // is unchanged by a swap): one bad marker puts its pair
                // with a good one off, and a symmetric cluster could make
                // the exchange look consistent.
                let ok =
                    offa0 > 0 && offb0 > 0 && na >= 1 && nb >= 1 && 2 * offa < na && 2 * offb < nb;
                debug_assert!(na == na0 && nb == nb0);
                if ok && fixed > 0 && best.map_or(true, |(f, _)| fixed > f) {
                    best = Some((fixed, (a, b)));
                }
            }
        }
        best.map(|(_, ab)| ab)
    }
}

/// Samples of solved frames far from the fitted model (see the module
/// docs).
pub fn residual_screen(pos: &Positions, fit: &SegmentFit) -> Vec<(usize, usize)> {
    let np = pos.markers();
    let basis: Vec<SVector<f64, 9>> = fit
        .rest_shape
        .iter()
        .map(|s| SVector::from(crate::fit::basis(&(s / fit.scale))))
        .collect();
    // Per marker its residual at every frame (NaN: missing or unsolved),
    // 8 bytes a sample.
    let nf = pos.frames();
    let mut res: Vec<Vec<f64>> = vec![vec![f64::NAN; nf]; np];
    for f in (0..nf).filter(|&f| fit.motion.valid[f]) {
        let m = crate::fit::deformation_matrix(&fit.coefficients[f]) * fit.scale;
        for (j, r) in res.iter_mut().enumerate() {
            if let Some(w) = pos.get(f, j) {
                r[f] = (w - fit.motion.apply(f, &(m * basis[j]))).norm();
            }
        }
    }
    let floor = RESIDUAL_FLOOR * fit.scale;
    let mut out = Vec::new();
    let mut buf = Vec::new();
    for (j, r) in res.iter().enumerate() {
        // NaN compares false: missing samples are never above the floor.
        if !r.iter().any(|&e| e > floor) {
            continue;
        }
        buf.clear();
        buf.extend(r.iter().copied().filter(|e| !e.is_nan()));
        let thr = floor.max(K_RESIDUAL * median(&mut buf));
        out.extend((0..nf).filter(|&f| r[f] > thr).map(|f| (f, j)));
    }
    out.sort_unstable();
    out
}

/// `pos` with the given samples missing.
pub fn without(pos: &Positions, samples: impl Iterator<Item = (usize, usize)>) -> Positions {
    let mut out = pos.clone();
    for (f, j) in samples {
        out.set(f, j, None);
    }
    out
}

/// Fit with the screen: distance screen, `fit`, residual screen and (when
/// that flags anything) `fit` once more; the outliers go into the result.
/// Should the excluded samples leave the segment unsolvable (e.g. a marker
/// flagged in every solvable frame), the screen's flags are dropped and the
/// data fitted as given.
pub fn fit_screened(
    pos: &Positions,
    fit: &dyn Fn(&Positions) -> Result<SegmentFit>,
) -> Result<SegmentFit> {
    let mut flags = distance_screen(pos);
    // The data as fitted: the input itself unless something was flagged
    // (no copy of a long take for nothing).
    let mut current: Cow<Positions> = if flags.is_empty() {
        Cow::Borrowed(pos)
    } else {
        Cow::Owned(without(pos, flags.iter().map(|&(f, j, _)| (f, j))))
    };
    let mut result = match fit(&current) {
        Err(Error::Unsolvable(_)) if !flags.is_empty() => {
            flags.clear();
            current = Cow::Borrowed(pos);
            fit(pos)?
        }
        other => other?,
    };
    let more = residual_screen(&current, &result);
    if !more.is_empty() {
        let again = without(&current, more.iter().copied());
        match fit(&again) {
            Ok(r) => {
                result = r;
                flags.extend(more.iter().map(|&(f, j)| (f, j, OutlierReason::Residual)));
            }
            Err(Error::Unsolvable(_)) => {}
            Err(e) => return Err(e),
        }
    }
    flags.sort_by_key(|&(f, j, _)| (f, j));
    result.outliers = flags
        .iter()
        .map(|&(frame, marker, reason)| Outlier {
            marker,
            frame,
            residual: pos
                .get(frame, marker)
                .map_or(f64::NAN, |w| (w - result.reconstruct(frame, marker)).norm()),
            reason,
        })
        .collect();
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_marker_has_all_or_max_partners() {
        for p in [3, 4, 12, 13, 14, 40, 156] {
            let idx = pair_indices(p);
            let mut degree = vec![0; p];
            for &(a, b) in &idx {
                assert!(a < b && b < p);
                degree[a] += 1;
                degree[b] += 1;
            }
            let want = (p - 1).min(MAX_PARTNERS);
            assert!(degree.iter().all(|&d| d == want), "{p}: {degree:?}");
        }
    }

    #[test]
    fn nothing_to_judge_flags_nothing() {
        // Fewer than 3 markers, no frames, or pairs seen together too rarely.
        assert!(distance_screen(&Positions::missing(10, 2)).is_empty());
        assert!(distance_screen(&Positions::missing(0, 4)).is_empty());
        let mut p = Positions::missing(MIN_COVISIBLE - 1, 3);
        for f in 0..p.frames() {
            for j in 0..3 {
                p.set(f, j, Some(Vector3::new(j as f64, (f * j) as f64, 0.0)));
            }
        }
        assert!(distance_screen(&p).is_empty());
    }
}
