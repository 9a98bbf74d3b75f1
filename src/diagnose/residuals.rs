//! The residuals read per factor and per factor kind: each factor's χ² and redundancy at the solution, the
//! iterated noise estimate, the χ² at a robust estimate, and from these each kind's verdict (outliers, noise
//! too small or too large) and the list of worst factors. The statistical core of the diagnosis, the stage
//! between the solve and the causes ([`super::causes`]).

use super::{FactorNote, Finding, KindChi2};
use crate::factors::FactorKind;
use crate::graph::Problem;
use crate::solve::covariance::predicted_covariances;
use crate::solve::vce::{self, Grouping, VceOptions};
use crate::solve::{Algorithm, Options, RobustConfig};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Outside `[1/NOISE_OFF, NOISE_OFF]` a σ scale is reported as wrong noise.
pub(super) const NOISE_OFF: f64 = 3.0;
/// A kind whose mean per-factor χ² exceeds its median by this much has a heavy tail (outliers).
const HEAVY_TAIL: f64 = 8.0;
/// Listed worst factors.
const WORST: usize = 10;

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

/// The options of the robust experiments: `robust` over Levenberg-Marquardt (Gauss-Newton's full steps
/// under GNC's changing weights need not settle: lab2 with 5 % wrong landmark ids under the lab's rule does
/// not converge in 100 iterations, LM does in 25), at least 100 iterations.
pub(super) fn robust_options(options: &Options, robust: RobustConfig) -> Options {
    Options {
        robust,
        max_iterations: options.max_iterations.max(100),
        linear_solver: options.effective_linear_solver(),
        ..Options::for_algorithm(Algorithm::LevenbergMarquardt)
    }
}

/// Each factor's χ² at a `--robust auto` estimate, when the problem has factors that may be outliers and
/// the robust solve succeeds and rejects some.
pub(super) fn robust_residuals(problem: &Problem, options: &Options) -> Option<Vec<f64>> {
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

/// Each factor's redundancy `r = dim − tr(W H)` at `values` (its share of the degrees of freedom), or its
/// dimension where the marginals cannot be computed.
pub(super) fn redundancies(problem: &Problem, values: &crate::graph::Values) -> Vec<f64> {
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
pub(super) fn estimated_noise(problem: &Problem, options: &Options) -> Option<vce::NoiseEstimate> {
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
pub(super) struct Residuals<'a> {
    pub(super) chi2: &'a [f64],
    pub(super) redundancy: &'a [f64],
    /// χ² at a robust estimate, where it rejected something ([`robust_residuals`]).
    pub(super) robust_chi2: Option<&'a [f64]>,
    pub(super) estimate: Option<&'a vce::NoiseEstimate>,
}

/// One factor kind's χ² against its degrees of freedom, and what it says.
pub(super) struct KindVerdict {
    pub(super) chi2: KindChi2,
    /// Outliers, or noise too small or too large.
    pub(super) finding: Option<Finding>,
    /// The outliers' notes.
    pub(super) suspects: Vec<FactorNote>,
    /// Whether a few factors make a heavy tail (outliers).
    pub(super) heavy: bool,
}

/// Judge the `n` factors of `kind`: a heavy tail of a few (outliers, judged at the robust estimate), else
/// its estimated σ scale beyond [`NOISE_OFF`] either way.
pub(super) fn judge_kind(
    problem: &Problem,
    kind: FactorKind,
    n: usize,
    res: &Residuals,
) -> KindVerdict {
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
pub(super) fn worst_factors(problem: &Problem, chi2: &[f64]) -> Vec<FactorNote> {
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
