//! The passes of one iteration over a file's system at its initial estimate, each timed alone in the
//! solver's own in-place storage: the linearization (with `Ω`'s zeroing), the cost of the factors (what a
//! trial step costs), the check of its diagonal blocks, and the numeric factorization.
//!
//! ```text
//! cargo run --release --example pass_timing -- FILE [REPEATS]
//! ```
//!
//! Prints the median and the minimum over REPEATS (default 41) of each. `GRAPHSLAM_THREADS=1` keeps the
//! passes on one thread (`solve::threads`).

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::linear_system::{Layout, LinearSystem};
use graphslam::solve::{RobustConfig, robust, robust::FactorWeights};
use std::path::PathBuf;
use std::time::Instant;

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2] * 1e3, t[0] * 1e3)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let repeats: usize = args.next().map_or(41, |r| r.parse().expect("REPEATS"));
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let active = vec![true; problem.factors.len()];
    let mut sys = LinearSystem::in_place_forced(&problem, layout, active).expect("in-place system");
    let (mut lin, mut cost, mut fac) = (Vec::new(), Vec::new(), Vec::new());
    let mut check = Vec::new();
    let mut sums = (0.0, 0.0);
    for _ in 0..repeats {
        let t = Instant::now();
        sums.0 = sys.linearize(&problem, &problem.initial, &robust, &weights);
        lin.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        sys.check_diagonal_blocks(&problem)
            .expect("diagonal blocks");
        check.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        sums.1 = robust::total_cost(&problem, &robust, &weights, &problem.initial);
        cost.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        sys.omega.factorize_in_place().expect("factorize");
        fac.push(t.elapsed().as_secs_f64());
    }
    let (l, d, c, f) = (stats(lin), stats(check), stats(cost), stats(fac));
    println!(
        "linearize {:.3} ms (min {:.3}), diagonal-block check {:.3} ms (min {:.3}), cost {:.3} ms (min {:.3}), \
         factorize {:.3} ms (min {:.3}); chi2 {:?} {:?}",
        l.0, l.1, d.0, d.1, c.0, c.1, f.0, f.1, sums.0, sums.1
    );
}
