//! How long the in-place selected inversion (`--robust auto`'s audit, decision 32) takes against one
//! in-place factorization of the same system, at the solution of a data set; the best of 9 each.
//!
//! ```text
//! cargo run --release --example selected_inverse_timing -- FILE.g2o
//! ```
//!
//! The file must be one the solver factorizes in place (faer's simplicial rule: intel, M3500, dlr; not
//! city10000, which goes supernodal).
use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::linear_system::{Layout, LinearSystem};
use graphslam::solve::{Options, RobustConfig, robust::FactorWeights};
use std::time::Instant;

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: selected_inverse_timing FILE");
    let p = io::read_path(
        std::path::Path::new(&path),
        Format::Auto,
        &ReadOptions::default(),
    )
    .unwrap();
    let s = graphslam::solve::solve(&p, &Options::default()).unwrap();
    let gauge = p.gauge();
    let layout = Layout::new(&p, &gauge, true);
    let mut sys = LinearSystem::in_place(&p, layout, Vec::new()).unwrap();
    let w = FactorWeights::new(&p, &RobustConfig::default());
    let (mut tf, mut ts) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..9 {
        sys.linearize(&p, &s.values, &RobustConfig::default(), &w);
        let t = Instant::now();
        sys.omega
            .factorize_in_place()
            .expect("a system the solver factorizes in place");
        tf = tf.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let sigma = sys.omega.selected_inverse().unwrap();
        ts = ts.min(t.elapsed().as_secs_f64());
        std::hint::black_box(sigma);
    }
    println!(
        "factorize {:.3} ms, selected inverse {:.3} ms, ratio {:.2}",
        tf * 1e3,
        ts * 1e3,
        ts / tf
    );
}
