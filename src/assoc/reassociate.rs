//! A second chance for rejected sightings. A robust solve switches off a sighting whose landmark id is wrong
//! (a wrong association), which loses its information; and TLS judges a sighting by `eᵀQ⁻¹e` at an estimate
//! its own absence has pulled away, so now and then it rejects a true one too. Here each rejected sighting
//! is tried against every landmark, its own included, and the problem is solved again.
//!
//! At the robust solution, with the rejected factors left out of Ω, sighting `z` of pose `x` is compared
//! with each landmark `m` by its innovation distance ([`super::innovation`], [`super::distance2`])
//!
//! ```text
//! d²(m) = eᵀ S⁻¹ e,   e = h(x, m) − z,   S = Jx Σx Jxᵀ + Jm Σm Jmᵀ + Q
//! ```
//!
//! (`Σx`, `Σm` the marginals by selected inversion, the pose–landmark cross-covariance left out as in the
//! front end): a leave-one-out predictive test, as the marginals do not contain the sighting. When exactly
//! one landmark has `d² ≤` χ²₂ at [`ReassociateOptions::gate`]:
//! - another landmark, that the pose does not already see through an inlier sighting (one scan sees a
//!   landmark once): the sighting **moves** there, and the second solve judges it again like any sighting;
//!   one it rejects again goes back to its file's landmark (its weight of about 0 leaves the estimate as it
//!   is). Two moves of one pose onto one landmark keep the nearer.
//! - its own landmark: it is consistent with the rest once their uncertainty is counted, so it is
//!   **restored** as a known inlier ([`crate::solve::RobustConfig::inliers`]) for the second solve.
//!
//! When no landmark is within that gate, the sighting's own landmark is tried once more against the gate
//! of a test over all `n` sightings that place a landmark, χ²₂ at `1 −` [`ReassociateOptions::restore_risk`]`/n`
//! (a Bonferroni bound: the chance that any true sighting of the file lies beyond it): among 1 584 true
//! sightings about sixteen lie beyond χ²₂(0.99) = 9.2 and one beyond 14, and TLS rejects some of them. If no
//! other landmark is within that wider gate either, it is restored. On lab2 seed 43 the true sighting of
//! landmark 44 from pose 0 (`d²` 14.6 to it, 683 to the next) was rejected for good, and without it the
//! map turned 7.5 mrad about the first pose, twice the clean run's position MAE.
//!
//! `S` leaves out the pose–landmark cross-covariance `Σxm`, as the front end does. Where a pose and the
//! landmarks near it are uncertain together but well placed relative to each other (far from the anchor,
//! or under an odometry noise stated too loose), that makes `S` too large, and several landmarks come
//! within the gate. Such an ambiguous sighting is tried once more with the full
//! `S + Jx Σxm Jmᵀ + (Jx Σxm Jmᵀ)ᵀ` (`Σxm` from two solves per landmark,
//! [`JointCovariance::cross`]) against the landmarks within twice the wide gate (the exact distance is at
//! least half the other, since `J Σ Jᵀ ≤ 2 (Jx Σx Jxᵀ + Jm Σm Jmᵀ)`), and goes to the one left within the
//! gate. lab3 with its default noise (odometry ten times too loose), 5 % wrong ids, seeds 1–30: 469 of 956
//! stayed rejected, now none. The exact test is kept to the ambiguous sightings: taken for every sighting
//! it put true sightings of UTIAS MRCLAM1 beyond the gate (a real map's errors that the stated noise does
//! not cover) and its ATE went from 0.074 to 0.199 m. Above [`CROSS_MAX_LANDMARKS`] candidate landmarks
//! (dlr: 567) the ambiguous sightings stay rejected.
//!
//! An ambiguous sighting (two landmarks within the gate) or one that no landmark explains stays rejected: a
//! wrong move would be a new outlier, a missed one only loses one measurement. The second solve uses the
//! same options, from the robust solution. Only sightings that place a landmark by themselves are tried
//! (range-bearing and point sightings): a range or a bearing alone is compatible with too many landmarks
//! to single one out.

use super::dense::{M2, M3, add2, chi2_quantile, mahalanobis2, sandwich23};
use super::{distance2, innovation};
use crate::factors::Var;
use crate::graph::Problem;
use crate::solve::covariance::JointCovariance;
use crate::solve::gnc::tls_objective;
use crate::solve::robust::REJECTED;
use crate::solve::{self, Options, Solution, SolveError};
use serde::Serialize;
use std::collections::HashSet;
use std::time::Instant;

/// Settings of [`reassociate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReassociateOptions {
    /// A landmark explains a sighting when its innovation distance is within χ²₂ at this probability.
    pub gate: f64,
    /// A sighting no landmark explains goes back to its own landmark when its distance there is within
    /// χ²₂ at `1 − restore_risk / n` (`n` sightings that place a landmark) and no other landmark's is.
    pub restore_risk: f64,
}

impl Default for ReassociateOptions {
    fn default() -> Self {
        Self {
            gate: 0.99,
            restore_risk: 0.01,
        }
    }
}

/// One rejected sighting given to another landmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reassignment {
    /// Index among the problem's factors.
    pub factor: usize,
    /// File and line it was read from, where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place: Option<String>,
    /// The file id of the sighting's pose.
    pub pose: i64,
    /// The file id of the landmark the file gave it.
    pub from: i64,
    /// The file id of the landmark it was moved to.
    pub to: i64,
    /// Its innovation distance `eᵀS⁻¹e` to that landmark at the robust solution.
    pub d2: f64,
    /// `to == from`: its own landmark is the one that explains it once the marginals are counted (the
    /// leave-one-out test above; TLS judged it by its `Q` alone, at an estimate pulled away by its absence),
    /// so it is put back as a known inlier.
    pub restored: bool,
    /// Whether the solve after the move kept it (weight ≥ the rejection threshold); if not, it went back to
    /// `from`.
    pub kept: bool,
}

/// The outcome of [`reassociate`] when a sighting moved.
#[derive(Debug, Clone)]
pub struct Reassociated {
    /// The problem with the kept moves written in (`initial`: the robust solution it was solved from).
    pub problem: Problem,
    /// Its solve as the robust one's continuation ([`solve::continued`]: χ² jumps at the boundary, where
    /// the moved sightings come in).
    pub solution: Solution,
    /// Every move tried, in factor order.
    pub moves: Vec<Reassignment>,
    /// Time taken: marginals, distances and the second solve (s).
    pub seconds: f64,
}

/// The landmark index of a sighting that places a landmark by itself.
fn landmark_of(problem: &Problem, k: usize) -> Option<(usize, usize)> {
    let f = &problem.factors[k];
    if !crate::sighting::Sighting::is_sighting(f) {
        return None;
    }
    match *f.vars() {
        [Var::Pose(i), Var::Landmark(j)] => Some((i, j)),
        _ => None,
    }
}

/// A rejected sighting (factor `factor` of pose `pose`, landmark `from`) and the one landmark `to` within
/// the gate, at innovation distance `d2` (`to == from`: its own).
#[derive(Debug, Clone, Copy)]
struct Move {
    factor: usize,
    pose: usize,
    from: usize,
    to: usize,
    d2: f64,
}

/// A rejected sighting (factor `factor` of pose `pose`, landmark `from`; the pose's marginal `sx`) and,
/// where two or more landmarks are within the gate, the landmarks that may be within it once the
/// cross-covariance is counted.
struct Ambiguous {
    factor: usize,
    pose: usize,
    from: usize,
    sx: M3,
    candidates: Vec<usize>,
}

/// The most candidate landmarks whose columns of `Σ` are taken for the ambiguous sightings (two solves
/// each, about a factorization's cost per ten on Victoria Park); beyond it the ambiguous sightings stay
/// rejected (dlr: 567, a third of a second for nothing the rest would notice).
pub const CROSS_MAX_LANDMARKS: usize = 128;

/// `eᵀ S⁻¹ e` of sighting `f` against landmark `j`, with the joint covariance of its pose and the landmark:
/// `S = Jx Σx Jxᵀ + Jm Σm Jmᵀ + Jx Σxm Jmᵀ + (Jx Σxm Jmᵀ)ᵀ + Q`.
fn joint_distance2(
    f: &crate::factors::Factor,
    j: usize,
    values: &crate::graph::Values,
    (sx, sm, sxm): (&M3, &M2, &[[f64; 2]; 3]),
) -> f64 {
    let inn = innovation(f, j, values, sm);
    let mut g = f.clone();
    let pose = g.vars()[0].index();
    g.set_vars(&[pose, j]);
    let jm = g.linearize(values).jac[1];
    let mut s = add2(&sandwich23(&inn.jx, sx), &inn.r);
    // Jx Σxm Jmᵀ, added with its transpose.
    for a in 0..2 {
        for b in 0..2 {
            let mut v = 0.0;
            for k in 0..3 {
                for l in 0..2 {
                    v += inn.jx[a][k] * sxm[k][l] * jm[b][l];
                }
            }
            s[a][b] += v;
            s[b][a] += v;
        }
    }
    mahalanobis2(inn.e, &s)
}

/// The moves of the rejected sightings at `values` (module documentation); empty where the marginals
/// cannot be computed.
fn find_moves(
    problem: &Problem,
    values: &crate::graph::Values,
    weights: &[f64],
    opts: &ReassociateOptions,
) -> Vec<Move> {
    let rejected: Vec<(usize, usize, usize)> = (0..problem.factors.len())
        .filter(|&k| weights[k] < REJECTED)
        .filter_map(|k| landmark_of(problem, k).map(|(i, j)| (k, i, j)))
        .collect();
    let m = problem.num_landmarks();
    if rejected.is_empty() || m < 2 {
        return Vec::new();
    }
    let which: Vec<Var> = rejected
        .iter()
        .map(|&(_, i, _)| Var::Pose(i))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .chain((0..m).map(Var::Landmark))
        .collect();
    let Ok(mut joint) = JointCovariance::new(problem, values, &which, Some(weights)) else {
        return Vec::new();
    };
    let gate = chi2_quantile(2, opts.gate);
    let sightings = (0..problem.factors.len())
        .filter(|&k| landmark_of(problem, k).is_some())
        .count();
    let unknown: M2 = [[f64::INFINITY, 0.0], [0.0, f64::INFINITY]];
    let test = Test {
        problem,
        values,
        gate,
        wide: chi2_quantile(2, 1.0 - opts.restore_risk / sightings as f64).max(gate),
        cov: (0..m)
            .map(|j| joint.marginals.landmark(j).unwrap_or(unknown))
            .collect(),
        // Which landmarks each pose already sees through an inlier sighting.
        seen: (0..problem.factors.len())
            .filter(|&k| weights[k] >= REJECTED)
            .filter_map(|k| landmark_of(problem, k))
            .collect(),
    };
    let mut moves = Vec::new();
    // Sightings with two or more landmarks within the gate, for the test with the cross-covariance.
    let mut ambiguous: Vec<Ambiguous> = Vec::new();
    for &(k, i, from) in &rejected {
        let Some(sx) = joint.marginals.pose(i) else {
            continue;
        };
        let f = &problem.factors[k];
        let d2: Vec<f64> = (0..m)
            .map(|j| distance2(&innovation(f, j, values, &test.cov[j]), &sx))
            .collect();
        let near: Vec<(usize, f64)> = (0..m)
            .filter(|&j| d2[j] <= test.wide)
            .map(|j| (j, d2[j]))
            .collect();
        let mut within = near.iter().filter(|&&(_, d2)| d2 <= gate);
        let sighting = Ambiguous {
            factor: k,
            pose: i,
            from,
            sx,
            candidates: Vec::new(),
        };
        match (within.next(), within.next(), near.as_slice()) {
            (Some(&(to, d2)), None, _) => moves.extend(test.move_to(&sighting, to, d2)),
            // None within the gate: its own landmark alone within the wide one restores it.
            (None, _, &[(own, d2)]) if own == from => {
                moves.extend(test.move_to(&sighting, own, d2))
            }
            (Some(_), Some(_), _) => ambiguous.push(Ambiguous {
                candidates: (0..m).filter(|&j| d2[j] <= 2.0 * test.wide).collect(),
                ..sighting
            }),
            _ => {}
        }
    }
    moves.extend(test.settle(&mut joint, &ambiguous));
    keep_nearer(moves)
}

/// What a rejected sighting is judged by ([`find_moves`]).
struct Test<'a> {
    problem: &'a Problem,
    values: &'a crate::graph::Values,
    /// χ²₂ at [`ReassociateOptions::gate`], and the wide gate.
    gate: f64,
    wide: f64,
    /// Each landmark's marginal.
    cov: Vec<M2>,
    /// The (pose, landmark) pairs of the inlier sightings.
    seen: HashSet<(usize, usize)>,
}

impl Test<'_> {
    /// The move of `s` to landmark `to` (at distance `d2`), unless its pose already sees `to` through
    /// an inlier sighting (one scan sees a landmark once).
    fn move_to(&self, s: &Ambiguous, to: usize, d2: f64) -> Option<Move> {
        (to == s.from || !self.seen.contains(&(s.pose, to))).then_some(Move {
            factor: s.factor,
            pose: s.pose,
            from: s.from,
            to,
            d2,
        })
    }

    /// The ambiguous sightings judged again with the pose–landmark cross-covariance: each moves to the one
    /// landmark then within the gate. None above [`CROSS_MAX_LANDMARKS`] candidate landmarks.
    fn settle(&self, joint: &mut JointCovariance, ambiguous: &[Ambiguous]) -> Vec<Move> {
        let pairs: Vec<(usize, usize)> = ambiguous
            .iter()
            .flat_map(|a| a.candidates.iter().map(move |&j| (a.pose, j)))
            .collect();
        let columns = pairs
            .iter()
            .map(|&(_, j)| j)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        if pairs.is_empty() || columns > CROSS_MAX_LANDMARKS {
            return Vec::new();
        }
        let Ok(cross) = joint.cross(self.problem, &pairs) else {
            return Vec::new();
        };
        let mut cross = cross.iter();
        let mut moves = Vec::new();
        for a in ambiguous {
            let f = &self.problem.factors[a.factor];
            let within: Vec<(usize, f64)> = a
                .candidates
                .iter()
                .zip(cross.by_ref())
                .map(|(&j, sxm)| {
                    let s = (&a.sx, &self.cov[j], sxm);
                    (j, joint_distance2(f, j, self.values, s))
                })
                .filter(|&(_, d2)| d2 <= self.gate)
                .collect();
            if let [(to, d2)] = within[..] {
                moves.extend(self.move_to(a, to, d2));
            }
        }
        moves
    }
}

/// Two moves of one pose onto one landmark: the nearer stays.
fn keep_nearer(mut moves: Vec<Move>) -> Vec<Move> {
    let mut best: std::collections::HashMap<(usize, usize), (f64, usize)> = Default::default();
    for mv in &moves {
        let e = best.entry((mv.pose, mv.to)).or_insert((mv.d2, mv.factor));
        if mv.d2 < e.0 || (mv.d2 == e.0 && mv.factor < e.1) {
            *e = (mv.d2, mv.factor);
        }
    }
    moves.retain(|mv| best[&(mv.pose, mv.to)].1 == mv.factor);
    moves
}

/// Try the rejected sightings of a robust `solution` of `problem` against the other landmarks (see the
/// module documentation). `Ok(None)`: no sighting was rejected, none had a single explaining landmark,
/// the marginals at the solution could not be computed, or the second solve ended with a higher TLS
/// objective than the first (the first is then the answer).
pub fn reassociate(
    problem: &Problem,
    solution: &Solution,
    options: &Options,
    opts: &ReassociateOptions,
) -> Result<Option<Reassociated>, SolveError> {
    let t0 = Instant::now();
    let Some(weights) = solution.weights.as_deref() else {
        return Ok(None);
    };
    let values = &solution.values;
    let moves = find_moves(problem, values, weights, opts);
    if moves.is_empty() {
        return Ok(None);
    }
    let mut moved = problem.clone();
    let mut options = options.clone();
    for mv in &moves {
        if mv.to == mv.from {
            options.robust.inliers.push(mv.factor);
        } else {
            moved.factors[mv.factor].set_vars(&[mv.pose, mv.to]);
        }
    }
    options.robust.inliers.sort_unstable();
    options.robust.inliers.dedup();
    moved.initial = values.clone();
    // From the answer: the relaxation is no second start here.
    options.robust.relaxed_start = false;
    let second = solve::solve(&moved, &options)?;
    // The second solve starts where the first ended and only adds sightings the rest explains, so by the
    // TLS objective (the restored sightings counted in full at both ends) it can only gain; a robust
    // re-solve that wanders into a worse basin is not kept.
    let gnc = options.robust.gnc.unwrap_or_default();
    let before = tls_objective(problem, &gnc, &options.robust.inliers, values);
    let after_objective = tls_objective(&moved, &gnc, &options.robust.inliers, &second.values);
    if after_objective > before * (1.0 + 1e-9) {
        return Ok(None);
    }
    let again = solve::continued(solution.clone(), second);
    let after = again.weights.as_deref().unwrap_or(&[]);
    let mut report = Vec::with_capacity(moves.len());
    for mv in &moves {
        let kept = after.get(mv.factor).is_some_and(|&w| w >= REJECTED);
        if !kept {
            moved.factors[mv.factor].set_vars(&[mv.pose, mv.from]);
        }
        report.push(Reassignment {
            factor: mv.factor,
            place: problem.factor_place(mv.factor),
            pose: problem.file_id(Var::Pose(mv.pose)),
            from: problem.file_id(Var::Landmark(mv.from)),
            to: problem.file_id(Var::Landmark(mv.to)),
            d2: mv.d2,
            restored: mv.to == mv.from,
            kept,
        });
    }
    Ok(Some(Reassociated {
        problem: moved,
        solution: again,
        moves: report,
        seconds: t0.elapsed().as_secs_f64(),
    }))
}
