//! An audit of the loop closures a robust solve accepted, by their leave-one-out residuals.
//!
//! TLS judges a closure by its own residual at the estimate, and a false closure that the estimate has
//! been bent to fit passes: between two poses that the composed odometry happens to place where the false
//! closure says (city10000, a false edge between poses 30.8 m apart that the start placed 3.3 m apart, as
//! the edge claims), both warm starts accept it, and 786 true closures that contradict the bend are
//! rejected instead. Its own residual is small; what gives it away is how much the rest had to move.
//!
//! For an accepted closure with residual `e`, information `W` and predicted covariance `H = J Σ Jᵀ` at the
//! solution ([`super::covariance::predicted_covariances_of_kept`]), the least-squares residual has covariance
//! `W⁻¹ − H`, and
//!
//! ```text
//! d² = eᵀ (W⁻¹ − H)⁻¹ e
//! ```
//!
//! is its deleted residual: the drop in χ² if it were left out, and the χ²_d statistic of the closure
//! against a solution without it (for a linear model exactly). A closure with high leverage (the only
//! thing holding a bend) has `H` close to `W⁻¹`, so a small `e` gives a large `d²`.
//!
//! Files often state their noise several times too loose or too tight (M3500's closures sit at χ² ≈ 0.06
//! per degree of freedom), so `d²` is scaled by the closures' own spread: `t = d² / ŝ` with
//! `ŝ = P90(d²) / χ²_d(0.9)` (the 90th percentile, so heavy tails such as intel's scan matches widen
//! it). A closure is a suspect when
//!
//! - `t` exceeds the χ²_d quantile at `1 − 10⁻³ / n` (n accepted closures: a Gaussian set of n would
//!   show such a value by chance once in a thousand), and
//! - `t` is at least [`BODY_GAP`] times every accepted closure below that quantile (it stands apart from
//!   the body of the distribution, which on real data has longer tails than a Gaussian), and
//! - `t` is at least a [`DOMINANT`]th of the largest `t` (the dominant ones only: closures strained by
//!   the bend it causes are judged again in the next round, after it is gone).
//!
//! `--robust auto` then solves again from that answer with the suspects held as known outliers
//! ([`super::RobustConfig::outliers`]), at most [`MAX_ROUNDS`] times: its warm phase weighs the closures
//! the bend made TLS reject again, and they pull the bend out. Measured on M3500, intel and
//! city10000 with 10 % and 50 % false closures, seeds 1–12 (docs/BENCHMARKS.md): every false closure
//! that TLS accepted had `t` ≥ 92, no true closure of a correct solution was a suspect (largest true `t`:
//! 15 on M3500, 22 on city10000, 47 on intel). Unseen seeds up to 100 showed false closures at 2.5–2.8×
//! the body (intel 50 % seed 22, M3500 50 % seed 50), which the audit now holds out too; those below
//! it (intel's at 1.3–1.7×, where its true tail reaches 1.5×) it cannot tell from the true ones.

use super::covariance::{
    predicted_covariances_from_answer, predicted_covariances_in, predicted_covariances_of_kept,
};
use super::linear_system::LinearSystem;
use super::{RobustConfig, Solution, SolveError};
use crate::factors::Information;
use crate::graph::{Problem, Values};
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// A suspect of the audit at the answer stands at least this many times above every accepted closure
/// that is not beyond the quantile. Measured at the answers of the corrupted M3500, intel and city10000
/// files: the largest true closure of a correct solution stands 1.0× the body on M3500 and city10000 and
/// 1.5× on intel (t = 46.6 against 31.0: its scan matches' long tail); a false closure that bent intel's
/// map by 0.098 m (50 %, `corrupt --seed 22`) stood 2.76× above it, under the 3× this used to be.
pub const BODY_GAP: f64 = 2.5;

/// A lone suspect mid-way ([`lone_suspect`]) stands at least this many times above the body and above
/// every other accepted closure: there the closures a bend strains stand out too (true ones up to 6× the
/// body on city10000 with 10 % false closures, seed 8, twelve warm steps in).
pub const GAP: f64 = 3.0;

/// The audit at the answer holds out only the suspects within this factor of the worst one: the closures
/// a bend strains stand out with it and are judged again once it is gone. Measured on the corrupted
/// files: a true closure strained by a false one stood at 0.22 of it (M3500 10 %, seed 44; at a tenth, as
/// this was until 2026-12-24, it was held out for good), two false closures of one answer at 0.80 of each
/// other (M3500 50 %, seed 44).
pub const DOMINANT: f64 = 3.0;

/// How many times `--robust auto` solves again with new suspects held out.
pub const MAX_ROUNDS: usize = 3;

/// Family-wise false-alarm rate of the quantile test over all accepted closures.
const ALPHA: f64 = 1e-3;

/// One accepted loop closure the audit held out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Suspect {
    /// Index among the problem's factors.
    pub factor: usize,
    /// File and line it was read from, where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place: Option<String>,
    /// Its deleted residual `d²` at the solution that accepted it.
    pub d2: f64,
    /// `d²` over the closures' spread `ŝ`.
    pub scaled: f64,
    /// The quantile `t` had to exceed.
    pub threshold: f64,
    /// Which audit round found it (1 for the first).
    pub round: usize,
    /// Set when a start still creeping found it ([`lone_suspect`]; in its warm phase,
    /// [`super::gnc::CREEP_ITERATIONS`], or its TLS phase, [`super::gnc::TLS_CREEP_ITERATIONS`]): the
    /// iteration of that start at which it was dropped. The start then went on without it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iteration: Option<usize>,
}

/// The accepted loop closures of `solution` (weight ≥ 0.5, not declared known inliers or outliers)
/// that stand out by their deleted residual, worst first. Errors: the marginals could not be computed
/// (see [`predicted_covariances_of_kept`]).
///
/// With `sys`, the solve's own system (factorized in place), the marginals are taken there, without a new
/// analysis ([`predicted_covariances_in`]).
pub fn suspects(
    problem: &Problem,
    solution: &Solution,
    robust: &RobustConfig,
    round: usize,
    sys: Option<&mut LinearSystem>,
) -> Result<Vec<Suspect>, SolveError> {
    let Some(weights) = solution.weights.as_deref() else {
        return Ok(Vec::new());
    };
    let Some(scores) = scores(problem, &solution.values, weights, robust, sys)? else {
        return Ok(Vec::new());
    };
    let mut out: Vec<Suspect> = scores
        .at_answer()
        .map(|(k, d2, t)| scores.suspect(problem, k, d2, t, round, None))
        .collect();
    out.sort_by(|a, b| b.scaled.total_cmp(&a.scaled));
    Ok(out)
}

/// The audit of an estimate the solve has not converged to (a start still creeping after
/// [`super::gnc::CREEP_ITERATIONS`] warm or [`super::gnc::TLS_CREEP_ITERATIONS`] TLS steps): the one accepted closure that is a suspect by [`suspects`]' tests
/// and stands [`GAP`] times above every other accepted closure, if there is one. Mid-way the closures
/// that the bend strains stand out too (city10000 with 10 % false closures, seed 7, twelve iterations
/// in: the false closure at 739 times the spread, a true one at 76), so only a lone culprit is named.
/// `weights` are each factor's weights at `values`; `iteration` is recorded in the suspect. With `sys`, the
/// solve's own system stored in place, the marginals come from it (linearized at `values` under `weights`
/// and factorized there: no new analysis or allocation of `L`; the caller linearizes it again before its
/// next step).
pub fn lone_suspect(
    problem: &Problem,
    values: &Values,
    weights: &[f64],
    robust: &RobustConfig,
    (round, iteration): (usize, usize),
    sys: Option<&mut LinearSystem>,
) -> Result<Option<Suspect>, SolveError> {
    let Some(scores) = scores(problem, values, weights, robust, sys)? else {
        return Ok(None);
    };
    Ok(scores
        .lone()
        .map(|(k, d2, t)| scores.suspect(problem, k, d2, t, round, Some(iteration))))
}

/// The accepted closures' deleted residuals, scaled by their spread.
struct Scores {
    /// Each accepted closure's factor, `d²` and `t = d² / ŝ`.
    closures: Vec<(usize, f64, f64)>,
    /// The χ²_d quantile at `1 − α / n`.
    threshold: f64,
    /// The largest `t` not beyond the quantile.
    body: f64,
    /// The largest `t`.
    worst: f64,
}

impl Scores {
    /// Beyond the quantile, and `gap` times above the body of the distribution.
    fn stands_out(&self, t: f64, gap: f64) -> bool {
        t > self.threshold && t >= gap * self.body
    }

    /// The suspects at an answer, `(factor, d², t)`: each closure that stands out by [`BODY_GAP`] and is
    /// within a [`DOMINANT`]th of the worst.
    fn at_answer(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        self.closures
            .iter()
            .copied()
            .filter(|&(_, _, t)| self.stands_out(t, BODY_GAP) && t >= self.worst / DOMINANT)
    }

    /// The largest closure's `(factor, d², t)` when it stands out by [`GAP`] and is [`GAP`] times every
    /// other.
    fn lone(&self) -> Option<(usize, f64, f64)> {
        let mut by_t = self.closures.clone();
        by_t.sort_by(|a, b| b.2.total_cmp(&a.2));
        let first = *by_t.first()?;
        let second = by_t.get(1).map_or(0.0, |c| c.2);
        (self.stands_out(first.2, GAP) && first.2 >= GAP * second).then_some(first)
    }

    fn suspect(
        &self,
        problem: &Problem,
        factor: usize,
        d2: f64,
        scaled: f64,
        round: usize,
        iteration: Option<usize>,
    ) -> Suspect {
        Suspect {
            factor,
            place: problem.factor_place(factor),
            d2,
            scaled,
            threshold: self.threshold,
            round,
            iteration,
        }
    }
}

/// The scores of the loop closures accepted at `values` (`weights` ≥ 0.5, not declared known inliers or
/// outliers); `None` when there are too few to know their spread.
fn scores(
    problem: &Problem,
    values: &Values,
    weights: &[f64],
    robust: &RobustConfig,
    sys: Option<&mut LinearSystem>,
) -> Result<Option<Scores>, SolveError> {
    let accepted: Vec<usize> = (0..problem.factors.len())
        .filter(|&k| {
            problem.factors[k].is_loop_closure()
                && weights[k] >= 0.5
                && !robust.is_known_inlier(k)
                && !robust.is_known_outlier(k)
        })
        .collect();
    if accepted.len() < 10 {
        return Ok(None);
    }
    let in_place = sys.and_then(|sys| {
        predicted_covariances_from_answer(sys, problem, values)
            .or_else(|| predicted_covariances_in(sys, problem, values, weights, &accepted))
    });
    let h = match in_place {
        Some(h) => h?,
        None => predicted_covariances_of_kept(problem, values, weights)?,
    };
    let d2: Vec<(usize, usize, f64)> = accepted
        .iter()
        .filter_map(|&k| {
            let f = &problem.factors[k];
            let lin = f.linearize(values);
            let h = h[k].as_ref()?;
            deleted_residual(&lin.e, f.information(), h).map(|d| (k, lin.dim, d))
        })
        .collect();
    let dim = d2.first().map_or(3, |&(_, d, _)| d);
    let Ok(chi2) = ChiSquared::new(dim as f64) else {
        return Ok(None);
    };
    let mut sorted: Vec<f64> = d2.iter().map(|&(_, _, d)| d).collect();
    sorted.sort_by(f64::total_cmp);
    let Some(&p90) = sorted.get(sorted.len() * 9 / 10) else {
        return Ok(None);
    };
    let spread = p90 / chi2.inverse_cdf(0.9);
    if !(spread > 0.0 && spread.is_finite()) {
        return Ok(None);
    }
    let threshold = chi2.inverse_cdf(1.0 - ALPHA / d2.len() as f64);
    let body = sorted
        .iter()
        .map(|d| d / spread)
        .filter(|&t| t <= threshold)
        .fold(0.0, f64::max);
    let worst = sorted.last().map_or(0.0, |d| d / spread);
    let closures = d2.iter().map(|&(k, _, d)| (k, d, d / spread)).collect();
    Ok(Some(Scores {
        closures,
        threshold,
        body,
        worst,
    }))
}

/// `eᵀ (W⁻¹ − H)⁻¹ e` over the first `dim` entries; `None` when `W⁻¹ − H` is not positive definite
/// (a closure with no redundancy at all: nothing else measures what it measures).
fn deleted_residual(e: &[f64; 3], w: &Information, h: &[[f64; 3]; 3]) -> Option<f64> {
    let cov = w.inverse();
    let mut s = [[0.0; 3]; 3];
    for i in 0..w.dim {
        for j in 0..w.dim {
            s[i][j] = cov[i][j] - h[i][j];
        }
    }
    let d2 = Information::from_covariance(w.dim, s).ok()?.mahalanobis2(e);
    (d2.is_finite() && d2 >= 0.0).then_some(d2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scores(t: &[f64]) -> Scores {
        let threshold = 35.0;
        let body = t
            .iter()
            .copied()
            .filter(|&t| t <= threshold)
            .fold(0.0, f64::max);
        Scores {
            closures: t
                .iter()
                .enumerate()
                .map(|(k, &t)| (k, t / 20.0, t))
                .collect(),
            threshold,
            body,
            worst: t.iter().copied().fold(0.0, f64::max),
        }
    }

    #[test]
    fn a_lone_suspect_stands_out_alone() {
        // city10000, 10 % false closures, seed 7, after twelve warm iterations: the false closure at
        // 768 times the spread, the next (a true one strained by the bend) at 76.
        assert_eq!(
            scores(&[22.0, 768.0, 51.0, 76.0]).lone().map(|c| c.0),
            Some(1)
        );
        // The other start at the same point: a true closure first, at only twice the next.
        assert_eq!(scores(&[156.0, 77.0, 54.0, 35.2]).lone(), None);
        // Alone but within the body of the distribution (3 × 30 > 80).
        assert_eq!(scores(&[80.0, 30.0, 20.0]).lone(), None);
        // Not beyond the quantile.
        assert_eq!(scores(&[34.0, 2.0, 1.0]).lone(), None);
        assert_eq!(scores(&[]).lone(), None);
    }

    #[test]
    fn a_suspect_at_the_answer_stands_above_the_body() {
        let at_answer = |t: &[f64]| -> Vec<usize> { scores(t).at_answer().map(|c| c.0).collect() };
        // intel with half its closures false (`corrupt --seed 22`), at the answer: the false closure
        // at 85.2, the long tail of true scan matches up to 46.5, the body at 30.9 (below the quantile).
        assert_eq!(at_answer(&[30.9, 85.2, 46.5, 28.8, 12.0]), vec![1]);
        // A correct answer of the same file: its tail alone is no suspect.
        assert!(at_answer(&[30.9, 46.5, 28.8, 12.0]).is_empty());
        // Above the quantile but within 2.5 × the body.
        assert!(at_answer(&[30.9, 77.0, 12.0]).is_empty());
        // Two bends: each stands out and is within a third of the worst (M3500 50 %, seed 44: 270.5 and
        // 215.8). One below a third is left for the next round: M3500 10 %, seed 44, a true closure at
        // 48.5 strained by the false one at 217.8, body 14.9.
        assert_eq!(at_answer(&[14.9, 270.5, 215.8, 10.0]), vec![1, 2]);
        assert_eq!(at_answer(&[14.9, 217.8, 48.5, 10.0]), vec![1]);
    }

    #[test]
    fn deleted_residual_grows_with_leverage() {
        // One scalar measurement with noise variance 1 and residual 0.5: at leverage h the deleted
        // residual is e² / (1 − h), as in linear regression.
        let w = Information::scalar(1.0).unwrap();
        let e = [0.5, 0.0, 0.0];
        for h in [0.0, 0.5, 0.9, 0.99] {
            let hh = [[h, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
            let d2 = deleted_residual(&e, &w, &hh).unwrap();
            assert!((d2 - 0.25 / (1.0 - h)).abs() < 1e-12, "{h}: {d2}");
        }
        let none = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        assert!(deleted_residual(&e, &w, &none).is_none());
    }
}
