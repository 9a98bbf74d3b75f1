//! The diagnosis's checks that read the problem or the run directly, not the residuals: what the problem's
//! structure leaves weak before any solve ([`structure`]), `Ω`'s condition at the solution ([`condition`]),
//! and the findings read off the run itself (oscillation, an ill-conditioned `Ω`, no convergence). They
//! share no state with the per-kind statistics ([`super::residuals`]), so they live apart from them.

use super::Finding;
use crate::factors::{FactorKind, Var};
use crate::graph::Problem;
use crate::solve::linear_system::{Cholesky, Layout, LinearSystem};
use crate::solve::robust::FactorWeights;
use crate::solve::{RobustConfig, Solution, StopReason};

/// Above this, Ω is reported as ill-conditioned (double precision leaves about 4 digits).
const ILL_CONDITIONED: f64 = 1e12;

/// Structural findings, before any solve: landmarks a single range, bearing or sighting holds, and the gauge.
pub fn structure(problem: &Problem) -> Vec<Finding> {
    let mut out = Vec::new();
    let nl = problem.num_landmarks();
    // Per landmark: (range-only, bearing-only, full sightings, other factors).
    let mut seen = vec![[0usize; 4]; nl];
    for f in &problem.factors {
        let slot = match f.kind() {
            FactorKind::Range => 0,
            FactorKind::Bearing => 1,
            FactorKind::RangeBearing | FactorKind::Point => 2,
            _ => 3,
        };
        for v in f.vars() {
            if let Var::Landmark(j) = v {
                seen[j][slot] += 1;
            }
        }
    }
    for (j, s) in seen.iter().enumerate() {
        let name = problem.describe(Var::Landmark(j));
        let [range, bearing, full, other] = *s;
        let total = range + bearing + full + other;
        let (code, message, fix) = if full == 0 && other == 0 && range == 1 && bearing == 0 {
            (
                "unconstrained",
                format!(
                    "{name} is seen once, by a range only: a circle about the pose, not a point"
                ),
                "add a second range from another pose, a bearing, or a prior on the landmark; or drop it",
            )
        } else if full == 0 && other == 0 && range == 0 && bearing == 1 {
            (
                "unconstrained",
                format!("{name} is seen once, by a bearing only: a ray from the pose, not a point"),
                "add a sighting from another pose or a range; or drop it",
            )
        } else if full == 0 && other == 0 && bearing == 0 && range == 2 {
            (
                "weak-landmark",
                format!(
                    "{name} is seen by two ranges only: two points fit, mirrored about the poses' line"
                ),
                "add a third range or a bearing",
            )
        } else if total == 1 && full == 1 {
            (
                "weak-landmark",
                format!("{name} is seen once: the sighting fixes it, and nothing checks it"),
                "a wrong sighting of it cannot be detected; sight it again or accept it",
            )
        } else {
            continue;
        };
        out.push(Finding {
            code,
            message,
            fix: Some(fix.into()),
        });
    }
    let gauge = problem.gauge();
    let held = gauge.iter().filter(|h| **h).count();
    let priors = problem
        .factors
        .iter()
        .filter(|f| matches!(f.kind(), FactorKind::PosePrior | FactorKind::LandmarkPrior))
        .count();
    if held > 0 && priors == 0 && !problem.fixed.iter().any(|f| *f) {
        out.push(Finding {
            code: "gauge",
            message: format!(
                "nothing anchors the map (no prior, no fixed pose): the solver holds {} to fix the gauge",
                problem.describe(Var::Pose(0))
            ),
            fix: None,
        });
    }
    out
}

/// The condition number of `Ω` at `values`: largest eigenvalue by power iteration, smallest by inverse
/// iteration on its Cholesky factor. `None` when Ω cannot be factorized.
pub fn condition(problem: &Problem, values: &crate::graph::Values) -> Option<f64> {
    let gauge = problem.gauge();
    let layout = Layout::new(problem, &gauge, true);
    let n = layout.n;
    if n == 0 {
        return None;
    }
    let mut sys = LinearSystem::new(problem, layout).ok()?;
    sys.linearize(
        problem,
        values,
        &RobustConfig::default(),
        &FactorWeights::default(),
    );
    let mut chol = Cholesky::new(&sys.omega).ok()?;
    chol.factorize(&sys.omega).ok()?;
    // A start that is no eigenvector of any structured matrix (deterministic).
    let start: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i * 7919) % 101) as f64 / 101.0)
        .collect();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (mut v, mut y) = (start.clone(), vec![0.0; n]);
    let mut largest = 0.0;
    for _ in 0..30 {
        let s = norm(&v);
        v.iter_mut().for_each(|x| *x /= s);
        sys.omega.multiply(&v, &mut y);
        largest = norm(&y);
        std::mem::swap(&mut v, &mut y);
    }
    let mut v = start;
    let mut smallest_inv = 0.0;
    for _ in 0..30 {
        let s = norm(&v);
        v.iter_mut().for_each(|x| *x /= s);
        let mut w = v.clone();
        chol.solve_in_place(&mut w);
        smallest_inv = norm(&w);
        v = w;
    }
    let c = largest * smallest_inv;
    c.is_finite().then_some(c)
}

/// Whether χ² rose in several iterations (a method that takes every step, wandering).
pub(super) fn oscillation(solution: &Solution) -> Option<Finding> {
    let it = &solution.trace.iterations;
    let rises = it
        .windows(2)
        .filter(|w| w[1].chi2 > w[0].chi2 * 1.001)
        .count();
    (rises >= 3 && !solution.summary.converged).then(|| Finding {
        code: "oscillation",
        message: format!(
            "χ² rose in {rises} of {} iterations: the steps overshoot and the estimate wanders",
            it.len().saturating_sub(1)
        ),
        fix: Some("use --algorithm lm or dogleg (steps are judged and damped)".into()),
    })
}

/// A run that stopped on χ² while its estimate still moved ([`StopReason::FlatValley`], DESIGN 55).
pub(super) fn flat_valley(solution: &Solution) -> Option<Finding> {
    if solution.summary.stop_reason != StopReason::FlatValley {
        return None;
    }
    let last = solution.trace.iterations.last()?;
    Some(Finding {
        code: "flat-valley",
        message: format!(
            "χ² stopped falling ({:.6}) while the estimate still moved (the last step {:.3e} long, its \
             largest change {:.3e}): a flat valley, along which the estimate may lie far from the minimum",
            last.chi2, last.step_norm, last.step_max
        ),
        fix: Some(
            "--algorithm gauss-newton or dogleg, or --init chordal; a valley this flat is a direction \
             the measurements hardly determine (its marginals: --covariances OUT)"
                .into(),
        ),
    })
}

/// Ω's condition number, when it is above [`ILL_CONDITIONED`].
pub(super) fn ill_conditioned(condition: Option<f64>) -> Option<Finding> {
    let c = condition.filter(|c| *c > ILL_CONDITIONED)?;
    Some(Finding {
        code: "ill-conditioned",
        message: format!(
            "Ω is ill-conditioned (condition ≈ {c:.1e}): some direction is barely constrained"
        ),
        fix: Some("look for weakly constrained variables; add a prior or a measurement".into()),
    })
}

/// A run that stopped without converging, and why it stopped.
pub(super) fn not_converged(solution: &Solution) -> Option<Finding> {
    let s = &solution.summary;
    (!s.converged).then(|| Finding {
        code: "not-converged",
        message: format!(
            "the run stopped after {} iterations without converging ({})",
            s.iterations, s.stop_reason
        ),
        fix: None,
    })
}
