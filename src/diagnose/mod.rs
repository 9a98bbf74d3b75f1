//! `graphslam diagnose FILE` (and `solve --diagnose`): why a run went as it did, and what to try.
//!
//! The diagnosis solves the problem with the given options and reads the result:
//!
//! - **χ² per factor kind against its degrees of freedom.** A kind's degrees of freedom are its redundancy
//!   `r = Σ (dim − tr(W J Σ Jᵀ))` at the solution ([`crate::solve::covariance::predicted_covariances`]);
//!   `χ²/r` far from 1 is noise assumed too tight (above) or too loose (below). Because a kind whose noise
//!   is wrong also bends the others' residuals, the factor by which each kind's σ is off comes from the
//!   iterated variance component estimate ([`crate::solve::vce`]), not from one `χ²/r`.
//! - **Outliers.** A noise that is uniformly wrong scales every residual alike, so the shape of a kind's
//!   per-factor χ² stays χ²-like (mean over median ≈ 1.3–1.5); a few false loop closures or wrong
//!   associations carry most of the χ² instead (a heavy tail). Factors beyond the χ² quantile 1 − 10⁻⁴ of
//!   their dimension, scaled by the kind's median, are suspects; the worst factors are listed with their
//!   file lines either way.
//! - **Weakly constrained variables**, from the structure before any solve: a landmark seen by one range
//!   only (a circle, not a point), by one bearing only (a ray), by a single sighting (nothing checks it),
//!   and the gauge (what holds the map in place). A solve that fails names the unconstrained variable.
//! - **Condition** of `Ω` at the solution: its largest eigenvalue by power iteration, its smallest by
//!   inverse iteration on the Cholesky factor (20 iterations each; an estimate, good to a few per cent).
//! - **Oscillation**: χ² rising in several iterations of a method that takes every step.
//! - **For a run that did not converge** (or converged with χ² far above its degrees of freedom), the
//!   likely cause among the lab's list, each *tested* by solving again with its fix: the iteration limit
//!   (ten times the limit), a poor start (chordal initialisation), outliers (`--robust auto`), wrong noise
//!   (the estimated noise), non-linearity (Levenberg-Marquardt where Gauss-Newton was used). The first fix
//!   that converges, in that order, is named with the flag to use.
//!
//! The module in four files, in the order a diagnosis runs: this one holds the report's types and
//! [`diagnose`], which calls the rest; `checks` the structural findings before the solve and the run's own
//! (condition, oscillation, no convergence); `residuals` the χ² per factor and per kind, the noise scales
//! and the outliers; `causes` the causes of a failed run, tested by their fixes.

mod causes;
mod checks;
mod residuals;

pub use checks::{condition, structure};

use crate::graph::Problem;
use crate::solve::Options;
use causes::cause;
use checks::{flat_valley, ill_conditioned, not_converged, oscillation};
use residuals::{
    Residuals, estimated_noise, judge_kind, redundancies, robust_residuals, worst_factors,
};
use serde::Serialize;

/// One thing the diagnosis found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    /// Stable name: `solve-failed`, `noise-too-small`, `noise-too-large`, `outliers`, `unconstrained`, `weak-landmark`,
    /// `gauge`, `ill-conditioned`, `oscillation`, `flat-valley`, `not-converged`, `cause-iterations`, `cause-poor-start`,
    /// `cause-outliers`, `cause-noise`, `cause-non-linearity`, `cause-unknown`.
    pub code: &'static str,
    /// One sentence for a person: what was seen, with the figures behind it.
    pub message: String,
    /// What to try, as a flag or an edit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fix: Option<String>,
}

/// χ² of one factor kind.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KindChi2 {
    /// The factor kind's name ([`FactorKind::name`](crate::factors::FactorKind::name)).
    pub kind: &'static str,
    /// Factors of this kind.
    pub factors: usize,
    /// Scalar residuals.
    pub observations: usize,
    /// Degrees of freedom: the redundancy at the solution (the observations when covariances fail).
    pub dof: f64,
    /// Sum over the kind's factors of `eᵀΩe` at the solution (unweighted by any robust kernel).
    pub chi2: f64,
    /// `χ² / dof`.
    pub ratio: f64,
    /// Mean over median of the per-factor χ² (≈ 1.3–1.5 for Gaussian residuals; large: a heavy tail).
    pub tail: f64,
    /// From the noise estimate: what the assumed σ should be multiplied by (per component where
    /// estimated by component: the extreme one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_scale: Option<f64>,
}

/// One factor in a list.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FactorNote {
    /// Its index in the problem's factor list.
    pub factor: usize,
    /// Its kind's name ([`FactorKind::name`](crate::factors::FactorKind::name)).
    pub kind: &'static str,
    /// `file:line`, where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place: Option<String>,
    /// The file ids of its variables.
    pub ids: Vec<i64>,
    /// Its `eᵀΩe` (for a suspect: at the robust estimate).
    pub chi2: f64,
    /// χ² over the kind's median χ².
    pub relative: f64,
}

/// What `graphslam diagnose` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The problem's short name (the file stem or world name).
    pub dataset: String,
    /// The solve failed: its error (the findings say why).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Whether the solve met its convergence test.
    pub converged: bool,
    /// Iterations the solve took.
    pub iterations: usize,
    /// Total `Σ eᵀΩe` at the solution (NaN when the solve failed).
    pub chi2: f64,
    /// Total degrees of freedom (observations minus unknowns).
    pub dof: f64,
    /// χ² per factor kind, one entry per kind present.
    pub kinds: Vec<KindChi2>,
    /// The factors with the largest χ² at the solution, largest first (at most 10).
    pub worst: Vec<FactorNote>,
    /// Factors judged outliers: in a kind with a heavy tail, beyond the scaled 1 − 10⁻⁴ quantile,
    /// largest first (empty when no kind has outliers).
    pub suspects: Vec<FactorNote>,
    /// Estimated condition number of Ω at the solution.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub condition: Option<f64>,
    /// What was found, in the order the checks ran.
    pub findings: Vec<Finding>,
}

impl Diagnosis {
    /// Whether a finding with `code` was made.
    pub fn has(&self, code: &str) -> bool {
        self.findings.iter().any(|f| f.code == code)
    }
}

/// Solve `problem` with `options` and diagnose the run (see the module docs). Never fails: a failing
/// solve is itself a finding.
pub fn diagnose(problem: &Problem, options: &Options) -> Diagnosis {
    let mut findings = structure(problem);
    let mut d = Diagnosis {
        dataset: problem.name.clone(),
        error: None,
        converged: false,
        iterations: 0,
        chi2: f64::NAN,
        dof: f64::NAN,
        kinds: Vec::new(),
        worst: Vec::new(),
        suspects: Vec::new(),
        condition: None,
        findings: Vec::new(),
    };
    let solution = match crate::solve::solve(problem, options) {
        Ok(s) => s,
        Err(e) => {
            findings.push(Finding {
                code: "solve-failed",
                message: format!("the solve failed: {e}"),
                fix: None,
            });
            d.error = Some(e.to_string());
            d.findings = findings;
            return d;
        }
    };
    d.converged = solution.summary.converged;
    d.iterations = solution.summary.iterations;
    d.chi2 = problem.chi2(&solution.values);
    let values = &solution.values;

    // Per factor: χ², redundancy.
    let chi2: Vec<f64> = problem.factors.iter().map(|f| f.chi2(values)).collect();
    let redundancy = redundancies(problem, values);
    d.dof = redundancy.iter().sum();

    let estimate = estimated_noise(problem, options);

    // The residuals' shape is judged at a robust estimate: least squares spreads a false loop closure's
    // error over its neighbours, a robust solve leaves it on the factor.
    let robust_chi2 = robust_residuals(problem, options);
    let residuals = Residuals {
        chi2: &chi2,
        redundancy: &redundancy,
        robust_chi2: robust_chi2.as_deref(),
        estimate: estimate.as_ref(),
    };
    let mut heavy = false;
    for (kind, n) in problem.factor_counts() {
        let verdict = judge_kind(problem, kind, n, &residuals);
        heavy |= verdict.heavy;
        findings.extend(verdict.finding);
        d.suspects.extend(verdict.suspects);
        d.kinds.push(verdict.chi2);
    }

    d.worst = worst_factors(problem, &chi2);
    d.condition = condition(problem, values);
    findings.extend(ill_conditioned(d.condition));
    findings.extend(oscillation(&solution));
    findings.extend(flat_valley(&solution));
    // A run that did not converge, or converged to a χ² far above its degrees of freedom: test
    // the causes by their fixes.
    if !d.converged || d.chi2 > 3.0 * d.dof.max(1.0) {
        findings.extend(not_converged(&solution));
        let c = cause(problem, options, &solution, heavy, estimate.as_ref());
        if c.code == "cause-poor-start" {
            // The statistics above describe the minimum a poor start led to, not the noise.
            findings
                .retain(|f| !matches!(f.code, "noise-too-small" | "noise-too-large" | "outliers"));
            d.suspects.clear();
        }
        findings.push(c);
    }
    d.findings = findings;
    d
}
