//! The floor of the factorization: writes a file's `Ω` (linearized at its initial estimate, the gauge held as
//! the solver holds it) as a Matrix Market file, and times graphslam's own factorization of that matrix, so
//! that `bench/cholmod.sh` can time CHOLMOD on the same matrix beside it.
//!
//! ```text
//! cargo run --release --example export_omega -- FILE.g2o OUT.mtx [RUNS]
//! ```
//!
//! Beside `OUT.mtx` it writes `OUT.perm`: graphslam's elimination order over the scalars, one 1-based index
//! a line. Prints one JSON line: the scalar dimension, the entries of `Ω`'s lower triangle and of `L`, the solver
//! `solve` picks for this system (in place, faer's, or single precision), and the median of `RUNS` (default 11)
//! numeric factorizations and of as many triangular solves.

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::linear_solver;
use graphslam::solve::linear_system::{Layout, LinearSystem};
use graphslam::solve::{LinearSolver, RobustConfig, robust::FactorWeights};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `Ω`'s lower triangle in the layout's scalar numbering (the caller's order, not the fill-reducing one:
/// CHOLMOD orders it itself), without the factor's fill blocks.
fn lower_triangle(sys: &LinearSystem) -> Vec<(usize, usize, f64)> {
    let (omega, layout) = (&sys.omega, &sys.layout);
    let mut entries = Vec::new();
    for (a, b) in omega.block_pairs() {
        let pair = omega.pair(a, b).expect("stored pair");
        let m = omega.get_block(pair);
        if a != b && m.iter().flatten().all(|&v| v == 0.0) {
            continue; // fill: in L's pattern, not in Ω's
        }
        for (i, row) in m.iter().enumerate().take(layout.dim(a)) {
            for (j, &v) in row.iter().enumerate().take(layout.dim(b)) {
                let (r, c) = (layout.offset[a] + i, layout.offset[b] + j);
                if r >= c && (v != 0.0 || r == c) {
                    entries.push((r, c, v));
                }
            }
        }
    }
    entries.sort_by_key(|&(r, c, _)| (c, r));
    entries
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let out = PathBuf::from(args.next().expect("OUT.mtx"));
    let runs: usize = args.next().map_or(11, |r| r.parse().expect("RUNS"));
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = linear_solver::system(LinearSolver::Cholesky, &problem, layout, Vec::new())
        .expect("system");
    sys.linearize(
        &problem,
        &problem.initial,
        &RobustConfig::default(),
        &FactorWeights::default(),
    );
    let entries = lower_triangle(&sys);
    let mut w = std::io::BufWriter::new(std::fs::File::create(&out).expect("create"));
    writeln!(w, "%%MatrixMarket matrix coordinate real symmetric").unwrap();
    writeln!(w, "% Ω of {} at its initial estimate", path.display()).unwrap();
    writeln!(w, "{} {} {}", sys.omega.n, sys.omega.n, entries.len()).unwrap();
    for (r, c, v) in &entries {
        writeln!(w, "{} {} {:e}", r + 1, c + 1, v).unwrap();
    }
    w.flush().unwrap();
    // graphslam's elimination order, expanded to scalars (1-based), for CHOLMOD to factorize the same L.
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(out.with_extension("perm")).expect("create"));
    for b in sys.omega.elimination_order() {
        for i in 0..sys.layout.dim(b) {
            writeln!(w, "{}", sys.layout.offset[b] + i + 1).unwrap();
        }
    }
    w.flush().unwrap();

    let t = Instant::now();
    let mut solver =
        linear_solver::analyse(LinearSolver::Cholesky, &sys, usize::MAX).expect("analyse");
    let analyse = t.elapsed().as_secs_f64();
    let saved = sys.omega.values.clone();
    let rhs: Vec<f64> = (0..sys.omega.n).map(|i| 1.0 + (i % 7) as f64).collect();
    let (mut factor, mut solve) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        sys.omega.zero(); // the values hold the matrix again, not the factor
        sys.omega.values.copy_from_slice(&saved);
        let t = Instant::now();
        solver.factorize(&mut sys, &problem).expect("factorize");
        factor.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let x = solver.solve(&sys, &rhs);
        solve.push(t.elapsed().as_secs_f64());
        assert!(x.iter().all(|v| v.is_finite()));
    }
    let kind = if sys.omega.factorizes_in_place() {
        "in-place"
    } else {
        "faer"
    };
    println!(
        "{{\"file\":\"{}\",\"n\":{},\"nnz_lower\":{},\"nnz_l\":{},\"solver\":\"{kind}\",\
         \"seconds_analyse\":{analyse:.6},\"seconds_factorize\":{:.6},\"seconds_solve\":{:.6}}}",
        path.display(),
        sys.omega.n,
        entries.len(),
        solver.factor_len(),
        median(factor),
        median(solve)
    );
}
