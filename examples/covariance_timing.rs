//! How long the covariance queries take against one numeric factorization of the same system, at the
//! solution of a data set.
//!
//! ```text
//! cargo run --release --example covariance_timing -- FILE.g2o [REPEATS] [DUMP] [ROBUST]
//! ```
//!
//! Solves `FILE` (Gauss-Newton, the defaults; with `ROBUST`, e.g. `auto`, that `--robust` and its final
//! weights), then times, each the best of `REPEATS` (default 5): one
//! numeric factorization of `Ω` at the solution (pattern, ordering and symbolic analysis done beforehand),
//! `predicted_covariances` and `marginals` of every pose and landmark (both from scratch: they build
//! their own system). With `DUMP`, writes every predicted covariance and marginal there as little-endian
//! `f64`s, so two builds can be compared entry by entry.

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::covariance::{Marginals, predicted_covariances};
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem};
use graphslam::solve::{Options, RobustConfig, robust::FactorWeights};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

fn best<T>(repeats: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut t_best = f64::INFINITY;
    let mut out = None;
    for _ in 0..repeats {
        let t = Instant::now();
        let v = f();
        t_best = t_best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (t_best, out.expect("one repeat"))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().expect("FILE"));
    let repeats: usize = args.next().map_or(5, |s| s.parse().expect("REPEATS"));
    let dump = args.next().filter(|d| d != "-");
    let robust = args.next();
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    let mut options = Options::default();
    if let Some(r) = &robust {
        options.robust = RobustConfig::parse(r).expect("ROBUST");
    }
    let solution = graphslam::solve::solve(&problem, &options).expect("solve");
    let values = &solution.values;
    let weights = solution.weights.as_deref();
    if let Some(w) = weights {
        println!(
            "weights: {} factors, {} zero, {} below 0.5, {} pruned",
            w.len(),
            w.iter().filter(|&&x| x == 0.0).count(),
            w.iter().filter(|&&x| x < 0.5).count(),
            solution.pruned
        );
    }

    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = LinearSystem::for_cholesky(&problem, layout, Vec::new()).expect("system");
    let scale = FactorWeights {
        gnc: weights.map(<[f64]>::to_vec).unwrap_or_default(),
        ..FactorWeights::default()
    };
    sys.linearize(&problem, values, &RobustConfig::default(), &scale);
    let mut chol = Cholesky::new(&sys.omega).expect("symbolic");
    let (t_fact, ()) = best(repeats, || chol.factorize(&sys.omega).expect("factorize"));
    let (t_h, h) = best(repeats, || {
        predicted_covariances(&problem, values, weights).expect("predicted")
    });
    let (t_m, m) = best(repeats, || {
        Marginals::all(&problem, values, weights).expect("marginals")
    });
    println!(
        "{}: n {} |L| {} factorize {:.2} ms, predicted_covariances {:.2} ms ({:.1}x), marginals {:.2} ms ({:.1}x)",
        path.file_name().unwrap_or_default().to_string_lossy(),
        sys.omega.n,
        chol.factor_len(),
        1e3 * t_fact,
        1e3 * t_h,
        t_h / t_fact,
        1e3 * t_m,
        t_m / t_fact
    );
    if let Some(dump) = dump {
        let mut w = std::io::BufWriter::new(std::fs::File::create(dump).expect("create"));
        let numbers = h
            .iter()
            .flatten()
            .flatten()
            .chain(m.entries.iter().flat_map(|e| e.covariance.iter().flatten()));
        for v in numbers {
            w.write_all(&v.to_le_bytes()).expect("write");
        }
    }
}
