//! Data association: sightings without landmark ids ([`crate::sighting`]) turned into landmarks, by maximum
//! likelihood, and revised as the estimate improves (Thrun, Burgard & Fox, *Probabilistic Robotics*,
//! §11.6–11.7).
//!
//! **Front end** ([`associate`]), sightings in time order (by pose, then file order). For sighting `z` of
//! pose `x` and a landmark `m`, the innovation is `e = h(x, m) − z` and its covariance
//!
//! ```text
//! S = Jx Σx Jxᵀ + Jm Σm Jmᵀ + Q          (Q = the sighting's Ω⁻¹)
//! ```
//!
//! with `Σx`, `Σm` the current marginals and the pose–landmark cross-covariance left out (see below). The
//! landmark is *individually compatible* when `eᵀS⁻¹e ≤ gate` (χ²₂ at [`AssocOptions::gate`]). A sighting with
//! no compatible landmark starts a new one, placed by inverting `h` at `x`, with covariance
//! `Jm⁻¹ (Jx Σx Jxᵀ + Q) Jm⁻ᵀ`. When every sighting of the pose has at most one candidate and no two share
//! one, each takes its candidate; otherwise the pose is *ambiguous*: `nn` takes pairs greedily by
//! increasing distance, each landmark once; `jcbb` searches the joint hypotheses ([`jcbb`], Neira & Tardós
//! 2001), whose joint innovation covariance keeps the pose uncertainty that all of the pose's sightings
//! share.
//!
//! **Incremental estimate.** Between solves, each new pose is predicted by composing the file's odometry
//! (the relative motion of its initial estimate) onto the previous pose, its covariance propagated through
//! the relative-pose factor's Jacobians, `Σt = J₂⁻¹ (J₁ Σt−1 J₁ᵀ + Ω⁻¹) J₂⁻ᵀ`; the pose is then corrected
//! by the sightings just associated (a three-unknown Gauss-Newton on the prediction and those sightings, the
//! landmarks held with their covariance added to `Q`: an iterated EKF update of the pose alone). Every
//! [`AssocOptions::solve_every`] poses, and at once when a sighting goes to a landmark unseen for more than
//! [`AssocOptions::loop_gap`] poses (a loop closure), the graph so far is solved (Levenberg-Marquardt, warm
//! started, at most 3 iterations) and the marginals of the newest pose and of every landmark are
//! recomputed by selected inversion ([`crate::solve::covariance`]). So the marginals are exact after each
//! solve and a cheap approximation between. The cross-covariance between the pose and the landmarks is left
//! out: it is not on the factor's pattern, and computing it per candidate would cost a solve each.
//!
//! **Back end** ([`merge`]): after the full solve, Thrun's correspondence test over pairs of landmarks, and
//! the re-assignment of sightings that became unlikely; re-solve and repeat until nothing changes.

pub mod dense;
pub mod jcbb;
pub mod merge;
pub mod reassociate;
pub mod score;

use crate::factors::{Factor, LandmarkHint, PoseHint, Var};
use crate::geometry::Point2;
use crate::graph::{GroundTruth, Origin, Problem, Source, Values};
use crate::sighting::Sightings;
use crate::solve::covariance::marginals;
use crate::solve::{self, Algorithm, Options, Solution, SolveError};
use dense::{M2, M3, add2, inv2, m2_of, mahalanobis2, sandwich22, sandwich23};
use serde::Serialize;
use std::time::Instant;

/// How sightings find their landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Mahalanobis-gated nearest neighbour, pairs taken greedily.
    Nn,
    /// Joint compatibility branch and bound on the poses where the nearest neighbour is ambiguous.
    Jcbb,
}

impl Method {
    /// The lower-case name the CLI flag takes and the report prints (`nn`, `jcbb`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Nn => "nn",
            Method::Jcbb => "jcbb",
        }
    }
}

/// The front end's and the correspondence test's settings. The defaults are justified by measurement in
/// docs/BENCHMARKS.md (section "Data association").
#[derive(Debug, Clone, PartialEq)]
pub struct AssocOptions {
    /// How a pose's sightings are paired with landmarks when the nearest neighbour is ambiguous.
    pub method: Method,
    /// Individual compatibility: the probability mass of the χ²₂ gate (0.99: `eᵀS⁻¹e ≤ 9.21`).
    pub gate: f64,
    /// Joint compatibility: JCBB accepts `k` pairs when their joint distance is within χ²₂ₖ at this.
    pub joint_gate: f64,
    /// Solve the graph so far after every this many poses with sightings.
    pub solve_every: usize,
    /// A sighting of a landmark unseen for more than this many poses solves the graph at once.
    pub loop_gap: usize,
    /// Thrun's test: merge two landmarks when the probability that their difference is zero,
    /// `P(χ²₂ ≥ dᵀΣ_d⁻¹d) = exp(−dᵀΣ_d⁻¹d / 2)`, is at least this.
    pub merge_threshold: f64,
    /// A sighting whose whitened residual at the solution, `eᵀΩe`, exceeds χ²₂ at this is re-examined.
    pub reassign_gate: f64,
    /// Rounds of correspondence test and re-assignment after the full solve (each ends in a solve).
    pub max_rounds: usize,
    /// JCBB's search is cut after this many hypotheses per pose (the best found so far is kept).
    pub jcbb_max_nodes: usize,
    /// A sighting no landmark admits starts a new one only when it is also beyond χ²₂ at this from every
    /// landmark; between the two gates it waits for the next solve ("pending"), so noise does not split a
    /// landmark in two.
    pub new_landmark_gate: f64,
}

impl Default for AssocOptions {
    fn default() -> Self {
        Self {
            method: Method::Jcbb,
            gate: 0.99,
            joint_gate: 0.99,
            solve_every: 25,
            loop_gap: 20,
            merge_threshold: 1e-6,
            reassign_gate: 0.999,
            max_rounds: 5,
            jcbb_max_nodes: 5000,
            new_landmark_gate: 0.99999,
        }
    }
}

/// What association did, and how well where the true landmarks are known.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AssociationReport {
    /// [`Method::name`] of the method used.
    pub method: String,
    /// [`AssocOptions::gate`] used (a probability).
    pub gate: f64,
    /// [`AssocOptions::joint_gate`] used (a probability).
    pub joint_gate: f64,
    /// [`AssocOptions::merge_threshold`] used (a probability).
    pub merge_threshold: f64,
    /// Sightings in the input (with or without landmark ids).
    pub sightings: usize,
    /// Landmarks the front end created.
    pub landmarks_created: usize,
    /// Landmarks at the end.
    pub landmarks: usize,
    /// Landmark pairs merged by the correspondence test.
    pub merges: usize,
    /// Sightings moved to another landmark after a solve.
    pub reassignments: usize,
    /// Of those, sightings made a landmark of their own (no landmark explains them).
    pub splits: usize,
    /// Poses whose sightings went through JCBB (ambiguous nearest neighbour).
    pub jcbb_poses: usize,
    /// Solves of the graph so far during the front end.
    pub incremental_solves: usize,
    /// Of which, solves at a loop closure.
    pub loop_closures: usize,
    /// Sightings that fell between the gates and waited for a solve.
    pub pending: usize,
    /// Rounds of correspondence test and re-assignment (each with a full solve).
    pub rounds: usize,
    /// Revisions undone because the solver could not take them (the last solvable association is kept).
    pub revisions_undone: usize,
    /// Wall-clock seconds of the front end (incremental association, its solves included).
    pub seconds_front_end: f64,
    /// Wall-clock seconds of the full solves and the correspondence tests.
    pub seconds_back_end: f64,
    /// Scoring against the true landmark ids, where every sighting has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<score::Score>,
}

/// Why association could not run.
#[derive(Debug, thiserror::Error)]
pub enum AssocError {
    /// The input has no landmark sightings at all.
    #[error(
        "data association needs sightings, and the file has none (no landmark sightings with or without ids)"
    )]
    NoSightings,
    /// A sighting names a pose index at or beyond the problem's pose count.
    #[error("sighting {index} is from pose {pose}, which the problem does not have")]
    PoseOutOfRange {
        /// The sighting's index in input order.
        index: usize,
        /// The pose index it names.
        pose: usize,
    },
    /// A solve of the graph (incremental or full) failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// The problem with its landmarks found, its solution, and the landmark of each sighting.
#[derive(Debug, Clone)]
pub struct Associated {
    /// The input problem plus one landmark per association class and one factor per sighting (after the
    /// input's factors, in sighting order). Ground truth of a landmark: that of the true landmark most of
    /// its sightings belong to, where known.
    pub problem: Problem,
    /// The last solve of `problem` (after the final round of the back end).
    pub solution: Solution,
    /// The landmark index of each input sighting.
    pub assignment: Vec<usize>,
    /// Counts, settings and timings of the run, and the score against the truth where known.
    pub report: AssociationReport,
}

/// A candidate landmark for one sighting: its index and squared Mahalanobis distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The landmark's index in the values.
    pub landmark: usize,
    /// `eᵀS⁻¹e` ([`distance2`]), compared with χ²₂ quantiles; dimensionless.
    pub d2: f64,
}

/// One sighting linearized against one landmark: residual, Jacobians (2×3 pose, 2×2 landmark) and the
/// innovation covariance without the pose part (`Jm Σm Jmᵀ + Q`).
#[derive(Debug, Clone, Copy)]
pub struct Innovation {
    /// The residual `h(x, m) − z` in the sighting's measurement units.
    pub e: [f64; 2],
    /// The pose Jacobian `∂e/∂x`, in the factor's 3×3 block: rows 0–1 are the 2×3 Jacobian, row 2 is unused.
    pub jx: [[f64; 3]; 3],
    /// `Jm Σm Jmᵀ + Q`: the innovation covariance before the pose's share `Jx Σx Jxᵀ` is added.
    pub r: M2,
}

/// The sighting `factor` (its pose set) against landmark `j` at `values`, with landmark covariance `sm`.
pub fn innovation(factor: &Factor, j: usize, values: &Values, sm: &M2) -> Innovation {
    let mut f = factor.clone();
    let pose = f.vars()[0].index();
    f.set_vars(&[pose, j]);
    let lin = f.linearize(values);
    let q = m2_of(&f.information().inverse());
    Innovation {
        e: [lin.e[0], lin.e[1]],
        jx: lin.jac[0],
        r: add2(&sandwich22(&lin.jac[1], sm), &q),
    }
}

/// `eᵀ S⁻¹ e` with `S = Jx Σx Jxᵀ + r`.
pub fn distance2(inn: &Innovation, sx: &M3) -> f64 {
    mahalanobis2(inn.e, &add2(&sandwich23(&inn.jx, sx), &inn.r))
}

/// The landmark a sighting implies from its pose at `values`, and that position's covariance given the
/// pose covariance `sx`.
fn new_landmark(factor: &Factor, values: &Values, sx: &M3) -> Option<(Point2, M2)> {
    let Some((_, LandmarkHint::At(p))) = factor.landmark_hint(values) else {
        return None;
    };
    let mut v = Values {
        poses: Vec::new(),
        landmarks: vec![p],
        biases: values.biases.clone(),
    };
    let pose = factor.vars()[0].index();
    v.poses = values.poses[..=pose].to_vec();
    let mut f = factor.clone();
    f.set_vars(&[pose, 0]);
    let lin = f.linearize(&v);
    let q = m2_of(&f.information().inverse());
    let jm = m2_of(&lin.jac[1]);
    // A landmark on top of the sensor has no direction: no landmark from it.
    let jmi = inv2(&jm)?;
    let inner = add2(&sandwich23(&lin.jac[0], sx), &q);
    let jmi3 = [
        [jmi[0][0], jmi[0][1], 0.0],
        [jmi[1][0], jmi[1][1], 0.0],
        [0.0; 3],
    ];
    let c = sandwich22(&jmi3, &inner);
    c.iter().flatten().all(|v| v.is_finite()).then_some((p, c))
}

/// Settings of the solves during the front end: warm-started Levenberg-Marquardt, a few iterations.
fn incremental_options() -> Options {
    Options {
        algorithm: Algorithm::LevenbergMarquardt,
        max_iterations: 3,
        relative_decrease: 1e-3,
        ..Options::default()
    }
}

/// The running state of the front end.
struct Front<'a> {
    base: &'a Problem,
    sightings: &'a Sightings,
    opts: &'a AssocOptions,
    values: Values,
    landmark_cov: Vec<M2>,
    last_seen: Vec<usize>,
    /// Landmark of each sighting (by input index), once associated.
    assign: Vec<Option<usize>>,
    /// Covariance of the current pose.
    pose_cov: M3,
    /// The relative-pose factor between each pose and the one before (index into `base.factors`).
    link: Vec<Option<usize>>,
    /// Base factors in order of their latest pose.
    by_pose: Vec<(usize, usize)>,
    /// Sightings between the gates, waiting for the next solve.
    pending: Vec<usize>,
    /// Landmarks seen from each pose.
    at_pose: Vec<Vec<usize>>,
    report: AssociationReport,
}

impl<'a> Front<'a> {
    fn new(base: &'a Problem, sightings: &'a Sightings, opts: &'a AssocOptions) -> Self {
        let n = base.num_poses();
        let mut link = vec![None; n];
        let mut by_pose = Vec::with_capacity(base.factors.len());
        for (k, f) in base.factors.iter().enumerate() {
            if let PoseHint::Link(a, b) = f.pose_hint()
                && a.max(b) == a.min(b) + 1
                && f.information().dim == 3
                && link[a.max(b)].is_none()
            {
                link[a.max(b)] = Some(k);
            }
            let latest = f
                .vars()
                .iter()
                .filter_map(|v| match v {
                    Var::Pose(i) => Some(*i),
                    _ => None,
                })
                .max()
                .unwrap_or(0);
            by_pose.push((latest, k));
        }
        by_pose.sort_unstable();
        let mut values = base.initial.clone();
        values.landmarks.clear();
        Self {
            base,
            sightings,
            opts,
            values,
            landmark_cov: Vec::new(),
            last_seen: Vec::new(),
            assign: vec![None; sightings.list.len()],
            pose_cov: [[0.0; 3]; 3],
            link,
            by_pose,
            pending: Vec::new(),
            at_pose: vec![Vec::new(); n],
            report: AssociationReport::default(),
        }
    }

    /// Predict pose `t` from pose `t − 1` by the file's relative motion, and propagate the covariance.
    fn advance(&mut self, t: usize) {
        let init = &self.base.initial.poses;
        let rel = init[t - 1].between(&init[t]);
        self.values.poses[t] = self.values.poses[t - 1].compose(&rel);
        let Some(k) = self.link[t] else {
            return;
        };
        let f = &self.base.factors[k];
        let lin = f.linearize(&self.values);
        let (ia, ib) = if lin.vars[0] == Var::Pose(t - 1) {
            (0, 1)
        } else {
            (1, 0)
        };
        let (j1, j2) = (lin.jac[ia], lin.jac[ib]);
        let Some(j2i) = dense::inv3(&j2) else {
            return;
        };
        let mut inner = f.information().inverse();
        let prop = mul3(&mul3(&j1, &self.pose_cov), &transpose3(&j1));
        for r in 0..3 {
            for c in 0..3 {
                inner[r][c] += prop[r][c];
            }
        }
        let s = mul3(&mul3(&j2i, &inner), &transpose3(&j2i));
        if s.iter().flatten().all(|v| v.is_finite()) {
            self.pose_cov = s;
        }
    }

    /// Candidates of sighting `i` (at the current estimate): every landmark within the gate, nearest first.
    /// Also the distance to the nearest landmark, within the gate or not. Landmarks already seen from the
    /// sighting's pose are left out.
    fn candidates(&self, i: usize, gate: f64, sx: &M3) -> (Vec<(Candidate, Innovation)>, f64) {
        let f = &self.sightings.list[i].factor;
        let seen = &self.at_pose[self.sightings.list[i].pose()];
        let mut nearest = f64::INFINITY;
        let mut out: Vec<(Candidate, Innovation)> = (0..self.values.landmarks.len())
            .filter(|j| !seen.contains(j))
            .filter_map(|j| {
                let inn = innovation(f, j, &self.values, &self.landmark_cov[j]);
                let d2 = distance2(&inn, sx);
                nearest = nearest.min(d2);
                (d2 <= gate).then_some((Candidate { landmark: j, d2 }, inn))
            })
            .collect();
        out.sort_by(|a, b| {
            a.0.d2
                .total_cmp(&b.0.d2)
                .then(a.0.landmark.cmp(&b.0.landmark))
        });
        (out, nearest)
    }

    /// A new landmark for sighting `i` from its pose at the estimate, with pose covariance `sx`.
    fn create(&mut self, i: usize, sx: &M3) -> Option<usize> {
        let t = self.sightings.list[i].pose();
        let f = &self.sightings.list[i].factor;
        let (at, cov) = new_landmark(f, &self.values, sx)?;
        self.values.landmarks.push(at);
        self.landmark_cov.push(cov);
        self.last_seen.push(t);
        self.report.landmarks_created += 1;
        Some(self.values.landmarks.len() - 1)
    }

    fn give(&mut self, i: usize, j: usize) {
        self.assign[i] = Some(j);
        self.at_pose[self.sightings.list[i].pose()].push(j);
    }

    /// Retry the pending sightings with the marginals of their poses (`pose_cov(i)`); `last`: nothing
    /// waits any longer (the nearest landmark within the outer gate, else a new one).
    fn retry_pending(&mut self, pose_cov: impl Fn(usize) -> Option<M3>, last: bool) {
        let gate = dense::chi2_quantile(2, self.opts.gate);
        let outer = dense::chi2_quantile(2, self.opts.new_landmark_gate);
        let pending = std::mem::take(&mut self.pending);
        for i in pending {
            let t = self.sightings.list[i].pose();
            let Some(sx) = pose_cov(t) else {
                self.pending.push(i);
                continue;
            };
            let (cands, nearest) = self.candidates(i, if last { outer } else { gate }, &sx);
            if let Some((c, _)) = cands.first() {
                self.give(i, c.landmark);
            } else if nearest > outer || last {
                if let Some(j) = self.create(i, &sx) {
                    self.give(i, j);
                }
            } else {
                self.pending.push(i);
            }
        }
    }

    /// Associate the sightings `group` (all of pose `t`); returns whether a loop was closed.
    fn process(&mut self, t: usize, group: &[usize]) -> bool {
        let gate = dense::chi2_quantile(2, self.opts.gate);
        let outer = dense::chi2_quantile(2, self.opts.new_landmark_gate);
        let sx = self.pose_cov;
        let (cands, nearest): (Vec<Vec<(Candidate, Innovation)>>, Vec<f64>) =
            group.iter().map(|&i| self.candidates(i, gate, &sx)).unzip();
        let mut shared = std::collections::HashMap::new();
        for c in cands.iter().flatten() {
            *shared.entry(c.0.landmark).or_insert(0usize) += 1;
        }
        let ambiguous = cands.iter().any(|c| c.len() > 1) || shared.values().any(|&n| n > 1);
        let pairs: Vec<Option<usize>> = if ambiguous && self.opts.method == Method::Jcbb {
            self.report.jcbb_poses += 1;
            let joint = jcbb::Problem {
                candidates: &cands,
                pose_cov: &self.pose_cov,
                confidence: self.opts.joint_gate,
                max_nodes: self.opts.jcbb_max_nodes,
            };
            joint.solve()
        } else {
            greedy(&cands)
        };
        // Correct the pose with the sightings just paired, then place the new landmarks from it.
        let matched: Vec<(usize, usize)> = group
            .iter()
            .zip(&pairs)
            .filter_map(|(&i, p)| p.map(|j| (i, j)))
            .collect();
        self.update_pose(t, &matched);
        let mut closed = false;
        let pose_spread = sx[0][0] + sx[1][1];
        for (k, (&i, p)) in group.iter().zip(&pairs).enumerate() {
            let j = match p {
                Some(j) => *j,
                None if nearest[k] <= outer => {
                    self.pending.push(i);
                    self.report.pending += 1;
                    continue;
                }
                None => {
                    let sxu = self.pose_cov;
                    // A sighting that places no landmark (zero range): nothing to learn from it.
                    let Some(j) = self.create(i, &sxu) else {
                        continue;
                    };
                    j
                }
            };
            // A loop closure: a landmark unseen for a while and much better known than the pose.
            let c = &self.landmark_cov[j];
            if t > self.last_seen[j] + self.opts.loop_gap && pose_spread > 4.0 * (c[0][0] + c[1][1])
            {
                closed = true;
            }
            self.last_seen[j] = self.last_seen[j].max(t);
            self.give(i, j);
        }
        closed
    }

    /// Gauss-Newton on pose `t` alone: its prediction (covariance `pose_cov`) and the paired sightings.
    fn update_pose(&mut self, t: usize, matched: &[(usize, usize)]) {
        if matched.is_empty() {
            return;
        }
        let mut prior = self.pose_cov;
        for (d, row) in prior.iter_mut().enumerate() {
            row[d] += 1e-12;
        }
        let Some(prior_info) = dense::inv3(&prior) else {
            return;
        };
        let x0 = self.values.poses[t];
        for _ in 0..3 {
            let x = self.values.poses[t];
            let dx = [
                x.x - x0.x,
                x.y - x0.y,
                crate::geometry::normalize_angle(x.theta - x0.theta),
            ];
            let mut h = prior_info;
            let mut g = [0.0; 3];
            for r in 0..3 {
                for c in 0..3 {
                    g[r] += prior_info[r][c] * dx[c];
                }
            }
            for &(i, j) in matched {
                let inn = innovation(
                    &self.sightings.list[i].factor,
                    j,
                    &self.values,
                    &self.landmark_cov[j],
                );
                let Some(ri) = inv2(&inn.r) else { continue };
                for a in 0..3 {
                    for b in 0..3 {
                        let mut v = 0.0;
                        for p in 0..2 {
                            for q in 0..2 {
                                v += inn.jx[p][a] * ri[p][q] * inn.jx[q][b];
                            }
                        }
                        h[a][b] += v;
                    }
                    for p in 0..2 {
                        for q in 0..2 {
                            g[a] += inn.jx[p][a] * ri[p][q] * inn.e[q];
                        }
                    }
                }
            }
            let Some(hi) = dense::inv3(&h) else { return };
            let mut step = [0.0; 3];
            for r in 0..3 {
                for c in 0..3 {
                    step[r] -= hi[r][c] * g[c];
                }
            }
            if !step.iter().all(|s| s.is_finite()) {
                return;
            }
            self.values.poses[t] = x.oplus(&step);
            // The covariance is not shrunk to `hi`: the landmarks' errors are correlated with the pose's
            // (they were placed from the poses before it), so treating them as independent news would count
            // the same information again at every pose; the prediction's covariance, reset by the next
            // solve's marginal, stays conservative. Measured on lab1, seeds 1–20: 8 duplicates with it
            // shrunk, 1 without (before the two gates).
            let _ = hi;
        }
    }

    /// The graph of poses `0..=t` with the sightings associated so far.
    fn prefix(&self, t: usize) -> Problem {
        let mut factors: Vec<Factor> = self
            .by_pose
            .iter()
            .take_while(|(latest, _)| *latest <= t)
            .map(|&(_, k)| self.base.factors[k].clone())
            .collect();
        factors.extend(self.sighting_factors());
        let mut fixed = self.base.fixed.clone();
        fixed.resize(self.base.num_poses(), false);
        fixed.truncate(t + 1);
        Problem {
            name: self.base.name.clone(),
            origin: Origin::default(),
            initial: Values {
                poses: self.values.poses[..=t].to_vec(),
                landmarks: self.values.landmarks.clone(),
                biases: self.values.biases.clone(),
            },
            pose_ids: self.base.pose_ids.iter().take(t + 1).copied().collect(),
            landmark_ids: (0..self.values.landmarks.len() as i64).collect(),
            bias_names: self.base.bias_names.clone(),
            fixed,
            factors,
            truth: None,
            pose_times: Vec::new(),
        }
    }

    /// One factor per associated sighting, in input order.
    fn sighting_factors(&self) -> impl Iterator<Item = Factor> + '_ {
        self.sightings
            .list
            .iter()
            .zip(&self.assign)
            .filter_map(|(s, a)| {
                a.map(|j| {
                    let mut f = s.factor.clone();
                    f.set_vars(&[s.pose(), j]);
                    f
                })
            })
    }

    /// Solve the graph so far and refresh the marginals of pose `t` and of every landmark.
    fn resolve(&mut self, t: usize, last: bool) {
        let p = self.prefix(t);
        self.report.incremental_solves += 1;
        let Ok(sol) = solve::solve(&p, &incremental_options()) else {
            // A solve that fails (a part not yet tied down) leaves the prediction as it was.
            if last {
                let sx = self.pose_cov;
                self.retry_pending(|_| Some(sx), true);
            }
            return;
        };
        self.values.poses[..=t].copy_from_slice(&sol.values.poses);
        self.values.landmarks = sol.values.landmarks.clone();
        self.values.biases = sol.values.biases.clone();
        let mut which: Vec<Var> = std::iter::once(Var::Pose(t))
            .chain((0..p.num_landmarks()).map(Var::Landmark))
            .collect();
        which.extend(
            self.pending
                .iter()
                .map(|&i| Var::Pose(self.sightings.list[i].pose())),
        );
        if let Ok(m) = marginals(&p, &sol.values, &which, None) {
            if let Some(c) = m.pose(t) {
                self.pose_cov = c;
            }
            for j in 0..p.num_landmarks() {
                if let Some(c) = m.landmark(j) {
                    self.landmark_cov[j] = c;
                }
            }
            self.retry_pending(|i| m.pose(i), last);
        } else if last {
            let sx = self.pose_cov;
            self.retry_pending(|_| Some(sx), true);
        }
    }
}

fn mul3(a: &M3, b: &M3) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    o
}

fn transpose3(a: &M3) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = a[j][i];
        }
    }
    o
}

/// Pairs taken greedily by increasing distance, each sighting and landmark once.
fn greedy(cands: &[Vec<(Candidate, Innovation)>]) -> Vec<Option<usize>> {
    let mut all: Vec<(f64, usize, usize)> = cands
        .iter()
        .enumerate()
        .flat_map(|(i, c)| c.iter().map(move |(c, _)| (c.d2, i, c.landmark)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; cands.len()];
    let mut used = std::collections::HashSet::new();
    for (_, i, j) in all {
        if out[i].is_none() && !used.contains(&j) {
            out[i] = Some(j);
            used.insert(j);
        }
    }
    out
}

/// The front end: the sightings pose by pose, each gated against the map so far, with a solve after a
/// loop closure or every `opts.solve_every` poses with sightings, and one of everything at the end for
/// what still waits.
fn front_end<'a>(base: &'a Problem, sightings: &'a Sightings, opts: &'a AssocOptions) -> Front<'a> {
    let mut front = Front::new(base, sightings, opts);
    front.report.method = opts.method.name().into();
    front.report.gate = opts.gate;
    front.report.joint_gate = opts.joint_gate;
    front.report.merge_threshold = opts.merge_threshold;
    front.report.sightings = sightings.list.len();
    let mut order: Vec<usize> = (0..sightings.list.len()).collect();
    order.sort_by_key(|&i| (sightings.list[i].pose(), i));
    let mut next = 0;
    // Poses with sightings since the last solve.
    let mut since = 0;
    for t in 0..base.num_poses() {
        if t > 0 {
            front.advance(t);
        }
        let start = next;
        while next < order.len() && sightings.list[order[next]].pose() == t {
            next += 1;
        }
        if start == next {
            continue;
        }
        let closed = front.process(t, &order[start..next]);
        since += 1;
        front.report.loop_closures += usize::from(closed);
        if closed || since >= opts.solve_every {
            front.resolve(t, false);
            since = 0;
        }
    }
    // What still waits is decided at a solve of everything.
    if !front.pending.is_empty() {
        front.resolve(base.num_poses() - 1, true);
    }
    front
}

/// Associate `sightings` on `base` (a problem without them: poses, odometry, any priors), solve, and revise
/// the association with Thrun's correspondence test ([`merge`]). `final_options` are the full solves'.
pub fn associate(
    base: &Problem,
    sightings: &Sightings,
    opts: &AssocOptions,
    final_options: &Options,
) -> Result<Associated, AssocError> {
    if sightings.is_empty() {
        return Err(AssocError::NoSightings);
    }
    if let Some((index, s)) = sightings
        .list
        .iter()
        .enumerate()
        .find(|(_, s)| s.pose() >= base.num_poses())
    {
        return Err(AssocError::PoseOutOfRange {
            index,
            pose: s.pose(),
        });
    }
    base.validate().map_err(SolveError::from)?;
    let t0 = Instant::now();
    let mut front = front_end(base, sightings, opts);
    front.report.seconds_front_end = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let Front {
        values,
        assign,
        mut report,
        ..
    } = front;
    let mut initial = values;
    let landmarks = std::mem::take(&mut initial.landmarks);
    let mut state = merge::State::new(base, sightings, landmarks, assign);
    let (problem, solution) = merge::revise(&mut state, initial, opts, final_options, &mut report)?;
    report.seconds_back_end = t1.elapsed().as_secs_f64();
    report.landmarks = problem.num_landmarks();
    let assignment = state.assignment();
    report.truth = score::score(
        sightings,
        &assignment,
        problem.num_landmarks(),
        &state.merged,
    );
    let mut problem = with_truth(problem, sightings, &assignment);
    // The reports compare with the start the user gave (dead reckoning), not the front end's estimate.
    problem.initial.poses = base.initial.poses.clone();
    Ok(Associated {
        problem,
        solution,
        assignment,
        report,
    })
}

/// The problem's sources and ground truth for its new landmarks: each landmark's first sighting, and the
/// true position of the true landmark most of its sightings belong to, for the landmark that holds most of
/// that true landmark's sightings (a duplicate has no truth: the landmark error is that of the map's
/// landmarks, the duplicates are counted as missed merges).
fn with_truth(mut p: Problem, sightings: &Sightings, assignment: &[usize]) -> Problem {
    let m = p.num_landmarks();
    let labels = score::principal_labels(sightings, assignment, m);
    let mut first = vec![Source::default(); m];
    let mut seen = vec![false; m];
    for (s, &j) in sightings.list.iter().zip(assignment) {
        if j < m && !seen[j] {
            seen[j] = true;
            first[j] = s.source;
        }
    }
    if !p.origin.files.is_empty() {
        p.origin.landmarks = first;
    }
    if let Some(t) = &mut p.truth {
        t.landmarks = labels
            .iter()
            .map(|l| l.and_then(|id| sightings.true_position(id)))
            .collect();
    } else if !sightings.true_landmarks.is_empty() {
        p.truth = Some(GroundTruth {
            poses: vec![None; p.num_poses()],
            landmarks: labels
                .iter()
                .map(|l| l.and_then(|id| sightings.true_position(id)))
                .collect(),
        });
    }
    p
}
