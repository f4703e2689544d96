//! Quadratic deformation model (paper Sec. 3, eqs. 17–25) fitted by a
//! bounded, structure-exploiting Levenberg–Marquardt.
//!
//! Model (normalised units, see `data`): ŵ_ij = σ R_i [Γ_i Ω_i Λ_i] s̃(ŝ_j) + t̂_i
//! (eqs. 18–19, 23), residual e_ij (eq. 24), cost ½ Σ |e_ij|² (eq. 25) over the
//! visible samples of solvable frames.
//!
//! Parameters. Per frame (24 slots): a local rotation update θ
//! (R ← R exp([θ]×)), a local translation update δt (t ← t + R δt) and the 18
//! coefficients (Γ33 is a fixed slot when the volume constraint is on, see
//! `coeffs`). Shared: the rest shape ŝ (3P) and the size σ. The residual is
//! evaluated in the frame's local axes (Rᵀe, same norm), which makes every
//! frame Jacobian independent of R_i.
//!
//! Gauge freedoms. The model is not invariant to moving the rest shape
//! (quadratic terms), but near the rigid case the global translation,
//! rotation and size of ŝ are (near) null directions. They are fixed by
//! linear(ised) equality constraints on the rest-shape step, solved exactly in
//! the reduced (KKT) system: the centroid Σ ŝ_j = 0 (linear, exact at every
//! step), the RMS radius (1/P) Σ |ŝ_j|² = 1 (σ carries the size), and for
//! `LocalFrame::Principal` the three off-diagonal second moments Σ x y,
//! Σ y z, Σ z x = 0 (the rest shape stays on its principal axes). Nonlinear
//! constraints are linearised with their current violation as right-hand
//! side, so they are restored at every step and hold at convergence. For
//! `LocalFrame::First` the rotation of the first solvable frame is fixed at
//! the identity instead. For `LocalFrame::Optimal` the rotation gauge is left
//! free: the common rotation of the local axes is optimised with everything
//! else (this is the 3-parameter orientation of the local axes; LM damping
//! keeps it well posed where the data do not determine it).
//!
//! The model has one more exact gauge: scaling the rest shape along the
//! local axes, ŝ → diag(a)ŝ, with Γ_rc → Γ_rc/a_c, Ω_rc → Ω_rc/a_c²,
//! Λ_r,cd → Λ_r,cd/(a_c a_d) (a1a2a3 = 1 under the volume constraint)
//! reproduces the data exactly. The LM lets damping handle it, and after
//! every accepted step the state is moved along this gauge (exactly, the
//! cost does not change) to the member with Σ_i ln Γkk,i = 0 for each axis
//! — the rest shape is the shape whose per-axis stretches average
//! (geometrically) to 1 over the take — followed by the exact RMS
//! renormalisation. The move is skipped when it would leave the bounds (the
//! bounds break the symmetry), so the condition holds unless bounds are
//! active. See `gauge_centre`.
//!
//! Linear algebra (`crate::solver::schur`). JᵀJ has one 24×24 block per
//! frame, a block-diagonal rest shape part (plus the σ row) and frame–shape
//! coupling blocks W_i. Frame blocks (damped) are eliminated by their
//! Cholesky factors L_i: with
//! Y_i = L_i⁻¹W_i the reduced matrix is S = H_ss − Σ_i Y_iᵀY_i (a dense
//! (3P+1)² Schur complement), solved by Cholesky with the constraints, then
//! each frame step is back-substituted. Frames are processed in parallel with
//! rayon in a fixed number of contiguous groups whose partial sums are added
//! in group order, so results do not depend on the thread count or schedule.
//! Two paths build a frame's coupling: the general one per sample (W_i has
//! the 3P+1 shape columns; segments of up to 20 markers, and incomplete
//! frames) and a structured one for complete frames of larger segments
//! (W_i = N_i X through the NC = 61 monomial columns, independent of P; see
//! `structured`). The frame factors L_i are kept for the back-substitution
//! within `FACTOR_BUDGET` and recomputed there beyond it (long takes), so
//! memory stays O(1) per frame beyond the data and the state.
//!
//! Prior toward rigid (`FitOptions::regularization`). With the 3–8 markers
//! of real segments a frame has 9–24 measurements for 23 parameters, so the
//! unregularised fit interpolates noise and soft tissue exactly and the
//! deformation absorbs rigid motion (the rigid component R_i, t_i that
//! joints are computed from drifts). Extra residuals √λ_i (c_ik − c_rigid,k)
//! over the free coefficients, λ_i = ρ n_i (n_i visible markers), add
//! λ_i to the diagonal of the frame block and λ_i (c − c_rigid) to its
//! gradient: the Schur structure is unchanged. The prior also fixes the
//! per-axis scaling gauge, so `gauge_centre` is only used when ρ = 0.
//!
//! Bounds: projected LM with an active set. A coefficient at a bound whose
//! gradient points outwards is held fixed for the step (its row and column
//! are removed from the frame block); the trial point is then projected onto
//! the feasible set (box, and the Γ11Γ22 product range under the volume
//! constraint) and accepted only if the true cost decreases (gain ratio > 0),
//! otherwise the damping grows. This keeps every iterate feasible and the
//! cost monotone, and is cheap because it never couples frames. Damping:
//! Marquardt scaling λ·max(diag(JᵀJ), 1e-9), Nielsen update
//! (`solver::strategy`).
//!
//! Files: `problem` (the model as a `solver::Problem`: cost, elimination,
//! reduced system, back-substitution, step application), `jacobian`
//! (per-sample linearisation, row Gram sums), `structured` (the monomial
//! path for complete frames), `gauge` (constraints and the scaling move).
//! The loop, stopping rules and damping are `crate::solver`'s.

mod gauge;
mod jacobian;
mod problem;
mod structured;
#[cfg(test)]
mod tests;

use crate::fit::coeffs::project;
use crate::fit::data::{Samples, State};
use crate::solver::block::BlockSystem;
use crate::solver::{minimize, MinimizerOptions, Summary};
use nalgebra::{SMatrix, SVector};

pub use gauge::gauge_centre;

/// Per-frame parameters: θ (3), δt (3), the 18 coefficients.
pub const NF: usize = 24;
type Mf = SMatrix<f64, NF, NF>;
type Vf = SVector<f64, NF>;
type Jf = SMatrix<f64, 3, NF>;
/// A frame's damped, factored system.
type FrameSys = BlockSystem<NF>;

/// Floor of the Marquardt scaling max(diag(JᵀJ), floor).
const DAMP_FLOOR: f64 = 1e-9;

#[derive(Clone, Debug)]
pub struct LmSettings {
    pub bound: f64,
    pub volume: bool,
    /// Frame whose rotation is held at the identity (`LocalFrame::First`).
    pub fix_rotation: Option<usize>,
    /// Keep the rest shape on its principal axes (`LocalFrame::Principal`).
    pub principal: bool,
    pub max_iterations: usize,
    pub function_tolerance: f64,
    pub step_tolerance: f64,
    pub gradient_tolerance: f64,
    /// Use the general (dense W_i) Schur path for every frame; the structured
    /// path for complete frames gives the same step (tested).
    pub dense_schur: bool,
    /// Relative prior weight ρ (`Regularization`): the cost gains
    /// ½ ρ n_i Σ_k (c_ik − c_rigid,k)² per frame over the free coefficients.
    pub prior: f64,
}

/// The structured path for complete frames (`structured`) works on the NC
/// monomial columns of the coupling instead of the 3P+1 shape columns; for
/// segments with 3P+1 ≤ NC (up to 20 markers) the general path is cheaper.
pub fn structured_path_slower(markers: usize) -> bool {
    3 * markers < structured::NC
}

/// Initialise the coefficients of every solvable frame by linear least
/// squares on the rigid pose (then projected onto the bounds).
pub fn init_coefficients(s: &Samples, st: &mut State, set: &LmSettings) {
    let mut pts = Vec::new();
    let mut tg = Vec::new();
    for f in 0..s.frames {
        if !s.valid[f] {
            continue;
        }
        pts.clear();
        tg.clear();
        let rt = st.rot[f].transpose();
        for k in s.range(f) {
            pts.push(st.shape[s.marker[k] as usize]);
            tg.push(rt * (s.w[k] - st.trans[f]) / st.sigma);
        }
        let (mut c, tau) = crate::fit::coeffs::linear_init(&pts, &tg, set.prior);
        project(&mut c, set.bound, set.volume);
        st.coef[f] = c;
        st.trans[f] += st.rot[f] * tau * st.sigma;
    }
}

/// Run the bounded LM from `st` (a feasible state); `progress(iteration,
/// cost)` may return false to cancel (`Error::Cancelled`).
pub fn solve(
    s: &Samples,
    st: &mut State,
    set: &LmSettings,
    progress: &dyn Fn(usize, f64) -> bool,
) -> crate::Result<Summary> {
    let mut pb = problem::SegmentProblem::new(s, set);
    let (_, den) = crate::fit::data::residual_norms(s, st);
    let options = MinimizerOptions {
        max_iterations: set.max_iterations,
        function_tolerance: set.function_tolerance,
        parameter_tolerance: set.step_tolerance,
        gradient_tolerance: set.gradient_tolerance,
        // Round-off of the data's own norm: an exact fit.
        cost_floor: 1e-30 * den.max(f64::MIN_POSITIVE),
    };
    minimize(&mut pb, st, &options, progress)
}
