//! Property tests: no text makes a reader panic, and no problem a reader accepts makes a solver panic.
//! Files are built as mostly valid graphs (vertices, edges of every kind with small ids, so references are
//! sometimes wrong and parts of the graph sometimes float free), then some fields are replaced by bad values
//! (NaN, ∞, huge, negative information, words), so the readers' deep paths and the solvers' singular and
//! degenerate paths are exercised, not only the first-token check.

use graphslam::io::{ReadOptions, g2o, gtsam, toro};
use graphslam::solve::{self, Algorithm, Options};
use proptest::prelude::*;
use std::path::Path;

fn num() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => (-5.0f64..5.0).prop_map(|v| format!("{v:.3}")),
        1 => Just("0".to_string()),
        1 => Just("NaN".to_string()),
        1 => Just("inf".to_string()),
        1 => Just("1e300".to_string()),
        1 => Just("-1".to_string()),
        1 => Just("x".to_string()),
    ]
}

fn info(n: usize) -> impl Strategy<Value = String> {
    prop_oneof![
        6 => Just(match n {
            1 => "10".to_string(),
            3 => "10 0 10".to_string(),
            _ => "10 0 0 10 0 10".to_string(),
        }),
        1 => prop::collection::vec(num(), n * (n + 1) / 2 / 2 + 1..=n * (n + 1) / 2).prop_map(|v| v.join(" ")),
    ]
}

fn id() -> impl Strategy<Value = u32> {
    prop_oneof![9 => 0u32..6, 1 => 100u32..103]
}

fn line() -> impl Strategy<Value = String> {
    let n3 = || prop::collection::vec(num(), 3).prop_map(|v| v.join(" "));
    let n2 = || prop::collection::vec(num(), 2).prop_map(|v| v.join(" "));
    prop_oneof![
        3 => (id(), n3()).prop_map(|(i, v)| format!("VERTEX_SE2 {i} {v}")),
        1 => (100u32..103, n2()).prop_map(|(i, v)| format!("VERTEX_XY {i} {v}")),
        4 => (id(), id(), n3(), info(3)).prop_map(|(i, j, v, m)| format!("EDGE_SE2 {i} {j} {v} {m}")),
        2 => (id(), 100u32..103, n2(), info(2)).prop_map(|(i, j, v, m)| format!("EDGE_SE2_XY {i} {j} {v} {m}")),
        1 => (id(), n3(), info(3)).prop_map(|(i, v, m)| format!("EDGE_PRIOR_SE2 {i} {v} {m}")),
        1 => (id(), 100u32..103, num(), info(1)).prop_map(|(i, j, v, m)| format!("EDGE_BEARING_SE2_XY {i} {j} {v} {m}")),
        1 => (id(), 100u32..103, n2(), info(2)).prop_map(|(i, j, v, m)| format!("GRAPHSLAM_RANGE_BEARING {i} {j} {v} {m}")),
        1 => (id(), 100u32..103, num()).prop_map(|(i, j, v)| format!("GRAPHSLAM_RANGE_AFFINE {i} {j} 0 1 {v} 4")),
        1 => (id(), id(), n3()).prop_map(|(i, j, v)| format!("EDGE2 {i} {j} {v} 1 0 1 1 0 0")),
        1 => (id(), id(), n3()).prop_map(|(i, j, v)| format!("ODOMETRY {i} {j} {v} 0.01 0 0 0.01 0 0.01")),
        1 => (id(), 0u32..3, n2()).prop_map(|(i, j, v)| format!("LANDMARK {i} {j} {v} 0.4 0 0.4")),
        1 => (id(), 0u32..3, n2()).prop_map(|(i, j, v)| format!("BR {i} {j} {v} 0.05 0.1")),
        1 => id().prop_map(|i| format!("FIX {i}")),
        1 => Just("EQUIV 1 2".to_string()),
        1 => Just("# comment".to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn readers_and_solvers_never_panic(lines in prop::collection::vec(line(), 0..14), skip in any::<bool>()) {
        let text = lines.join("\n");
        let opts = ReadOptions { skip_unknown: skip, ..ReadOptions::default() };
        let file = Path::new("fuzz.txt");
        let parsed = [
            g2o::parse_str(&text, file, &opts).ok(),
            toro::parse_str(&text, file, &opts).ok(),
            gtsam::parse_str(&text, file, &opts).ok(),
        ];
        for (problem, _) in parsed.into_iter().flatten() {
            for algorithm in [
                Algorithm::GaussNewton,
                Algorithm::LevenbergMarquardt,
                Algorithm::Dogleg,
                Algorithm::Graphslam,
            ] {
                let o = Options { algorithm, max_iterations: 5, ..Options::default() };
                // Any outcome but a panic is acceptable: a solution or a typed error.
                let _ = solve::solve(&problem, &o);
            }
        }
    }
}

/// The generator does reach the solvers: a fixed sample of its files must include accepted ones.
#[test]
fn the_generator_produces_files_the_readers_accept() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = prop::collection::vec(line(), 1..10);
    let mut accepted = 0;
    for _ in 0..300 {
        let text = strategy.new_tree(&mut runner).unwrap().current().join("\n");
        let opts = ReadOptions {
            skip_unknown: true,
            ..ReadOptions::default()
        };
        if g2o::parse_str(&text, Path::new("f"), &opts).is_ok()
            || gtsam::parse_str(&text, Path::new("f"), &opts).is_ok()
        {
            accepted += 1;
        }
    }
    eprintln!("{accepted} of 300 generated files accepted");
    assert!(
        accepted >= 15,
        "only {accepted} of 300 generated files were accepted"
    );
}
