//! What a solve holds per factor on a pose graph (issue 8's target: 500 bytes per factor at the peak; the
//! measured peaks are in docs/BENCHMARKS.md, "Memory"). Counted from the capacities of what a full-Cholesky
//! solve keeps for its whole run, on a chain of 1.1·10⁵ `EDGE_SE2` lines without vertex lines (the case the
//! figure is measured on, at 10⁶; above [`PLACED_SLOTS_MAX`] slots, as there): the read problem and the linear system (`Ω` in its factor's storage, factorized
//! in place, its block pattern and order, the factors' slots, the layout, `b`). The driver's vectors
//! (four per unknown at the peak: estimate, the problem's start, ξ, in whose place the step is solved, and
//! LM's undamped diagonal or the trial) and the factorization's work space (four `u32` per block while it
//! runs) come on top.

use graphslam::factors::Factor;
use graphslam::graph::Source;
use graphslam::io::{ReadOptions, g2o};
use graphslam::solve::RobustConfig;
use graphslam::solve::linear_system::{Cholesky, Layout, LinearSystem, PLACED_SLOTS_MAX};
use graphslam::solve::robust::FactorWeights;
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

/// The in-place system of a chain of `edges` edges, in bytes per factor.
fn in_place_system(edges: usize) -> f64 {
    let (p, _) = g2o::parse_str(&chain(edges), Path::new("chain.g2o"), &ReadOptions::DEFAULT)
        .expect("a valid chain");
    let sys = LinearSystem::in_place(&p, Layout::new(&p, &p.gauge(), true), Vec::new()).unwrap();
    sys.heap_bytes() as f64 / edges as f64
}

/// A small system keeps each block's place (12 bytes a block, three a factor), a large one its pair id
/// (4 bytes a block).
#[test]
fn small_systems_keep_their_blocks_places() {
    let small = in_place_system(10_000);
    let large = in_place_system(110_000);
    const { assert!(3 * 10_000 <= PLACED_SLOTS_MAX && 3 * 110_000 > PLACED_SLOTS_MAX) };
    // Measured: 240.3 at 10⁴ (pair ids would hold 24 less), 220.1 at 1.1·10⁵.
    assert!(
        (230.0..245.0).contains(&small) && large <= 222.0,
        "{small:.1} against {large:.1} B per factor"
    );
}

#[test]
fn a_chain_solve_holds_few_bytes_per_factor() {
    let edges = 110_000;
    let (p, _) = g2o::parse_str(&chain(edges), Path::new("chain.g2o"), &ReadOptions::DEFAULT)
        .expect("a valid chain");
    let m = p.factors.len() as f64;
    assert_eq!(p.factors.len(), edges);
    // The reader hands over its lists without the spare capacity of growth by doubling.
    assert_eq!(p.factors.capacity(), p.factors.len());
    assert_eq!(p.origin.factors.capacity(), p.origin.factors.len());
    let problem = (p.factors.capacity() * size_of::<Factor>()
        + p.origin.factors.capacity() * size_of::<Source>()) as f64
        / m;

    let gauge = p.gauge();
    // The solver's system: Ω stored in its factor's block pattern and factorized in place, so that Ω and L
    // are one array (and no faer work space is held).
    let mut sys = LinearSystem::in_place(&p, Layout::new(&p, &gauge, true), Vec::new()).unwrap();
    assert!(sys.omega.factorizes_in_place());
    let system = sys.heap_bytes() as f64 / m;
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    sys.linearize(&p, &p.initial, &robust, &weights);
    sys.omega.factorize_in_place().unwrap();
    let factorized = sys.heap_bytes() as f64 / m;

    // faer's: Ω in its order, and a separate L with faer's work space.
    let ordered =
        LinearSystem::for_cholesky(&p, Layout::new(&p, &gauge, true), Vec::new()).unwrap();
    let faer =
        (ordered.heap_bytes() + Cholesky::new(&ordered.omega).unwrap().heap_bytes()) as f64 / m;

    println!(
        "bytes per factor: problem {problem:.1}, system with its factor {system:.1} (after linearizing and factorizing {factorized:.1}); Ω and faer's factor {faer:.1}"
    );
    // Measured when written: problem 120 (128 since `BetweenFactor` keeps its measurement's sine and
    // cosine, DESIGN 45); system 213 (Ω = L 120: 15 values per pose; its block pattern,
    // order and column offsets 49; the factors' slots 12; the layout 32), 237 with b after a linearization,
    // the same after the factorization; faer's Ω and L held 541. At 1.1·10⁵ edges (above
    // `PLACED_SLOTS_MAX`, as a 10⁶ chain is): 220.1, 244.1 and 548.1. The bounds leave about 1–3 %.
    assert!(problem <= 129.0, "problem: {problem:.1} B per factor");
    assert!(system <= 222.0, "linear system: {system:.1} B per factor");
    assert!(
        factorized <= system + 24.5,
        "after a factorization: {factorized:.1} against {system:.1} and b"
    );
    assert!(
        faer - system >= 300.0,
        "in place saves {:.1} B per factor",
        faer - system
    );
    assert!(problem + factorized <= 373.0);
}
