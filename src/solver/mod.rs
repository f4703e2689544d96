//! A small, reusable nonlinear least-squares solver, split the way Ceres
//! Solver is: `minimizer` (the Levenberg–Marquardt loop, its stopping
//! rules and the `Summary` of a solve), `strategy` (the LM damping, changed
//! only through `accepted`/`rejected`), `schur` (eliminate the per-frame
//! blocks → solve the reduced shared system with its gauge constraints →
//! back-substitute, deterministic over a fixed frame grouping) and `block`
//! (one frame's damped, factored system with its active set).
//!
//! A problem (the quadratic segment model of `crate::fit::quadratic` is
//! the first) implements `minimizer::Problem`: its cost, a damped step
//! built from the `schur`/`block` pieces, how a step is applied and
//! projected onto the bounds, and an optional exact gauge move after an
//! accepted step.

pub mod block;
pub mod dynamic;
pub mod minimizer;
pub mod schur;
pub mod strategy;

pub use minimizer::{
    minimize, DampedStep, IterationSummary, MinimizerOptions, Problem, Summary, Termination,
};
