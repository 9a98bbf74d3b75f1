//! One numeric factorization and one solve of a file's system at its initial estimate, in the solver's
//! own in-place storage ([`graphslam::solve::in_place`]) even where the solver would hand the system to
//! faer, beside faer's factorization of the same system in the same block order.
//!
//! ```text
//! cargo run --release --example factor_timing -- FILE [REPEATS]
//! ```
//!
//! Prints the median and the minimum over REPEATS (default 21) of each, and the entries of `L`: the
//! figures behind the choice between the two kernels (`in_place::prefers_supernodal`).

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem};
use graphslam::solve::ordering;
use graphslam::solve::{RobustConfig, robust::FactorWeights};
use std::path::PathBuf;
use std::time::Instant;

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let repeats: usize = args.next().map_or(21, |r| r.parse().expect("REPEATS"));
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    let gauge = problem.gauge();
    let active = vec![true; problem.factors.len()];

    let layout = Layout::new(&problem, &gauge, true);
    let mut sys = LinearSystem::in_place_forced(&problem, layout, active).expect("in-place system");
    let (mut fac, mut sol) = (Vec::new(), Vec::new());
    let mut x = Vec::new();
    for _ in 0..repeats {
        sys.linearize(&problem, &problem.initial, &robust, &weights);
        let t = Instant::now();
        sys.omega.factorize_in_place().expect("factorize");
        fac.push(t.elapsed().as_secs_f64());
        x.clone_from(&sys.b);
        let t = Instant::now();
        sys.omega.solve_with_factor(&mut x);
        sol.push(t.elapsed().as_secs_f64());
    }
    let ((fm, fmin), (sm, smin)) = (stats(fac), stats(sol));
    println!(
        "in place: factorize median {:.3} ms (min {:.3}), solve {:.3} ms (min {:.3})",
        fm * 1e3,
        fmin * 1e3,
        sm * 1e3,
        smin * 1e3
    );

    let layout = Layout::new(&problem, &gauge, true);
    let mut sys = LinearSystem::new(&problem, layout).expect("system");
    sys.linearize(&problem, &problem.initial, &robust, &weights);
    let nb = sys.omega.num_blocks();
    let order = ordering::BlockGraph::new(nb, || sys.omega.block_pairs()).amd();
    let perm = ordering::expand(&order, &sys.omega.block_dims());
    let mut chol = Cholesky::with_ordering(&sys.omega, Some(&perm)).expect("symbolic");
    let (mut fac, mut sol) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let t = Instant::now();
        chol.factorize(&sys.omega).expect("factorize");
        fac.push(t.elapsed().as_secs_f64());
        x.clone_from(&sys.b);
        let t = Instant::now();
        chol.solve_in_place(&mut x);
        sol.push(t.elapsed().as_secs_f64());
    }
    let ((fm, fmin), (sm, smin)) = (stats(fac), stats(sol));
    println!(
        "faer ({}): factorize median {:.3} ms (min {:.3}), solve {:.3} ms (min {:.3}); nnz(L) {}",
        if chol.is_supernodal() {
            "supernodal"
        } else {
            "simplicial"
        },
        fm * 1e3,
        fmin * 1e3,
        sm * 1e3,
        smin * 1e3,
        chol.factor_len()
    );
}
