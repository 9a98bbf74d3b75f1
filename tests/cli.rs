//! The command line as a user runs it: exit codes, error messages, the JSON summary, the demo's figures.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn graphslam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(args)
        .output()
        .expect("run graphslam")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("graphslam-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON value")
}

#[test]
fn solve_json_has_the_documented_keys() {
    let Some(path) = common::dataset("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    let v = json(&graphslam(&["solve", path.to_str().unwrap(), "--json"]));
    for key in [
        "poses",
        "landmarks",
        "factors",
        "chi2_initial",
        "chi2_final",
        "iterations",
        "converged",
        "stop_reason",
        "seconds_optimize",
        "seconds_total",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(v["poses"], 41);
    assert_eq!(v["landmarks"], 36);
    assert_eq!(v["factors"], 297);
    assert_eq!(v["converged"], true);
    let chi2 = v["chi2_final"].as_f64().unwrap();
    assert!((chi2 - 474.0995).abs() / 474.0995 < 1e-4, "{chi2}");
    assert!(v["seconds_optimize"].as_f64().unwrap() <= v["seconds_total"].as_f64().unwrap());
}

#[test]
fn solve_writes_a_graph_that_reads_back_at_the_minimum() {
    let Some(path) = common::dataset("g2o/intel.g2o") else {
        return;
    };
    let dir = temp_dir("roundtrip");
    let out = dir.join("intel-solved.g2o");
    let first = json(&graphslam(&[
        "solve",
        path.to_str().unwrap(),
        "--json",
        "-o",
        out.to_str().unwrap(),
    ]));
    let again = json(&graphslam(&["solve", out.to_str().unwrap(), "--json"]));
    let (a, b) = (
        first["chi2_final"].as_f64().unwrap(),
        again["chi2_initial"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-9 * a, "solved {a}, read back {b}");
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn malformed_input_exits_1_with_file_line_and_field() {
    let dir = temp_dir("malformed");
    let v = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n";
    let cases = [
        (
            "truncated.g2o",
            format!("{v}EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n"),
            ":3",
        ),
        (
            "nonnumeric.g2o",
            format!("{v}EDGE_SE2 0 1 1 zero 0 1 0 0 1 0 1\n"),
            ":3",
        ),
        (
            "nan.g2o",
            format!("{v}EDGE_SE2 0 1 1 NaN 0 1 0 0 1 0 1\n"),
            ":3",
        ),
        (
            "unknown-id.g2o",
            format!("{v}EDGE_SE2 0 7 1 0 0 1 0 0 1 0 1\n"),
            ":3",
        ),
        ("duplicate.g2o", format!("{v}VERTEX_SE2 1 2 0 0\n"), ":3"),
        (
            "not-pd.g2o",
            format!("{v}EDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n"),
            ":3",
        ),
        ("empty.g2o", String::new(), "empty.g2o"),
        ("unknown-tag.g2o", format!("{v}EDGE_SE3 0 1\n"), ":3"),
    ];
    for (name, text, place) in cases {
        let p = write(&dir, name, &text);
        let out = graphslam(&["solve", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(name) && err.contains(place), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
    let out = graphslam(&["solve", dir.join("does-not-exist.g2o").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn unconstrained_variable_is_named() {
    let dir = temp_dir("singular");
    // Landmark 5 is declared but never observed: nothing constrains it.
    let p = write(
        &dir,
        "singular.g2o",
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 3 3\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n",
    );
    let out = graphslam(&["solve", p.to_str().unwrap(), "--algorithm", "gauss-newton"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("landmark") && err.contains("id 5"), "{err}");
}

#[test]
fn simulated_file_solves_with_ground_truth_and_noise_overrides() {
    let dir = temp_dir("sim");
    let f = dir.join("lab1.g2o");
    let out = graphslam(&[
        "simulate",
        "lab1",
        "--seed",
        "3",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&graphslam(&[
        "solve",
        f.to_str().unwrap(),
        "--algorithm",
        "graphslam",
        "--json",
    ]));
    for key in ["mean_error", "mae", "ate"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["converged"], true);
    let tuned = json(&graphslam(&[
        "solve",
        f.to_str().unwrap(),
        "--algorithm",
        "graphslam",
        "--motion-noise",
        "0.5,0.5,0.2",
        "--json",
    ]));
    assert_ne!(
        v["chi2_final"], tuned["chi2_final"],
        "the override must change the problem"
    );
    let bad = graphslam(&["solve", f.to_str().unwrap(), "--motion-noise", "0.1,-1,0.1"]);
    assert_eq!(
        bad.status.code(),
        Some(2),
        "clap rejects a bad flag value with its usage code"
    );
}

#[test]
fn demo_shows_the_three_lessons() {
    let dir = temp_dir("demo");
    let out = graphslam(&["demo", "--json", "--out", dir.to_str().unwrap()]);
    let rows = json(&out);
    let rows = rows.as_array().expect("an array");
    let get = |name: &str| {
        rows.iter()
            .find(|r| r["dataset"] == name)
            .unwrap_or_else(|| panic!("no row {name}"))
    };
    let pos_mae = |r: &Value, k: &str| r[k][0].as_f64().unwrap().hypot(r[k][1].as_f64().unwrap());
    for name in ["lab1", "lab1-far-start", "lab2"] {
        let r = get(name);
        assert_eq!(r["converged"], true, "{name}");
        assert!(
            r["iterations"].as_u64().unwrap() <= 10,
            "{name}: {}",
            r["iterations"]
        );
        assert!(
            pos_mae(r, "mae") < pos_mae(r, "dead_reckoning_mae"),
            "{name}: MAE not below odometry's"
        );
    }
    assert!(
        pos_mae(get("lab2"), "mae") < pos_mae(get("lab1"), "mae"),
        "lab2 must beat lab1"
    );
    let (d, t) = (get("lab3"), get("lab3-tuned"));
    assert_eq!(t["converged"], true);
    assert!(
        d["converged"] == false || pos_mae(d, "mae") >= 5.0 * pos_mae(t, "mae"),
        "lab3 defaults should fail"
    );
    // The sensor rows, each against the plain run of its world: lab1's rigid error goes, lab3 converges, a
    // range offset is harmless when estimated and costly when not.
    let pos = |r: &Value| 0.5 * (r["mae"][0].as_f64().unwrap() + r["mae"][1].as_f64().unwrap());
    for (name, base, factor) in [
        ("lab1+gps", "lab1", 0.35),
        ("lab1+compass", "lab1", 0.3),
        ("lab1+gyro", "lab1", 0.45),
        ("lab2+ranges-bias", "lab2", 0.8),
        ("lab3+gps", "lab3", 0.1),
        ("lab3+compass", "lab3", 0.1),
        ("lab3+gyro", "lab3", 0.1),
    ] {
        let (r, b) = (get(name), get(base));
        assert_eq!(r["baseline"], base, "{name}");
        assert_eq!(r["sensors"].as_array().unwrap().len(), 1, "{name}");
        assert_eq!(r["converged"], true, "{name}");
        assert!(
            pos(r) < factor * pos(b),
            "{name}: {} vs {base} {}",
            pos(r),
            pos(b)
        );
    }
    assert!(
        get("lab1+gps")["sensors"][0]
            .as_str()
            .unwrap()
            .starts_with("gps")
    );
    let est = get("lab2+ranges-bias");
    assert_eq!(est["biases"][0]["name"], "range offset (m)");
    assert!((est["biases"][0]["value"].as_f64().unwrap() - 0.3).abs() < 0.01);
    let unmodelled = get("lab2+ranges-unmodelled");
    assert!(unmodelled["biases"].as_array().unwrap().is_empty());
    assert!(pos(unmodelled) > 1.8 * pos(get("lab2")));
    for name in ["lab1", "lab2", "lab3", "lab3-tuned", "lab1-far-start"] {
        assert!(get(name)["sensors"].as_array().unwrap().is_empty());
        assert_eq!(get(name)["baseline"], Value::Null);
    }
    for r in rows {
        for key in [
            "dataset",
            "algorithm",
            "iterations",
            "converged",
            "mean_error",
            "mae",
            "ate",
            "seconds",
            "figures",
            "sensors",
        ] {
            assert!(r.get(key).is_some(), "missing {key}");
        }
        for f in r["figures"].as_array().unwrap() {
            let p = PathBuf::from(f.as_str().unwrap());
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            assert!(len > 10_000, "{} missing or tiny", p.display());
        }
    }
}

#[test]
fn simulate_adds_sensors_that_read_back() {
    let dir = temp_dir("sensors");
    let f = dir.join("lab1-sensors.g2o");
    let out = graphslam(&[
        "simulate",
        "lab1",
        "--gps",
        "0.5,10",
        "--compass",
        "0.02",
        "--gyro",
        "0.002,0.5",
        "--ranges",
        "0.1,0.3",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&f).unwrap();
    let count = |tag: &str| text.lines().filter(|l| l.starts_with(tag)).count();
    // 159 poses: GPS at 0, 10, …, 150; a compass reading at every pose; a gyro reading per step.
    assert_eq!(count("EDGE_PRIOR_SE2_XY "), 16);
    assert_eq!(count("GRAPHSLAM_COMPASS "), 159);
    assert_eq!(count("GRAPHSLAM_GYRO "), 158);
    assert!(count("GRAPHSLAM_RANGE_BIASED ") > 159);
    assert_eq!(count("GRAPHSLAM_RANGE "), 0);
    assert!(text.contains("GRAPHSLAM_BIAS 0 0 range offset (m)"));
    // The same problem as the library's simulation with these options.
    let p = graphslam::io::read_path(
        &f,
        graphslam::io::Format::Auto,
        &graphslam::io::ReadOptions::default(),
    )
    .unwrap();
    let opts = graphslam::sim::SimOptions {
        gps: Some(graphslam::sim::Gps {
            sigma: 0.5,
            every: 10,
        }),
        compass: Some(graphslam::sim::Compass {
            sigma: 0.02,
            every: 1,
        }),
        gyro: Some(graphslam::sim::Gyro {
            sigma: 0.002,
            dt: 0.5,
        }),
        ranges: Some(graphslam::sim::Ranges {
            sigma: 0.1,
            bias: 0.3,
            estimate_bias: true,
        }),
        ..Default::default()
    };
    let q = graphslam::sim::simulate(graphslam::sim::World::Lab1, &opts).unwrap();
    assert_eq!(p.factors.len(), q.factors.len());
    assert_eq!(p.chi2(&p.initial), q.chi2(&q.initial));
    // It solves.
    let v = json(&graphslam(&["solve", f.to_str().unwrap(), "--json"]));
    assert_eq!(v["converged"], true);
    // Without the bias variable: plain GRAPHSLAM_RANGE lines.
    let g = dir.join("lab1-unmodelled.g2o");
    let out = graphslam(&[
        "simulate",
        "lab1",
        "--ranges",
        "0.1,0.3",
        "--unmodelled-bias",
        "--out",
        g.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&g).unwrap();
    assert!(text.contains("GRAPHSLAM_RANGE ") && !text.contains("GRAPHSLAM_BIAS"));
    // Bad sensor values are usage errors (exit 2) that name the problem.
    for (flag, value, says) in [
        ("--gps", "0", "positive"),
        ("--gps", "0.5,0", "EVERY"),
        ("--gps", "0.5,2.5", "EVERY"),
        ("--compass", "nan", "finite"),
        ("--gyro", "0.01,-1", "time step"),
        ("--ranges", "0.1,0.3,1", "SIGMA[,BIAS]"),
    ] {
        let out = graphslam(&[
            "simulate",
            "lab1",
            flag,
            value,
            "--out",
            f.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(says), "{flag} {value}: {err}");
    }
}

#[test]
fn solve_writes_map_error_and_omega_figures() {
    let Some(path) = common::dataset("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    let dir = temp_dir("figures");
    let out = graphslam(&[
        "solve",
        path.to_str().unwrap(),
        "--figures",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["map", "error", "omega"] {
        let p = dir.join(format!("simulation-pose-landmark-{f}.png"));
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 10_000, "{} missing or tiny", p.display());
    }
}

#[test]
fn same_input_same_output_bit_for_bit() {
    let Some(path) = common::dataset("g2o/dlr.g2o") else {
        return;
    };
    let dir = temp_dir("determinism");
    let mut outputs = Vec::new();
    for k in 0..2 {
        let out = dir.join(format!("dlr-{k}.g2o"));
        let run = graphslam(&["solve", path.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert!(run.status.success());
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(
        outputs[0] == outputs[1],
        "two solves of the same file wrote different graphs"
    );
    let a = dir.join("lab3-a.g2o");
    let b = dir.join("lab3-b.g2o");
    for p in [&a, &b] {
        assert!(
            graphslam(&[
                "simulate",
                "lab3",
                "--seed",
                "7",
                "--gps",
                "0.5,10",
                "--out",
                p.to_str().unwrap()
            ])
            .status
            .success()
        );
    }
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "simulate is not deterministic"
    );
}

/// A problem small enough to solve in milliseconds.
const TWO_POSES: &str = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n";

#[test]
fn stdout_errors_end_the_program_without_a_panic() {
    let dir = temp_dir("stdout");
    let f = write(&dir, "two.g2o", TWO_POSES);
    // A full disk: exit 1 with one line.
    if let Ok(full) = std::fs::File::create("/dev/full") {
        let out = Command::new(env!("CARGO_BIN_EXE_graphslam"))
            .args(["solve", f.to_str().unwrap(), "--json"])
            .stdout(full)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("cannot write to standard output"), "{err}");
    }
    // A reader that went away before the output: a quiet exit, as Unix tools do.
    let mut child = Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(["solve", f.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn invalid_option_values_exit_2_naming_the_flag_and_range() {
    let dir = temp_dir("ranges");
    let f = write(&dir, "two.g2o", TWO_POSES);
    let out_file = dir.join("out.g2o");
    let (f, o) = (f.to_str().unwrap(), out_file.to_str().unwrap());
    let sim = |flag: &'static str, v: &'static str| vec!["simulate", "lab1", "--out", o, flag, v];
    let solve = |flag: &'static str, v: &'static str| vec!["solve", f, flag, v];
    let cases = [
        (sim("--noise-scale", "nan"), "[1e-6, 1e6]"),
        (sim("--noise-scale", "0"), "[1e-6, 1e6]"),
        (sim("--noise-scale", "-1"), "[1e-6, 1e6]"),
        (sim("--noise-scale", "1e300"), "[1e-6, 1e6]"),
        (sim("--noise-scale", "1e-320"), "[1e-6, 1e6]"),
        (sim("--gps", "1e300"), "[1e-9, 1e6]"),
        (sim("--compass", "1e300"), "[1e-9, 1e6]"),
        (sim("--gyro", "1,1e-300"), "[1e-6, 1e6]"),
        (sim("--ranges", "1e300"), "[1e-9, 1e6]"),
        (solve("--motion-noise", "1e300,1e300,1e300"), "[1e-9, 1e6]"),
        (solve("--odometry-noise", "1e300,1,1"), "[1e-9, 1e6]"),
        (solve("--robust", "all:tukey:1e-320"), "[1e-6, 1e6]"),
    ];
    for (args, range) in cases {
        let out = graphslam(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(args[args.len() - 2]),
            "{args:?} names no flag: {err}"
        );
        assert!(err.contains(range), "{args:?} states no range: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!out_file.exists(), "nothing is written on a usage error");
}

#[test]
fn refuses_to_overwrite_the_input_and_keeps_targets_on_failure() {
    let dir = temp_dir("overwrite");
    let f = write(&dir, "two.g2o", TWO_POSES);
    let fs = f.to_str().unwrap();
    let out = graphslam(&["solve", fs, "-o", fs]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--force") && err.contains("input"), "{err}");
    assert_eq!(std::fs::read_to_string(&f).unwrap(), TWO_POSES);
    // With --force the input is replaced, by the complete solved graph.
    let out = graphslam(&["solve", fs, "-o", fs, "--force"]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&f).unwrap();
    assert!(
        text.starts_with("VERTEX_SE2 0 ") && text.contains("EDGE_SE2 0 1 "),
        "{text}"
    );
    // A check that fails while writing (TORO holds no landmarks) leaves the old target as it was.
    let landmarks = write(
        &dir,
        "lm.g2o",
        "VERTEX_SE2 0 0 0 0\nVERTEX_XY 1 1 0\nEDGE_SE2_XY 0 1 1 0 1 0 1\n",
    );
    let old = write(&dir, "old.graph", "old contents\n");
    let out = graphslam(&[
        "solve",
        landmarks.to_str().unwrap(),
        "-o",
        old.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("only poses"), "{err}");
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "old contents\n");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn refuses_to_write_into_a_data_set() {
    let Some(dr) = common::dataset("plaza/Plaza1_DR.txt") else {
        return;
    };
    // A copy of the set, so a failure of this test cannot damage the shared one.
    let dir = temp_dir("plaza-copy");
    for name in [
        "Plaza1_DR.txt",
        "Plaza1_TD.txt",
        "Plaza1_GT.csv",
        "Plaza1_TL.csv",
    ] {
        std::fs::copy(dr.with_file_name(name), dir.join(name)).unwrap();
    }
    let gt = dir.join("Plaza1_GT.csv");
    let before = std::fs::read(&gt).unwrap();
    let input = dir.join("Plaza1_DR.txt");
    let out = graphslam(&["solve", input.to_str().unwrap(), "-o", gt.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("data set") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&gt).unwrap(), before);
}

/// Wait for `child` at most `secs` seconds; kill it and fail if it is still running.
fn wait_or_kill(
    child: &mut std::process::Child,
    secs: u64,
    what: &str,
) -> std::process::ExitStatus {
    let t0 = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if t0.elapsed().as_secs() >= secs {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("{what}: still running after {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn a_killed_write_leaves_the_old_file_intact() {
    let dir = temp_dir("killed");
    // A graph large enough that its write takes real work: a chain of 20 000 poses.
    let mut text = String::new();
    for i in 0..20_000 {
        text.push_str(&format!("VERTEX_SE2 {i} {i} 0 0\n"));
    }
    for i in 1..20_000 {
        text.push_str(&format!("EDGE_SE2 {} {i} 1 0 0 1 0 0 1 0 1\n", i - 1));
    }
    let input = write(&dir, "chain.g2o", &text);
    let target = write(&dir, "existing.g2o", "the old graph\n");
    // The test hook holds the finished temporary file for 60 s before the rename; the kill lands there.
    let mut child = Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args([
            "solve",
            input.to_str().unwrap(),
            "-o",
            target.to_str().unwrap(),
        ])
        .env(graphslam::output::PAUSE_ENV, "60000")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let temp = loop {
        let found = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().contains(".existing.g2o.tmp-"));
        // Complete: its last edge is written (the pause comes after the last byte and the sync).
        if let Some(p) = found
            && std::fs::read_to_string(&p).is_ok_and(|t| t.contains("EDGE_SE2 19998 19999 "))
        {
            break p;
        }
        assert!(t0.elapsed().as_secs() < 60, "no temporary file appeared");
        assert!(
            child.try_wait().unwrap().is_none(),
            "exited before the kill"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "the old graph\n");
    assert!(
        temp.exists(),
        "the half-done work is a hidden temporary, not the target"
    );
}

#[test]
fn figures_of_a_huge_ground_truth_finish() {
    let dir = temp_dir("huge-truth");
    // Beyond the readers' physical bound (1e9): refused at its line, at once.
    let f = write(
        &dir,
        "huge.g2o",
        &format!(
            "{TWO_POSES}GRAPHSLAM_TRUTH_SE2 0 0 0 0\nGRAPHSLAM_TRUTH_SE2 1 1.7e308 -1.7e308 0\n"
        ),
    );
    let figs = dir.join("figs");
    let run = |file: &Path| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_graphslam"))
            .args([
                "solve",
                file.to_str().unwrap(),
                "--figures",
                figs.to_str().unwrap(),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let status = wait_or_kill(&mut child, 60, "solve --figures with a far ground truth");
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        (status, err)
    };
    let (status, err) = run(&f);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("huge.g2o:") && err.contains("1.7e308"),
        "{err}"
    );
    // Inside the bound, a truth 9e8 m away is drawn, and the figures finish.
    let g = write(
        &dir,
        "far.g2o",
        &format!("{TWO_POSES}GRAPHSLAM_TRUTH_SE2 0 0 0 0\nGRAPHSLAM_TRUTH_SE2 1 9e8 -9e8 0\n"),
    );
    let (status, err) = run(&g);
    assert!(status.success(), "{err}");
    let map = figs.join("far-map.png");
    assert!(std::fs::metadata(&map).map(|m| m.len()).unwrap_or(0) > 10_000);
}

#[test]
fn view_solves_as_solve_does_and_refuses_the_output_flags_it_does_not_write() {
    let dir = temp_dir("view-step");
    let (with_ids, hidden) = (dir.join("lab1.g2o"), dir.join("lab1-hidden.g2o"));
    for (file, extra) in [(&with_ids, None), (&hidden, Some("--hide-ids"))] {
        let f = file.to_str().unwrap();
        let args: Vec<&str> = ["simulate", "lab1", "--out", f]
            .into_iter()
            .chain(extra)
            .collect();
        assert!(graphslam(&args).status.success());
    }
    // Sightings without ids are associated before the page is drawn, as `solve` does: every sighting is on it.
    let drawn = |file: &Path, page: &str| -> String {
        let out = graphslam(&[
            "view",
            file.to_str().unwrap(),
            "--out",
            dir.join(page).to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        let n = err.split(" factors drawn").next().unwrap();
        n.rsplit(' ').next().unwrap().to_string()
    };
    assert_eq!(drawn(&hidden, "h.html"), drawn(&with_ids, "i.html"));
    for flag in [
        &["--json"][..],
        &["--figures", "figs"],
        &["--output", "x.g2o"],
    ] {
        let args: Vec<&str> = ["view", with_ids.to_str().unwrap()]
            .into_iter()
            .chain(flag.iter().copied())
            .collect();
        let out = graphslam(&args);
        assert_eq!(out.status.code(), Some(2), "{flag:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(flag[0]) && err.contains("graphslam solve"),
            "{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
