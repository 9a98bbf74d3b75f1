//! Robust estimation on the shared data sets with planted outliers (`graphslam::corrupt`, seed 1): pattern
//! refresh, `--robust auto` against the clean solve, the new kernels on clean files, and the outlier report
//! and lab worlds through the binary.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use graphslam::corrupt::{self, CorruptOptions, Corruption, OutlierKind};
use graphslam::eval;
use graphslam::io::{self, Format, ReadOptions};
use graphslam::report::REJECTED;
use graphslam::solve::{self, Algorithm, Options, RobustConfig, Solution};
use graphslam::{Problem, Values};

fn g2o(name: &str) -> Option<Problem> {
    let path = common::dataset(&format!("g2o/{name}.g2o"))?;
    Some(io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap())
}

fn false_loops(p: &Problem, fraction: f64) -> Corruption {
    let opts = CorruptOptions {
        fraction,
        kind: OutlierKind::Loops,
        seed: 1,
    };
    corrupt::corrupt(p, &opts).unwrap()
}

fn solve_with(p: &Problem, algorithm: Algorithm, robust: &str, refine: bool) -> Solution {
    let options = Options {
        algorithm,
        robust: RobustConfig::parse(robust).unwrap(),
        refine,
        ..Options::default()
    };
    solve::solve(p, &options).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// ATE of `est` against `reference` (position RMSE after the best rigid alignment).
fn ate(est: &Values, reference: &Values) -> f64 {
    let truth: Vec<_> = reference.poses.iter().copied().map(Some).collect();
    eval::pose_errors(&est.poses, &truth).unwrap().ate
}

/// The factors a solve rejected (final weight below `report::REJECTED`).
fn rejected(s: &Solution) -> BTreeSet<usize> {
    let w = s.weights.as_ref().expect("a robust solve has weights");
    (0..w.len()).filter(|&k| w[k] < REJECTED).collect()
}

/// Pattern refresh: the false loop closures leave the factorized pattern (one re-analysis or a few, not
/// one per iteration), and the estimate is the clean optimum: its χ² over the true factors, and the
/// robust cost, equal the clean solve's χ² to 1e-6.
#[test]
fn rejected_loop_closures_leave_the_pattern_and_the_clean_optimum_is_reached() {
    for name in ["intel", "M3500"] {
        let Some(clean) = g2o(name) else { return };
        let reference = solve::solve(&clean, &Options::default()).unwrap();
        let c = false_loops(&clean, 0.1);
        let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
        let n = rejected(&s).len();
        eprintln!(
            "{name} 10 %: {} false, {n} rejected, {} pruned, {} re-analyses, χ² {} (clean {})",
            c.false_factors.len(),
            s.pruned,
            s.summary.reanalyses,
            s.summary.chi2_final,
            reference.summary.chi2_final
        );
        assert!(s.summary.reanalyses > 0, "{name}");
        assert!(s.summary.reanalyses < s.summary.iterations, "{name}");
        assert!(
            n > 0 && s.pruned <= n && 10 * s.pruned >= 9 * n,
            "{name}: {} of {n}",
            s.pruned
        );
        let chi2 = reference.summary.chi2_final;
        assert!(
            rel(s.summary.chi2_final, chi2) < 1e-6,
            "{name}: {}",
            s.summary.chi2_final
        );
        assert!(rel(clean.chi2(&s.values), chi2) < 1e-6, "{name}");
    }
}

/// `--robust auto` on M3500 and intel with 10 % and 50 % false loop closures: the estimate is the clean
/// solve's (ATE after rigid alignment below 0.05 m), at least 99 % of the false closures are rejected and at
/// most 1 % of the true ones.
#[test]
fn robust_auto_survives_half_the_loop_closures_being_false() {
    for name in ["M3500", "intel"] {
        let Some(clean) = g2o(name) else { return };
        let reference = solve::solve(&clean, &Options::default()).unwrap();
        let true_loops: BTreeSet<usize> = (0..clean.factors.len())
            .filter(|&k| corrupt::is_loop_closure(&clean.factors[k]))
            .collect();
        for fraction in [0.1, 0.5] {
            let c = false_loops(&clean, fraction);
            let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
            let out = rejected(&s);
            let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
            let hit = out.intersection(&planted).count();
            let wrong = out.intersection(&true_loops).count();
            let e = ate(&s.values, &reference.values);
            eprintln!(
                "{name} {fraction}: ATE {e:.2e} m, {hit}/{} false rejected, {wrong}/{} true rejected, {:.3} s",
                planted.len(),
                true_loops.len(),
                s.summary.seconds_optimize
            );
            assert!(e < 0.05, "{name} {fraction}: ATE {e}");
            assert!(100 * hit >= 99 * planted.len(), "{name} {fraction}: {hit}");
            assert!(
                100 * wrong <= true_loops.len(),
                "{name} {fraction}: {wrong}"
            );
        }
    }
}
