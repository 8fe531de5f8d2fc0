//! Optimization of the telescope coefficients (Section IV-B).
//!
//! Two objectives over the same parameterization: the paper's area under the
//! velocity envelope (maximized), and the traversal time ∫ dθ/envelope
//! (minimized), which is what a time-efficient motion needs: the area rewards
//! high peaks, the time punishes the slow stretches that dominate the cycle.
//! Both are subject to every joint position limit at every grid θ (with a
//! small margin so that the limits also hold between grid points).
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
use crate::telescope::{TelescopeKind, TelescopeProfile};

/// What the optimizer maximizes or minimizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// Maximize ∫ envelope dθ (the paper's choice).
    Area,
    /// Minimize ∫ dθ / envelope [s].
    Time,
}

/// Optimizer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerSettings {
    /// The objective.
    pub objective: Objective,
    /// RNG seed: the same seed gives the same coefficients.
    pub seed: u64,
    /// Budget of objective evaluations.
    pub max_evaluations: usize,
    /// θ samples over the path domain used while optimizing.
    pub grid_points: usize,
    /// Position limits are shrunk by this fraction of each joint's range.
    pub limit_margin: f64,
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
    /// Traversal time riding its envelope on the optimizer grid [s].
    pub envelope_time_s: f64,
    /// Objective evaluations spent.
    pub evaluations: usize,
}

/// Penalty base for infeasible candidates: above any feasible objective value.
const INFEASIBLE: f64 = 1e6;

struct Problem<'a> {
    crane: &'a Crane,
    path: &'a CartesianPath,
    kind: TelescopeKind,
    bounds: Vec<(f64, f64)>,
    grid: Vec<f64>,
    settings: OptimizerSettings,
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

    fn score(&self, unit: &[f64]) -> Score {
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
        match jp.penalized_samples(&self.grid, self.settings.limit_margin) {
            Err(excess) => Score::Infeasible(excess + outside),
            Ok(_) if outside > 0.0 => Score::Infeasible(outside),
            Ok(points) => {
                let env = envelope(&points, &self.crane.limits);
                let (a, t) = (area(&env), traversal_time(&env));
                let objective = match self.settings.objective {
                    Objective::Area => -a,
                    Objective::Time => t,
                };
                Score::Feasible {
                    objective,
                    area: a,
                    time: t,
                }
            }
        }
    }

    fn value(&self, unit: &[f64]) -> f64 {
        match self.score(unit) {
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
    };
    let dim = kind.dimension();
    let (best_unit, evaluations) = if dim == 1 {
        scan_one_dimension(&problem, settings.max_evaluations)
    } else {
        let results =
            RestartOptions::new(dim, 0.0..=1.0, RestartStrategy::BIPOP(Default::default()))
                .max_function_evals(settings.max_evaluations)
                .seed(settings.seed)
                .build()
                .map_err(|e| PlanError::Optimizer(format!("{e:?}")))?
                .run_with_reuse(|x: &DVector<f64>| problem.value(x.as_slice()));
        let best = results
            .best
            .ok_or_else(|| PlanError::Optimizer("CMA-ES returned no candidate".into()))?;
        (
            best.point
                .iter()
                .map(|u| u.clamp(0.0, 1.0))
                .collect::<Vec<_>>(),
            results.function_evals,
        )
    };
    match problem.score(&best_unit) {
        Score::Feasible { area, time, .. } => {
            let coefficients = problem.coefficients(&best_unit);
            Ok(OptimizedTelescope {
                profile: kind.profile(&coefficients, path.domain()),
                coefficients,
                area,
                envelope_time_s: time,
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

/// Dense scan of [0, 1] then golden-section refinement around the best.
fn scan_one_dimension(problem: &Problem<'_>, budget: usize) -> (Vec<f64>, usize) {
    let scan = (budget / 2).clamp(16, 2000);
    let mut best = (0.0, f64::INFINITY);
    for i in 0..=scan {
        let u = i as f64 / scan as f64;
        let v = problem.value(&[u]);
        if v < best.1 {
            best = (u, v);
        }
    }
    let step = 1.0 / scan as f64;
    let (mut a, mut b) = ((best.0 - step).max(0.0), (best.0 + step).min(1.0));
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let mut evaluations = scan + 1;
    for _ in 0..40 {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        evaluations += 2;
        if problem.value(&[c]) < problem.value(&[d]) {
            b = d;
        } else {
            a = c;
        }
    }
    let mid = 0.5 * (a + b);
    let refined = if problem.value(&[mid]) < best.1 {
        mid
    } else {
        best.0
    };
    (vec![refined], evaluations + 1)
}
