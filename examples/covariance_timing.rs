//! How long the covariance queries take against one numeric factorization of the same system, at the
//! solution of a data set.
//!
//! ```text
//! cargo run --release --example covariance_timing -- FILE.g2o [REPEATS] [DUMP] [ROBUST] [drop-rejected]
//! ```
//!
//! With `drop-rejected` (after a robust solve), the factors of weight 0 are taken out of the problem
//! before the covariance queries: what they cost in fill when they stay in `Ω`'s pattern.
//!
//! Solves `FILE` (Gauss-Newton, the defaults; with `ROBUST`, e.g. `auto`, that `--robust` and its final
//! weights), then times, each the best of `REPEATS` (default 5): one
//! numeric factorization of `Ω` at the solution (pattern, ordering and symbolic analysis done beforehand),
//! `predicted_covariances` and `marginals` of every pose and landmark (both from scratch: they build
//! their own system), and after a robust solve `predicted_covariances_of_kept`. With `DUMP`, writes every predicted covariance and marginal there as little-endian
//! `f64`s, so two builds can be compared entry by entry. Times are wall clock and this thread's CPU time (the
//! latter moves less on a loaded machine).

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::covariance::{
    Marginals, predicted_covariances, predicted_covariances_of_kept,
};
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem};
use graphslam::solve::{Options, RobustConfig, robust::FactorWeights};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// This thread's CPU time (s): on a loaded machine it moves less than the wall clock.
fn cpu_seconds() -> f64 {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec that we own.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        0.0
    }
}

/// The best wall-clock and the best CPU time of `repeats` runs of `f`, and its last result.
fn best<T>(repeats: usize, mut f: impl FnMut() -> T) -> ((f64, f64), T) {
    let (mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY);
    let mut out = None;
    for _ in 0..repeats {
        let (t, c) = (Instant::now(), cpu_seconds());
        let v = f();
        cpu = cpu.min(cpu_seconds() - c);
        wall = wall.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    ((wall, cpu), out.expect("one repeat"))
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
    let mut solution = graphslam::solve::solve(&problem, &options).expect("solve");
    let mut problem = problem;
    if args.next().as_deref() == Some("drop-rejected")
        && let Some(w) = solution.weights.take()
    {
        let keep: Vec<bool> = w.iter().map(|&x| x != 0.0).collect();
        let mut k = 0;
        problem.factors.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        solution.weights = Some(w.into_iter().filter(|&x| x != 0.0).collect());
        println!(
            "dropped the factors of weight 0: {} left",
            problem.factors.len()
        );
    }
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
    let ms = |t: (f64, f64)| format!("{:.2} ms (cpu {:.2})", 1e3 * t.0, 1e3 * t.1);
    println!(
        "{}: n {} |L| {} factorize {}, predicted_covariances {} = {:.1}x (cpu {:.1}x), marginals {} = {:.1}x (cpu {:.1}x)",
        path.file_name().unwrap_or_default().to_string_lossy(),
        sys.omega.n,
        chol.factor_len(),
        ms(t_fact),
        ms(t_h),
        t_h.0 / t_fact.0,
        t_h.1 / t_fact.1,
        ms(t_m),
        t_m.0 / t_fact.0,
        t_m.1 / t_fact.1,
    );
    if let Some(w) = weights {
        let (t_k, _) = best(repeats, || {
            predicted_covariances_of_kept(&problem, values, w).expect("kept")
        });
        println!(
            "predicted_covariances_of_kept {} = {:.1}x (cpu {:.1}x)",
            ms(t_k),
            t_k.0 / t_fact.0,
            t_k.1 / t_fact.1
        );
    }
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
