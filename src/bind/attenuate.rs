//! The far-field rule: the quadratic terms grow with the square of the
//! distance, so a vertex far outside a segment's markers would move far
//! more than any marker did. Each (vertex, segment) pair gets one constant
//! factor, so the keys stay linear:
//!
//! ```text
//! a_s(v) = falloff(d_s(v) / r_s) · min(1, L_s / max_i |d_s,i(x_s(v))|)
//! falloff(t) = 1 − smoothstep(t) = 1 − 3t² + 2t³ on [0, 1], 0 beyond
//! ```
//!
//! with d_s(v) the distance of the vertex's local point x_s(v) outside the
//! box of the segment's rest-shape markers (its local frame: the principal
//! axes by default), r_s the segment's extent radius (largest marker
//! distance from the centroid, `crate::body::segment_size`) and L_s the
//! largest model displacement of any marker over the take
//! (`field::marker_limit`; the peaks max_i |d_s,i| are kept: a_s times the
//! peak is the heat map of a one-segment vertex with exact keys). Inside the box the falloff is 1, at markers
//! the clamp is 1 (their displacement is at most L_s by definition), so
//! vertices on the markers reproduce the model exactly; no vertex moves
//! more than the largest L_s of its segments (|Σ_s w_s a_s d_s| ≤
//! Σ_s w_s L_s). The measured effect is in `crate::bind`'s module doc.

use nalgebra::{DMatrix, Vector3};
use rayon::prelude::*;

use super::field::{field_matrix, frame_max, BLOCK};
use crate::body::segment_size;
use crate::fit::SegmentFit;

/// The box of a segment's rest-shape markers and its extent radius.
#[derive(Clone, Debug)]
pub struct Extent {
    pub lo: Vector3<f64>,
    pub hi: Vector3<f64>,
    pub radius: f64,
}

impl Extent {
    pub fn of(fit: &SegmentFit) -> Extent {
        let lo = fit
            .rest_shape
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |a, p| a.inf(p));
        let hi = fit
            .rest_shape
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
        Extent {
            lo,
            hi,
            radius: segment_size(fit).max(1e-12),
        }
    }

    /// Distance of a local point outside the box (0 inside).
    pub fn outside(&self, x: &Vector3<f64>) -> f64 {
        let below = (self.lo - x).sup(&Vector3::zeros());
        let above = (x - self.hi).sup(&Vector3::zeros());
        (below + above).norm()
    }

    /// 1 inside the box, smoothly to 0 at one extent radius outside it.
    pub fn falloff(&self, x: &Vector3<f64>) -> f64 {
        let t = (self.outside(x) / self.radius).clamp(0.0, 1.0);
        1.0 - t * t * (3.0 - 2.0 * t)
    }
}

/// (a_s, peak) for every local point given its falloff: peak = max_i
/// |d_i(x)| (0 where the falloff is 0, which skips the frame scan) and
/// a_s = falloff · min(1, limit / peak).
pub fn factors(
    fit: &SegmentFit,
    dev: &DMatrix<f64>,
    limit: f64,
    points: &[Vector3<f64>],
    falloff: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let near: Vec<usize> = (0..points.len()).filter(|&v| falloff[v] > 0.0).collect();
    let peaks = peaks_at(fit, dev, points, &near);
    let mut out = vec![0.0; points.len()];
    let mut all = vec![0.0; points.len()];
    for (&v, &m) in near.iter().zip(&peaks) {
        let clamp = if m > limit { limit / m } else { 1.0 };
        out[v] = falloff[v] * clamp;
        all[v] = m;
    }
    (out, all)
}

/// max_i |d_i(x)| at `points[which]` (local frame), in parallel blocks.
pub fn peaks_at(
    fit: &SegmentFit,
    dev: &DMatrix<f64>,
    points: &[Vector3<f64>],
    which: &[usize],
) -> Vec<f64> {
    let frames = dev.nrows();
    which
        .par_chunks(BLOCK)
        .flat_map_iter(|chunk| {
            let pts: Vec<Vector3<f64>> = chunk.iter().map(|&v| points[v]).collect();
            let o = field_matrix(fit, &pts, |_, phi| *phi);
            frame_max(&[(dev, &o)], frames, pts.len())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn falloff_is_one_inside_and_zero_one_radius_out() {
        let e = Extent {
            lo: Vector3::new(-1.0, -2.0, -1.0),
            hi: Vector3::new(1.0, 2.0, 1.0),
            radius: 2.0,
        };
        assert_eq!(e.falloff(&Vector3::new(0.9, -1.9, 0.0)), 1.0);
        assert!((e.falloff(&Vector3::new(2.0, 0.0, 0.0)) - 0.5).abs() < 1e-12);
        assert_eq!(e.falloff(&Vector3::new(0.0, 4.0, 0.0)), 0.0);
        assert_eq!(e.falloff(&Vector3::new(0.0, 9.0, 0.0)), 0.0);
    }
}
