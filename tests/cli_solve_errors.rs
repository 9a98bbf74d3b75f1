//! `graphslam solve` on inputs that must fail honestly: exit 1 with a message that says what broke, never a
//! "converged" summary. Each case has a control, the same graph without the fault, that solves.

use std::path::PathBuf;
use std::process::Output;

fn solve(file: &PathBuf, args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .arg("solve")
        .arg(file)
        .args(["--json"])
        .args(args)
        .output()
        .expect("run graphslam")
}

/// Writes `text` to a file of this test process's temporary folder.
fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("graphslam-solve-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Exit 1, nothing on stdout (no JSON summary, so no `"converged"`), and the error line on stderr.
fn error_of(out: &Output, case: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{case}: {stderr}");
    assert!(out.stdout.is_empty(), "{case}: stdout {:?}", out.stdout);
    assert!(!stderr.contains("converged"), "{case}: {stderr}");
    assert!(stderr.starts_with("error: "), "{case}: {stderr}");
    stderr
}

fn converges(out: &Output, case: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{case}: {stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON value");
    assert_eq!(v["converged"], true, "{case}");
    assert!(v["chi2_final"].as_f64().unwrap().is_finite(), "{case}");
}

/// A loop of six poses. `far`: pose `far` starts at x = 1e308. `heavy`: edge `heavy` has information 1e200.
fn loop_of_six(far: Option<usize>, heavy: Option<usize>) -> String {
    let mut g = String::new();
    for k in 0..6 {
        let x = if far == Some(k) { 1e308 } else { k as f64 };
        g += &format!("VERTEX_SE2 {k} {x} {} 0.05\n", 0.1 * k as f64);
    }
    for k in 0..5 {
        let info = if heavy == Some(k) {
            "1e200 0 0 1e200 0 1e200"
        } else {
            "100 0 0 100 0 400"
        };
        g += &format!("EDGE_SE2 {k} {} 1 0.1 0 {info}\n", k + 1);
    }
    g + "EDGE_SE2 0 5 5 0.5 0 100 0 0 100 0 400\n"
}

const METHODS: [&str; 4] = ["levenberg-marquardt", "dogleg", "gauss-newton", "graphslam"];

// A vertex at 1e308 or an information of 1e200 no longer reaches the solver: the readers refuse magnitudes
// beyond their physical bounds at the line (the solver's own NonFinite and BadlyScaled errors, for problems
// built in code, are tested in src/solve/tests.rs). Under every method the exit is 1 with file:line and
// field, never "converged".

#[test]
fn a_vertex_at_1e308_is_refused_at_its_line_under_every_method() {
    let good = write("loop.g2o", &loop_of_six(None, None));
    let far = write("far.g2o", &loop_of_six(Some(3), None));
    for method in METHODS {
        converges(&solve(&good, &["--algorithm", method]), method);
        let msg = error_of(&solve(&far, &["--algorithm", method]), method);
        assert!(
            msg.contains("far.g2o:4: field 'x'") && msg.contains("physical bound"),
            "{method}: {msg}"
        );
    }
}

#[test]
fn an_information_of_1e200_is_refused_at_its_line_not_a_missing_constraint() {
    let heavy = write("heavy.g2o", &loop_of_six(None, Some(2)));
    for method in METHODS {
        let msg = error_of(&solve(&heavy, &["--algorithm", method]), method);
        assert!(
            msg.contains("heavy.g2o:9: field 'I11'") && msg.contains("physical bound"),
            "{method}: {msg}"
        );
        assert!(!msg.contains("is not constrained"), "{method}: {msg}");
    }
}

/// Chain A (poses 0–4, pose 0 held as the gauge) and chain B (poses 5–9) joined only by landmark 100, seen
/// from poses 4 and 5; chain B also sees landmark 101. With `second_link`, pose 4 sees 101 too.
fn two_chains(second_link: bool) -> String {
    let pose = |k: usize| (k as f64, 0.1 * k as f64, 0.05);
    let landmarks = [(100, (4.5, 2.0)), (101, (8.0, -2.0))];
    let mut g = String::new();
    for k in 0..10 {
        let (x, y, t) = pose(k);
        g += &format!("VERTEX_SE2 {k} {} {y} {t}\n", x + 0.05 * (k as f64).sin());
    }
    for (id, (x, y)) in landmarks {
        g += &format!("VERTEX_XY {id} {x} {y}\n");
    }
    // Poses share the heading, so the relative pose is the displacement turned by −0.05.
    let local = |p: (f64, f64, f64), (x, y): (f64, f64)| {
        let (dx, dy, (s, c)) = (x - p.0, y - p.1, p.2.sin_cos());
        (c * dx + s * dy, -s * dx + c * dy)
    };
    for k in (0..4).chain(5..9) {
        let (x, y) = local(pose(k), (pose(k + 1).0, pose(k + 1).1));
        g += &format!("EDGE_SE2 {k} {} {x} {y} 0 100 0 0 100 0 400\n", k + 1);
    }
    let mut sightings = vec![(4, 0), (5, 0), (7, 1), (9, 1)];
    if second_link {
        sightings.push((4, 1));
    }
    for (p, m) in sightings {
        let (id, at) = landmarks[m];
        let (x, y) = local(pose(p), at);
        g += &format!("EDGE_SE2_XY {p} {id} {} {} 100 0 100\n", x + 0.01, y - 0.02);
    }
    g
}

#[test]
fn two_chains_joined_by_one_landmark_name_the_free_rotation_under_lm() {
    let free = write("two_chains.g2o", &two_chains(false));
    let held = write("two_chains_held.g2o", &two_chains(true));
    let cases: [(&str, &[&str]); 3] = [
        ("lm", &[]),
        ("lm huber", &["--robust", "all:huber:1"]),
        ("lm identity", &["--lm-damping", "identity"]),
    ];
    for (case, args) in cases {
        converges(&solve(&held, args), case);
        let msg = error_of(&solve(&free, args), case);
        // The file first, then the variables with the lines they were read from.
        assert!(
            msg.starts_with("error: ")
                && msg.contains("two_chains.g2o: the linear system is singular: pose 5 (id 5) at ")
                && msg.contains("two_chains.g2o:6 (and 4 other pose(s)")
                && msg.contains("can turn about landmark 0 (id 100) at ")
                && msg.contains("two_chains.g2o:11,"),
            "{case}: {msg}"
        );
    }
}

/// The reproducer of a false "singular": a 20 000-pose odometry chain under a kernel. Its weakest mode is
/// badly conditioned but constrained, and the structure proves it so; a Tukey kernel that weighs the link
/// 9999 → 10000 (a 1 km jump) to zero leaves the far half free, and that is caught.
#[test]
fn a_long_chain_under_a_kernel_solves_and_a_link_weighed_to_zero_is_singular() {
    let chain = |jump: f64| {
        let mut g = String::new();
        for k in 0..20_000 {
            g += &format!("VERTEX_SE2 {k} {k} 0 0\n");
        }
        for k in 1..20_000 {
            let dx = if k == 10_000 { jump } else { 1.0 };
            g += &format!("EDGE_SE2 {} {k} {dx} 0 0 1 0 0 1 0 1\n", k - 1);
        }
        g
    };
    let plain = write("long-chain.g2o", &chain(1.0));
    converges(&solve(&plain, &["--robust", "all:huber:100"]), "huber");
    let jump = write("long-chain-jump.g2o", &chain(1000.0));
    converges(&solve(&jump, &["--robust", "all:huber:1"]), "huber, jump");
    let err = error_of(&solve(&jump, &["--robust", "all:tukey:3"]), "tukey, jump");
    let pose: usize = err
        .split("singular: pose ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!((10_000..20_000).contains(&pose), "{err}");
}

#[test]
fn structural_errors_name_the_file_and_the_variables_line() {
    // Two poses tied to nothing that is held: the message cites where pose 2 was read.
    let g = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 5 0 0\nVERTEX_SE2 3 6 0 0\n\
             EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 2 3 1 0 0 1 0 0 1 0 1\n";
    let f = write("disconnected.g2o", g);
    let msg = error_of(&solve(&f, &[]), "disconnected");
    assert!(
        msg.contains("disconnected.g2o: pose 2 (id 2) at ")
            && msg.contains("disconnected.g2o:3 (and 1 other"),
        "{msg}"
    );
    // Nothing to solve: the file is named.
    let f = write("all_fixed.g2o", "VERTEX_SE2 0 0 0 0\nFIX 0\n");
    let msg = error_of(&solve(&f, &[]), "all fixed");
    assert!(
        msg.contains("all_fixed.g2o: the problem has no free variables"),
        "{msg}"
    );
    // A landmark seen by one bearing: named with its vertex line.
    let g = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 1 1\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n\
             EDGE_BEARING_SE2_XY 1 5 0.5 1\n";
    let f = write("one_bearing.g2o", g);
    let msg = error_of(&solve(&f, &[]), "one bearing");
    assert!(
        msg.contains("landmark 0 (id 5) at ") && msg.contains("one_bearing.g2o:3"),
        "{msg}"
    );
}
