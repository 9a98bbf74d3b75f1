//! The chordal relaxation under graduated non-convexity: a start that false loop closures do not bend.
//!
//! The plain relaxation ([`super::chordal_poses`]) weighs every loop closure fully, so random false ones
//! bend it, and a robust solve started there rejects true closures by the hundred. Here each of its two
//! linear stages is solved under GNC-TLS (Yang, Antonante, Tzoumas & Carlone, RA-L 2020) over the
//! outlier-prone factors ([`crate::solve::robust::outlier_prone`]), the rest weighing 1:
//!
//! 1. **Headings.** A factor's ratio is `r = Ω_θθ δ² / c̄²` with `δ = θⱼ − θᵢ − Δθ` (wrapped) at the
//!    projected headings and `c̄² = χ²₁(0.999)` (or the user's threshold squared). The first solve weighs
//!    every factor 1 (the plain relaxation, GNC's convex end); then μ starts at `1 / (2 r_max − 1)` and
//!    grows by 1.4 per step, each step one weighted linear solve, until the weights are 0 or 1 and the
//!    set of inliers did not change.
//! 2. **Positions**, with those headings fixed and the factors the first stage rejected left out: the same
//!    schedule on `r = eᵀ W e / c̄²`, `e = tⱼ − tᵢ − Rᵢ t_z` in the world frame, `c̄² = χ²₂(0.999)`,
//!    from μ = 0.1 rather than the convex end (`POSITIONS_FIRST_MU`).
//!
//! Each stage is linear, so a step costs one factorization of a 2 × 2-block system and no linearization.
//! A weight below 10⁻³ counts as 0 and its factor leaves the pattern, so random false edges fill the
//! factor in the convex end's solve only, and each change of the pattern is analysed again (keeping the
//! pattern while 95 % of its entries remained made a 2·10⁴-pose world's relaxation 3× slower: 698 false
//! edges were 2.5 % of the entries and most of the fill). The convex end's solve is costly where the
//! false edges are many, but it is what makes the answer independent of the start: with μ started from
//! the ratios at the start's headings instead, composed odometry over 10⁵ steps (headings radians off)
//! ended 82 m from the truth with 22 137 true closures rejected, against 0.7 m and 121. Why TLS and not
//! Geman-McClure here: GM's weight `(μ/(μ + r))²` is never 0, so every false edge stays in the pattern
//! until μ is near 1. Why μ grows by 1.4 and not faster: doubling it took 995 solves against 1 785 over 30
//! corrupted Manhattan worlds of 10³–10⁴ poses (10, 30 and 50 % false closures, 12 876 in all) and
//! rejected every false closure there too, but on a 2·10⁴-pose world with half its closures false the
//! headings went astray: 1 771 true closures rejected, 9.5 m from the truth, against 18 and 0.43 m.
//!
//! It is a start for odometry composed over a long path, where every closure is far off and the warm
//! kernels of `--robust auto` see none of them (`solve::relaxed`); `--init chordal`
//! takes it under any `--robust` setting.

use super::{Reuse, headings, positions, rot, to_world, xy_block};
use crate::factors::Factor;
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::{Problem, Values};
use crate::solve::SolveError;
use crate::solve::gnc::tls_weight;
use crate::solve::robust::{RobustConfig, outlier_prone};

/// `χ²_d(0.999)` for d = 1 (a heading) and d = 2 (a position).
const CHI2_999: [f64; 2] = [10.828, 13.816];

/// μ's factor per step, Yang et al.'s (see the module's text).
const MU_STEP: f64 = 1.4;

/// Where the positions' schedule starts: TLS's band at μ = 0.1 holds ratios up to 11. The headings have
/// left few false closures by then (23 of 1 705 on a 10⁴-pose world with half its closures false), and the
/// first solve, over every closure they kept, is near the answer. Measured on the 30 worlds of the
/// module's text: 1 309 solves in all against 1 785 from the convex end, 117 true closures dropped
/// against 123, every false one rejected either way (with μ doubling, from μ = 0.3 and 1, 288 and 959
/// true closures dropped against 155 from 0.1).
const POSITIONS_FIRST_MU: f64 = 0.1;

/// A weight below this counts as 0, so that its factor leaves the pattern: in the schedule's first
/// steps every factor far off has a weight near `√(μ/r)`, and random false edges would fill the factor
/// for several steps while adding next to nothing.
const NEGLIGIBLE: f64 = 1e-3;

/// A bound on the steps of one stage: μ from `1/(2 r_max − 1)` past 1 in steps of 1.4 takes
/// `log(2 r_max)/log 1.4` steps, 64 for `r_max = 10⁹`; the schedule ends some 8 steps past μ = 1.
const MAX_STEPS: usize = 100;

/// What the robust relaxation found: the poses, and each factor's final weight (0: rejected in either
/// stage; 1 otherwise).
#[derive(Debug, Clone)]
pub struct RobustRelaxation {
    /// Every pose, headings and positions.
    pub poses: Vec<Pose2>,
    /// Per factor: 1, or 0 where a stage rejected it.
    pub weights: Vec<f64>,
    /// Weighted linear solves over both stages.
    pub solves: usize,
}

/// Whether the robust relaxation has anything to judge: a pose graph (no landmarks, whose sightings it
/// cannot weigh) with loop closures. What `--robust auto` requires before it starts from it.
pub fn relaxation_judges(problem: &Problem) -> bool {
    problem.num_landmarks() == 0 && problem.factors.iter().any(|f| f.is_loop_closure())
}

/// The chordal estimate of every pose with the outlier-prone factors graduated out as above, from (and
/// where nothing constrains a pose, falling back to) `values`. Known inliers of `robust` weigh 1, its
/// known outliers 0; a GNC threshold it sets replaces `c̄`.
pub fn robust_chordal_poses(
    problem: &Problem,
    values: &Values,
    robust: &RobustConfig,
) -> Result<RobustRelaxation, SolveError> {
    problem.validate_values(values)?;
    let threshold = robust.gnc.and_then(|g| g.threshold).map(|c| c * c);
    let prone: Vec<bool> = problem
        .factors
        .iter()
        .enumerate()
        .map(|(k, f)| outlier_prone(f) && !robust.is_known_inlier(k))
        .collect();
    let mut weights: Vec<f64> = (0..problem.factors.len())
        .map(|k| if robust.is_known_outlier(k) { 0.0 } else { 1.0 })
        .collect();
    let mut reuse = Reuse::default();
    let mut solves = 0;

    let c2 = threshold.unwrap_or(CHI2_999[0]);
    let mut theta = Vec::new();
    weights = graduate(&prone, &weights, c2, None, |w| {
        solves += 1;
        theta = headings(problem, values, &mut reuse, w)?;
        Ok(heading_chi2(problem, &theta))
    })?;

    let c2 = threshold.unwrap_or(CHI2_999[1]);
    let mut poses = Vec::new();
    weights = graduate(&prone, &weights, c2, Some(POSITIONS_FIRST_MU), |w| {
        solves += 1;
        poses = positions(problem, values, &theta, &mut reuse, w)?;
        Ok(position_chi2(problem, &poses))
    })?;
    Ok(RobustRelaxation {
        poses,
        weights,
        solves,
    })
}

/// GNC-TLS from the convex end (or, with `first_mu`, from the larger of the convex end's μ and it) over
/// one linear stage. `solve` solves the stage with the given weights
/// and returns each factor's χ² at its solution (NaN: the factor has no part in this stage); `prone`
/// marks the factors GNC may weigh down, and a factor whose weight in `start` is 0 stays out. Returns the
/// final weights, binary, after the last solve was made with them.
fn graduate(
    prone: &[bool],
    start: &[f64],
    c2: f64,
    first_mu: Option<f64>,
    mut solve: impl FnMut(&[f64]) -> Result<Vec<f64>, SolveError>,
) -> Result<Vec<f64>, SolveError> {
    let judged = |k: usize| prone[k] && start[k] > 0.0;
    let ratios = |s: &[f64]| -> Vec<f64> {
        s.iter()
            .enumerate()
            .map(|(k, &s)| {
                if judged(k) && s.is_finite() {
                    s / c2
                } else {
                    f64::NAN
                }
            })
            .collect()
    };
    let mut w = start.to_vec();
    let mut r = ratios(&solve(&w)?);
    let r_max = r
        .iter()
        .copied()
        .filter(|r| !r.is_nan())
        .fold(0.0, f64::max);
    if r_max <= 1.0 {
        return Ok(w);
    }
    let mut mu = (1.0 / (2.0 * r_max - 1.0).max(1e-12)).max(first_mu.unwrap_or(0.0));

    for _ in 0..MAX_STEPS {
        let next: Vec<f64> = (0..w.len())
            .map(|k| match r[k] {
                r if r.is_nan() => w[k],
                r => Some(tls_weight(r, mu))
                    .filter(|&w| w >= NEGLIGIBLE)
                    .unwrap_or(0.0),
            })
            .collect();
        let binary = next.iter().all(|&v| v == 0.0 || v == 1.0);
        let same = next.iter().zip(&w).all(|(a, b)| (*a >= 0.5) == (*b >= 0.5));
        if binary && same {
            break;
        }
        w = next;
        r = ratios(&solve(&w)?);
        mu *= MU_STEP;
    }
    // TLS's limit at the last solution: the inliers are the factors within their threshold.
    let last: Vec<f64> = (0..w.len())
        .map(|k| match r[k] {
            r if r.is_nan() => w[k],
            r if r <= 1.0 => 1.0,
            _ => 0.0,
        })
        .collect();
    if last != w {
        solve(&last)?;
    }
    Ok(last)
}

/// Each factor's heading χ² at the headings `theta` (NaN: no heading part).
fn heading_chi2(problem: &Problem, theta: &[f64]) -> Vec<f64> {
    let rel = |i: usize, j: usize, d: f64, info: f64| {
        let e = normalize_angle(theta[j] - theta[i] - d);
        info * e * e
    };
    let abs = |i: usize, m: f64, info: f64| {
        let e = normalize_angle(theta[i] - m);
        info * e * e
    };
    problem
        .factors
        .iter()
        .map(|f| match f {
            Factor::Between(b) => rel(b.i, b.j, b.measurement().theta, b.information.get(2, 2)),
            Factor::Odometry(o) => rel(o.i, o.j, o.control.dtheta, o.information.get(2, 2)),
            Factor::Gyro(g) => rel(g.i, g.j, g.rate * g.dt, g.information.get(0, 0)),
            Factor::PosePrior(p) => abs(p.pose, p.measurement.theta, p.information.get(2, 2)),
            Factor::Compass(c) => abs(c.pose, c.measurement, c.information.get(0, 0)),
            _ => f64::NAN,
        })
        .collect()
}

/// Each factor's position χ² at `poses`, in the terms of [`positions`] (NaN: no position part).
fn position_chi2(problem: &Problem, poses: &[Pose2]) -> Vec<f64> {
    let quad = |e: [f64; 2], w: [[f64; 2]; 2]| {
        e[0] * (w[0][0] * e[0] + w[0][1] * e[1]) + e[1] * (w[1][0] * e[0] + w[1][1] * e[1])
    };
    problem
        .factors
        .iter()
        .map(|f| match f {
            Factor::Between(b) => {
                let (pi, pj, z) = (&poses[b.i], &poses[b.j], b.measurement());
                let (s, c) = pi.theta.sin_cos();
                let e = [
                    pj.x - pi.x - (c * z.x - s * z.y),
                    pj.y - pi.y - (s * z.x + c * z.y),
                ];
                let a = rot(pi.theta + z.theta);
                quad(e, to_world(&a, &xy_block(&b.information)))
            }
            Factor::Odometry(o) => {
                let (pi, pj) = (&poses[o.i], &poses[o.j]);
                let (s, c) = pi.theta.sin_cos();
                let e = [
                    pj.x - pi.x - o.control.ds * c,
                    pj.y - pi.y - o.control.ds * s,
                ];
                quad(e, xy_block(&o.information))
            }
            Factor::Gps(g) => {
                let p = &poses[g.pose];
                quad(
                    [p.x - g.measurement.x, p.y - g.measurement.y],
                    xy_block(&g.information),
                )
            }
            Factor::PosePrior(p) => {
                let q = &poses[p.pose];
                let w = to_world(&rot(p.measurement.theta), &xy_block(&p.information));
                quad([q.x - p.measurement.x, q.y - p.measurement.y], w)
            }
            _ => f64::NAN,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::corrupt::corrupted_manhattan;
    use crate::sim::manhattan::{ManhattanOptions, manhattan};

    fn rms_position_error(a: &[Pose2], problem: &Problem) -> f64 {
        let truth: Vec<Pose2> = (problem.truth.as_ref().unwrap().poses.iter())
            .map(|t| t.unwrap())
            .collect();
        super::super::tests::rms_position_error(a, &truth)
    }

    /// A long walk started from its composed odometry, with 30 % of its loop closures false: the plain
    /// relaxation is bent by them, the robust one rejects every false closure, keeps nearly every true
    /// one and lands near the truth.
    #[test]
    fn false_closures_do_not_bend_the_robust_relaxation() {
        let (_, c) = corrupted_manhattan(2000, 4, 0.3, 3);
        let p = &c.problem;
        let relaxed = robust_chordal_poses(p, &p.initial, &RobustConfig::default()).unwrap();
        let rejected: Vec<usize> = (0..p.factors.len())
            .filter(|&k| relaxed.weights[k] == 0.0)
            .collect();
        for k in &c.false_factors {
            assert!(rejected.contains(k), "false closure {k} kept");
        }
        let closures = p.factors.iter().filter(|f| f.is_loop_closure()).count();
        let true_rejected = rejected.len() - c.false_factors.len();
        assert!(
            100 * true_rejected < closures - c.false_factors.len(),
            "{true_rejected} true closures rejected"
        );
        assert!(relaxed.weights.iter().all(|&w| w == 0.0 || w == 1.0));
        for (f, w) in p.factors.iter().zip(&relaxed.weights) {
            if !outlier_prone(f) {
                assert_eq!(*w, 1.0);
            }
        }
        let robust = rms_position_error(&relaxed.poses, p);
        let plain = rms_position_error(&super::super::chordal_poses(p, &p.initial).unwrap(), p);
        let odometry = rms_position_error(&p.initial.poses, p);
        assert!(robust < 0.5, "robust relaxation {robust} m from the truth");
        assert!(plain > 5.0 * robust, "plain relaxation {plain} m");
        assert!(odometry > 5.0 * robust, "odometry {odometry} m");
    }

    /// Known outliers stay out and known inliers are never weighed down.
    #[test]
    fn known_inliers_and_outliers_are_kept_as_declared() {
        let (_, c) = corrupted_manhattan(400, ManhattanOptions::default().seed, 0.2, 1);
        let p = &c.problem;
        let closure = (0..p.factors.len())
            .find(|&k| p.factors[k].is_loop_closure() && !c.false_factors.contains(&k))
            .unwrap();
        let declared = RobustConfig {
            inliers: vec![c.false_factors[0]],
            outliers: vec![closure],
            ..RobustConfig::default()
        };
        let relaxed = robust_chordal_poses(p, &p.initial, &declared).unwrap();
        assert_eq!(relaxed.weights[c.false_factors[0]], 1.0);
        assert_eq!(relaxed.weights[closure], 0.0);
        for k in &c.false_factors[1..] {
            assert_eq!(relaxed.weights[*k], 0.0, "false closure {k} kept");
        }
    }

    /// A graph without false closures loses (almost) none: the relaxation's weights are 1 on at least
    /// 99 % of the closures, and its poses are as near the truth as the plain relaxation's.
    #[test]
    fn a_clean_graph_keeps_its_closures() {
        let p = manhattan(&ManhattanOptions {
            poses: 1500,
            seed: 2,
            ..ManhattanOptions::default()
        })
        .unwrap();
        let relaxed = robust_chordal_poses(&p, &p.initial, &RobustConfig::default()).unwrap();
        let closures: Vec<usize> = (0..p.factors.len())
            .filter(|&k| p.factors[k].is_loop_closure())
            .collect();
        let dropped = closures
            .iter()
            .filter(|&&k| relaxed.weights[k] == 0.0)
            .count();
        assert!(
            100 * dropped <= closures.len(),
            "{dropped} of {} dropped",
            closures.len()
        );
        let plain = super::super::chordal_poses(&p, &p.initial).unwrap();
        let (robust, plain) = (
            rms_position_error(&relaxed.poses, &p),
            rms_position_error(&plain, &p),
        );
        assert!(
            robust <= 1.1 * plain + 0.01,
            "{robust} m from the truth, plain {plain} m"
        );
    }
}
