//! Criterion benchmarks of `graphslam::solve::solve` on the shared data sets.
//!
//! Each benchmark times one whole solve from the file's initial estimate with the default options
//! (Levenberg-Marquardt, g2o-like settings): symbolic analysis, every linearization, factorization and
//! update. Reading the file is done once, outside the timing. The side-by-side comparison with g2o, GTSAM
//! and factrs is `bench/compare.sh`; this bench is for tracking graphslam's own speed between commits:
//!
//!     cargo bench --bench solve            # all
//!     cargo bench --bench solve -- intel   # one
//!
//! Data come from `$GRAPHSLAM_DATA` or `<crate>/../shared/datasets`. When a file is missing the benchmark is
//! skipped with a message, unless `CI=true`, where that is an error.
//!
//! Not yet here: the lab's simulated worlds (`graphslam::sim`), to be added once that module exists.

use criterion::{Criterion, criterion_group, criterion_main};
use graphslam::graph::Problem;
use graphslam::io::{Format, ReadOptions, read_path};
use graphslam::solve::{Algorithm, Options, solve};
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
fn bench_solve(c: &mut Criterion, id: &str, file: &str, options: &Options) {
    let Some(problem) = load(file) else { return };
    // Fail here, once, rather than timing a solver that errors out.
    if let Err(e) = solve(&problem, options) {
        panic!("{id}: solve failed: {e}");
    }
    let mut group = c.benchmark_group("solve");
    // A solve takes 0.05-1 s: few samples, enough time for them.
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(8));
    group.bench_function(id, |b| {
        b.iter(|| solve(black_box(&problem), black_box(options)))
    });
    group.finish();
}

fn pose_graphs(c: &mut Criterion) {
    let lm = Options::default();
    bench_solve(c, "intel/lm", "g2o/intel.g2o", &lm);
    bench_solve(c, "M3500/lm", "g2o/M3500.g2o", &lm);
}

fn landmarks(c: &mut Criterion) {
    let lm = Options::default();
    bench_solve(
        c,
        "simulation-pose-landmark/lm",
        "g2o/simulation-pose-landmark.g2o",
        &lm,
    );
    let graphslam = Options {
        algorithm: Algorithm::Graphslam,
        ..Options::default()
    };
    bench_solve(
        c,
        "simulation-pose-landmark/graphslam",
        "g2o/simulation-pose-landmark.g2o",
        &graphslam,
    );
    bench_solve(c, "dlr/lm", "g2o/dlr.g2o", &lm);
}

criterion_group!(benches, pose_graphs, landmarks);
criterion_main!(benches);
