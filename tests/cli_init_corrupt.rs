//! `simulate manhattan`, `solve --init` and `corrupt` through the binary.

use std::path::{Path, PathBuf};
use std::process::Command;

fn graphslam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(args)
        .output()
        .unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("graphslam-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["solve", path.to_str().unwrap(), "--json"];
    args.extend_from_slice(extra);
    let out = graphslam(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn chordal_starts_a_manhattan_world_near_its_optimum() {
    let dir = temp_dir("manhattan");
    let file = dir.join("m.g2o");
    let out = graphslam(&[
        "simulate",
        "manhattan",
        "--poses",
        "4000",
        "--seed",
        "3",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&file).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("VERTEX_SE2")).count(),
        4000
    );
    assert!(text.lines().any(|l| l == "FIX 0"));
    let plain = json(&file, &["--init", "file"]);
    let chordal = json(&file, &["--init", "chordal"]);
    // The default (`--init auto`) takes the chordal start here: it has loop closures and a lower χ².
    let auto = json(&file, &[]);
    assert_eq!(auto["init"], "chordal", "{auto}");
    assert_eq!(auto["chi2_initial"], chordal["chi2_initial"]);
    assert_eq!(plain["init"], "file");
    let robust = json(&file, &["--robust", "auto"]);
    assert_eq!(
        robust["init"], "file",
        "a robust solve keeps the file's start"
    );
    let tree = json(&file, &["--init", "spanning-tree"]);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    // The chordal start is already close to the optimum: its χ² is within a few percent of the final one,
    // where the file's composed odometry starts orders of magnitude above it.
    assert!(
        f(&chordal, "chi2_initial") < 1.5 * f(&chordal, "chi2_final"),
        "{chordal}"
    );
    assert!(f(&plain, "chi2_initial") > 100.0 * f(&plain, "chi2_final"));
    // Every start reaches the same minimum on this small world.
    for v in [&plain, &tree] {
        assert!(
            (f(v, "chi2_final") - f(&chordal, "chi2_final")).abs()
                <= 1e-6 * f(&chordal, "chi2_final")
        );
    }
    let bad = graphslam(&["solve", file.to_str().unwrap(), "--init", "magic"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("file, spanning-tree, chordal"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn corrupt_records_the_false_factors_it_adds() {
    let dir = temp_dir("corrupt");
    let file = dir.join("m.g2o");
    let s = file.to_str().unwrap();
    assert!(
        graphslam(&["simulate", "manhattan", "--poses", "2000", "--out", s])
            .status
            .success()
    );
    let out_file = dir.join("c.g2o");
    let o = out_file.to_str().unwrap();
    let run = graphslam(&["corrupt", s, "--outliers", "0.5", "--seed", "4", "--out", o]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("c.g2o.outliers.json")).unwrap())
            .unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    let edges: Vec<&str> = text.lines().filter(|l| l.starts_with("EDGE_SE2")).collect();
    let loops = edges
        .iter()
        .filter(|l| {
            let f: Vec<i64> = l
                .split_whitespace()
                .skip(1)
                .take(2)
                .map(|x| x.parse().unwrap())
                .collect();
            (f[0] - f[1]).abs() > 1
        })
        .count();
    let false_factors = side["false_factors"].as_array().unwrap();
    assert_eq!(false_factors.len(), loops.div_ceil(2));
    let corrupted = std::fs::read_to_string(&out_file).unwrap();
    let corrupted_edges: Vec<&str> = corrupted
        .lines()
        .filter(|l| l.starts_with("EDGE_SE2"))
        .collect();
    assert_eq!(corrupted_edges.len(), edges.len() + false_factors.len());
    // Each recorded factor is the edge line at its index, between the recorded ids.
    for ff in false_factors {
        let line = corrupted_edges[ff["factor"].as_u64().unwrap() as usize];
        let ids: Vec<i64> = line
            .split_whitespace()
            .skip(1)
            .take(2)
            .map(|x| x.parse().unwrap())
            .collect();
        let want: Vec<i64> = ff["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        assert_eq!(ids, want);
    }
    // Refused: the input as output, a fraction out of range, lab flags on manhattan.
    assert_eq!(
        graphslam(&["corrupt", s, "--outliers", "0.1", "--out", s])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        graphslam(&["corrupt", s, "--outliers", "nan", "--out", o])
            .status
            .code(),
        Some(2)
    );
    let lab = graphslam(&["simulate", "manhattan", "--gps", "0.5", "--out", o]);
    assert_eq!(lab.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
