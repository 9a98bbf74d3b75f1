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
//!
//! In files: this one holds the settings, the report and the result, one sighting's innovation against one
//! landmark (what every stage gates with), and [`associate`], which runs the stages; `front` the front end
//! (gating and pairing pose by pose), `incremental` the incremental estimate between its solves, [`merge`]
//! the back end.

pub mod dense;
pub mod jcbb;
pub mod merge;
pub mod reassociate;
pub mod score;

mod front;
mod incremental;

use crate::factors::Factor;
use crate::graph::{GroundTruth, Problem, Source, Values};
use crate::sighting::Sightings;
use crate::solve::{Options, Solution, SolveError};
use dense::{M2, M3, add2, m2_of, mahalanobis2, sandwich22, sandwich23};
use front::{Front, front_end};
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
