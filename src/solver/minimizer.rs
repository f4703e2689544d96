//! The Levenberg–Marquardt loop and its stopping rules (Ceres Solver's
//! `TrustRegionMinimizer`, reduced to what quadrig's problems need).
//!
//! Each iteration asks the problem for the damped step at the strategy's λ
//! (`Problem::solve_step`), stops if the projected gradient is already below
//! tolerance, evaluates the trial point and accepts it when the cost
//! decreased with a positive gain ratio ρ = (cost − cost')/predicted; the
//! strategy (`strategy`) then updates λ. After an accepted step the problem
//! may move the state along an exact gauge (`Problem::after_accept`).
//!
//! Every way out sets a `Termination` and a message, Ceres style:
//! function tolerance |Δcost|/cost ≤ f_tol, parameter tolerance
//! |δ| ≤ x_tol (|x| + x_tol), gradient tolerance max|g_proj| ≤ g_tol, the
//! cost floor (an exact fit: cost ≤ the problem's floor), the iteration
//! limit, or damping past `strategy::MAX_DAMPING` (no step decreases the
//! cost); a cancel from the progress callback is `Error::Cancelled`.

use crate::error::{Error, Result};
use crate::solver::strategy::LevenbergMarquardt;
use serde::Serialize;

/// A nonlinear least-squares problem as the minimizer sees it.
pub trait Problem {
    type State: Clone;
    type Step: DampedStep;
    /// ½ Σ r² at `x`.
    fn cost(&self, x: &Self::State) -> f64;
    /// The step solving (JᵀJ + λD) δ = −g (with the problem's constraints
    /// and active bounds); None if that system is not positive definite.
    fn solve_step(&mut self, x: &Self::State, damping: f64) -> Option<Self::Step>;
    /// x ⊞ δ projected onto the feasible set, and |δ| as applied.
    fn apply(&self, x: &Self::State, step: &Self::Step) -> (Self::State, f64);
    /// |x| for the parameter tolerance.
    fn norm(&self, x: &Self::State) -> f64;
    /// After an accepted step: move `x` along an exact gauge of the model if
    /// it has one; returns the cost there if `x` changed.
    fn after_accept(&self, _x: &mut Self::State) -> Option<f64> {
        None
    }
}

/// What the minimizer reads from a solved step.
pub trait DampedStep {
    /// Decrease of the damped quadratic model, −gᵀδ − ½δᵀJᵀJδ.
    fn predicted_decrease(&self) -> f64;
    /// Max norm of the gradient projected on the free directions.
    fn gradient_max_norm(&self) -> f64;
    /// Parameters held at a bound for this step.
    fn bounds_active(&self) -> usize;
}

/// Stopping rules (Ceres' names). Checked in one place, `validate`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MinimizerOptions {
    pub max_iterations: usize,
    pub function_tolerance: f64,
    pub parameter_tolerance: f64,
    pub gradient_tolerance: f64,
    /// Absolute cost at or below which the fit is exact (round-off).
    pub cost_floor: f64,
}

impl MinimizerOptions {
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("function_tolerance", self.function_tolerance),
            ("parameter_tolerance", self.parameter_tolerance),
            ("gradient_tolerance", self.gradient_tolerance),
            ("cost_floor", self.cost_floor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be a non-negative finite number, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// Why the minimizer stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    FunctionTolerance,
    ParameterTolerance,
    GradientTolerance,
    /// The cost reached the problem's floor (an exact fit).
    CostFloor,
    MaxIterations,
    /// λ exceeded `strategy::MAX_DAMPING`: no step decreased the cost.
    DampingExploded,
    /// No iterative solve was run (a closed-form model).
    NotRun,
}

impl Termination {
    /// A tolerance or the floor was met (`NotRun`: the closed form is exact).
    pub fn converged(self) -> bool {
        !matches!(
            self,
            Termination::MaxIterations | Termination::DampingExploded
        )
    }

    /// The snake_case name the reports and the Python API use.
    pub fn as_str(self) -> &'static str {
        match self {
            Termination::FunctionTolerance => "function_tolerance",
            Termination::ParameterTolerance => "parameter_tolerance",
            Termination::GradientTolerance => "gradient_tolerance",
            Termination::CostFloor => "cost_floor",
            Termination::MaxIterations => "max_iterations",
            Termination::DampingExploded => "damping_exploded",
            Termination::NotRun => "not_run",
        }
    }
}

/// One row of the per-iteration summary. `cost` is the problem's cost
/// after the step when accepted (before it otherwise); `damping` the λ the
/// step was solved at (the raised λ when the system could not be solved).
#[derive(Clone, Debug, Serialize)]
pub struct IterationSummary {
    pub iteration: usize,
    pub cost: f64,
    pub step_norm: f64,
    pub damping: f64,
    pub bounds_active: usize,
    pub accepted: bool,
}

/// What a solve did (Ceres' `Solver::Summary`, the parts quadrig uses).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub termination: Termination,
    pub message: String,
    pub initial_cost: f64,
    pub final_cost: f64,
    pub iterations: Vec<IterationSummary>,
}

impl Summary {
    /// The summary of a model fitted without iterating (rigid, weighted).
    pub fn not_run(message: impl Into<String>) -> Self {
        Summary {
            termination: Termination::NotRun,
            message: message.into(),
            initial_cost: 0.0,
            final_cost: 0.0,
            iterations: Vec::new(),
        }
    }

    pub fn converged(&self) -> bool {
        self.termination.converged()
    }

    pub fn accepted_steps(&self) -> usize {
        self.iterations.iter().filter(|s| s.accepted).count()
    }
}

/// Minimize `problem` from `x` (feasible). `progress(iteration, cost)` is
/// called after every iteration with a solved step; false cancels.
pub fn minimize<P: Problem>(
    problem: &mut P,
    x: &mut P::State,
    options: &MinimizerOptions,
    progress: &dyn Fn(usize, f64) -> bool,
) -> Result<Summary> {
    options.validate()?;
    let cost = problem.cost(x);
    let mut run = Run {
        problem,
        options,
        progress,
        lm: LevenbergMarquardt::default(),
        cost,
        summary: Summary {
            termination: Termination::MaxIterations,
            message: String::new(),
            initial_cost: cost,
            final_cost: cost,
            iterations: Vec::new(),
        },
    };
    if cost <= options.cost_floor {
        return Ok(run.stop(Termination::CostFloor, cost_floor_message(cost, options)));
    }
    for iteration in 1..=options.max_iterations {
        if let Some((reason, message)) = run.iterate(x, iteration)? {
            return Ok(run.stop(reason, message));
        }
    }
    let n = options.max_iterations;
    let msg = format!("Maximum number of iterations reached. Number of iterations: {n}.");
    Ok(run.stop(Termination::MaxIterations, msg))
}

/// One `minimize` call: the problem, the damping, the current cost and
/// the summary being written.
struct Run<'a, P: Problem> {
    problem: &'a mut P,
    options: &'a MinimizerOptions,
    progress: &'a dyn Fn(usize, f64) -> bool,
    lm: LevenbergMarquardt,
    cost: f64,
    summary: Summary,
}

impl<P: Problem> Run<'_, P> {
    /// Solve, try and accept or reject one step; Some(reason) to stop.
    fn iterate(
        &mut self,
        x: &mut P::State,
        iteration: usize,
    ) -> Result<Option<(Termination, String)>> {
        let cost = self.cost;
        let Some(step) = self.problem.solve_step(x, self.lm.damping()) else {
            // Not positive definite at this damping: damp harder.
            self.lm.rejected();
            self.record(iteration, cost, 0.0, self.lm.damping(), 0, false);
            return Ok(self.exploded());
        };
        let gradient = step.gradient_max_norm();
        let gtol = self.options.gradient_tolerance;
        if gradient <= gtol {
            self.record(
                iteration,
                cost,
                0.0,
                self.lm.damping(),
                step.bounds_active(),
                false,
            );
            let msg = format!(
                "Gradient tolerance reached. Gradient max norm: {gradient:.3e} <= {gtol:.3e}"
            );
            return Ok(Some((Termination::GradientTolerance, msg)));
        }
        let (trial, step_norm) = self.problem.apply(x, &step);
        let new_cost = self.problem.cost(&trial);
        let predicted = step.predicted_decrease();
        let rho = if predicted > 0.0 {
            (cost - new_cost) / predicted
        } else {
            -1.0
        };
        let accepted = new_cost < cost && rho > 0.0;
        let shown = if accepted { new_cost } else { cost };
        let (damping, active) = (self.lm.damping(), step.bounds_active());
        self.record(iteration, shown, step_norm, damping, active, accepted);
        if !accepted {
            self.lm.rejected();
            self.report(iteration)?;
            return Ok(self.exploded());
        }
        *x = trial;
        self.cost = self.problem.after_accept(x).unwrap_or(new_cost);
        self.lm.accepted(rho);
        self.report(iteration)?;
        let x_norm = self.problem.norm(x);
        Ok(converged(cost, self.cost, step_norm, x_norm, self.options))
    }

    fn report(&self, iteration: usize) -> Result<()> {
        if (self.progress)(iteration, self.cost) {
            Ok(())
        } else {
            Err(Error::Cancelled)
        }
    }

    fn exploded(&self) -> Option<(Termination, String)> {
        self.lm.exploded().then(|| {
            let msg = format!(
                "Damping {:.3e} exceeded {:.0e}: no step decreases the cost.",
                self.lm.damping(),
                crate::solver::strategy::MAX_DAMPING
            );
            (Termination::DampingExploded, msg)
        })
    }

    fn record(
        &mut self,
        iteration: usize,
        cost: f64,
        step_norm: f64,
        damping: f64,
        bounds_active: usize,
        accepted: bool,
    ) {
        self.summary.iterations.push(IterationSummary {
            iteration,
            cost,
            step_norm,
            damping,
            bounds_active,
            accepted,
        });
    }

    fn stop(self, termination: Termination, message: String) -> Summary {
        let mut summary = self.summary;
        summary.termination = termination;
        summary.final_cost = self.cost;
        summary.message = message;
        summary
    }
}

/// The stopping rules after an accepted step, in order.
fn converged(
    old: f64,
    cost: f64,
    step_norm: f64,
    x_norm: f64,
    o: &MinimizerOptions,
) -> Option<(Termination, String)> {
    if old - cost <= o.function_tolerance * old {
        let rel = (old - cost) / old;
        return Some((
            Termination::FunctionTolerance,
            format!(
                "Function tolerance reached. |cost_change|/cost: {rel:.3e} <= {:.3e}",
                o.function_tolerance
            ),
        ));
    }
    if step_norm <= o.parameter_tolerance * (x_norm + o.parameter_tolerance) {
        return Some((
            Termination::ParameterTolerance,
            format!(
                "Parameter tolerance reached. Relative step_norm: {:.3e} <= {:.3e}.",
                step_norm / (x_norm + o.parameter_tolerance),
                o.parameter_tolerance
            ),
        ));
    }
    if cost <= o.cost_floor {
        return Some((Termination::CostFloor, cost_floor_message(cost, o)));
    }
    None
}

fn cost_floor_message(cost: f64, o: &MinimizerOptions) -> String {
    format!(
        "Cost {cost:.3e} at or below the floor {:.3e}: an exact fit.",
        o.cost_floor
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    /// Rosenbrock as least squares: r = [10 (y − x²), 1 − x], minimum 0 at
    /// (1, 1); `shift` adds a third residual c to make the minimum cost ½c².
    /// `worsen` makes every trial point worse (a wrong Jacobian).
    struct Rosenbrock {
        shift: f64,
        worsen: bool,
    }

    impl Rosenbrock {
        fn residuals(&self, x: &Vector2<f64>) -> [f64; 3] {
            [10.0 * (x.y - x.x * x.x), 1.0 - x.x, self.shift]
        }
    }

    struct Step {
        dx: Vector2<f64>,
        predicted: f64,
        gradient: f64,
    }

    impl DampedStep for Step {
        fn predicted_decrease(&self) -> f64 {
            self.predicted
        }
        fn gradient_max_norm(&self) -> f64 {
            self.gradient
        }
        fn bounds_active(&self) -> usize {
            0
        }
    }

    impl Problem for Rosenbrock {
        type State = Vector2<f64>;
        type Step = Step;
        fn cost(&self, x: &Vector2<f64>) -> f64 {
            0.5 * self.residuals(x).iter().map(|r| r * r).sum::<f64>()
        }
        fn solve_step(&mut self, x: &Vector2<f64>, damping: f64) -> Option<Step> {
            let r = self.residuals(x);
            let j = Matrix2::new(-20.0 * x.x, 10.0, -1.0, 0.0);
            let rv = Vector2::new(r[0], r[1]);
            let h = j.transpose() * j;
            let g = j.transpose() * rv;
            let mut hd = h;
            for a in 0..2 {
                hd[(a, a)] += damping * h[(a, a)].max(1e-9);
            }
            let dx = hd.cholesky()?.solve(&(-g));
            let predicted = -(g.dot(&dx) + 0.5 * dx.dot(&(h * dx)));
            Some(Step {
                dx,
                predicted,
                gradient: g.amax(),
            })
        }
        fn apply(&self, x: &Vector2<f64>, step: &Step) -> (Vector2<f64>, f64) {
            let dx = if self.worsen { -step.dx } else { step.dx };
            (x + dx, dx.norm())
        }
        fn norm(&self, x: &Vector2<f64>) -> f64 {
            x.norm()
        }
    }

    fn options(max_iterations: usize, f: f64, x: f64, g: f64, floor: f64) -> MinimizerOptions {
        MinimizerOptions {
            max_iterations,
            function_tolerance: f,
            parameter_tolerance: x,
            gradient_tolerance: g,
            cost_floor: floor,
        }
    }

    fn run(p: &mut Rosenbrock, o: &MinimizerOptions) -> (Summary, Vector2<f64>) {
        let mut x = Vector2::new(-1.2, 1.0);
        let s = minimize(p, &mut x, o, &|_, _| true).unwrap();
        (s, x)
    }

    #[test]
    fn an_exact_fit_stops_at_the_cost_floor() {
        let mut p = Rosenbrock {
            shift: 0.0,
            worsen: false,
        };
        let (s, x) = run(&mut p, &options(200, 0.0, 0.0, 0.0, 1e-24));
        assert_eq!(s.termination, Termination::CostFloor, "{}", s.message);
        assert!((x - Vector2::new(1.0, 1.0)).amax() < 1e-10);
        assert!(s.final_cost <= 1e-24 && s.initial_cost > 1.0);
        assert!(s.converged());
        // Costs of accepted steps never increase.
        let acc: Vec<f64> = s
            .iterations
            .iter()
            .filter(|i| i.accepted)
            .map(|i| i.cost)
            .collect();
        assert!(acc.windows(2).all(|w| w[1] <= w[0]));
    }

    #[test]
    fn each_tolerance_names_itself() {
        let shifted = || Rosenbrock {
            shift: 0.3,
            worsen: false,
        };
        let (s, _) = run(&mut shifted(), &options(200, 1e-6, 0.0, 0.0, 0.0));
        assert_eq!(s.termination, Termination::FunctionTolerance);
        assert!(
            s.message.starts_with("Function tolerance reached"),
            "{}",
            s.message
        );
        let (s, _) = run(&mut shifted(), &options(200, 0.0, 1e-6, 0.0, 0.0));
        assert_eq!(s.termination, Termination::ParameterTolerance);
        assert!(s.message.starts_with("Parameter tolerance reached"));
        let (s, x) = run(&mut shifted(), &options(200, 0.0, 0.0, 1e-9, 0.0));
        assert_eq!(s.termination, Termination::GradientTolerance);
        assert!(s.message.starts_with("Gradient tolerance reached"));
        // The last row is the gradient check: no step taken.
        let last = s.iterations.last().unwrap();
        assert!(!last.accepted && last.step_norm == 0.0);
        assert!((x - Vector2::new(1.0, 1.0)).amax() < 1e-6);
        assert!((s.final_cost - 0.5 * 0.09).abs() < 1e-12);
    }

    #[test]
    fn the_iteration_limit_is_not_convergence() {
        let mut p = Rosenbrock {
            shift: 0.0,
            worsen: false,
        };
        let (s, _) = run(&mut p, &options(3, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(s.termination, Termination::MaxIterations);
        assert_eq!(s.iterations.len(), 3);
        assert!(!s.converged());
        assert!(
            s.message.contains("Number of iterations: 3"),
            "{}",
            s.message
        );
    }

    #[test]
    fn steps_that_never_help_explode_the_damping() {
        let mut p = Rosenbrock {
            shift: 0.0,
            worsen: true,
        };
        let (s, x) = run(&mut p, &options(1000, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(s.termination, Termination::DampingExploded, "{}", s.message);
        assert_eq!(s.accepted_steps(), 0);
        assert_eq!(x, Vector2::new(-1.2, 1.0));
        assert_eq!(s.final_cost, s.initial_cost);
        assert!(!s.converged());
    }

    #[test]
    fn a_cancel_is_an_error_and_bad_options_are_refused() {
        let mut p = Rosenbrock {
            shift: 0.0,
            worsen: false,
        };
        let mut x = Vector2::new(-1.2, 1.0);
        let o = options(100, 0.0, 0.0, 0.0, 0.0);
        let e = minimize(&mut p, &mut x, &o, &|it, _| it < 2).unwrap_err();
        assert!(matches!(e, Error::Cancelled));
        let bad = options(100, f64::NAN, 0.0, 0.0, 0.0);
        let e = minimize(&mut p, &mut x, &bad, &|_, _| true).unwrap_err();
        assert!(e.to_string().contains("function_tolerance"), "{e}");
    }
}
