//! The causes of a run that did not converge (or converged far above its degrees of freedom), each tested
//! by solving again with its fix, in the lab's order (listed in the docs of [`super`]). Every test is a full
//! solve, so this is the diagnosis's slowest stage and runs only for such a run.

use super::Finding;
use super::residuals::{NOISE_OFF, robust_options};
use crate::graph::Problem;
use crate::solve::chordal::{self, InitMethod};
use crate::solve::vce;
use crate::solve::{Algorithm, Options, RobustConfig, Solution, SolveError};

/// Solve again with each cause's fix, in the lab's order, and name the first that converges (see the
/// module docs).
pub(super) fn cause(
    problem: &Problem,
    options: &Options,
    solution: &Solution,
    heavy: bool,
    estimate: Option<&vce::NoiseEstimate>,
) -> Finding {
    cause_iterations(problem, options, solution, heavy)
        .or_else(|| cause_poor_start(problem, options, solution, heavy))
        .or_else(|| cause_outliers(problem, options, heavy))
        .or_else(|| cause_noise(estimate))
        .or_else(|| cause_non_linearity(problem, options))
        .unwrap_or_else(|| Finding {
            code: "cause-unknown",
            message:
                "no single fix made it converge (more iterations, chordal start, robust kernel, \
                      estimated noise, Levenberg-Marquardt)"
                    .into(),
            fix: Some("check the data association and the measurement models".into()),
        })
}

/// Whether a solve converged.
fn converged(s: &Result<Solution, SolveError>) -> bool {
    s.as_ref().is_ok_and(|s| s.summary.converged)
}

/// Cause 1, the iteration limit: ten times as many iterations.
fn cause_iterations(
    problem: &Problem,
    options: &Options,
    solution: &Solution,
    heavy: bool,
) -> Option<Finding> {
    if solution.summary.converged {
        return None;
    }
    let more = Options {
        max_iterations: (options.max_iterations * 10).max(100),
        ..options.clone()
    };
    let s = crate::solve::solve(problem, &more);
    if !converged(&s) || heavy {
        return None;
    }
    let n = s.as_ref().map_or(0, |s| s.summary.iterations);
    Some(Finding {
        code: "cause-iterations",
        message: format!(
            "likely cause: too few iterations: with a limit of {} it converges after {n}",
            more.max_iterations
        ),
        fix: Some(format!("--max-iterations {}", (n * 3 / 2).max(n + 5))),
    })
}

/// Cause 2, a poor start: the chordal initialisation, kept when it converges to under half the χ² (or converges
/// at all where the run did not).
fn cause_poor_start(
    problem: &Problem,
    options: &Options,
    solution: &Solution,
    heavy: bool,
) -> Option<Finding> {
    let base = problem.chi2(&solution.values);
    let initial = chordal::initial_estimate(problem, InitMethod::Chordal).ok()?;
    let p = Problem {
        initial,
        ..problem.clone()
    };
    let s = crate::solve::solve(&p, options);
    let chi2 = s.as_ref().map_or(f64::NAN, |s| problem.chi2(&s.values));
    let better = converged(&s) && chi2 < 0.5 * base;
    (better || (!solution.summary.converged && converged(&s) && !heavy)).then(|| Finding {
        code: "cause-poor-start",
        message: format!(
            "likely cause: a poor start: from the chordal initialisation it converges to χ² {chi2:.4e} \
             (against {base:.4e})"
        ),
        fix: Some("--init chordal".into()),
    })
}

/// Cause 3, outliers (a heavy tail was seen): the robust solve, when it converges rejecting something.
fn cause_outliers(problem: &Problem, options: &Options, heavy: bool) -> Option<Finding> {
    if !heavy {
        return None;
    }
    let mut robust = RobustConfig::default();
    robust.add("auto").ok()?;
    let s = crate::solve::solve(problem, &robust_options(options, robust));
    let rejected = s
        .as_ref()
        .ok()
        .and_then(|s| s.weights.as_ref())
        .map_or(0, |w| w.iter().filter(|&&w| w < 0.1).count());
    (converged(&s) && rejected > 0).then(|| Finding {
        code: "cause-outliers",
        message: format!(
            "likely cause: outliers: a robust solve rejects {rejected} factors and converges"
        ),
        fix: Some("--robust auto (with --algorithm lm)".into()),
    })
}

/// Cause 4, wrong noise: the estimated noise, when some σ is off by more than [`NOISE_OFF`] and the solve with
/// it converged.
fn cause_noise(estimate: Option<&vce::NoiseEstimate>) -> Option<Finding> {
    let e = estimate?;
    let off = e
        .groups
        .iter()
        .filter(|g| g.estimated)
        .any(|g| g.sigma_scale > NOISE_OFF || g.sigma_scale < 1.0 / NOISE_OFF);
    if !off || !e.solution.summary.converged {
        return None;
    }
    let worst = e.groups.iter().filter(|g| g.estimated).max_by(|a, b| {
        a.sigma_scale
            .ln()
            .abs()
            .total_cmp(&b.sigma_scale.ln().abs())
    });
    let what = worst.map_or(String::new(), |g| {
        format!(
            " ({} {}: σ × {:.3})",
            g.kind,
            g.component_name.unwrap_or(""),
            g.sigma_scale
        )
    });
    Some(Finding {
        code: "cause-noise",
        message: format!(
            "likely cause: wrong noise{what}: with the noise estimated from the residuals it \
             converges in {} iterations",
            e.solution.summary.iterations
        ),
        fix: Some("--estimate-noise (or type the estimated σ in)".into()),
    })
}

/// Cause 5, non-linearity (Gauss-Newton's full steps): Levenberg-Marquardt.
fn cause_non_linearity(problem: &Problem, options: &Options) -> Option<Finding> {
    if !matches!(
        options.algorithm,
        Algorithm::GaussNewton | Algorithm::Graphslam
    ) {
        return None;
    }
    let lm = Options {
        max_iterations: options.max_iterations.max(100),
        ..Options::for_algorithm(Algorithm::LevenbergMarquardt)
    };
    converged(&crate::solve::solve(problem, &lm)).then(|| Finding {
        code: "cause-non-linearity",
        message: "likely cause: non-linearity: Gauss-Newton's full steps overshoot; \
                  Levenberg-Marquardt converges"
            .into(),
        fix: Some("--algorithm lm (or dogleg)".into()),
    })
}
