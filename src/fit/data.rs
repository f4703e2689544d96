//! Visible samples of one segment in normalised units, and the fit state
//! shared by every stage.
//!
//! Normalisation (internal only): `ŵ = (w − c) / scale0` with `c` the mean of
//! all visible samples and `scale0` the RMS distance of the visible samples to
//! their frame's visible centroid. Missing samples are simply absent from the
//! lists: no stage ever sees a zero-filled value.

use crate::error::{Error, Result};
use crate::fit::linalg::non_collinear;
use crate::fit::{basis, deformation_matrix, RIGID_COEFFICIENTS};
use crate::markers::Positions;
use nalgebra::{Matrix3, SVector, Vector3};

pub struct Samples {
    pub frames: usize,
    pub markers: usize,
    pub centre: Vector3<f64>,
    pub scale0: f64,
    /// Samples of frame i are `start[i]..start[i+1]`.
    pub start: Vec<usize>,
    pub marker: Vec<u32>,
    pub w: Vec<Vector3<f64>>,
    /// Frame has ≥ 3 visible, non-collinear markers.
    pub valid: Vec<bool>,
}

impl Samples {
    // Long on purpose: one pass per quantity in the order the stages need
    // them (visible samples at exact capacity, centre, per-frame validity,
    // the normalising scale), each depending on the previous.
    pub fn new(pos: &Positions) -> Result<Samples> {
        let (nf, np) = (pos.frames(), pos.markers());
        if np < 3 {
            return Err(Error::invalid(format!(
                "a segment needs at least 3 markers, got {np}"
            )));
        }
        if nf == 0 {
            return Err(Error::invalid("positions have no frames"));
        }
        // Exact capacity: growing by doubling would hold up to 3× the
        // samples while reallocating (the largest buffer of a long take).
        let visible = (0..nf)
            .map(|f| (0..np).filter(|&p| pos.get(f, p).is_some()).count())
            .sum::<usize>();
        let mut start = Vec::with_capacity(nf + 1);
        let mut marker = Vec::with_capacity(visible);
        let mut w = Vec::with_capacity(visible);
        start.push(0);
        for f in 0..nf {
            for p in 0..np {
                if let Some(v) = pos.get(f, p) {
                    marker.push(p as u32);
                    w.push(v);
                }
            }
            start.push(w.len());
        }
        if w.is_empty() {
            return Err(Error::invalid("every frame is empty (no visible marker)"));
        }
        let centre = w.iter().sum::<Vector3<f64>>() / w.len() as f64;
        let mut s = Samples {
            frames: nf,
            markers: np,
            centre,
            scale0: 1.0,
            start,
            marker,
            w,
            valid: vec![false; nf],
        };
        let mut ss = 0.0;
        for f in 0..nf {
            let r = s.range(f);
            if r.is_empty() {
                continue;
            }
            let c = s.frame_centroid(f);
            let mut scatter = Matrix3::zeros();
            for k in r.clone() {
                let d = s.w[k] - c;
                ss += d.norm_squared();
                scatter += d * d.transpose();
            }
            s.valid[f] = r.len() >= 3 && non_collinear(&scatter);
        }
        let scale0 = (ss / s.w.len() as f64).sqrt();
        if !(scale0 > 0.0 && scale0.is_finite()) {
            return Err(Error::Unsolvable(
                "the markers do not spread in space (all samples coincide in every frame)".into(),
            ));
        }
        if !s.valid.iter().any(|&v| v) {
            return Err(Error::Unsolvable(
                "no frame has 3 or more visible, non-collinear markers".into(),
            ));
        }
        let mut seen = vec![false; np];
        for f in 0..nf {
            if s.valid[f] {
                for k in s.range(f) {
                    seen[s.marker[k] as usize] = true;
                }
            }
        }
        if let Some(p) = seen.iter().position(|&v| !v) {
            return Err(Error::Unsolvable(format!(
                "marker {p} is never visible in a solvable frame; its rest position is undetermined"
            )));
        }
        for v in s.w.iter_mut() {
            *v = (*v - centre) / scale0;
        }
        s.scale0 = scale0;
        Ok(s)
    }

    #[inline]
    pub fn range(&self, f: usize) -> std::ops::Range<usize> {
        self.start[f]..self.start[f + 1]
    }

    pub fn frame_centroid(&self, f: usize) -> Vector3<f64> {
        let r = self.range(f);
        let n = r.len().max(1) as f64;
        r.map(|k| self.w[k]).sum::<Vector3<f64>>() / n
    }

    /// All markers visible in every valid frame (the SVD can be used).
    pub fn complete(&self) -> bool {
        (0..self.frames).all(|f| !self.valid[f] || self.range(f).len() == self.markers)
    }

    pub fn valid_frames(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.frames).filter(|&f| self.valid[f])
    }
}

/// Model state in normalised units: `ŵ_ij = σ R_i [Γ Ω Λ]_i s̃(ŝ_j) + t̂_i`.
#[derive(Clone, Debug)]
pub struct State {
    pub rot: Vec<Matrix3<f64>>,
    pub trans: Vec<Vector3<f64>>,
    pub coef: Vec<[f64; 18]>,
    pub shape: Vec<Vector3<f64>>,
    pub sigma: f64,
}

impl State {
    pub fn rigid(frames: usize, shape: Vec<Vector3<f64>>) -> State {
        State {
            rot: vec![Matrix3::identity(); frames],
            trans: vec![Vector3::zeros(); frames],
            coef: vec![RIGID_COEFFICIENTS; frames],
            shape,
            sigma: 1.0,
        }
    }

    #[inline]
    pub fn predict(&self, f: usize, j: usize) -> Vector3<f64> {
        let b = SVector::<f64, 9>::from(basis(&self.shape[j]));
        self.rot[f] * (deformation_matrix(&self.coef[f]) * b) * self.sigma + self.trans[f]
    }

    /// Rigid-only normalisation: centre the shape on its centroid and make
    /// its RMS radius 1, moving the difference into t and σ. Exact only while
    /// every frame is rigid (used between the rigid stages and the LM).
    pub fn normalise_rigid(&mut self) {
        let n = self.shape.len() as f64;
        let c = self.shape.iter().sum::<Vector3<f64>>() / n;
        for s in self.shape.iter_mut() {
            *s -= c;
        }
        for f in 0..self.rot.len() {
            self.trans[f] += self.rot[f] * c * self.sigma;
        }
        let rho = (self.shape.iter().map(|s| s.norm_squared()).sum::<f64>() / n).sqrt();
        if rho > 0.0 {
            for s in self.shape.iter_mut() {
                *s /= rho;
            }
            self.sigma *= rho;
        }
    }

    /// Exact re-expression after a change of the rest-shape RMS radius ρ
    /// (pure scaling): ŝ → ŝ/ρ, σ → σρ, Ω and Λ → ρ·(Ω, Λ); Γ unchanged.
    pub fn rescale_exact(&mut self) {
        let n = self.shape.len() as f64;
        let rho = (self.shape.iter().map(|s| s.norm_squared()).sum::<f64>() / n).sqrt();
        if rho.is_nan() || rho <= 0.0 || rho == 1.0 {
            return;
        }
        for s in self.shape.iter_mut() {
            *s /= rho;
        }
        self.sigma *= rho;
        for c in self.coef.iter_mut() {
            for v in c[6..].iter_mut() {
                *v *= rho;
            }
        }
    }
}

/// Cost ½ Σ |ŵ − model|² over visible samples of valid frames, and
/// Σ |ŵ − frame centroid|² (the denominator of error_percent).
pub fn residual_norms(s: &Samples, st: &State) -> (f64, f64) {
    let mut num = 0.0;
    let mut den = 0.0;
    for f in 0..s.frames {
        if !s.valid[f] {
            continue;
        }
        let c = s.frame_centroid(f);
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            num += (s.w[k] - st.predict(f, j)).norm_squared();
            den += (s.w[k] - c).norm_squared();
        }
    }
    (num, den)
}
