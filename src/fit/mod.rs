//! Segment fitting (paper Sec. 2.1, 2.3, 3).
//!
//! TEMPORARY STUB: per-frame Kabsch against the first fully visible frame,
//! so that dependants can build against the final API. The fitting work
//! replaces the body of `fit_segment` and adds the real stages.
//!
//! Coefficient convention (fixed; the rig builder and the Python API rely on
//! it): the rest shape `s_j` (capture units, local frame, centred on its
//! centroid) is normalised as `ŝ_j = s_j / scale`, and
//!
//! ```text
//! w_ij = R_i · scale · [Γ_i Ω_i Λ_i] · s̃(ŝ_j) + t_i,
//! s̃ = [x y z x² y² z² xy yz zx]ᵀ                      (paper eqs. 17–19)
//! ```
//!
//! `coefficients[i]` holds the 18 entries in the order of `COEFFICIENT_NAMES`
//! (Γ as values, so the rigid case is Γ = I, Ω = Λ = 0).

use crate::error::{Error, Result};
use crate::markers::Positions;
use crate::motion::RigidMotion;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

pub const COEFFICIENT_NAMES: [&str; 18] = [
    "gamma_11",
    "gamma_12",
    "gamma_13",
    "gamma_22",
    "gamma_23",
    "gamma_33",
    "omega_12",
    "omega_13",
    "omega_21",
    "omega_23",
    "omega_31",
    "omega_32",
    "lambda_11",
    "lambda_13",
    "lambda_21",
    "lambda_22",
    "lambda_32",
    "lambda_33",
];

/// Index of Γ33 in `COEFFICIENT_NAMES` (dependent under the volume constraint).
pub const GAMMA_33: usize = 5;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Model {
    Rigid,
    Weighted,
    Quadratic,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum LocalFrame {
    /// Principal axes of the rest shape, sign-fixed (default).
    Principal,
    /// Axes of the shape as seen in its first valid frame.
    First,
    /// Orientation of the local axes fitted too (3 shared parameters).
    Optimal,
}

#[derive(Clone, Debug, Serialize)]
pub struct FitOptions {
    pub model: Model,
    pub frame: LocalFrame,
    /// Enforce Γ11Γ22Γ33 = 1 exactly.
    pub volume: bool,
    /// Half-width of the bounds around the rigid values (paper: 0.5).
    pub bound: f64,
    pub max_iterations: usize,
    /// Relative cost decrease below which LM stops.
    pub tolerance: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            model: Model::Quadratic,
            frame: LocalFrame::Principal,
            volume: true,
            bound: 0.5,
            max_iterations: 100,
            tolerance: 1e-10,
        }
    }
}

/// One row of the per-iteration summary (Ceres-style).
#[derive(Clone, Debug, Serialize)]
pub struct IterationSummary {
    pub iteration: usize,
    pub cost: f64,
    pub step_norm: f64,
    pub damping: f64,
    pub bounds_active: usize,
    pub accepted: bool,
}

#[derive(Clone, Debug)]
pub struct SegmentFit {
    pub model: Model,
    pub options: FitOptions,
    /// Rigid component per frame (R_i, t_i), capture units.
    pub motion: RigidMotion,
    /// Rest shape s_j in the local frame, capture units.
    pub rest_shape: Vec<Vector3<f64>>,
    /// Normalisation length (capture units): ŝ = s / scale.
    pub scale: f64,
    /// Per frame, the 18 entries in `COEFFICIENT_NAMES` order.
    pub coefficients: Vec<[f64; 18]>,
    /// 100·‖W − Ŵ‖_F / ‖W‖_F on registered data, visible samples only.
    pub error_percent: f64,
    pub iterations: usize,
    pub converged: bool,
    pub summary: Vec<IterationSummary>,
    /// Frames with fewer than 3 visible non-collinear markers.
    pub unsolved_frames: Vec<usize>,
}

/// Quadratic basis s̃ of a normalised point (paper eq. 17).
pub fn basis(s: &Vector3<f64>) -> [f64; 9] {
    let (x, y, z) = (s.x, s.y, s.z);
    [x, y, z, x * x, y * y, z * z, x * y, y * z, z * x]
}

/// The 3×9 deformation matrix [Γ Ω Λ] from the 18 coefficients.
pub fn deformation_matrix(c: &[f64; 18]) -> nalgebra::SMatrix<f64, 3, 9> {
    let mut m = nalgebra::SMatrix::<f64, 3, 9>::zeros();
    // Γ upper triangular (eq. 20)
    m[(0, 0)] = c[0];
    m[(0, 1)] = c[1];
    m[(0, 2)] = c[2];
    m[(1, 1)] = c[3];
    m[(1, 2)] = c[4];
    m[(2, 2)] = c[5];
    // Ω zero diagonal (eq. 21), columns x², y², z²
    m[(0, 4)] = c[6];
    m[(0, 5)] = c[7];
    m[(1, 3)] = c[8];
    m[(1, 5)] = c[9];
    m[(2, 3)] = c[10];
    m[(2, 4)] = c[11];
    // Λ (eq. 22), columns xy, yz, zx
    m[(0, 6)] = c[12];
    m[(0, 8)] = c[13];
    m[(1, 6)] = c[14];
    m[(1, 7)] = c[15];
    m[(2, 7)] = c[16];
    m[(2, 8)] = c[17];
    m
}

/// Row (0..3) and column (0..9) of each coefficient in [Γ Ω Λ].
pub const COEFFICIENT_POSITIONS: [(usize, usize); 18] = [
    (0, 0),
    (0, 1),
    (0, 2),
    (1, 1),
    (1, 2),
    (2, 2),
    (0, 4),
    (0, 5),
    (1, 3),
    (1, 5),
    (2, 3),
    (2, 4),
    (0, 6),
    (0, 8),
    (1, 6),
    (1, 7),
    (2, 7),
    (2, 8),
];

pub const RIGID_COEFFICIENTS: [f64; 18] = {
    let mut c = [0.0; 18];
    c[0] = 1.0;
    c[3] = 1.0;
    c[5] = 1.0;
    c
};

impl SegmentFit {
    /// Model position of marker j at frame i (eq. 19), capture coordinates.
    pub fn reconstruct(&self, i: usize, j: usize) -> Vector3<f64> {
        let b = basis(&(self.rest_shape[j] / self.scale));
        let m = deformation_matrix(&self.coefficients[i]);
        let local = m * nalgebra::SVector::<f64, 9>::from_column_slice(&b) * self.scale;
        self.motion.apply(i, &local)
    }

    /// Every marker at every frame, also where it was missing.
    pub fn reconstruction(&self) -> Positions {
        let (f, p) = (self.coefficients.len(), self.rest_shape.len());
        let mut out = Positions::missing(f, p);
        for i in 0..f {
            for j in 0..p {
                out.set(i, j, Some(self.reconstruct(i, j)));
            }
        }
        out
    }
}

/// Fit one segment. STUB: rigid per-frame Kabsch only (see module docs).
pub fn fit_segment(positions: &Positions, options: &FitOptions) -> Result<SegmentFit> {
    let (nf, np) = (positions.frames(), positions.markers());
    if np < 3 {
        return Err(Error::invalid(format!(
            "a segment needs at least 3 markers, got {np}"
        )));
    }
    let reference = (0..nf)
        .find(|&f| (0..np).all(|p| positions.is_visible(f, p)))
        .ok_or_else(|| Error::invalid("no frame with every marker visible (stub fit)"))?;
    let pts: Vec<Vector3<f64>> = (0..np)
        .map(|p| positions.get(reference, p).unwrap())
        .collect();
    let c = pts.iter().sum::<Vector3<f64>>() / np as f64;
    let rest: Vec<Vector3<f64>> = pts.iter().map(|p| p - c).collect();
    let scale = (rest.iter().map(|v| v.norm_squared()).sum::<f64>() / np as f64).sqrt();
    let mut rotations = Vec::with_capacity(nf);
    let mut translations = Vec::with_capacity(nf);
    let mut valid = Vec::with_capacity(nf);
    let mut unsolved = Vec::new();
    for f in 0..nf {
        let vis: Vec<usize> = (0..np).filter(|&p| positions.is_visible(f, p)).collect();
        if vis.len() < 3 {
            rotations.push(Matrix3::identity());
            translations.push(Vector3::zeros());
            valid.push(false);
            unsolved.push(f);
            continue;
        }
        let cw = vis
            .iter()
            .map(|&p| positions.get(f, p).unwrap())
            .sum::<Vector3<f64>>()
            / vis.len() as f64;
        let cr = vis.iter().map(|&p| rest[p]).sum::<Vector3<f64>>() / vis.len() as f64;
        let mut h = Matrix3::zeros();
        for &p in &vis {
            h += (positions.get(f, p).unwrap() - cw) * (rest[p] - cr).transpose();
        }
        let svd = h.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let d = (u * vt).determinant().signum();
        let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
        rotations.push(r);
        translations.push(cw - r * cr);
        valid.push(true);
    }
    let fit = SegmentFit {
        model: Model::Rigid,
        options: options.clone(),
        motion: RigidMotion {
            rotations,
            translations,
            valid,
        },
        rest_shape: rest,
        scale,
        coefficients: vec![RIGID_COEFFICIENTS; nf],
        error_percent: f64::NAN,
        iterations: 0,
        converged: true,
        summary: Vec::new(),
        unsolved_frames: unsolved,
    };
    Ok(fit)
}
