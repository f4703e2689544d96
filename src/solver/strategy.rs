//! Levenberg–Marquardt damping (the trust-region strategy of Ceres Solver's
//! `LevenbergMarquardtStrategy`): the minimizer asks for a step at the
//! current damping λ and tells the strategy whether it was `accepted` (with
//! its gain ratio ρ) or `rejected`; the strategy alone changes λ.
//!
//! Update (Nielsen 1999, Madsen–Nielsen–Tingleff eq. 3.15): accepted,
//! λ ← λ · max(1/3, 1 − (2ρ − 1)³), ν ← 2; rejected (or the damped system was
//! not positive definite), λ ← λ ν, ν ← 2ν. λ never falls below
//! `MIN_DAMPING`; once it exceeds `MAX_DAMPING` no step of any length
//! decreases the cost and the minimizer stops (`Termination::DampingExploded`).

/// Initial damping (relative to the Marquardt scaling max(diag(JᵀJ), floor)).
pub const INITIAL_DAMPING: f64 = 1e-4;
/// Smallest damping after an accepted step.
pub const MIN_DAMPING: f64 = 1e-15;
/// Damping past which the minimizer gives up.
pub const MAX_DAMPING: f64 = 1e20;

#[derive(Clone, Debug, PartialEq)]
pub struct LevenbergMarquardt {
    lambda: f64,
    nu: f64,
}

impl Default for LevenbergMarquardt {
    fn default() -> Self {
        Self::new(INITIAL_DAMPING)
    }
}

impl LevenbergMarquardt {
    pub fn new(lambda: f64) -> Self {
        LevenbergMarquardt { lambda, nu: 2.0 }
    }

    /// The damping λ the next step is solved at.
    pub fn damping(&self) -> f64 {
        self.lambda
    }

    /// The step was taken; ρ = actual / predicted cost decrease (> 0).
    pub fn accepted(&mut self, rho: f64) {
        self.lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
        self.lambda = self.lambda.max(MIN_DAMPING);
        self.nu = 2.0;
    }

    /// The step was refused (cost not decreased) or could not be solved.
    pub fn rejected(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }

    /// No step of any length helps any more.
    pub fn exploded(&self) -> bool {
        self.lambda > MAX_DAMPING
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_model_divides_damping_by_three() {
        let mut lm = LevenbergMarquardt::new(3e-4);
        lm.accepted(1.0);
        assert!((lm.damping() - 1e-4).abs() < 1e-18);
        // ρ = ½ keeps λ (1 − 0³ = 1).
        lm.accepted(0.5);
        assert!((lm.damping() - 1e-4).abs() < 1e-18);
        // A poor model (ρ → 0) nearly doubles it: 1 − (−1)³ = 2.
        lm.accepted(1e-12);
        assert!((lm.damping() / 2e-4 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rejections_grow_geometrically_and_acceptance_resets() {
        let mut lm = LevenbergMarquardt::new(1.0);
        lm.rejected();
        lm.rejected();
        lm.rejected();
        // ×2, ×4, ×8.
        assert_eq!(lm.damping(), 64.0);
        lm.accepted(1.0);
        lm.rejected();
        // ν was reset to 2 by the acceptance.
        assert!((lm.damping() - 64.0 / 3.0 * 2.0).abs() < 1e-12);
    }

    #[test]
    fn damping_has_a_floor_and_explodes_past_its_ceiling() {
        let mut lm = LevenbergMarquardt::new(MIN_DAMPING);
        lm.accepted(1.0);
        assert_eq!(lm.damping(), MIN_DAMPING);
        let mut lm = LevenbergMarquardt::new(1.0);
        let mut n = 0;
        while !lm.exploded() {
            lm.rejected();
            n += 1;
        }
        // λ = 2^(n(n+1)/2) first exceeds 1e20 at n = 12 (2^66 ≈ 7.4e19 at 11).
        assert_eq!(n, 12);
        assert!(lm.damping() > MAX_DAMPING);
    }
}
