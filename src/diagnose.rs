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

use crate::factors::{FactorKind, Var};
use crate::graph::Problem;
use crate::solve::chordal::{self, InitMethod};
use crate::solve::covariance::predicted_covariances;
use crate::solve::linear_system::{Cholesky, Layout, LinearSystem};
use crate::solve::robust::FactorWeights;
use crate::solve::vce::{self, Grouping, VceOptions};
use crate::solve::{Algorithm, Options, RobustConfig, Solution, SolveError};
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// One thing the diagnosis found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    /// Stable name: `solve-failed`, `noise-too-small`, `noise-too-large`, `outliers`, `unconstrained`, `weak-landmark`,
    /// `gauge`, `ill-conditioned`, `oscillation`, `not-converged`, `cause-iterations`, `cause-poor-start`,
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
    /// The factor kind's name ([`FactorKind::name`]).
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
    /// Its kind's name ([`FactorKind::name`]).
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

/// Outside `[1/NOISE_OFF, NOISE_OFF]` a σ scale is reported as wrong noise.
const NOISE_OFF: f64 = 3.0;
/// A kind whose mean per-factor χ² exceeds its median by this much has a heavy tail (outliers).
const HEAVY_TAIL: f64 = 8.0;
/// Listed worst factors.
const WORST: usize = 10;
/// Above this, Ω is reported as ill-conditioned (double precision leaves about 4 digits).
const ILL_CONDITIONED: f64 = 1e12;

fn chi2_quantile(dim: usize, p: f64) -> f64 {
    ChiSquared::new(dim as f64).map_or(f64::NAN, |c| c.inverse_cdf(p))
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn note(problem: &Problem, k: usize, chi2: f64, median: f64) -> FactorNote {
    let f = &problem.factors[k];
    FactorNote {
        factor: k,
        kind: f.kind().name(),
        place: problem.factor_place(k),
        ids: f.vars().iter().map(|&v| problem.file_id(v)).collect(),
        chi2,
        relative: relative_chi2(chi2, median),
    }
}

/// χ² over its kind's median; raw χ² where the median is 0 (a kind whose factors are all met exactly).
fn relative_chi2(chi2: f64, median: f64) -> f64 {
    if median > 0.0 { chi2 / median } else { chi2 }
}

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

/// The options of the robust experiments: `robust` over Levenberg-Marquardt (Gauss-Newton's full steps
/// under GNC's changing weights need not settle: lab2 with 5 % wrong landmark ids under the lab's rule does
/// not converge in 100 iterations, LM does in 25), at least 100 iterations.
fn robust_options(options: &Options, robust: RobustConfig) -> Options {
    Options {
        robust,
        max_iterations: options.max_iterations.max(100),
        linear_solver: options.effective_linear_solver(),
        ..Options::for_algorithm(Algorithm::LevenbergMarquardt)
    }
}

/// Each factor's χ² at a `--robust auto` estimate, when the problem has factors that may be outliers and
/// the robust solve succeeds and rejects some.
fn robust_residuals(problem: &Problem, options: &Options) -> Option<Vec<f64>> {
    if !problem
        .factors
        .iter()
        .any(crate::solve::robust::outlier_prone)
    {
        return None;
    }
    let mut robust = RobustConfig::default();
    robust.add("auto").ok()?;
    let s = crate::solve::solve(problem, &robust_options(options, robust)).ok()?;
    // A robust solve that rejects nothing sees no outliers: a heavy tail there is the model's, not theirs.
    let rejected = s.weights.as_ref()?.iter().any(|&w| w < 0.1);
    rejected.then(|| problem.factors.iter().map(|f| f.chi2(&s.values)).collect())
}

/// Whether χ² rose in several iterations (a method that takes every step, wandering).
fn oscillation(solution: &Solution) -> Option<Finding> {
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

/// Ω's condition number, when it is above [`ILL_CONDITIONED`].
fn ill_conditioned(condition: Option<f64>) -> Option<Finding> {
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
fn not_converged(solution: &Solution) -> Option<Finding> {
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

/// Each factor's redundancy `r = dim − tr(W H)` at `values` (its share of the degrees of freedom), or its
/// dimension where the marginals cannot be computed.
fn redundancies(problem: &Problem, values: &crate::graph::Values) -> Vec<f64> {
    let h = predicted_covariances(problem, values, None).ok();
    problem
        .factors
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let info = f.information();
            match &h {
                Some(h) => {
                    let mut tr = 0.0;
                    for r in 0..info.dim {
                        for c in 0..info.dim {
                            tr += info.get(r, c) * h[k][c][r];
                        }
                    }
                    info.dim as f64 - tr
                }
                None => info.dim as f64,
            }
        })
        .collect()
}

/// The noise estimate: by kind for the messages, by component for the scales.
fn estimated_noise(problem: &Problem, options: &Options) -> Option<vce::NoiseEstimate> {
    vce::estimate_noise(
        problem,
        options,
        &VceOptions {
            grouping: Grouping::Component,
            max_rounds: 10,
            tolerance: 0.02,
            // A kind that decides its variables alone (odometry under far too tight a noise) has little
            // redundancy; it must still be estimable for its σ to be named.
            min_redundancy: 0.5,
            ..VceOptions::default()
        },
    )
    .ok()
}

/// What [`judge_kind`] reads, per factor at the solution.
struct Residuals<'a> {
    chi2: &'a [f64],
    redundancy: &'a [f64],
    /// χ² at a robust estimate, where it rejected something ([`robust_residuals`]).
    robust_chi2: Option<&'a [f64]>,
    estimate: Option<&'a vce::NoiseEstimate>,
}

/// One factor kind's χ² against its degrees of freedom, and what it says.
struct KindVerdict {
    chi2: KindChi2,
    /// Outliers, or noise too small or too large.
    finding: Option<Finding>,
    /// The outliers' notes.
    suspects: Vec<FactorNote>,
    /// Whether a few factors make a heavy tail (outliers).
    heavy: bool,
}

/// Judge the `n` factors of `kind`: a heavy tail of a few (outliers, judged at the robust estimate), else
/// its estimated σ scale beyond [`NOISE_OFF`] either way.
fn judge_kind(problem: &Problem, kind: FactorKind, n: usize, res: &Residuals) -> KindVerdict {
    let (chi2, redundancy, estimate) = (res.chi2, res.redundancy, res.estimate);
    let (mut finding, mut notes, mut heavy) = (None, Vec::new(), false);
    let idx: Vec<usize> = (0..problem.factors.len())
        .filter(|&k| problem.factors[k].kind() == kind)
        .collect();
    let c: f64 = idx.iter().map(|&k| chi2[k]).sum();
    let r: f64 = idx.iter().map(|&k| redundancy[k]).sum();
    let obs: usize = idx
        .iter()
        .map(|&k| problem.factors[k].information().dim)
        .sum();
    let mut per: Vec<f64> = idx.iter().map(|&k| chi2[k]).collect();
    let med = median(&mut per);
    let tail = (c / n as f64) / med.max(1e-300);
    // Scales of this kind's estimated groups (extreme in log).
    let sigma_scale = estimate.as_ref().and_then(|e| {
        e.groups
            .iter()
            .filter(|g| g.kind == kind.name() && g.estimated)
            .map(|g| g.sigma_scale)
            .max_by(|a, b| a.ln().abs().total_cmp(&b.ln().abs()))
    });
    let kc = KindChi2 {
        kind: kind.name(),
        factors: n,
        observations: obs,
        dof: r,
        chi2: c,
        ratio: c / r,
        tail,
        sigma_scale,
    };
    let dim = problem.factors[idx[0]].information().dim;
    let (rc, rtail, rmed) = match res.robust_chi2 {
        Some(rc) => {
            let mut per: Vec<f64> = idx.iter().map(|&k| rc[k]).collect();
            let med = median(&mut per);
            let mean = per.iter().sum::<f64>() / n as f64;
            (rc, mean / med.max(1e-300), med)
        }
        // No robust estimate that rejects anything: no outliers to judge.
        None => (chi2, 0.0, med),
    };
    let threshold = chi2_quantile(dim, 1.0 - 1e-4) * rmed / chi2_quantile(dim, 0.5);
    let mut suspects: Vec<usize> = idx.iter().copied().filter(|&k| rc[k] > threshold).collect();
    // A heavy tail made by a few factors (not half the kind, which is a wrong model or start).
    let share: f64 = suspects.iter().map(|&k| rc[k]).sum::<f64>()
        / idx.iter().map(|&k| rc[k]).sum::<f64>().max(1e-300);
    if rtail > HEAVY_TAIL && r >= 2.0 && share >= 0.5 && 4 * suspects.len() < n {
        heavy = true;
        suspects.sort_by(|a, b| rc[*b].total_cmp(&rc[*a]));
        let tail = rtail;
        finding = Some(Finding {
            code: "outliers",
            message: format!(
                "{}: {} of {n} factors have χ² beyond the 1 − 10⁻⁴ quantile (scaled by the kind's \
                 median, at a robust estimate) and carry {:.0} % of the χ² there (mean over median \
                 {tail:.0}): false loop closures or wrong associations",
                kind.name(),
                suspects.len(),
                100.0 * share
            ),
            fix: Some("--robust auto (or remove the listed factors)".into()),
        });
        notes = suspects
            .iter()
            .map(|&k| note(problem, k, rc[k], rmed))
            .collect();
    } else if let Some(s) = sigma_scale.filter(|_| r >= 0.5) {
        finding = noise_finding(kind, c, r, s);
    }
    KindVerdict {
        chi2: kc,
        finding,
        suspects: notes,
        heavy,
    }
}

/// A kind whose estimated σ scale `s` is off by more than [`NOISE_OFF`] either way (`c`: its χ², `r`: its
/// degrees of freedom).
fn noise_finding(kind: FactorKind, c: f64, r: f64, s: f64) -> Option<Finding> {
    let (code, size, by) = if s > NOISE_OFF {
        ("noise-too-small", "small", s)
    } else if s < 1.0 / NOISE_OFF {
        ("noise-too-large", "large", 1.0 / s)
    } else {
        return None;
    };
    Some(Finding {
        code,
        message: format!(
            "{}: χ² {c:.4e} over {r:.1} degrees of freedom (χ²/r = {:.3e}): the assumed noise is too \
             {size}, σ about {by:.3}× too {size}",
            kind.name(),
            c / r
        ),
        fix: Some(format!(
            "multiply the {} σ by {s:.3} (or --estimate-noise)",
            kind.name()
        )),
    })
}

/// The worst factors, by χ² relative to their kind's median.
fn worst_factors(problem: &Problem, chi2: &[f64]) -> Vec<FactorNote> {
    let medians: std::collections::HashMap<FactorKind, f64> = problem
        .factor_counts()
        .into_iter()
        .map(|(kind, _)| {
            let mut v: Vec<f64> = (0..problem.factors.len())
                .filter(|&k| problem.factors[k].kind() == kind)
                .map(|k| chi2[k])
                .collect();
            (kind, median(&mut v))
        })
        .collect();
    let relative = |k: usize| relative_chi2(chi2[k], medians[&problem.factors[k].kind()]);
    let mut order: Vec<usize> = (0..problem.factors.len()).collect();
    order.sort_by(|a, b| relative(*b).total_cmp(&relative(*a)).then(a.cmp(b)));
    order
        .iter()
        .take(WORST)
        .map(|&k| note(problem, k, chi2[k], medians[&problem.factors[k].kind()]))
        .collect()
}

/// Solve again with each cause's fix, in the lab's order, and name the first that converges (see the
/// module docs).
fn cause(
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
