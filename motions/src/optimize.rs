//! Optimization of the telescope coefficients (Section IV-B).
//!
//! Three objectives over the same parameterization: the paper's area under
//! the velocity envelope (maximized); the traversal time ∫ dθ/envelope
//! (minimized), the velocity-only bound, which punishes the slow stretches
//! the area ignores; and the cycle time of the profile the product plans
//! (minimized): the acceleration-limited cyclic time of a periodic path or
//! rest-to-rest duration of an open one at the spec's velocity and
//! acceleration fractions, by [`crate::profile::integrated_time`]. The
//! jerk-limited profile keeps the base's cyclic period (see
//! [`crate::shaper`]), so this is also the jerk-limited cycle time. With
//! acceleration limits the envelope bound misleads: higher Fourier orders
//! lower it while raising the real cycle time. The cycle objective starts
//! from the envelope-time optimum (the cheap surrogate, half the budget) and
//! refines it by a local CMA-ES run on the real objective.
//! All are subject to every joint position limit at every grid θ, shrunk by
//! the spec's position margin.
//!
//! The landscape is multimodal (IK branches, limit boundaries), so a single
//! local search is not enough: we use CMA-ES with BIPOP restarts (the `cmaes`
//! crate), seeded for reproducibility, over coefficients normalized to the
//! unit box. A single coefficient (constant telescope) is searched
//! exhaustively on a dense grid and refined by golden-section search.

use cmaes::restart::{RestartOptions, RestartStrategy};
use cmaes::DVector;
use serde::{Deserialize, Serialize};

use crate::crane::Crane;
use crate::envelope::{area, envelope, traversal_time};
use crate::error::PlanError;
use crate::joint_path::JointPath;
use crate::path::CartesianPath;
use crate::profile::integrated_time;
use crate::telescope::{TelescopeKind, TelescopeProfile};

/// What the optimizer maximizes or minimizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// Maximize ∫ envelope dθ (the paper's choice).
    Area,
    /// Minimize ∫ dθ / envelope \[s\].
    Time,
    /// Minimize the acceleration-limited cycle time (periodic paths) or
    /// rest-to-rest duration (open paths) of the planned profile \[s\].
    Cycle,
}

/// Optimizer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerSettings {
    /// The objective.
    pub objective: Objective,
    /// RNG seed: the same seed gives the same coefficients.
    pub seed: u64,
    /// Budget of objective evaluations: a hard cap.
    pub max_evaluations: usize,
    /// θ samples over the path domain used while optimizing.
    pub grid_points: usize,
    /// Position limits are shrunk by this fraction of each joint's range.
    pub limit_margin: f64,
    /// Share of each velocity limit the planned profile uses (cycle objective).
    pub velocity_fraction: f64,
    /// Share of each acceleration limit the planned profile uses (cycle objective).
    pub acceleration_fraction: f64,
}

/// Result of the optimization.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptimizedTelescope {
    /// The profile found.
    pub profile: TelescopeProfile,
    /// Its coefficients in parameterization order.
    pub coefficients: Vec<f64>,
    /// Area under its envelope on the optimizer grid.
    pub area: f64,
    /// Traversal time riding its envelope on the optimizer grid \[s\].
    pub envelope_time_s: f64,
    /// Acceleration-limited cycle (or rest-to-rest) time on the optimizer
    /// grid, when the cycle objective was used \[s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycle_time_s: Option<f64>,
    /// Objective evaluations spent.
    pub evaluations: usize,
}

/// Penalty base for infeasible candidates: above any feasible objective value.
const INFEASIBLE: f64 = 1e6;

/// Value of every candidate after the budget is spent: above any penalty.
const EXHAUSTED: f64 = 1e12;

/// Initial step of the cycle objective's local refinement, in the unit box
/// (20% of each coefficient's range). Measured on the circle with all of
/// Table II: 0.05 gave 4.504 s (M = 2) / 4.558 s (M = 4) per revolution,
/// 0.2 gave 4.498 / 4.484 s, 0.4 gave 4.499 / 4.537 s.
const REFINE_STEP: f64 = 0.2;

struct Problem<'a> {
    crane: &'a Crane,
    path: &'a CartesianPath,
    kind: TelescopeKind,
    bounds: Vec<(f64, f64)>,
    grid: Vec<f64>,
    settings: OptimizerSettings,
    /// Evaluations computed so far; none beyond `cap`.
    spent: std::cell::Cell<usize>,
    /// The current stage's budget end (at most `settings.max_evaluations`).
    cap: std::cell::Cell<usize>,
}

enum Score {
    Feasible {
        objective: f64,
        area: f64,
        time: f64,
    },
    Infeasible(f64),
}

impl Problem<'_> {
    fn coefficients(&self, unit: &[f64]) -> Vec<f64> {
        unit.iter()
            .zip(&self.bounds)
            .map(|(u, (lo, hi))| lo + u.clamp(0.0, 1.0) * (hi - lo))
            .collect()
    }

    fn score(&self, unit: &[f64], objective: Objective) -> Score {
        let outside: f64 = unit
            .iter()
            .map(|u| (-u).max(0.0) + (u - 1.0).max(0.0))
            .sum();
        let profile = self
            .kind
            .profile(&self.coefficients(unit), self.path.domain());
        let jp = JointPath {
            crane: self.crane,
            path: self.path,
            telescope: &profile,
        };
        let second_order = objective == Objective::Cycle;
        match jp.penalized_samples(&self.grid, self.settings.limit_margin, second_order) {
            Err(excess) => Score::Infeasible(excess + outside),
            Ok(_) if outside > 0.0 => Score::Infeasible(outside),
            Ok(points) => {
                let env = envelope(&points, &self.crane.limits);
                let (a, t) = (area(&env), traversal_time(&env));
                let objective = match objective {
                    Objective::Area => -a,
                    Objective::Time => t,
                    Objective::Cycle => integrated_time(
                        &points,
                        &self.crane.limits,
                        self.settings.velocity_fraction,
                        self.settings.acceleration_fraction,
                        self.path.is_periodic(),
                    ),
                };
                Score::Feasible {
                    objective,
                    area: a,
                    time: t,
                }
            }
        }
    }

    /// The penalized objective; once the budget is spent, a constant above
    /// every value seen (so the search ends without more work).
    fn value(&self, unit: &[f64], objective: Objective) -> f64 {
        if self.spent.get() >= self.cap.get() {
            return EXHAUSTED;
        }
        self.spent.set(self.spent.get() + 1);
        match self.score(unit, objective) {
            Score::Feasible { objective, .. } => objective,
            Score::Infeasible(excess) => INFEASIBLE + 1e3 * excess,
        }
    }
}

/// Optimizes the coefficients of `kind` for `path` on `crane`.
pub fn optimize_telescope(
    crane: &Crane,
    path: &CartesianPath,
    kind: TelescopeKind,
    settings: OptimizerSettings,
) -> Result<OptimizedTelescope, PlanError> {
    let (t0, t1) = path.domain();
    let n = settings.grid_points.max(8);
    let grid = (0..n)
        .map(|i| t0 + (t1 - t0) * i as f64 / (n - 1) as f64)
        .collect();
    let problem = Problem {
        crane,
        path,
        kind,
        bounds: kind.bounds(&crane.limits),
        grid,
        settings,
        spent: std::cell::Cell::new(0),
        cap: std::cell::Cell::new(settings.max_evaluations),
    };
    let dim = kind.dimension();
    // the cycle objective: the envelope-time optimum first, on half the budget
    let (first, first_budget) = match settings.objective {
        Objective::Cycle => (Objective::Time, settings.max_evaluations / 2),
        other => (other, settings.max_evaluations),
    };
    problem.cap.set(first_budget);
    let mut best_unit = if dim == 1 {
        scan_one_dimension(&problem, first, first_budget)
    } else {
        let results =
            RestartOptions::new(dim, 0.0..=1.0, RestartStrategy::BIPOP(Default::default()))
                .max_function_evals(first_budget)
                .seed(settings.seed)
                .build()
                .map_err(|e| PlanError::Optimizer(format!("{e:?}")))?
                .run_with_reuse(|x: &DVector<f64>| problem.value(x.as_slice(), first));
        let best = results
            .best
            .ok_or_else(|| PlanError::Optimizer("CMA-ES returned no candidate".into()))?;
        best.point
            .iter()
            .map(|u| u.clamp(0.0, 1.0))
            .collect::<Vec<_>>()
    };
    problem.cap.set(settings.max_evaluations);
    if settings.objective == Objective::Cycle {
        best_unit = refine(&problem, best_unit)?;
    }
    let evaluations = problem.spent.get();
    match problem.score(&best_unit, settings.objective) {
        Score::Feasible {
            objective,
            area,
            time,
        } => {
            let coefficients = problem.coefficients(&best_unit);
            Ok(OptimizedTelescope {
                profile: kind.profile(&coefficients, path.domain()),
                coefficients,
                area,
                envelope_time_s: time,
                cycle_time_s: (settings.objective == Objective::Cycle).then_some(objective),
                evaluations,
            })
        }
        Score::Infeasible(excess) => {
            let profile = kind.profile(&problem.coefficients(&best_unit), path.domain());
            let jp = JointPath {
                crane,
                path,
                telescope: &profile,
            };
            let detail = match jp.sample(&problem.grid, false) {
                Err(e) => e.to_string(),
                Ok(_) => format!("limits violated by {excess:.3e} within the safety margin"),
            };
            Err(PlanError::NoFeasibleTelescope {
                evaluations,
                detail,
            })
        }
    }
}

/// The cycle objective's second stage: a local CMA-ES run from `start` on
/// the rest of the budget; keeps `start` unless a feasible point beats it.
fn refine(problem: &Problem<'_>, start: Vec<f64>) -> Result<Vec<f64>, PlanError> {
    let objective = Objective::Cycle;
    let start_value = problem.value(&start, objective);
    let remaining = problem
        .settings
        .max_evaluations
        .saturating_sub(problem.spent.get());
    if remaining < 8 || start.len() < 2 {
        // one coefficient: the scan already ran on the surrogate; a 1-D
        // refinement is a golden-section search on the real objective
        if start.len() == 1 && remaining >= 8 {
            return Ok(scan_one_dimension(problem, objective, remaining));
        }
        return Ok(start);
    }
    let mut cmaes = cmaes::CMAESOptions::new(start.clone(), REFINE_STEP)
        .max_function_evals(remaining)
        .seed(problem.settings.seed)
        .build(|x: &DVector<f64>| problem.value(x.as_slice(), objective))
        .map_err(|e| PlanError::Optimizer(format!("{e:?}")))?;
    cmaes.run();
    Ok(match cmaes.overall_best_individual() {
        Some(best) if best.value < start_value && best.value < INFEASIBLE => {
            best.point.iter().map(|u| u.clamp(0.0, 1.0)).collect()
        }
        _ => start,
    })
}

/// Dense scan of [0, 1] then golden-section refinement around the best.
fn scan_one_dimension(problem: &Problem<'_>, objective: Objective, budget: usize) -> Vec<f64> {
    let scan = (budget / 2)
        .clamp(16, 2000)
        .min(budget.saturating_sub(84).max(8));
    let mut best = (0.0, f64::INFINITY);
    for i in 0..=scan {
        let u = i as f64 / scan as f64;
        let v = problem.value(&[u], objective);
        if v < best.1 {
            best = (u, v);
        }
    }
    let step = 1.0 / scan as f64;
    let (mut a, mut b) = ((best.0 - step).max(0.0), (best.0 + step).min(1.0));
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        if problem.value(&[c], objective) < problem.value(&[d], objective) {
            b = d;
        } else {
            a = c;
        }
    }
    let mid = 0.5 * (a + b);
    let refined = if problem.value(&[mid], objective) < best.1 {
        mid
    } else {
        best.0
    };
    vec![refined]
}
