//! What a solve holds per factor on a pose graph (issue 8's target: 500 bytes per factor at the peak; the
//! measured peaks are in docs/BENCHMARKS.md, "Memory"). Counted from the capacities of what a full-Cholesky
//! solve keeps for its whole run, on a chain of 10⁴ `EDGE_SE2` lines without vertex lines (the case the
//! figure is measured on): the read problem, the linear system (`Ω`, its pattern and order, the factors'
//! slots, the layout) and the factorization (`L`, its symbolic structure, the work space). The step
//! policy's vectors (a few per unknown) come on top.

use graphslam::factors::Factor;
use graphslam::graph::Source;
use graphslam::io::{ReadOptions, g2o};
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem};
use std::mem::size_of;
use std::path::Path;

fn chain(edges: usize) -> String {
    (0..edges)
        .map(|i| {
            let t = 0.01 * (i % 7) as f64;
            format!("EDGE_SE2 {i} {} 1 0.01 {t} 100 0 0 100 0 1000\n", i + 1)
        })
        .collect()
}

#[test]
fn a_chain_solve_holds_few_bytes_per_factor() {
    let (p, _) = g2o::parse_str(
        &chain(10_000),
        Path::new("chain.g2o"),
        &ReadOptions::DEFAULT,
    )
    .expect("a valid chain");
    let m = p.factors.len() as f64;
    assert_eq!(p.factors.len(), 10_000);
    // The reader hands over its lists without the spare capacity of growth by doubling.
    assert_eq!(p.factors.capacity(), p.factors.len());
    assert_eq!(p.origin.factors.capacity(), p.origin.factors.len());
    let problem = (p.factors.capacity() * size_of::<Factor>()
        + p.origin.factors.capacity() * size_of::<Source>()) as f64
        / m;

    let gauge = p.gauge();
    let ordered =
        LinearSystem::for_cholesky(&p, Layout::new(&p, &gauge, true), Vec::new()).unwrap();
    let chol = Cholesky::new(&ordered.omega).unwrap();
    let system = ordered.heap_bytes() as f64 / m;
    let factor = chol.heap_bytes() as f64 / m;

    // The same system in the layout's order: faer permutes a copy of Ω (values and indices, 12 bytes per
    // stored entry, 15 entries per chain factor) into its own order at every factorization.
    let plain = LinearSystem::new(&p, Layout::new(&p, &gauge, true)).unwrap();
    let plain_factor = Cholesky::new(&plain.omega).unwrap().heap_bytes() as f64 / m;

    println!(
        "bytes per factor: problem {problem:.1}, system {system:.1}, factorization {factor:.1} (in the layout's order {plain_factor:.1})"
    );
    // Measured when written: problem 120, system 289, factorization 252 bytes per factor; the layout's
    // order costs 216 more in the factorization (faer's permuted copy in its work space). The bounds
    // leave about 5 %.
    assert!(problem <= 121.0, "problem: {problem:.1} B per factor");
    assert!(system <= 305.0, "linear system: {system:.1} B per factor");
    assert!(factor <= 265.0, "factorization: {factor:.1} B per factor");
    assert!(
        plain_factor - factor >= 150.0,
        "the ordered system saves {:.1} B per factor",
        plain_factor - factor
    );
    assert!(problem + system + factor <= 690.0);
}
