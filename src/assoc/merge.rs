//! After a solve: Thrun's correspondence test, which merges landmarks that are likely one, and the
//! re-assignment of sightings their landmark no longer explains (*Probabilistic Robotics* §11.6,
//! `GraphSLAM_correspondence_test`).
//!
//! For landmarks `j`, `k` the difference `d = m_j − m_k` has covariance `Σ_d = Σ_jj + Σ_kk − Σ_jk − Σ_kj`,
//! read from the joint marginal: `Σ_d = Aᵀ Ω⁻¹ A` with `A` the two columns `+I` at `m_j` and `−I` at `m_k`,
//! two solves with the factorization of `Ω` at the solution. Under "one landmark" `dᵀ Σ_d⁻¹ d` is χ²₂, so
//! the probability of a difference at least this large is `exp(−dᵀΣ_d⁻¹d / 2)`; the pair is merged when that
//! is at least [`super::AssocOptions::merge_threshold`]. Only pairs that pass the same test with the
//! cross-covariance left out (a cheap bound, as nearby landmarks are positively correlated) are solved for,
//! and landmarks seen from the same pose are never merged (one scan does not see one landmark twice).
//! Each landmark takes part in one merge per round, the most likely first.
//!
//! A sighting whose whitened residual `eᵀΩe` at the solution exceeds χ²₂ at
//! [`super::AssocOptions::reassign_gate`] is re-examined with the marginals: it moves to the landmark with
//! the smallest innovation distance when that is within the gate and smaller than its own landmark's; when
//! no landmark, its own included, is within the gate, it becomes a landmark of its own (once per sighting,
//! so a merge that undoes the split is final).

use super::dense::{M2, add2, chi2_quantile, inv2, mahalanobis2};
use super::{AssocError, AssociationReport, distance2, innovation};
use crate::factors::{Factor, LandmarkHint};
use crate::geometry::Point2;
use crate::graph::{Problem, Values};
use crate::sighting::Sightings;
use crate::solve::covariance::Marginals;
use crate::solve::linear_system::{Cholesky, Layout, LinearSystem};
use crate::solve::robust::FactorWeights;
use crate::solve::{self, Options, RobustConfig, Solution};

/// The association being revised.
pub struct State<'a> {
    base: &'a Problem,
    sightings: &'a Sightings,
    landmarks: Vec<Point2>,
    assign: Vec<Option<usize>>,
    split_once: Vec<bool>,
    /// For each merge made, the majority true id on either side (for scoring false merges).
    pub merged: Vec<(Option<i64>, Option<i64>)>,
}

impl<'a> State<'a> {
    /// The front end's result to revise: landmark positions, and each sighting's landmark index in
    /// `landmarks` (`None`: the sighting places no landmark). `assign` has one entry per sighting.
    pub fn new(
        base: &'a Problem,
        sightings: &'a Sightings,
        landmarks: Vec<Point2>,
        assign: Vec<Option<usize>>,
    ) -> Self {
        let n = assign.len();
        Self {
            base,
            sightings,
            landmarks,
            assign,
            split_once: vec![false; n],
            merged: Vec::new(),
        }
    }

    /// The landmark of each sighting (`usize::MAX` for one that places no landmark).
    pub fn assignment(&self) -> Vec<usize> {
        self.assign
            .iter()
            .map(|a| a.unwrap_or(usize::MAX))
            .collect()
    }

    /// The full problem: the base graph, the landmarks and one factor per associated sighting.
    pub fn problem(&self, values: &Values) -> Problem {
        let mut p = self.base.clone();
        let with_sources = p.origin.factors.len() == p.factors.len() && !p.origin.files.is_empty();
        for (s, a) in self.sightings.list.iter().zip(&self.assign) {
            if let Some(j) = a {
                let mut f = s.factor.clone();
                f.set_vars(&[s.pose(), *j]);
                p.factors.push(f);
                if with_sources {
                    p.origin.factors.push(s.source);
                }
            }
        }
        p.initial = Values {
            poses: values.poses.clone(),
            landmarks: self.landmarks.clone(),
            biases: values.biases.clone(),
        };
        p.landmark_ids = (0..self.landmarks.len() as i64).collect();
        p.origin.landmarks.clear();
        p
    }

    /// Landmarks without sightings leave; the others are renumbered in order.
    fn compact(&mut self) {
        let mut used = vec![false; self.landmarks.len()];
        for j in self.assign.iter().flatten() {
            used[*j] = true;
        }
        let mut map = vec![usize::MAX; self.landmarks.len()];
        let mut kept = Vec::new();
        for (j, l) in self.landmarks.iter().enumerate() {
            if used[j] {
                map[j] = kept.len();
                kept.push(*l);
            }
        }
        self.landmarks = kept;
        for a in self.assign.iter_mut().flatten() {
            *a = map[*a];
        }
    }

    /// The poses each landmark is seen from, sorted.
    fn seen_from(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.landmarks.len()];
        for (s, a) in self.sightings.list.iter().zip(&self.assign) {
            if let Some(j) = a {
                out[*j].push(s.pose());
            }
        }
        for v in &mut out {
            v.sort_unstable();
            v.dedup();
        }
        out
    }
}

fn share_a_pose(a: &[usize], b: &[usize]) -> bool {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Equal => return true,
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
        }
    }
    false
}

/// Solve, test, revise, repeat ([`super::AssocOptions::max_rounds`] full solves at most). Returns the last
/// problem with its solution.
pub fn revise(
    state: &mut State,
    start: Values,
    opts: &super::AssocOptions,
    options: &Options,
    report: &mut AssociationReport,
) -> Result<(Problem, Solution), AssocError> {
    state.compact();
    let mut values = start;
    let mut round = 0;
    let mut last_good: Option<(Problem, Solution, Vec<Option<usize>>)> = None;
    loop {
        let problem = state.problem(&values);
        let solution = match (solve::solve(&problem, options), last_good.take()) {
            (Ok(s), _) => s,
            (Err(e), None) => return Err(e.into()),
            // A revision the solver cannot take (e.g. a landmark left weakly held): keep the last good one.
            (Err(_), Some((p, s, assign))) => {
                state.assign = assign;
                report.revisions_undone += 1;
                return Ok((p, s));
            }
        };
        round += 1;
        report.rounds = round;
        if round >= opts.max_rounds.max(1) {
            return Ok((problem, solution));
        }
        let Ok(marg) = Marginals::all(&problem, &solution.values, None) else {
            return Ok((problem, solution));
        };
        last_good = Some((problem.clone(), solution.clone(), state.assign.clone()));
        state.landmarks = solution.values.landmarks.clone();
        let merges = merge_pairs(state, &problem, &solution.values, &marg, opts)?;
        report.merges += merges;
        // Sightings are re-examined only at a solution of the current landmarks: after merges, solve first.
        let (moved, split) = if merges == 0 {
            reassign(state, &solution.values, &marg, opts)
        } else {
            (0, 0)
        };
        report.reassignments += moved + split;
        report.splits += split;
        if merges + moved + split == 0 {
            return Ok((problem, solution));
        }
        state.compact();
        values = solution.values;
    }
}

/// The majority true id of each landmark's sightings, where known.
fn majority(state: &State) -> Vec<Option<i64>> {
    super::score::labels(state.sightings, &state.assignment(), state.landmarks.len())
}

/// Thrun's test over the likely pairs; merges them. Returns how many were merged.
fn merge_pairs(
    state: &mut State,
    problem: &Problem,
    values: &Values,
    marg: &Marginals,
    opts: &super::AssocOptions,
) -> Result<usize, AssocError> {
    let q = -2.0 * opts.merge_threshold.clamp(1e-300, 1.0).ln();
    let m = state.landmarks.len();
    let cov: Vec<M2> = (0..m)
        .map(|j| {
            marg.landmark(j)
                .unwrap_or([[f64::INFINITY, 0.0], [0.0, f64::INFINITY]])
        })
        .collect();
    let seen = state.seen_from();
    let mut likely = Vec::new();
    for j in 0..m {
        for k in j + 1..m {
            let d = [
                state.landmarks[j].x - state.landmarks[k].x,
                state.landmarks[j].y - state.landmarks[k].y,
            ];
            if mahalanobis2(d, &add2(&cov[j], &cov[k])) <= q && !share_a_pose(&seen[j], &seen[k]) {
                likely.push((j, k, d));
            }
        }
    }
    if likely.is_empty() {
        return Ok(0);
    }
    // A factorization that fails here (the marginals succeeded, so only numerically) skips the test.
    let Ok(mut joint) = JointSolver::new(problem, values) else {
        return Ok(0);
    };
    let mut tested: Vec<(f64, usize, usize)> = likely
        .into_iter()
        .filter_map(|(j, k, d)| {
            let sd = joint.difference_covariance(j, k)?;
            let d2 = mahalanobis2(d, &sd);
            (d2 <= q).then_some((d2, j, k))
        })
        .collect();
    tested.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let labels = majority(state);
    let mut busy = vec![false; m];
    let mut count = 0;
    for (_, j, k) in tested {
        if busy[j] || busy[k] {
            continue;
        }
        busy[j] = true;
        busy[k] = true;
        // The merged landmark starts at the information-weighted mean of the two.
        if let (Some(ij), Some(ik)) = (inv2(&cov[j]), inv2(&cov[k])) {
            let s = add2(&ij, &ik);
            if let Some(si) = inv2(&s) {
                let (a, b) = (state.landmarks[j], state.landmarks[k]);
                let v = [
                    ij[0][0] * a.x + ij[0][1] * a.y + ik[0][0] * b.x + ik[0][1] * b.y,
                    ij[1][0] * a.x + ij[1][1] * a.y + ik[1][0] * b.x + ik[1][1] * b.y,
                ];
                state.landmarks[j] = Point2::new(
                    si[0][0] * v[0] + si[0][1] * v[1],
                    si[1][0] * v[0] + si[1][1] * v[1],
                );
            }
        }
        for a in state.assign.iter_mut().flatten() {
            if *a == k {
                *a = j;
            }
        }
        state.merged.push((labels[j], labels[k]));
        count += 1;
    }
    Ok(count)
}

/// Re-examine the sightings their landmark no longer explains. Returns (moved, split).
fn reassign(
    state: &mut State,
    values: &Values,
    marg: &Marginals,
    opts: &super::AssocOptions,
) -> (usize, usize) {
    let whitened_gate = chi2_quantile(2, opts.reassign_gate);
    let gate = chi2_quantile(2, opts.gate);
    let m = state.landmarks.len();
    let cov: Vec<M2> = (0..m)
        .map(|j| {
            marg.landmark(j)
                .unwrap_or([[f64::INFINITY, 0.0], [0.0, f64::INFINITY]])
        })
        .collect();
    // Landmarks already seen from each pose (by other sightings), so a move keeps one sighting per landmark
    // and pose.
    let mut at_pose: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    for (s, a) in state.sightings.list.iter().zip(&state.assign) {
        if let Some(j) = a {
            at_pose.entry(s.pose()).or_default().push(*j);
        }
    }
    let (mut moved, mut split) = (0, 0);
    let mut values = values.clone();
    for i in 0..state.assign.len() {
        let Some(j) = state.assign[i] else { continue };
        let s = &state.sightings.list[i];
        let t = s.pose();
        let mut f: Factor = s.factor.clone();
        f.set_vars(&[t, j]);
        let r = f.residual(&values);
        if f.information().mahalanobis2(&r) <= whitened_gate {
            continue;
        }
        let Some(sx) = marg.pose(t) else { continue };
        let own = distance2(&innovation(&s.factor, j, &values, &cov[j]), &sx);
        let others = at_pose.get(&t).cloned().unwrap_or_default();
        let best = (0..m)
            .filter(|&l| l != j && !others.contains(&l))
            .map(|l| {
                (
                    distance2(&innovation(&s.factor, l, &values, &cov[l]), &sx),
                    l,
                )
            })
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        match best {
            Some((d2, l)) if d2 <= gate && d2 < own => {
                state.assign[i] = Some(l);
                if let Some(v) = at_pose.get_mut(&t)
                    && let Some(p) = v.iter().position(|&x| x == j)
                {
                    v[p] = l;
                }
                moved += 1;
            }
            _ if own > gate && !state.split_once[i] => {
                let Some((_, LandmarkHint::At(p))) = s.factor.landmark_hint(&values) else {
                    continue;
                };
                state.split_once[i] = true;
                state.landmarks.push(p);
                values.landmarks.push(p);
                state.assign[i] = Some(state.landmarks.len() - 1);
                split += 1;
            }
            _ => {}
        }
    }
    (moved, split)
}

/// The factorization of `Ω` at a solution, for blocks of `Ω⁻¹` by column solves.
struct JointSolver {
    layout: Layout,
    chol: Cholesky,
}

impl JointSolver {
    fn new(problem: &Problem, values: &Values) -> Result<Self, AssocError> {
        let layout = Layout::new(problem, &problem.gauge(), true);
        let mut sys = LinearSystem::new(problem, layout)?;
        sys.linearize(
            problem,
            values,
            &RobustConfig::default(),
            &FactorWeights::default(),
        );
        let mut chol = Cholesky::new(&sys.omega)?;
        chol.factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))?;
        Ok(Self {
            layout: sys.layout,
            chol,
        })
    }

    /// `Σ_jj + Σ_kk − Σ_jk − Σ_kj` of landmarks `j` and `k`.
    fn difference_covariance(&mut self, j: usize, k: usize) -> Option<M2> {
        use crate::factors::Var;
        let oj = self.layout.offset[self.layout.block(Var::Landmark(j))?];
        let ok = self.layout.offset[self.layout.block(Var::Landmark(k))?];
        let mut out = [[0.0; 2]; 2];
        for c in 0..2 {
            let mut rhs = vec![0.0; self.layout.n];
            rhs[oj + c] = 1.0;
            rhs[ok + c] = -1.0;
            self.chol.solve_in_place(&mut rhs);
            for r in 0..2 {
                out[r][c] = rhs[oj + r] - rhs[ok + r];
            }
        }
        out.iter().flatten().all(|v| v.is_finite()).then_some(out)
    }
}
