//! `--robust auto` (decisions 21, 32, 40, 43): its two warm starts raced on two threads
//! ([`solve_auto`], [`gnc::Race`]), the start with the lower TLS objective kept, and the audit of the
//! accepted loop closures with its rounds ([`solve_audited`]); where both starts end too far off, the
//! robust relaxation ([`relaxed`]) or the path in windows ([`windowed`]) takes over.

use super::linear_system::LinearSystem;
use super::{
    Options, RobustStart, Solution, SolveError, audit, chordal, driver, gnc, gnc_inner_method,
    relaxed, robust, windowed,
};
use crate::graph::Problem;

/// `--robust auto` from the file's start and, on a landmark graph without loop closures whose joint
/// relaxation places every landmark and lowers χ² ([`relaxed_start`]), from the relaxation too; the
/// answer with the lower TLS objective ([`gnc::tls_objective`]) is kept, and both runs' time and
/// iterations are counted. The relaxation weighs every sighting fully, so a wrong landmark id bends it
/// (the lab's worlds with 5 % wrong ids: from it alone, lab3 seed 20 ends 37 times the clean MAE), and the
/// file's start may lie far off (Victoria Park's and dlr's composed odometry: from it alone `--robust
/// auto` rejects 743 and 1 403 sightings at TLS objectives 16 405 and 42 783, where from the relaxation
/// it rejects 3 and 130 at 5 376 and 28 178); the objective tells which.
pub(super) fn solve_from_starts(
    problem: &Problem,
    options: &Options,
) -> Result<Solution, SolveError> {
    let t = std::time::Instant::now();
    let relaxed = relaxed_start(problem, options);
    let seconds_relaxation = t.elapsed().as_secs_f64();
    let from_file = solve_audited(problem, options)?;
    let Some(relaxed) = relaxed else {
        return Ok(from_file);
    };
    let second = Problem {
        initial: relaxed,
        ..problem.clone()
    };
    let from_relaxed = solve_audited(&second, options)?;
    let gnc = options.robust.gnc.unwrap_or_default();
    let inliers = &options.robust.inliers;
    let objective = |s: &Solution| gnc::tls_objective(problem, &gnc, inliers, &s.values);
    let compared = StartsCompared {
        file: objective(&from_file),
        relaxation: objective(&from_relaxed),
        kept: "file",
    };
    let (mut kept, other, compared) = if compared.relaxation < compared.file {
        let kept = "relaxation";
        (from_relaxed, from_file, StartsCompared { kept, ..compared })
    } else {
        (from_file, from_relaxed, compared)
    };
    kept.summary.seconds_optimize += other.summary.seconds_optimize + seconds_relaxation;
    kept.summary.iterations += other.summary.iterations;
    // χ² initial stays the kept start's: the report names that start (`init`).
    kept.compared_starts = Some(compared);
    Ok(kept)
}

/// The TLS objectives at the answers `--robust auto` reached from the file's start and from the joint
/// relaxation ([`solve_from_starts`]), and which start's answer was kept (`file` or `relaxation`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StartsCompared {
    /// The start whose answer was kept.
    pub kept: &'static str,
    /// The TLS objective of the answer from the file's start.
    pub file: f64,
    /// The TLS objective of the answer from the joint relaxation.
    pub relaxation: f64,
}

/// The joint relaxation of `problem` as a second start for `--robust auto` ([`solve_from_starts`]):
/// where the caller left the start to the solver (`RobustConfig::relaxed_start`), the graph has
/// landmarks that the relaxation places ([`chordal::joint::applies`]) and no loop closures (a pose
/// graph's relaxation is the robust one of `--init chordal`), and the relaxation lowers χ² from the
/// file's start (a second pass that starts at an answer keeps it).
fn relaxed_start(problem: &Problem, options: &Options) -> Option<crate::graph::Values> {
    if !options.robust.relaxed_start
        || problem.factors.iter().any(|f| f.is_loop_closure())
        || !chordal::joint::applies(problem)
    {
        return None;
    }
    let relaxed = chordal::chordal(problem, &problem.initial).ok()?;
    (problem.chi2(&relaxed) < problem.chi2(&problem.initial)).then_some(relaxed)
}

/// `--robust auto` with its audit ([`audit`]): while accepted loop closures stand out by their deleted
/// residuals, solve again from the answer with them held as known outliers (at most [`audit::MAX_ROUNDS`]
/// times). An answer that did not converge is not audited. The times and iterations of every round are
/// counted; the starts reported are the last round's, the initial χ² the file's.
pub(super) fn solve_audited(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let audit_round = (!options.robust.no_audit).then_some(1);
    let relax = chordal::relaxation_judges(problem);
    let (mut solution, mut early, mut sys) = solve_auto(problem, options, audit_round, relax)?;
    let mut options = options.clone();
    widen_through_tail(problem, &mut options, &mut solution, &mut early, &mut sys)?;
    // Each round's solve reports its own run; the scale holds for all of them.
    let widened = solution.loop_threshold_scale;
    if options.robust.no_audit {
        return Ok(solution);
    }
    let mut audited = Vec::new();
    let (mut seconds, mut iterations) = (0.0, 0);
    let chi2_initial = solution.summary.chi2_initial;
    for round in 1..=audit::MAX_ROUNDS {
        // Closures a creeping warm phase dropped ([`gnc::CREEP_ITERATIONS`]) stay out of later rounds.
        let dropped = std::mem::take(&mut solution.audited);
        options
            .robust
            .outliers
            .extend(dropped.iter().map(|s| s.factor));
        audited.extend(dropped);
        // The deleted residuals are those of an optimum: an answer that ran out of iterations has not
        // separated its closures (city10000 with half its closures false, `corrupt --seed 34`: the far
        // path's TLS at its 100-iteration limit; the suspects found there sent a second round into GNC
        // from the convex end, 6·10⁷-entry factors, for more than a quarter of an hour).
        if !solution.summary.stop_reason.converged() {
            break;
        }
        let t = std::time::Instant::now();
        let found = match early.take() {
            Some(found) => found?,
            None => audit::suspects(problem, &solution, &options.robust, round, sys.as_mut())?,
        };
        seconds += t.elapsed().as_secs_f64();
        if found.is_empty() {
            break;
        }
        options
            .robust
            .outliers
            .extend(found.iter().map(|s| s.factor));
        options.robust.outliers.sort_unstable();
        audited.extend(found);
        seconds += solution.summary.seconds_optimize;
        iterations += solution.summary.iterations;
        // From the answer, not the file's start: the warm phase's kernel weighs again the true closures
        // the bend had TLS reject, and they pull it out (M3500 with half its closures false, seeds 7, 9
        // and 11: 3–4 iterations instead of 10–11, the same answers).
        let from_answer = Problem {
            initial: std::mem::take(&mut solution.values),
            ..problem.clone()
        };
        (solution, early, sys) = solve_auto(&from_answer, &options, Some(round + 1), false)?;
    }
    audited.append(&mut solution.audited);
    solution.loop_threshold_scale = widened;
    solution.summary.seconds_optimize += seconds;
    solution.summary.iterations += iterations;
    solution.summary.chi2_initial = chi2_initial;
    solution.audited = audited;
    Ok(solution)
}

/// Where the loop closures `solution` rejects show a heavy tail just beyond their threshold
/// ([`gnc::tail_scale`]), solve again from its answer with the closures' threshold widened through the
/// tail (the scale kept in `options` for the audit's rounds), once. The closures a creeping start dropped
/// stay out; the time and iterations of both solves are counted.
fn widen_through_tail(
    problem: &Problem,
    options: &mut Options,
    solution: &mut Solution,
    early: &mut Option<Audit>,
    sys: &mut Option<LinearSystem>,
) -> Result<(), SolveError> {
    if !solution.summary.stop_reason.converged() {
        return Ok(());
    }
    let t = std::time::Instant::now();
    let found = gnc::tail_scale(problem, &solution.values, &options.robust);
    solution.summary.seconds_optimize += t.elapsed().as_secs_f64();
    let Some(scale) = found else {
        return Ok(());
    };
    let mut gnc = options.robust.gnc.unwrap_or_default();
    gnc.loop_scale *= scale;
    options.robust.gnc = Some(gnc);
    let dropped = std::mem::take(&mut solution.audited);
    options
        .robust
        .outliers
        .extend(dropped.iter().map(|s| s.factor));
    options.robust.outliers.sort_unstable();
    let from_answer = Problem {
        initial: std::mem::take(&mut solution.values),
        ..problem.clone()
    };
    let audit_round = (!options.robust.no_audit).then_some(1);
    let (mut again, audit, system) = solve_auto(&from_answer, options, audit_round, false)?;
    let first = &solution.summary;
    again.summary.seconds_optimize += first.seconds_optimize;
    again.summary.iterations += first.iterations;
    again.summary.chi2_initial = first.chi2_initial;
    again.audited.splice(0..0, dropped);
    again.loop_threshold_scale = Some(gnc.loop_scale);
    (*solution, *early, *sys) = (again, audit, system);
    Ok(())
}

/// An audit's suspects ([`audit::suspects`]), or why it could not be made.
pub(super) type Audit = Result<Vec<audit::Suspect>, SolveError>;

/// `--robust auto`: TLS after each of [`gnc::WARM_KERNELS`]' warm phases, the two runs side by side on two
/// threads; the answer with the lower TLS objective is kept (ties: the first). One warm kernel alone settles
/// in a wrong basin on some graphs (measured in docs/BENCHMARKS.md: Geman-McClure on one of eighteen
/// corrupted files, DCS on another), and the objective tells the wrong basin from the right one: a true loop
/// closure rejected costs its threshold. A start given up ([`gnc::Race`]) is not kept.
///
/// With `audit_round`, the start that ends while the other still runs audits its answer at once, on the
/// core the other leaves free ([`audit::suspects`] for that round); the audit comes back beside the kept
/// answer when it was that start's. The audit is a function of the answer alone, so the outcome does
/// not depend on which start ended first.
///
/// With `relax`, when both warm phases end too far from the answer (each parks, [`gnc::Race::park`]),
/// the run goes on from the robust chordal relaxation instead ([`relaxed::solve_relaxed`]).
pub(super) fn solve_auto(
    problem: &Problem,
    options: &Options,
    audit_round: Option<usize>,
    relax: bool,
) -> Result<(Solution, Option<Audit>, Option<LinearSystem>), SolveError> {
    let start = std::time::Instant::now();
    let race = gnc::Race::default();
    let run = |index: usize| run_start(problem, options, &race, index, audit_round, relax);
    let (first, second) = std::thread::scope(|scope| {
        let other = scope.spawn(|| run(1));
        let first = run(0);
        (first, other.join())
    });
    let second = second.unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    let wall = start.elapsed().as_secs_f64();
    if let (Ok(x), Ok(y)) = (&first, &second)
        && x.far
        && y.far
    {
        let mut attempt = first?.solution;
        attempt.summary.seconds_optimize = wall;
        let t = std::time::Instant::now();
        return match relaxed::solve_relaxed(problem, options, audit_round, attempt) {
            Ok(relaxed::Relaxed::Solved(relaxed)) => Ok(*relaxed),
            // The relaxation's small-angle model does not fit the file's noise: the path in windows.
            Ok(relaxed::Relaxed::Misjudged(spent)) => {
                windowed::solve_windowed(problem, options, audit_round, *spent)
            }
            // Nothing holds some pose without the closures the relaxation dropped (a graph of loop
            // closures alone): the run goes as before, GNC from the convex end after the warm phases.
            Err(_) => {
                let mut again = solve_auto(problem, options, audit_round, false)?;
                again.0.summary.seconds_optimize += wall + t.elapsed().as_secs_f64();
                Ok(again)
            }
        };
    }
    let (best, other) = match (first, second) {
        (Ok(x), Ok(y)) => keep_better(x, y),
        (Ok(x), Err(_)) | (Err(_), Ok(x)) => (x, None),
        (Err(e), Err(_)) => return Err(e),
    };
    let Ended {
        mut solution,
        mut start,
        audit,
        sys,
        ..
    } = best;
    start.kept = true;
    solution.starts = std::iter::once(start).chain(other).collect();
    // Both starts ran at once: the optimize time is the wall time of the pair.
    solution.summary.seconds_optimize = wall;
    Ok((solution, audit, sys))
}

/// Start `index` of `--robust auto` ([`gnc::WARM_KERNELS`]`[index]`), racing the other in `race`; with
/// `audit_round`, it audits its answer if it ends while the other still runs; with `relax`, it stops
/// where both warm phases ended too far ([`gnc::Gnc::relaxing_when_far`]).
fn run_start(
    problem: &Problem,
    options: &Options,
    race: &gnc::Race,
    index: usize,
    audit_round: Option<usize>,
    relax: bool,
) -> Result<Ended, SolveError> {
    let gnc = robust::GncOptions {
        from_convex: false,
        ..options.robust.gnc.unwrap_or_default()
    };
    let inliers = &options.robust.inliers[..];
    let kernel = gnc::WARM_KERNELS[index];
    let entry = gnc::RaceEntry { race, start: index };
    let mut policy = gnc::Gnc::new(
        problem,
        gnc,
        inliers,
        Some(kernel),
        gnc_inner_method(options),
    )
    .racing(race, index)
    .auditing(audit_round)
    .relaxing_when_far(relax);
    let (mut solution, mut sys) = driver::run_keeping(problem, options, &mut policy)?;
    solution.audited = policy.take_dropped();
    policy.agreed_at_end();
    let objective = gnc::tls_objective(problem, &gnc, inliers, &solution.values);
    let abandoned = policy.abandoned();
    let work = policy.work();
    let final_inliers = policy.final_inliers();
    race.finish(
        entry.start,
        if abandoned { f64::INFINITY } else { objective },
        work,
        final_inliers,
    );
    let audit = match audit_round {
        Some(round) if !abandoned && !race.other_finished(index) => {
            let robust = &options.robust;
            Some(audit::suspects(
                problem,
                &solution,
                robust,
                round,
                Some(&mut sys),
            ))
        }
        _ => None,
    };
    let mut start = RobustStart {
        kernel: kernel.to_string(),
        tls_objective: objective,
        iterations: solution.summary.iterations,
        seconds: solution.summary.seconds_optimize,
        work,
        abandoned,
        given_up: None,
        kept: false,
    };
    if let Some((mark, why)) = policy.given_up() {
        start.reported_at(mark, why);
    }
    Ok(Ended {
        solution,
        start,
        audit,
        marks: policy.take_marks(),
        final_inliers,
        far: policy.far(),
        // An audit made here leaves the factor in `sys`; the next would linearize it again anyway.
        sys: Some(sys),
    })
}

/// The start to keep, and the other's report: each judged against the other once both have ended
/// ([`Ended::judged_against`]); then not given up, and the lower TLS objective (ties: the first).
///
/// `x` is the agreeing start ([`gnc::AGREEING_START`]). `y` is judged against `x`'s end first, then the
/// agreement is sought over `y`'s marks up to that verdict: a `y` that learnt of `x`'s end only after its
/// own (it ran ahead) then counts the same marks as one that stopped at the verdict, so the start kept
/// does not depend on which thread ran ahead (city10000 with half its closures false, `corrupt --seed
/// 46`: before, `x` was kept in some runs and `y` in others, 19 or 23 iterations).
fn keep_better(mut x: Ended, mut y: Ended) -> (Ended, Option<RobustStart>) {
    y.judged_against(&x);
    x.agreed_with(&y);
    x.judged_against(&y);
    let rank = |s: &RobustStart| (s.abandoned, s.tls_objective);
    if rank(&y.start) < rank(&x.start) {
        (y, Some(x.start))
    } else {
        (x, Some(y.start))
    }
}

/// How one of `--robust auto`'s starts ended.
struct Ended {
    solution: Solution,
    start: RobustStart,
    /// Its audit, when it ended while the other still ran.
    audit: Option<Audit>,
    /// Where it stood at each iteration ([`gnc::Mark`]).
    marks: Vec<gnc::Mark>,
    /// Its final inliers, hashed, when its TLS weights were frozen at the end.
    final_inliers: Option<u64>,
    /// Its last linear system, for the audit's marginals.
    sys: Option<LinearSystem>,
    /// It stopped where both warm phases ended too far ([`gnc::Gnc::far`]).
    far: bool,
}

impl Ended {
    /// The rules of [`gnc::verdict`], applied again once both have ended (each may have ended before it
    /// learnt how the other did): a start that repeats `other`, or stalled above it, past the work at
    /// which `other` ended, is not kept.
    fn judged_against(&mut self, other: &Ended) {
        let (o, s) = (&other.start, &self.start);
        if o.abandoned || s.abandoned {
            return;
        }
        if let Some((mark, why)) =
            gnc::verdict(&self.marks, (o.tls_objective, o.work, other.final_inliers))
        {
            self.start.reported_at(mark, why);
        }
    }
}

impl Ended {
    /// [`gnc::agreement`] on the whole runs, for start [`gnc::AGREEING_START`] (`self`, which may have
    /// ended before it learnt of it): given up at its mark of the first pair, unless an earlier verdict
    /// gave it up. `other`'s marks count up to where it was given up (it ran on until it learnt that).
    fn agreed_with(&mut self, other: &Ended) {
        let upto = match other.start.given_up {
            Some(_) => other
                .marks
                .iter()
                .position(|m| m.work >= other.start.work)
                .map_or(other.marks.len(), |i| i + 1),
            None => other.marks.len(),
        };
        let Some(i) = gnc::agreement(&self.marks, &other.marks[..upto], f64::INFINITY) else {
            return;
        };
        let mark = self.marks[i];
        if !self.start.abandoned || mark.work < self.start.work {
            self.start.reported_at(mark, gnc::GiveUp::Agreed);
        }
    }
}

impl RobustStart {
    /// A start given up, reported where the verdict fell (it may have learnt it iterations later).
    fn reported_at(&mut self, mark: gnc::Mark, why: gnc::GiveUp) {
        self.tls_objective = mark.objective;
        self.iterations = mark.iterations;
        self.work = mark.work;
        self.abandoned = true;
        self.given_up = Some(why);
    }
}
