//! Does the anchor hold the frame? For a data set with ground truth: the anchor's heading against the truth's
//! direction of travel over the first metres and against the odometry's (graphslam::io::anchor), then the
//! solve's raw position RMSE, its ATE and the rotation of its best alignment onto the truth, as read and after
//! re-anchoring at the corrected heading.
//!
//! ```text
//! cargo run --release --example anchor_check -- PATH [--range-bias shared|per-beacon] [--estimate-range-scale]
//!     [--huber DELTA]
//! ```

use graphslam::eval::{align_rigid, pose_errors};
use graphslam::factors::{Factor, RobustKernel};
use graphslam::io::anchor::{self, DEFAULT_METRES, DEFAULT_TOLERANCE};
use graphslam::io::{self, Format, RangeBias, ReadOptions};
use graphslam::solve::{self, Options, RobustConfig, robust::Selector};
use graphslam::{Point2, Problem};
use std::path::PathBuf;
use std::process::ExitCode;

struct Args {
    path: PathBuf,
    read: ReadOptions,
    solve: Options,
}

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut path = None;
    let mut read = ReadOptions::default();
    let mut solve = Options::default();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--range-bias" => {
                let v = it.next().ok_or("--range-bias needs a value")?;
                read.range_bias = RangeBias::parse(&v).ok_or(format!("bad --range-bias {v}"))?;
            }
            "--estimate-range-scale" => read.estimate_range_scale = true,
            "--huber" => {
                let v = it.next().ok_or("--huber needs a value")?;
                let d: f64 = v.parse().map_err(|_| format!("bad --huber {v}"))?;
                solve.robust = RobustConfig {
                    rules: vec![(Selector::All, RobustKernel::Huber(d))],
                    ..RobustConfig::default()
                };
            }
            _ if path.is_none() => path = Some(PathBuf::from(a)),
            _ => return Err(format!("unexpected argument '{a}'")),
        }
    }
    let path = path.ok_or("usage: anchor_check PATH [options]")?;
    Ok(Args { path, read, solve })
}

/// Solve and print raw RMSE, ATE, mean heading error and the rotation of the best alignment.
fn solve_and_report(label: &str, problem: &Problem, options: &Options) -> Result<(), String> {
    let sol = solve::solve(problem, options).map_err(|e| e.to_string())?;
    let truth = problem.truth.as_ref().ok_or("no ground truth")?;
    let e = pose_errors(&sol.values.poses, &truth.poses).ok_or("no pose has a truth")?;
    let (est, tru): (Vec<Point2>, Vec<Point2>) = sol
        .values
        .poses
        .iter()
        .zip(&truth.poses)
        .filter_map(|(p, t)| t.map(|t| (p.translation(), t.translation())))
        .unzip();
    let at = |k: usize| {
        truth.poses[k].map_or(f64::NAN, |t| {
            graphslam::geometry::normalize_angle(sol.values.poses[k].theta - t.theta)
        })
    };
    println!(
        "{label:<12} heading error at pose 0 {:+.4}, pose 1 {:+.4}, pose 2 {:+.4}, last {:+.4} rad",
        at(0),
        at(1),
        at(2),
        at(truth.poses.len() - 1)
    );
    let turn = align_rigid(&est, &tru).map_or(f64::NAN, |t| t.theta);
    println!(
        "{label:<12} raw RMSE {:8.4} m   ATE {:7.4} m   final drift {:8.4} m   heading mean error {:+.4} rad   \
         MAE {:.4} rad   best alignment turns the estimate by {:+.4} rad ({:+.1}°)   [{}]",
        e.rmse_position,
        e.ate,
        e.final_drift,
        e.mean_error[2],
        e.mae[2],
        turn,
        turn.to_degrees(),
        sol.summary.stop_reason.describe()
    );
    Ok(())
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let mut problem =
        io::read_path(&args.path, Format::Auto, &args.read).map_err(|e| e.to_string())?;
    println!(
        "{}: {} poses, {} landmarks",
        problem.name,
        problem.num_poses(),
        problem.num_landmarks()
    );
    for metres in [2.0, 5.0, DEFAULT_METRES, 100.0, f64::INFINITY] {
        match anchor::check(&problem, metres) {
            Some(c) => println!(
                "first {:7.1} m ({:5} steps, to pose {:5}): anchor heading {:+.4}, truth heading {:+.4}; truth's \
                 heading against its travel as the odometry drives it: {:+.4} rad ({:+.1}°), spread {:.3}; \
                 anchor turn {:+.4}",
                c.metres,
                c.steps,
                c.pose,
                c.anchor_heading,
                c.truth_heading,
                c.disagreement,
                c.disagreement.to_degrees(),
                c.spread,
                c.turn()
            ),
            None => println!("first {metres:5.1} m: no check (no truth at pose 0, or no motion)"),
        }
    }
    solve_and_report("as read", &problem, &args.solve)?;
    match anchor::reanchor_if_turned(&mut problem, DEFAULT_METRES, DEFAULT_TOLERANCE) {
        Some(note) => {
            println!("re-anchored: {note}");
            solve_and_report("re-anchored", &problem, &args.solve)?;
        }
        None => println!(
            "the anchor agrees within {DEFAULT_TOLERANCE} rad over {DEFAULT_METRES} m: left as read"
        ),
    }
    // The experiment for a loose first link: the same prior at the truth of pose 1 as well.
    if let Some(t1) = problem
        .truth
        .as_ref()
        .and_then(|t| t.poses.get(1).copied().flatten())
    {
        let prior = problem.factors.iter().find_map(|f| match f {
            Factor::PosePrior(p) if p.pose == 0 => Some(p.clone()),
            _ => None,
        });
        if let Some(mut p) = prior {
            p.pose = 1;
            p.measurement = t1;
            problem.factors.push(Factor::PosePrior(p));
            solve_and_report("+prior on 1", &problem, &args.solve)?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("anchor_check: {e}");
            ExitCode::FAILURE
        }
    }
}
