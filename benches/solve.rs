//! Criterion benchmarks of `graphslam::solve::solve` on the shared data sets.
//!
//! Each benchmark times one whole solve from the file's initial estimate with the default options
//! (Levenberg-Marquardt, g2o-like settings, sparse Cholesky; `lm-schur`: the same with the landmarks
//! eliminated by the Schur solver): symbolic analysis, every linearization, factorization and update. Reading the file is done once, outside the timing. The side-by-side comparison with g2o, GTSAM
//! and factrs is `bench/compare.sh`; this bench is for tracking graphslam's own speed between commits:
//!
//!     cargo bench --bench solve            # all
//!     cargo bench --bench solve -- intel   # one
//!     cargo bench --bench solve -- --test  # each once, as a test
//!
//! Data come from `$GRAPHSLAM_DATA` or `<crate>/../shared/datasets`. When a file is missing the benchmark is
//! skipped with a message, unless `CI=true`, where that is an error.
//!
//! The lab's simulated worlds (seed 1) are solved the lab's way: GraphSLAM steps, stop when the largest
//! state change is below 1e-4, at most 20 iterations (lab3 with its tuned noise and iteration limit); the
//! simulation itself is not timed.

use criterion::{Criterion, criterion_group, criterion_main};
use graphslam::graph::Problem;
use graphslam::io::{Format, ReadOptions, read_path};
use graphslam::lab::LabCase;
use graphslam::sim::{World, simulate};
use graphslam::solve::{Algorithm, LinearSolver, Options, solve};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn data_dir() -> PathBuf {
    match std::env::var_os("GRAPHSLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/datasets"),
    }
}

/// The problem in `relative` (under the data folder), or `None` (skip) when the file is not there.
fn load(relative: &str) -> Option<Problem> {
    let path = data_dir().join(relative);
    if !path.is_file() {
        let msg = format!(
            "{} not found (set GRAPHSLAM_DATA to the data folder)",
            path.display()
        );
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{msg}");
        }
        eprintln!("skipping: {msg}");
        return None;
    }
    match read_path(&path, Format::Auto, &ReadOptions::default()) {
        Ok(problem) => Some(problem),
        Err(e) => panic!("cannot read {}: {e}", path.display()),
    }
}

/// Benchmarks one solve of `file` with `options` under the name `id`.
fn bench_file(c: &mut Criterion, id: &str, file: &str, options: &Options) {
    if let Some(problem) = load(file) {
        bench_problem(c, id, &problem, options);
    }
}

/// Benchmarks one solve of `problem` with `options` under the name `id`.
fn bench_problem(c: &mut Criterion, id: &str, problem: &Problem, options: &Options) {
    // Fail here, once, rather than timing a solver that errors out.
    if let Err(e) = solve(problem, options) {
        panic!("{id}: solve failed: {e}");
    }
    let mut group = c.benchmark_group("solve");
    // A solve takes 0.01-1 s: few samples, enough time for them.
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(8));
    group.bench_function(id, |b| {
        b.iter(|| solve(black_box(problem), black_box(options)))
    });
    group.finish();
}

fn pose_graphs(c: &mut Criterion) {
    let lm = Options::default();
    bench_file(c, "intel/lm", "g2o/intel.g2o", &lm);
    bench_file(c, "M3500/lm", "g2o/M3500.g2o", &lm);
}

fn landmarks(c: &mut Criterion) {
    let lm = Options::default();
    bench_file(
        c,
        "simulation-pose-landmark/lm",
        "g2o/simulation-pose-landmark.g2o",
        &lm,
    );
    let graphslam = Options {
        algorithm: Algorithm::Graphslam,
        ..Options::default()
    };
    bench_file(
        c,
        "simulation-pose-landmark/graphslam",
        "g2o/simulation-pose-landmark.g2o",
        &graphslam,
    );
    bench_file(c, "dlr/lm", "g2o/dlr.g2o", &lm);
    // The same LM steps with the landmarks eliminated (Thrun's reduction as the linear solver).
    let lm_schur = Options {
        linear_solver: LinearSolver::Schur,
        ..Options::default()
    };
    bench_file(
        c,
        "simulation-pose-landmark/lm-schur",
        "g2o/simulation-pose-landmark.g2o",
        &lm_schur,
    );
    bench_file(c, "dlr/lm-schur", "g2o/dlr.g2o", &lm_schur);
}

fn lab_worlds(c: &mut Criterion) {
    let cases = [
        LabCase::new(World::Lab1, 1),
        LabCase::new(World::Lab2, 1),
        LabCase::tuned(World::Lab3, 1),
    ];
    for case in cases {
        let problem = simulate(case.world, &case.sim).unwrap();
        let options = Options {
            algorithm: case.algorithm,
            max_iterations: case.max_iterations,
            state_tolerance: Some(case.tolerance),
            ..Options::default()
        };
        let id = format!("{}/{}", case.label, case.algorithm.name());
        bench_problem(c, &id, &problem, &options);
    }
}

// No HTML plots: criterion's plotting backend needs system fonts this project does not install (it panics
// without them); the numbers are printed and kept in target/criterion either way.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = pose_graphs, landmarks, lab_worlds
}
criterion_main!(benches);
