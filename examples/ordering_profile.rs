//! Where a large solve's factorization time goes: the ordering (AMD on the scalar pattern against AMD on the
//! block graph, expanded), the fill it gives and one numeric factorization with each, on one or two threads.
//!
//! ```text
//! cargo run --release --example ordering_profile -- FILE.g2o [chordal,scalar,block,nd]
//! ```
//!
//! `chordal` times the chordal start (which orders its own systems); `scalar`, `block` and `nd` order the
//! solve's system by AMD on the scalars, AMD on the blocks or METIS on the blocks and factorize it once
//! (`GRAPHSLAM_THREADS=1` for one thread).

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem};
use graphslam::solve::ordering;
use graphslam::solve::{RobustConfig, robust::FactorWeights};
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let path = PathBuf::from(std::env::args().nth(1).expect("FILE"));
    let t = Instant::now();
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).expect("read");
    println!("read {:.2} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = LinearSystem::new(&problem, layout).expect("system");
    println!(
        "pattern {:.2} s: {} scalars, {} block pairs",
        t.elapsed().as_secs_f64(),
        sys.omega.n,
        sys.omega.num_block_pairs()
    );
    let t = Instant::now();
    sys.linearize(
        &problem,
        &problem.initial,
        &RobustConfig::default(),
        &FactorWeights::default(),
    );
    println!("linearize {:.2} s", t.elapsed().as_secs_f64());
    let which = std::env::args()
        .nth(2)
        .unwrap_or_else(|| "scalar,block".into());
    for name in which.split(',') {
        let t = Instant::now();
        if name == "chordal" {
            let v =
                graphslam::solve::chordal::chordal(&problem, &problem.initial).expect("chordal");
            let tc = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let chi2 = problem.chi2(&v);
            println!(
                "chordal {tc:.4} s (its nested dissection included), chi2 {chi2:.2} in {:.4} s",
                t.elapsed().as_secs_f64()
            );
            continue;
        }
        let mut chol = match name {
            "scalar" => Cholesky::with_ordering(&sys.omega, None).expect("symbolic"),
            "nd" => {
                let nb = sys.omega.num_blocks();
                let order = ordering::BlockGraph::new(nb, || sys.omega.block_pairs())
                    .nested_dissection(&sys.omega.block_dims())
                    .expect("metis");
                let tb = t.elapsed().as_secs_f64();
                let perm = ordering::expand(&order, &sys.omega.block_dims());
                println!("  block nd {tb:.4} s");
                Cholesky::with_ordering(&sys.omega, Some(&perm)).expect("symbolic")
            }
            _ => {
                let nb = sys.omega.num_blocks();
                let order = ordering::BlockGraph::new(nb, || sys.omega.block_pairs()).amd();
                let tb = t.elapsed().as_secs_f64();
                let perm = ordering::expand(&order, &sys.omega.block_dims());
                println!("  block amd {tb:.4} s");
                Cholesky::with_ordering(&sys.omega, Some(&perm)).expect("symbolic")
            }
        };
        let ts = t.elapsed().as_secs_f64();
        // The best of three numeric factorizations (the first also faults the factor's pages in).
        let mut tf = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            chol.factorize(&sys.omega).expect("factorize");
            tf = tf.min(t.elapsed().as_secs_f64());
        }
        let t = Instant::now();
        let mut x = sys.b.clone();
        chol.solve_in_place(&mut x);
        let tsol = t.elapsed().as_secs_f64();
        let hash = x.iter().fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
        println!("  solution hash {hash:016x}");
        println!(
            "{name}: symbolic {ts:.4} s, nnz(L) {} ({}), factorize {tf:.4} s, solve {tsol:.4} s",
            chol.factor_len(),
            if chol.is_supernodal() {
                "supernodal"
            } else {
                "simplicial"
            }
        );
    }
}
