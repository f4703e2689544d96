//! Segment fitting (paper Sec. 2.1, 2.3, 3).
//!
//! Stages (one module each): `data` (visible samples, normalisation),
//! `rigid` (Sec. 2.1), `weighted` (Sec. 2.3), `frame` (local frame choice),
//! `coeffs` (bounds, volume constraint, linear initialisation) and
//! `quadratic` (Sec. 3, bounded Levenberg–Marquardt with a Schur complement).
//!
//! Units: all outputs are in capture units. Internally the data are
//! normalised (see `data`); the rest shape is reported centred on its
//! centroid with RMS radius `scale`, i.e. ŝ = s / scale has RMS radius 1, and
//! the coefficients refer to ŝ.
//!
//! error_percent = 100·‖W − Ŵ‖_F / ‖W‖_F on registered data: every frame
//! minus the centroid of its visible markers (the same centroid is taken off
//! the reconstruction), visible samples of solvable frames only.
//!
//! Missing markers are excluded from every stage (never zero-filled). A
//! frame with fewer than 3 visible non-collinear markers is listed in
//! `unsolved_frames`, takes no part in the fit, has `motion.valid = false`,
//! rigid coefficients and a rigid motion interpolated from its solvable
//! neighbours (slerp / lerp; copied at the ends).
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

// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod coeffs;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod data;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod frame;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod frame_search;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
pub(crate) mod linalg;
pub mod outliers;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod quadratic;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod rigid;
// Index loops mirror the equations.
#[allow(clippy::needless_range_loop)]
mod weighted;

use crate::error::{Error, Result};
use crate::markers::Positions;
use crate::motion::RigidMotion;
use nalgebra::Vector3;
use serde::Serialize;

pub use coeffs::bounds as coefficient_bounds;
/// The bounds and volume projection of the coefficients, also used by the
/// body fit's soft tissue (`crate::kinematic::soft`).
pub(crate) use coeffs::project as project_coefficients;
pub use frame::principal_axes;
pub use frame_search::axes_angle;
pub use outliers::{Outlier, OutlierReason};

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

/// Serialized as its spelling (`crate::names`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    Rigid,
    Weighted,
    Quadratic,
}

impl Model {
    /// "rigid", "weighted" or "quadratic", as the Python API and reports spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Model::Rigid => "rigid",
            Model::Weighted => "weighted",
            Model::Quadratic => "quadratic",
        }
    }
}

crate::names::named!(
    Model,
    "model",
    [Model::Rigid, Model::Weighted, Model::Quadratic]
);

/// Serialized as its spelling (`crate::names`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LocalFrame {
    /// Principal axes of the rest shape, sign-fixed (default); the quadratic
    /// LM keeps the rest shape on its principal axes (see `frame`).
    Principal,
    /// Axes of the shape as seen in its first valid frame: R of the first
    /// solvable frame is the identity.
    First,
    /// Orientation of the local axes fitted too (3 shared parameters): a
    /// seeded search over orientations (`frame_search`), a short LM screen
    /// of the principal axes and the 24 best candidates on a sub-problem,
    /// the winner fitted in full and kept only where it beats the
    /// `Principal` fit (never worse than it); about 2.5× the cost of
    /// `Principal` on the paper's cube, a fixed ~0.3–1 s on small segments.
    Optimal,
}

impl LocalFrame {
    /// "principal", "first" or "optimal", as the Python API spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            LocalFrame::Principal => "principal",
            LocalFrame::First => "first",
            LocalFrame::Optimal => "optimal",
        }
    }
}

crate::names::named!(
    LocalFrame,
    "local frame",
    [
        LocalFrame::Principal,
        LocalFrame::First,
        LocalFrame::Optimal
    ]
);

#[derive(Clone, Debug, Serialize)]
pub struct FitOptions {
    pub model: Model,
    pub frame: LocalFrame,
    /// Enforce Γ11Γ22Γ33 = 1 exactly.
    pub volume: bool,
    /// Half-width of the bounds around the rigid values (paper: 0.5).
    pub bound: f64,
    pub max_iterations: usize,
    /// LM stops when the relative cost decrease falls below `tolerance`,
    /// the relative step norm below `tolerance`·1e-2 or the projected
    /// gradient (max norm, normalised units) below `tolerance`·1e-4 — the
    /// ratios of Ceres Solver's defaults (function 1e-6, parameter 1e-8,
    /// gradient 1e-10). On CMU 01_01's 11 segments 1e-6 stops after 81 LM
    /// iterations in all instead of 132 at 1e-10, with every segment's
    /// error equal to 4 significant digits and joint residuals within
    /// 0.02 mm; noise-free synthetic data still converge to round-off (the
    /// relative decrease stays near 1 until then).
    pub tolerance: f64,
    /// Tikhonov prior pulling the deformation toward rigid (quadratic model
    /// only); see `Regularization`.
    pub regularization: Regularization,
    /// Alternations of the weighted factorization (Sec. 2.3). None: 50 for
    /// the weighted model (`weighted::MAX_ITERATIONS`), 5 when it only
    /// starts the quadratic LM (`weighted::WARM_START_ITERATIONS`, see
    /// `crate::fit::weighted` for why that suffices). Setting it makes a
    /// weighted fit reproduce the quadratic model's starting point exactly.
    pub weighted_iterations: Option<usize>,
    /// Screen for outlier samples (spikes, swaps, ghost markers) and fit
    /// without them; see `crate::fit::outliers`. Default on.
    pub outliers: bool,
}

/// Weight of the prior ½ ρ n_i Σ_k (c_ik − c_rigid,k)² added to the LM cost
/// for every solvable frame i (n_i visible markers, normalised units, the 17
/// free coefficients). ρ is relative to the data: a coefficient's data
/// curvature is about n_i · (its basis moment), ≈ n_i/3 for Γ, so ρ = 0.01
/// weights the prior like 3 % of the data on each mode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Regularization {
    /// ρ from the segment's marker count P (see `Regularization::weight`).
    Auto,
    /// This ρ (0: unregularised, the paper's eq. 25).
    Fixed(f64),
}

impl Regularization {
    /// Relative weight ρ for a segment of `markers` markers.
    pub fn weight(&self, markers: usize) -> f64 {
        match *self {
            Regularization::Fixed(v) => v,
            Regularization::Auto => auto_weight(markers),
        }
    }
}

/// The automatic rule: ρ = 0.1 up to 8 markers (3P ≤ 24 measurements per
/// frame for 23 per-frame parameters: under-determined without a prior),
/// falling linearly to 0 at 20 markers (dense segments, e.g. the paper's
/// cube, are unregularised). Measured on the synthetic chains (10 seeds,
/// 300 frames, 4–8 markers per segment, soft tissue 15 mm, noise 0.2 mm;
/// mean joint-centre error, rigid-model fit in brackets): leg ρ = 0 11.83,
/// 0.001 3.99, 0.01 3.11, 0.1 2.78, 1 2.97 mm (3.12); arm ρ = 0 6.85,
/// 0.001 3.46, 0.01 2.86, 0.1 2.68, 1 2.77 mm (2.88) (measured at
/// tolerance 1e-10; at the default 1e-6, ρ = 0.1: leg 2.79, arm 2.68 mm,
/// rigid 3.12 / 2.88 — `tests/joints_synthetic.rs`). Unregularised, 3 of
/// 20 knees/elbows were classified universal; with ρ ≥ 0.001 none. Soft
/// 10 mm / noise 0.5 mm, ρ = 0.03, 0.1, 0.3: leg 1.94, 1.87, 1.91 (2.10),
/// arm 1.86, 1.81, 1.83 (1.94); soft 20 mm / noise 0.3 mm: leg 3.92, 3.81,
/// 3.88 (4.21), arm 3.72, 3.65, 3.67 (3.88). Soft 15 / noise 0.2 with 4
/// markers on every segment, ρ = 0.03, 0.1, 0.3, 1: leg 4.24, 4.12, 4.32,
/// 4.59 (4.86), arm 3.24, 3.25, 3.47, 3.75 (4.02); with 8 markers, ρ = 0.03,
/// 0.1, 0.3: leg 2.54, 2.60, 2.72 (3.02), arm 2.37, 2.42, 2.52 (2.75). Bone pins (OTTAWA walking, 4
/// markers, relative rotation vs bone): thigh rigid 5.49°, ρ = 0 7.76°,
/// ρ = 0.1 5.49°; shank rigid 3.77°, ρ = 0 4.55°, ρ = 0.1 4.00°, ρ = 1 3.78°.
fn auto_weight(markers: usize) -> f64 {
    let p = markers as f64;
    AUTO_WEIGHT * ((AUTO_DENSE - p) / (AUTO_DENSE - AUTO_SPARSE)).clamp(0.0, 1.0)
}

const AUTO_WEIGHT: f64 = 0.1;
const AUTO_SPARSE: f64 = 8.0;
const AUTO_DENSE: f64 = 20.0;

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            model: Model::Quadratic,
            frame: LocalFrame::Principal,
            volume: true,
            bound: 0.5,
            max_iterations: 100,
            tolerance: 1e-6,
            regularization: Regularization::Auto,
            weighted_iterations: None,
            outliers: true,
        }
    }
}

pub use crate::solver::{IterationSummary, Summary, Termination};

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
    /// LM iterations (0 for the rigid and weighted models).
    pub iterations: usize,
    /// `summary.converged()`: a tolerance was met (always for the
    /// closed-form models).
    pub converged: bool,
    /// Why the LM stopped (Ceres' `Solver::Summary`), with its costs and
    /// per-iteration rows; `Termination::NotRun` for rigid and weighted.
    pub summary: Summary,
    /// Frames with fewer than 3 visible non-collinear markers.
    pub unsolved_frames: Vec<usize>,
    /// Samples excluded by the outlier screen, in frame order.
    pub outliers: Vec<Outlier>,
}

/// Quadratic basis s̃ of a normalised point (paper eq. 17).
pub fn basis(s: &Vector3<f64>) -> [f64; 9] {
    let (x, y, z) = (s.x, s.y, s.z);
    [x, y, z, x * x, y * y, z * z, x * y, y * z, z * x]
}

/// K = ∂s̃/∂ŝ (9×3) for the basis order [x y z x² y² z² xy yz zx].
#[inline]
pub fn basis_jacobian(p: &Vector3<f64>) -> nalgebra::SMatrix<f64, 9, 3> {
    let (x, y, z) = (p.x, p.y, p.z);
    nalgebra::SMatrix::<f64, 9, 3>::from_row_slice(&[
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        2.0 * x,
        0.0,
        0.0,
        0.0,
        2.0 * y,
        0.0,
        0.0,
        0.0,
        2.0 * z,
        y,
        x,
        0.0,
        0.0,
        z,
        y,
        z,
        0.0,
        x,
    ])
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

/// Fit one segment with the model and options given.
pub fn fit_segment(positions: &Positions, options: &FitOptions) -> Result<SegmentFit> {
    fit_segment_with(positions, options, &|_, _| true)
}

/// As `fit_segment`, calling `progress(iteration, cost)` after every LM
/// iteration; returning false cancels the fit with `Error::Cancelled`.
pub fn fit_segment_with(
    positions: &Positions,
    options: &FitOptions,
    progress: &dyn Fn(usize, f64) -> bool,
) -> Result<SegmentFit> {
    options.validate()?;
    if options.outliers {
        return outliers::fit_screened(positions, &|p| fit_unscreened(p, options, progress));
    }
    fit_unscreened(positions, options, progress)
}

/// The stages on the samples given (no outlier screen).
fn fit_unscreened(
    positions: &Positions,
    options: &FitOptions,
    progress: &dyn Fn(usize, f64) -> bool,
) -> Result<SegmentFit> {
    let s = data::Samples::new(positions)?;
    let mut st = rigid::fit_rigid(&s);
    frame::orient(&s, &mut st, options.frame);
    let mut lm = None;
    if options.model != Model::Rigid {
        let budget = options.weighted_iterations.unwrap_or(match options.model {
            Model::Weighted => weighted::MAX_ITERATIONS,
            _ => weighted::WARM_START_ITERATIONS,
        });
        st = weighted::fit_weighted(&s, &st, budget);
        frame::orient(&s, &mut st, options.frame);
    }
    if options.model == Model::Quadratic {
        let set = quadratic::LmSettings {
            bound: options.bound,
            volume: options.volume,
            fix_rotation: match options.frame {
                LocalFrame::First => s.valid_frames().next(),
                _ => None,
            },
            principal: options.frame == LocalFrame::Principal,
            max_iterations: options.max_iterations,
            function_tolerance: options.tolerance,
            step_tolerance: options.tolerance * 1e-2,
            gradient_tolerance: options.tolerance * 1e-4,
            dense_schur: quadratic::structured_path_slower(s.markers),
            prior: options.regularization.weight(s.markers),
        };
        let res = if options.frame == LocalFrame::Optimal {
            optimal_lm(&s, &mut st, &set, progress)?
        } else {
            run_lm(&s, &mut st, &set, progress)?
        };
        // The RMS constraint holds at convergence; remove any residual
        // deviation exactly (pure rescaling) and stay feasible.
        st.rescale_exact();
        for f in s.valid_frames() {
            coeffs::project(&mut st.coef[f], options.bound, options.volume);
        }
        lm = Some(res);
    }
    Ok(finish(&s, st, options, lm))
}

/// Linear coefficient initialisation, the scaling gauge (unregularised)
/// and the bounded LM from the rigid state `st`.
fn run_lm(
    s: &data::Samples,
    st: &mut data::State,
    set: &quadratic::LmSettings,
    progress: &dyn Fn(usize, f64) -> bool,
) -> Result<Summary> {
    quadratic::init_coefficients(s, st, set);
    if set.prior == 0.0 {
        let frames: Vec<usize> = s.valid_frames().collect();
        quadratic::gauge_centre(st, &frames, set.bound, set.volume);
    }
    quadratic::solve(s, st, set, progress)
}

/// `LocalFrame::Optimal`: the `Principal` fit converged, and the full LM
/// (free rotation gauge) from the orientation `frame_search::search`
/// selects. The search's fit is kept only when it is lower in the fit's own
/// objective (eq. 25 plus the prior) and not higher in the data residual
/// (error_percent; the two differ by the prior toward rigid on segments
/// under 20 markers), otherwise the `Principal` fit is returned: never worse
/// than `Principal` in either (its summary is the kept run's).
fn optimal_lm(
    s: &data::Samples,
    st: &mut data::State,
    set: &quadratic::LmSettings,
    progress: &dyn Fn(usize, f64) -> bool,
) -> Result<Summary> {
    let mut principal = st.clone();
    let principal_set = quadratic::LmSettings {
        principal: true,
        ..set.clone()
    };
    let pr = run_lm(s, &mut principal, &principal_set, progress)?;
    let q = frame_search::search(s, st, set);
    frame::apply_axes(st, &q);
    let r = run_lm(s, st, set, progress)?;
    let residual = |x: &data::State| data::residual_norms(s, x).0;
    if r.final_cost < pr.final_cost && residual(st) <= residual(&principal) {
        Ok(r)
    } else {
        *st = principal;
        Ok(pr)
    }
}

impl FitOptions {
    /// The one check of every option (the bindings, the CLI and the add-on
    /// call it through `fit_segment` or `quadrig.FitOptions`).
    pub fn validate(&self) -> Result<()> {
        let (lo, hi) = self.bound_range();
        if !(self.bound.is_finite() && self.bound > lo) {
            return Err(Error::invalid(format!(
                "bound must be a positive finite number, got {}",
                self.bound
            )));
        }
        if self.bound >= hi {
            return Err(Error::invalid(format!(
                "bound must be below 1 with the volume constraint (Γ diagonal must stay positive), got {}",
                self.bound
            )));
        }
        if let Regularization::Fixed(v) = self.regularization {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "regularization must be a non-negative finite number, got {v}"
                )));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::invalid(format!(
                "tolerance must be a non-negative finite number, got {}",
                self.tolerance
            )));
        }
        Ok(())
    }

    /// Open interval (lo, hi) of valid bounds: above 0, and below 1 with the
    /// volume constraint (Γ's diagonal 1 ± bound must stay positive for
    /// Γ33 = 1/(Γ11Γ22)); unbounded above without it.
    pub fn bound_range(&self) -> (f64, f64) {
        (0.0, if self.volume { 1.0 } else { f64::INFINITY })
    }
}

/// What a model without the LM did instead.
fn closed_form(model: Model) -> &'static str {
    match model {
        Model::Rigid => "Rigid model: rank-3 factorization and metric upgrade (Sec. 2.1), no LM.",
        _ => "Weighted model: alternation with inverse-covariance weights (Sec. 2.3), no LM.",
    }
}

/// Convert the normalised state to capture units, interpolate the unsolved
/// frames and compute the error.
fn finish(
    s: &data::Samples,
    mut st: data::State,
    options: &FitOptions,
    lm: Option<Summary>,
) -> SegmentFit {
    let (num, den) = data::residual_norms(s, &st);
    let error_percent = 100.0 * (num / den.max(f64::MIN_POSITIVE)).sqrt();
    let valid = s.valid.clone();
    let unsolved: Vec<usize> = (0..s.frames).filter(|&f| !valid[f]).collect();
    for &f in &unsolved {
        let prev = (0..f).rev().find(|&g| valid[g]);
        let next = (f + 1..s.frames).find(|&g| valid[g]);
        let (r, t) = match (prev, next) {
            (Some(a), Some(b)) => {
                let u = (f - a) as f64 / (b - a) as f64;
                (
                    linalg::slerp(&st.rot[a], &st.rot[b], u),
                    st.trans[a] * (1.0 - u) + st.trans[b] * u,
                )
            }
            (Some(a), None) => (st.rot[a], st.trans[a]),
            (None, Some(b)) => (st.rot[b], st.trans[b]),
            (None, None) => (st.rot[f], st.trans[f]),
        };
        st.rot[f] = r;
        st.trans[f] = t;
        st.coef[f] = RIGID_COEFFICIENTS;
    }
    let scale = s.scale0 * st.sigma;
    let translations = st.trans.iter().map(|t| t * s.scale0 + s.centre).collect();
    let rest_shape = st.shape.iter().map(|p| p * scale).collect();
    let summary = lm.unwrap_or_else(|| Summary::not_run(closed_form(options.model)));
    let (iterations, converged) = (summary.iterations.len(), summary.converged());
    SegmentFit {
        model: options.model,
        options: options.clone(),
        motion: RigidMotion {
            rotations: st.rot,
            translations,
            valid,
        },
        rest_shape,
        scale,
        coefficients: st.coef,
        error_percent,
        iterations,
        converged,
        summary,
        unsolved_frames: unsolved,
        outliers: Vec::new(),
    }
}
