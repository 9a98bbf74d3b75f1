//! `--robust auto` from far off where the robust relaxation misjudges the closures: the path in growing
//! windows (docs/DESIGN.md decision 21).
//!
//! The relaxation's small-angle model fits Manhattan-like worlds; on a file with real noise it can keep
//! false closures and drop true ones (city10000 with half its closures false, `corrupt --seed 34`: it
//! kept 16 678 of the 26 031 factors, and the solve over them ended at χ² 3.7·10⁸). Within a stretch of
//! the path the composed odometry has drifted little, so there the closures are near and the warm starts
//! judge them. [`solve_windowed`] solves the first [`WINDOWS`]th of the poses with every factor among
//! them, attaches the next stretch of the file's start to the last pose solved, solves again, and so on;
//! the last window is the whole problem, from an estimate whose closures are all near, audited as usual.

use super::auto::{Audit, solve_auto};
use super::{LinearSystem, Options, Solution, SolveError, continued};
use crate::factors::Var;
use crate::graph::{Problem, Values};

/// How many windows the path is cut into (the last is the whole problem). Measured on city10000 with
/// half its closures false, seed 34: five windows of 2 000 poses, each converged, 2.4 s in all, ending at
/// the clean optimum with every false closure rejected and no true one (the clean solve takes 0.2–0.3 s;
/// the warm starts and the relaxation before the windows, 35 s).
pub const WINDOWS: usize = 5;

/// `--robust auto` over growing windows of the path, for a pose graph whose poses are numbered along it
/// (no landmarks or calibrations; [`super::chordal::relaxation_judges`]). `spent` is what the runs before
/// this one cost (their time and iterations are counted in the answer). The last window's audit and
/// system are returned as [`solve_auto`] returns them. With [`Options::record_estimates`], each window's
/// iterates are recorded over the whole path (the poses beyond the window attached as the next window
/// will attach them); its rows' χ² are the window's own.
pub(super) fn solve_windowed(
    problem: &Problem,
    options: &Options,
    audit_round: Option<usize>,
    spent: Solution,
) -> Result<(Solution, Option<Audit>, Option<LinearSystem>), SolveError> {
    let n = problem.num_poses();
    let mut estimate = problem.initial.poses.clone();
    let mut before = spent;
    let mut solved = 0;
    for w in 1..WINDOWS {
        let k = n * w / WINDOWS;
        if k <= solved + 1 {
            continue;
        }
        attach(&mut estimate, &problem.initial.poses, solved, k);
        let (part, kept) = first_poses(problem, k, &estimate);
        let within = Options {
            robust: super::RobustConfig {
                inliers: renumbered(&options.robust.inliers, &kept),
                outliers: renumbered(&options.robust.outliers, &kept),
                ..options.robust.clone()
            },
            ..options.clone()
        };
        // A stretch that its own factors do not hold (a gap in the odometry, bridged only later on):
        // the whole problem from what was solved so far.
        let Ok((mut answer, _, _)) = solve_auto(&part, &within, None, false) else {
            break;
        };
        estimate[..k].copy_from_slice(&answer.values.poses);
        // The window's iterates cover its own poses; recorded whole, the rest of the path as it will
        // be attached next, so that every row of the trace has an estimate of the whole problem.
        for iterate in &mut answer.trace.estimates {
            let mut poses = iterate.poses.clone();
            poses.extend_from_slice(&problem.initial.poses[k..]);
            attach(&mut poses, &problem.initial.poses, k, n);
            *iterate = Values {
                poses,
                ..problem.initial.clone()
            };
        }
        before = continued(before, answer);
        solved = k;
    }
    attach(&mut estimate, &problem.initial.poses, solved, n);
    let whole = Problem {
        initial: Values {
            poses: estimate,
            ..problem.initial.clone()
        },
        ..problem.clone()
    };
    let (answer, audit, sys) = solve_auto(&whole, options, audit_round, false)?;
    let mut joined = continued(before, answer);
    joined.summary.chi2_initial = problem.chi2(&problem.initial);
    Ok((joined, audit, sys))
}

/// Poses `from..to` of the file's start, moved rigidly so that the last solved pose (`from − 1`) sits
/// where the estimate has it: the stretch keeps the shape the file gives it (the composed odometry).
fn attach(
    estimate: &mut [crate::geometry::Pose2],
    start: &[crate::geometry::Pose2],
    from: usize,
    to: usize,
) {
    let Some(last) = from.checked_sub(1) else {
        return;
    };
    let frame = estimate[last];
    let origin = start[last];
    for i in from..to {
        estimate[i] = frame.compose(&origin.between(&start[i]));
    }
}

/// Factor indices `of` the whole problem (sorted) as indices among the factors marked in `kept`.
fn renumbered(of: &[usize], kept: &[bool]) -> Vec<usize> {
    let mut next = 0;
    let new: Vec<Option<usize>> = kept
        .iter()
        .map(|&k| {
            k.then(|| {
                next += 1;
                next - 1
            })
        })
        .collect();
    of.iter()
        .filter_map(|&k| new.get(k).copied().flatten())
        .collect()
}

/// The problem over its first `k` poses and the factors among them, from `estimate`; and which of the
/// problem's factors it kept.
fn first_poses(
    problem: &Problem,
    k: usize,
    estimate: &[crate::geometry::Pose2],
) -> (Problem, Vec<bool>) {
    let within =
        |f: &crate::factors::Factor| f.vars().iter().all(|v| matches!(*v, Var::Pose(i) if i < k));
    let keep: Vec<bool> = problem.factors.iter().map(within).collect();
    let mut origin = problem.origin.clone();
    if origin.factors.len() == problem.factors.len() {
        origin.factors = (origin.factors.iter().zip(&keep))
            .filter(|&(_, &k)| k)
            .map(|(s, _)| *s)
            .collect();
    }
    origin.poses.truncate(k);
    let head = |v: &[f64]| v.get(..k).map_or_else(Vec::new, <[f64]>::to_vec);
    let part = Problem {
        name: problem.name.clone(),
        origin,
        initial: Values {
            poses: estimate[..k].to_vec(),
            ..problem.initial.clone()
        },
        pose_ids: problem.pose_ids[..k.min(problem.pose_ids.len())].to_vec(),
        landmark_ids: problem.landmark_ids.clone(),
        bias_names: problem.bias_names.clone(),
        fixed: problem.fixed[..k.min(problem.fixed.len())].to_vec(),
        factors: (problem.factors.iter().zip(&keep))
            .filter(|&(_, &k)| k)
            .map(|(f, _)| f.clone())
            .collect(),
        truth: None,
        pose_times: head(&problem.pose_times),
    };
    (part, keep)
}
