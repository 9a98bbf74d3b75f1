//! Noise that tunes itself: variance component estimation (Helmert; Förstner 1979), iterated with the solve.
//!
//! Each *group* of factors — a factor kind, or one residual component of a kind whose information is diagonal
//! (odometry's `x`, `y`, `θ`; a sighting's range and bearing) — gets an unknown covariance scale `s_g`: its
//! true noise is `s_g · W_g⁻¹`, where `W_g` is the information the file or the lab assumed. At a
//! least-squares estimate, the expected χ² of a group is not its number of observations `n_g` but its
//! *redundancy*
//!
//! ```text
//! r_g = Σ_{i ∈ g} (dim_i − tr(W_i H_i)),      H_i = J_i Σ J_iᵀ
//! ```
//!
//! (`H_i` is the covariance of factor `i`'s predicted measurement, from the joint marginal covariance `Σ` of
//! its variables: [`super::covariance::predicted_covariances`]); the `r_g` of all groups sum to `m − n`,
//! observations minus unknowns. A factor that alone decides its variables (the lab's anchor prior) has
//! `r ≈ 0`, one checked by many others `r ≈ dim`. So
//!
//! ```text
//! ŝ_g = χ²_g / r_g,      χ²_g = Σ_{i ∈ g} e_iᵀ W_i e_i
//! ```
//!
//! (per component `c`: `χ²_gc = Σ W_i,cc e_i,c²` and `r_gc = Σ (1 − (W_i H_i)_cc)`, exact for diagonal
//! `W_i`). Scaling each group's information by `1 / ŝ_g` changes the estimate, hence `χ²_g` and `r_g`, so
//! [`estimate_noise`] iterates: solve from the initial estimate, estimate the scales, rescale, solve again,
//! until every ratio `χ²_g / r_g` is within [`VceOptions::tolerance`] of 1 (Förstner's iteration; at the fixed
//! point each group's residuals are as large as its noise says). Groups whose redundancy is below
//! [`VceOptions::min_redundancy`] cannot be estimated (nothing checks them) and keep their scale of 1.
//!
//! Each solve starts from the problem's initial estimate, so the final solution is exactly the one a user
//! would get by typing the estimated noise in.
//!
//! **Two starts.** The iteration can have more than one fixed point: with odometry assumed far too loose,
//! the first solve may follow the sightings into a twisted map, whose odometry residuals the next estimate
//! then explains by a large odometry noise (lab3 seed 56: θ noise 115× the true one). So [`estimate_noise`]
//! also starts with the odometry σ 10× tighter ([`TIGHT_START`]: dead reckoning first, loosened as the
//! residuals ask), when odometry is weighed against another estimated kind, and keeps the fixed point the
//! data favour by the restricted likelihood (Patterson & Thompson 1971), linearized at each solution:
//! `−2 ln L_R = Σ_g n_g ln s_g + ln det Ω_s + χ²_s` ([`restricted_deviance`]); a settled start beats an
//! unsettled one. After a robust solve, factors weighing less than
//! [`OUTLIER_WEIGHT`] are left out of the statistics (their residuals are not noise) and the others count
//! with their weights.
//!
//! - W. Förstner, "Ein Verfahren zur Schätzung von Varianz- und Kovarianzkomponenten", Allgemeine
//!   Vermessungs-Nachrichten 86 (1979) 446–453.
//! - K.-R. Koch, *Parameter Estimation and Hypothesis Testing in Linear Models*, Springer 1999, §3.6.
//! - H. D. Patterson, R. Thompson, "Recovery of inter-block information when block sizes are unequal",
//!   Biometrika 58 (1971) 545–554.

use super::covariance::predicted_covariances;
use super::{Algorithm, Options, Solution, SolveError, solve};
use crate::factors::{FactorKind, Information};
use crate::graph::Problem;
use serde::Serialize;
use std::time::Instant;

/// Factors weighing less than this after a robust solve are outliers, left out of the statistics.
pub const OUTLIER_WEIGHT: f64 = 0.5;

/// The scales a round may multiply by, and the scales a group may reach: far enough for a noise 10⁴× off in
/// σ, near enough that the information stays a normal floating-point number.
const ROUND_FACTOR: std::ops::RangeInclusive<f64> = 1e-4..=1e4;
const TOTAL_SCALE: std::ops::RangeInclusive<f64> = 1e-10..=1e10;

/// Each round multiplies a scale by `(χ²/r)^RELAXATION`. Förstner's plain update (exponent 1) approaches its
/// fixed point from one side, slowly: on lab3 with the default noise, 12–20 rounds to settle within 1 %
/// (seed 18 not within 20); 1.5 settles in 8–12 rounds to the same scales, 2 overshoots and oscillates.
const RELAXATION: f64 = 1.5;

/// How factors are grouped into variance components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Grouping {
    /// One scale per factor kind (the covariance's shape is kept).
    Kind,
    /// One scale per residual component of each kind whose factors all have diagonal information (the
    /// others: one per kind). Odometry's `x`, `y` and `θ` noise are then estimated apart.
    Component,
}

/// Settings of [`estimate_noise`].
#[derive(Debug, Clone, PartialEq)]
pub struct VceOptions {
    /// Which factors share one covariance scale.
    pub grouping: Grouping,
    /// Solves at most (each followed by one estimate of the scales).
    pub max_rounds: usize,
    /// Settled when every estimated group's `χ²/r` is within this of 1.
    pub tolerance: f64,
    /// A group with less redundancy than this keeps its scale.
    pub min_redundancy: f64,
    /// A round whose solve stops unconverged is solved again with this method (from the same start), and
    /// its estimate is used when it converges: a wandering estimate's residuals say nothing about the noise.
    pub fallback: Option<Algorithm>,
}

impl Default for VceOptions {
    fn default() -> Self {
        Self {
            grouping: Grouping::Component,
            max_rounds: 20,
            tolerance: 0.01,
            min_redundancy: 2.0,
            fallback: Some(Algorithm::Dogleg),
        }
    }
}

/// One group's estimate, at the final solution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupScale {
    /// The factor kind's name.
    pub kind: &'static str,
    /// The residual component (0-based), `None` for the whole kind.
    pub component: Option<usize>,
    /// The component's name (`x`, `θ`, `range`, …) where the kind has one.
    pub component_name: Option<&'static str>,
    /// Factors in the group.
    pub factors: usize,
    /// Scalar residuals in the group.
    pub observations: usize,
    /// χ² of the group at the final solution, with the estimated noise.
    pub chi2: f64,
    /// Its redundancy there.
    pub redundancy: f64,
    /// The covariance scale found: the noise is `scale × W⁻¹` of the assumed information `W` (1: as assumed).
    pub scale: f64,
    /// `√scale`: what the assumed standard deviations are multiplied by.
    pub sigma_scale: f64,
    /// False when the group's redundancy was too small to estimate (its scale stays 1).
    pub estimated: bool,
}

/// One solve and the estimate after it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VceRound {
    /// The round's number, from 1.
    pub round: usize,
    /// Optimizer iterations of the solve whose solution the round kept.
    pub iterations: usize,
    /// Whether that solve converged.
    pub converged: bool,
    /// The method of [`VceOptions::fallback`] when this round's solution is its.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<&'static str>,
    /// Final χ² of the round's solve, with the round's scales applied to the information.
    pub chi2: f64,
    /// The scales this round's solve used, per group.
    pub scales: Vec<f64>,
    /// `χ²_g / r_g` at this round's solution, per group (1 for groups not estimated).
    pub ratios: Vec<f64>,
}

/// What [`estimate_noise`] found.
#[derive(Debug, Clone)]
pub struct NoiseEstimate {
    /// The problem with each group's information divided by its scale: the one [`NoiseEstimate::solution`]
    /// solves (for covariances, figures and output).
    pub problem: Problem,
    /// The last round's solution of [`NoiseEstimate::problem`].
    pub solution: Solution,
    /// Each group's scale and statistics at that solution.
    pub groups: Vec<GroupScale>,
    /// Every round in order: its solve and the ratios it gave.
    pub rounds: Vec<VceRound>,
    /// Whether the scales settled within [`VceOptions::max_rounds`].
    pub settled: bool,
    /// Wall-clock seconds of the whole estimate (all rounds).
    pub seconds: f64,
    /// The starts tried, the kept one marked ([`estimate_noise`]).
    pub starts: Vec<VceStart>,
}

/// The JSON and table form of a [`NoiseEstimate`].
#[derive(Debug, Clone, Serialize)]
pub struct NoiseReport {
    /// The grouping the estimate used.
    pub grouping: Grouping,
    /// [`NoiseEstimate::settled`].
    pub settled: bool,
    /// Rounds run (solves, not counting fallback solves).
    pub rounds: usize,
    /// Optimizer iterations over all rounds.
    pub iterations: usize,
    /// [`NoiseEstimate::seconds`].
    pub seconds: f64,
    /// [`NoiseEstimate::groups`].
    pub groups: Vec<GroupScale>,
    /// [`NoiseEstimate::rounds`].
    pub trace: Vec<VceRound>,
    /// [`NoiseEstimate::starts`].
    pub starts: Vec<VceStart>,
}

impl NoiseEstimate {
    /// The report form, labelled with the `grouping` the estimate was made with.
    pub fn report(&self, grouping: Grouping) -> NoiseReport {
        NoiseReport {
            grouping,
            settled: self.settled,
            rounds: self.rounds.len(),
            iterations: self.rounds.iter().map(|r| r.iterations).sum(),
            seconds: self.seconds,
            groups: self.groups.clone(),
            trace: self.rounds.clone(),
            starts: self.starts.clone(),
        }
    }
    /// The scale found for component `component` of `kind` (or for the whole kind), if it has a group.
    pub fn scale(&self, kind: FactorKind, component: usize) -> Option<f64> {
        self.groups
            .iter()
            .find(|g| g.kind == kind.name() && g.component.is_none_or(|c| c == component))
            .map(|g| g.scale)
    }
}

/// A group: the factors of one kind, all their components or one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Group {
    kind: FactorKind,
    component: Option<usize>,
}

/// The name of residual component `c` of `kind`, where it has a conventional one.
pub fn component_name(kind: FactorKind, c: usize) -> Option<&'static str> {
    use FactorKind::*;
    let names: &[&str] = match kind {
        Between | PosePrior | Odometry => &["x", "y", "θ"],
        Point | LandmarkPrior | Gps => &["x", "y"],
        RangeBearing => &["range", "bearing"],
        _ => &[],
    };
    names.get(c).copied()
}

fn is_diagonal(info: &Information) -> bool {
    (0..info.dim).all(|r| (0..info.dim).all(|c| r == c || info.get(r, c) == 0.0))
}

/// The groups of `problem` under `grouping`, in [`FactorKind::ALL`] order.
fn groups(problem: &Problem, grouping: Grouping) -> Vec<Group> {
    let mut out = Vec::new();
    for (kind, _) in problem.factor_counts() {
        let mut infos = problem
            .factors
            .iter()
            .filter(|f| f.kind() == kind)
            .map(|f| f.information());
        let dim = infos.clone().next().map_or(1, |i| i.dim);
        let split = grouping == Grouping::Component
            && dim > 1
            && infos.all(|i| i.dim == dim && is_diagonal(i));
        if split {
            out.extend((0..dim).map(|c| Group {
                kind,
                component: Some(c),
            }));
        } else {
            out.push(Group {
                kind,
                component: None,
            });
        }
    }
    out
}

/// Per group: factors, observations, χ² and redundancy at `solution` of `problem`.
struct Stats {
    factors: Vec<usize>,
    observations: Vec<usize>,
    chi2: Vec<f64>,
    redundancy: Vec<f64>,
}

fn statistics(
    problem: &Problem,
    solution: &Solution,
    groups: &[Group],
) -> Result<Stats, SolveError> {
    let weights = solution.weights.as_deref();
    // After a robust solve, the rejected factors (weight 0) stay out of the pattern; they are skipped
    // below anyway.
    let h: Vec<[[f64; 3]; 3]> = match weights {
        Some(w) => super::covariance::predicted_covariances_of_kept(problem, &solution.values, w)?
            .into_iter()
            .map(|h| h.unwrap_or([[0.0; 3]; 3]))
            .collect(),
        None => predicted_covariances(problem, &solution.values, None)?,
    };
    let n = groups.len();
    let mut s = Stats {
        factors: vec![0; n],
        observations: vec![0; n],
        chi2: vec![0.0; n],
        redundancy: vec![0.0; n],
    };
    for (k, f) in problem.factors.iter().enumerate() {
        let w = weights.and_then(|w| w.get(k)).copied().unwrap_or(1.0);
        if w < OUTLIER_WEIGHT {
            continue;
        }
        let info = f.information();
        let e = f.residual(&solution.values);
        let d = info.dim;
        // W e and W H with the factor's weight.
        let mut we = [0.0; 3];
        let mut wh = [[0.0; 3]; 3];
        for r in 0..d {
            for c in 0..d {
                we[r] += w * info.get(r, c) * e[c];
                for j in 0..d {
                    wh[r][c] += w * info.get(r, j) * h[k][j][c];
                }
            }
        }
        for (g, group) in groups.iter().enumerate() {
            if group.kind != f.kind() {
                continue;
            }
            let comps = match group.component {
                Some(c) => c..c + 1,
                None => 0..d,
            };
            s.factors[g] += 1;
            for c in comps {
                s.observations[g] += 1;
                s.chi2[g] += e[c] * we[c];
                s.redundancy[g] += 1.0 - wh[c][c];
            }
        }
    }
    Ok(s)
}

/// `problem` with each group's information divided by its scale in `scales`. The information of a
/// component group is diagonal, so only its diagonal entry changes.
fn rescaled(problem: &Problem, groups: &[Group], scales: &[f64]) -> Problem {
    let mut p = problem.clone();
    for f in &mut p.factors {
        let kind = f.kind();
        let info = f.information_mut();
        for (g, group) in groups.iter().enumerate() {
            if group.kind != kind {
                continue;
            }
            info.divide(group.component, scales[g]);
        }
    }
    p
}

/// `options` with `method` and that method's own limits (at least as many iterations as asked for), the
/// linear solver and robust settings kept.
fn fallback_options(options: &Options, method: Algorithm) -> Options {
    let base = Options::for_algorithm(method);
    Options {
        algorithm: method,
        max_iterations: options.max_iterations.max(base.max_iterations),
        state_tolerance: None,
        linear_solver: options.effective_linear_solver(),
        ..options.clone()
    }
}

/// Solve `problem` with `options`, estimate each group's noise scale from the residuals, rescale and solve
/// again until the scales settle (see the module docs). The problem's own information is the starting
/// point; each round's solve starts from `problem.initial`. Errors: any solve's or covariance's error
/// (an unconstrained variable, a non-finite estimate).
pub fn estimate_noise(
    problem: &Problem,
    options: &Options,
    vce: &VceOptions,
) -> Result<NoiseEstimate, SolveError> {
    let t0 = Instant::now();
    let groups = groups(problem, vce.grouping);
    let file = vec![1.0; groups.len()];
    let tight: Vec<f64> = groups
        .iter()
        .map(|g| {
            if g.kind == FactorKind::Odometry {
                TIGHT_START
            } else {
                1.0
            }
        })
        .collect();
    let mut a = fixed_point(problem, options, vce, &groups, file)?;
    a.starts.push(start_report("file", &a));
    // Worth a second start only when odometry is weighed against another estimated kind.
    let other = groups
        .iter()
        .zip(&a.groups)
        .any(|(g, s)| g.kind != FactorKind::Odometry && s.estimated);
    if tight.iter().all(|&t| t == 1.0) || !other {
        a.seconds = t0.elapsed().as_secs_f64();
        return Ok(a);
    }
    let mut b = match fixed_point(problem, options, vce, &groups, tight) {
        Ok(b) => b,
        Err(_) => {
            a.seconds = t0.elapsed().as_secs_f64();
            return Ok(a);
        }
    };
    b.starts.push(start_report("tight-odometry", &b));
    let (sa, sb) = (&a.starts[0], &b.starts[0]);
    // Settled beats not settled; then the restricted likelihood.
    let b_wins = (sb.settled, -sb.score) > (sa.settled, -sa.score);
    let starts = vec![
        VceStart {
            kept: !b_wins,
            ..sa.clone()
        },
        VceStart {
            kept: b_wins,
            ..sb.clone()
        },
    ];
    let mut kept = if b_wins { b } else { a };
    kept.starts = starts;
    kept.seconds = t0.elapsed().as_secs_f64();
    Ok(kept)
}

/// The second start's odometry scale: σ 10× below the file's, so the first solve follows dead reckoning
/// and the sightings bend it only as far as the noise estimate lets them.
pub const TIGHT_START: f64 = 1e-2;

/// One start's outcome, compared by [`restricted_deviance`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VceStart {
    /// `file` (the file's noise) or `tight-odometry` (odometry σ 10× tighter).
    pub start: &'static str,
    /// `−2 ln` of the restricted likelihood at its fixed point (lower is better).
    pub score: f64,
    /// Whether its scales settled.
    pub settled: bool,
    /// Its rounds.
    pub rounds: usize,
    /// Whether it is the estimate kept.
    pub kept: bool,
}

fn start_report(start: &'static str, e: &NoiseEstimate) -> VceStart {
    VceStart {
        start,
        score: restricted_deviance(e).unwrap_or(f64::INFINITY),
        settled: e.settled,
        rounds: e.rounds.len(),
        kept: true,
    }
}

/// `−2 ln L_R` of an estimate, up to a constant (Patterson & Thompson's restricted likelihood, linearized at
/// its solution): `Σ_g n_g ln s_g + ln det Ω_s + χ²_s`, with `Ω_s` and `χ²_s` of the rescaled problem. Two
/// fixed points of the iteration can hold different estimates (a map twisted by mis-weighted sightings
/// explained by large odometry noise); the likelihood says which the data favour.
pub fn restricted_deviance(e: &NoiseEstimate) -> Result<f64, SolveError> {
    let weights = e.solution.weights.as_deref();
    let log_det = super::covariance::log_det_information(&e.problem, &e.solution.values, weights)?;
    let chi2 = e.problem.chi2(&e.solution.values);
    let volume: f64 = e
        .groups
        .iter()
        .map(|g| g.observations as f64 * g.scale.ln())
        .sum();
    Ok(volume + log_det + chi2)
}

/// One round's solve; where it does not converge and `vce.fallback` names a method, the solve by that
/// method when it converges (whether it was taken is the second value).
fn solve_round(
    current: &Problem,
    options: &Options,
    vce: &VceOptions,
) -> Result<(Solution, bool), SolveError> {
    let solution = solve(current, options)?;
    if let Some(method) = vce.fallback.filter(|_| !solution.summary.converged) {
        let other = solve(current, &fallback_options(options, method))?;
        if other.summary.converged {
            return Ok((other, true));
        }
    }
    Ok((solution, false))
}

/// The report of each group at the final round.
fn group_scales(
    groups: &[Group],
    stats: &Stats,
    scales: &[f64],
    estimable: &[bool],
) -> Vec<GroupScale> {
    groups
        .iter()
        .enumerate()
        .map(|(g, group)| GroupScale {
            kind: group.kind.name(),
            component: group.component,
            component_name: group.component.and_then(|c| component_name(group.kind, c)),
            factors: stats.factors[g],
            observations: stats.observations[g],
            chi2: stats.chi2[g],
            redundancy: stats.redundancy[g],
            scale: scales[g],
            sigma_scale: scales[g].sqrt(),
            estimated: estimable[g],
        })
        .collect()
}

/// Förstner's iteration from `start` scales (see the module docs).
fn fixed_point(
    problem: &Problem,
    options: &Options,
    vce: &VceOptions,
    groups: &[Group],
    start: Vec<f64>,
) -> Result<NoiseEstimate, SolveError> {
    let t0 = Instant::now();
    let mut scales = start;
    let mut current = rescaled(problem, groups, &scales);
    let mut rounds = Vec::new();
    let max_rounds = vce.max_rounds.max(1);
    let mut round = 0;
    loop {
        round += 1;
        let (solution, fell_back) = solve_round(&current, options, vce)?;
        let stats = statistics(&current, &solution, groups)?;
        let estimable: Vec<bool> = stats
            .redundancy
            .iter()
            .map(|&r| r >= vce.min_redundancy)
            .collect();
        let ratios: Vec<f64> = (0..groups.len())
            .map(|g| {
                let ratio = stats.chi2[g] / stats.redundancy[g];
                if estimable[g] && ratio.is_finite() && ratio > 0.0 {
                    ratio
                } else {
                    1.0
                }
            })
            .collect();
        rounds.push(VceRound {
            round,
            iterations: solution.summary.iterations,
            converged: solution.summary.converged,
            fallback: fell_back.then(|| solution.summary.algorithm.name()),
            chi2: solution.summary.chi2_final,
            scales: scales.clone(),
            ratios: ratios.clone(),
        });
        let settled = ratios.iter().all(|r| (r - 1.0).abs() <= vce.tolerance);
        if settled || round == max_rounds {
            return Ok(NoiseEstimate {
                problem: current,
                solution,
                groups: group_scales(groups, &stats, &scales, &estimable),
                rounds,
                settled,
                seconds: t0.elapsed().as_secs_f64(),
                starts: Vec::new(),
            });
        }
        for (s, r) in scales.iter_mut().zip(&ratios) {
            let f = r
                .powf(RELAXATION)
                .clamp(*ROUND_FACTOR.start(), *ROUND_FACTOR.end());
            *s = (*s * f).clamp(*TOTAL_SCALE.start(), *TOTAL_SCALE.end());
        }
        current = rescaled(problem, groups, &scales);
    }
}
