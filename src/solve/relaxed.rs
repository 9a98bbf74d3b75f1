//! `--robust auto` from far off: when both warm starts end with most closures beyond threshold, the run
//! goes on from the robust chordal relaxation ([`super::chordal::robust_chordal_poses`]), a plain solve
//! over the closures it kept (the near ones admitted again), then TLS from μ = 1 (docs/DESIGN.md
//! decision 21). Where that solve brings back many of the closures the relaxation dropped, it misjudged
//! them, and the path is solved in windows instead ([`super::windowed`]).

use super::auto::Audit;
use super::{
    LinearSystem, Options, RobustConfig, RobustStart, Solution, SolveError, chordal, continued,
    driver, gnc, gnc_inner_method, inner_method, robust,
};
use crate::graph::{Problem, Values};

/// `--robust auto` from far off: both warm phases ended with most closures beyond threshold (odometry
/// composed over a long path, under which every closure is far off, the true ones too). Instead of GNC-GM
/// from the convex end, whose first steps factorize every false edge's fill, the robust chordal
/// relaxation ([`chordal::robust_chordal_poses`]) judges the closures on its two linear stages; a plain
/// solve over the factors it kept brings the estimate into the basin, and the closures it dropped that
/// stand within [`READMIT`] times their threshold there are admitted again (at most
/// [`READMISSION_ROUNDS`] solves); then TLS from μ = 1 over every factor, with the creeping audit, ends
/// the run. `attempt` is the first run's, its time the pair's; every stage's time and iterations are
/// counted. An error (a pose that nothing the relaxation kept holds) is the caller's to fall back on;
/// so is a relaxation that [`misjudged`] the closures ([`Relaxed::Misjudged`], with what it spent).
pub(super) fn solve_relaxed(
    problem: &Problem,
    options: &Options,
    audit_round: Option<usize>,
    attempt: Solution,
) -> Result<Relaxed, SolveError> {
    let t = std::time::Instant::now();
    let relaxed = chordal::robust_chordal_poses(problem, &problem.initial, &options.robust)?;
    let mut kept: Vec<bool> = relaxed.weights.iter().map(|&w| w > 0.0).collect();
    let seconds_relaxation = t.elapsed().as_secs_f64();
    let mut values = Values {
        poses: relaxed.poses,
        ..problem.initial.clone()
    };
    let mut settled: Option<Solution> = None;
    let gnc = robust::GncOptions {
        from_convex: false,
        ..options.robust.gnc.unwrap_or_default()
    };
    let inliers = &options.robust.inliers[..];
    let c2 = gnc::thresholds(problem, &gnc, inliers);
    let plain = Options {
        robust: RobustConfig::default(),
        refine: false,
        ..options.clone()
    };
    for round in 0..READMISSION_ROUNDS {
        let over_kept = only_factors(problem, &kept, &values);
        let mut next = driver::run(&over_kept, &plain, inner_method(&plain).as_mut())?;
        values = std::mem::take(&mut next.values);
        settled = Some(match settled {
            None => {
                next.summary.seconds_optimize += seconds_relaxation;
                next
            }
            Some(before) => continued(before, next),
        });
        let held = kept.clone();
        let readmitted = readmit(problem, &options.robust, &c2, &values, &mut kept);
        if round == 0 && misjudged(problem, &options.robust, &held, &kept) {
            let spent = match settled.take() {
                Some(s) => continued(attempt, s),
                None => attempt,
            };
            return Ok(Relaxed::Misjudged(Box::new(spent)));
        }
        if !readmitted {
            break;
        }
    }
    let from_there = Problem {
        initial: values,
        ..problem.clone()
    };
    // TLS from μ = 1, as after a warm phase: from the basin the true closures are within their
    // threshold, and a warm kernel would weigh them down against the odometry and drift off again.
    let mut policy = gnc::Gnc::new(&from_there, gnc, inliers, None, gnc_inner_method(options))
        .auditing(audit_round);
    let (mut solution, sys) = driver::run_keeping(&from_there, options, &mut policy)?;
    solution.audited = policy.take_dropped();
    solution.starts = vec![RobustStart {
        kernel: "relaxation".into(),
        tls_objective: gnc::tls_objective(problem, &gnc, inliers, &solution.values),
        iterations: solution.summary.iterations,
        seconds: solution.summary.seconds_optimize,
        work: policy.work(),
        abandoned: false,
        given_up: None,
        kept: true,
    }];
    let before = match settled {
        Some(settled) => continued(attempt, settled),
        None => attempt,
    };
    let mut joined = continued(before, solution);
    joined.summary.chi2_initial = problem.chi2(&problem.initial);
    Ok(Relaxed::Solved(Box::new((joined, None, Some(sys)))))
}

/// Mark in `kept` each dropped factor (not a known outlier) whose χ² at `values` is within [`READMIT`]
/// times its threshold; whether any was.
fn readmit(
    problem: &Problem,
    robust: &RobustConfig,
    c2: &[f64],
    values: &Values,
    kept: &mut [bool],
) -> bool {
    let mut readmitted = false;
    for (k, f) in problem.factors.iter().enumerate() {
        if !kept[k] && !robust.is_known_outlier(k) {
            kept[k] = f.chi2(values) <= READMIT * c2[k];
            readmitted |= kept[k];
        }
    }
    readmitted
}

/// What [`solve_relaxed`] came to.
pub(super) enum Relaxed {
    /// The answer, as [`super::auto::solve_auto`] returns it.
    Solved(Box<(Solution, Option<Audit>, Option<LinearSystem>)>),
    /// The closures the relaxation kept do not fit together ([`misjudged`]): what was spent so far, to be
    /// counted by whatever runs next.
    Misjudged(Box<Solution>),
}

/// The relaxation misjudged the closures when the solve over the ones it kept brings back more than
/// [`MISJUDGED`] times as many of those it dropped (`held`: kept by the relaxation; `kept`: and
/// admitted again).
fn misjudged(problem: &Problem, robust: &RobustConfig, held: &[bool], kept: &[bool]) -> bool {
    let (mut prone, mut back) = (0usize, 0usize);
    for (k, f) in problem.factors.iter().enumerate() {
        if robust::outlier_prone(f) && !robust.is_known_inlier(k) {
            prone += usize::from(held[k]);
            back += usize::from(kept[k] && !held[k]);
        }
    }
    back as f64 > MISJUDGED * prone as f64
}

/// See [`misjudged`]. Measured at the first solve over the kept closures: on Manhattan worlds of
/// 10³–2·10⁴ poses with 10–50 % false closures 1–18 came back for 348–6 849 held (at most 0.6 %); on
/// city10000 with half its closures false, seed 34, 2 315 for 6 679 (35 %), where the relaxation had
/// dropped thousands of true closures and the run went on to a wrong answer.
const MISJUDGED: f64 = 0.05;

/// How many times [`solve_relaxed`] solves over the factors it keeps, re-admitting those that come
/// within [`READMIT`] times their threshold.
const READMISSION_ROUNDS: usize = 3;

/// A closure the relaxation dropped comes back when its χ² at the solve over the kept factors is within
/// this many times its threshold `c̄²`: left out of the estimate, a true closure's residual has the
/// estimate's own uncertainty of its relative pose added to its noise, so it can stand beyond `c̄²`
/// there and within it once admitted. Measured at the first such solve on 31 corrupted Manhattan worlds
/// of 10³–10⁴ poses (10–50 % false closures): the true closures the relaxation dropped stood at 1.8–4.8
/// times `c̄²` (with 4, a 2000-pose world lost the one at 4.8: TLS kept it out), the false ones at 59
/// and more; 16 is near the geometric middle of the gap. A false closure let in here still faces TLS.
const READMIT: f64 = 16.0;

/// `problem` over the factors marked in `kept`, from `values`.
fn only_factors(problem: &Problem, kept: &[bool], values: &Values) -> Problem {
    let mut origin = problem.origin.clone();
    if origin.factors.len() == problem.factors.len() {
        origin.factors = (origin.factors.iter().zip(kept))
            .filter(|&(_, &k)| k)
            .map(|(s, _)| *s)
            .collect();
    }
    Problem {
        factors: (problem.factors.iter().zip(kept))
            .filter(|&(_, &k)| k)
            .map(|(f, _)| f.clone())
            .collect(),
        origin,
        initial: values.clone(),
        ..problem.clone()
    }
}
