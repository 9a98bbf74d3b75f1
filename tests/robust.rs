//! Robust estimation on the shared data sets with planted outliers (`graphslam::corrupt`, seed 1): pattern
//! refresh, `--robust auto` against the clean solve, the new kernels on clean files, and the outlier report
//! and lab worlds through the binary.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use graphslam::corrupt::{self, CorruptOptions, Corruption, OutlierKind};
use graphslam::eval;
use graphslam::io::{self, Format, ReadOptions};
use graphslam::report::REJECTED;
use graphslam::solve::{self, Algorithm, Options, RobustConfig, Solution, audit, gnc};
use graphslam::{Problem, Values};

fn g2o(name: &str) -> Option<Problem> {
    let path = common::dataset(&format!("g2o/{name}.g2o"))?;
    Some(io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap())
}

fn false_loops(p: &Problem, fraction: f64) -> Corruption {
    false_loops_seeded(p, fraction, 1)
}

fn false_loops_seeded(p: &Problem, fraction: f64, seed: u64) -> Corruption {
    let opts = CorruptOptions {
        fraction,
        kind: OutlierKind::Loops,
        seed,
    };
    corrupt::corrupt(p, &opts).unwrap()
}

fn solve_with(p: &Problem, algorithm: Algorithm, robust: &str, refine: bool) -> Solution {
    let options = Options {
        algorithm,
        robust: RobustConfig::parse(robust).unwrap(),
        refine,
        ..Options::default()
    };
    solve::solve(p, &options).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// ATE of `est` against `reference` (position RMSE after the best rigid alignment).
fn ate(est: &Values, reference: &Values) -> f64 {
    let truth: Vec<_> = reference.poses.iter().copied().map(Some).collect();
    eval::pose_errors(&est.poses, &truth).unwrap().ate
}

/// The factors a solve rejected (final weight below `report::REJECTED`).
fn rejected(s: &Solution) -> BTreeSet<usize> {
    let w = s.weights.as_ref().expect("a robust solve has weights");
    (0..w.len()).filter(|&k| w[k] < REJECTED).collect()
}

/// Pattern refresh: the false loop closures leave the factorized pattern (one re-analysis or a few, not
/// one per iteration), and the estimate is the clean optimum: its χ² over the true factors, and the
/// robust cost, equal the clean solve's χ² to 1e-6.
#[test]
fn rejected_loop_closures_leave_the_pattern_and_the_clean_optimum_is_reached() {
    for name in ["intel", "M3500"] {
        let Some(clean) = g2o(name) else { return };
        let reference = solve::solve(&clean, &Options::default()).unwrap();
        let c = false_loops(&clean, 0.1);
        let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
        let n = rejected(&s).len();
        eprintln!(
            "{name} 10 %: {} false, {n} rejected, {} pruned, {} re-analyses, χ² {} (clean {})",
            c.false_factors.len(),
            s.pruned,
            s.summary.reanalyses,
            s.summary.chi2_final,
            reference.summary.chi2_final
        );
        assert!(s.summary.reanalyses > 0, "{name}");
        assert!(s.summary.reanalyses < s.summary.iterations, "{name}");
        assert!(
            n > 0 && s.pruned <= n && 10 * s.pruned >= 9 * n,
            "{name}: {} of {n}",
            s.pruned
        );
        let chi2 = reference.summary.chi2_final;
        assert!(
            rel(s.summary.chi2_final, chi2) < 1e-6,
            "{name}: {}",
            s.summary.chi2_final
        );
        assert!(rel(clean.chi2(&s.values), chi2) < 1e-6, "{name}");
    }
}

/// `--robust auto` on M3500 and intel with 10 % and 50 % false loop closures: the estimate is the clean
/// solve's (ATE after rigid alignment below 0.05 m), at least 99 % of the false closures are rejected and at
/// most 1 % of the true ones.
#[test]
fn robust_auto_survives_half_the_loop_closures_being_false() {
    for name in ["M3500", "intel"] {
        let Some(clean) = g2o(name) else { return };
        let reference = solve::solve(&clean, &Options::default()).unwrap();
        let true_loops: BTreeSet<usize> = (0..clean.factors.len())
            .filter(|&k| clean.factors[k].is_loop_closure())
            .collect();
        for fraction in [0.1, 0.5] {
            let c = false_loops(&clean, fraction);
            let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
            let out = rejected(&s);
            let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
            let hit = out.intersection(&planted).count();
            let wrong = out.intersection(&true_loops).count();
            let e = ate(&s.values, &reference.values);
            eprintln!(
                "{name} {fraction}: ATE {e:.2e} m, {hit}/{} false rejected, {wrong}/{} true rejected, {:.3} s",
                planted.len(),
                true_loops.len(),
                s.summary.seconds_optimize
            );
            assert!(e < 0.05, "{name} {fraction}: ATE {e}");
            assert!(100 * hit >= 99 * planted.len(), "{name} {fraction}: {hit}");
            assert!(
                100 * wrong <= true_loops.len(),
                "{name} {fraction}: {wrong}"
            );
            if name == "intel" {
                // Both starts reach one basin here; Geman-McClure's stops once it has reached DCS's
                // inliers twice in a row, before DCS has ended (decision 56).
                let kept = s.starts.iter().find(|st| st.kept).unwrap();
                let other = s.starts.iter().find(|st| !st.kept).unwrap();
                assert_eq!(other.given_up, Some(gnc::GiveUp::Agreed), "{:?}", s.starts);
                assert!(other.work < kept.work, "{:?}", s.starts);
            }
        }
    }
}

/// city10000 with half its loop closures false, seed 5: the Geman-McClure start's warm phase ends with
/// most closures beyond their threshold, and GNC from the convex end would weigh every false edge at once
/// (one factorization of 6.9·10⁷ entries, 3.5 s, while the other start waited for it). It now parks until
/// the DCS start has finished, and is given up then: no start does much more than the kept one's work.
#[test]
fn a_start_too_far_for_tls_waits_instead_of_factorizing_every_false_edge() {
    let Some(clean) = g2o("city10000") else {
        return;
    };
    let reference = solve::solve(&clean, &Options::default()).unwrap();
    let c = false_loops_seeded(&clean, 0.5, 5);
    let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
    let e = ate(&s.values, &reference.values);
    let kept = s.starts.iter().find(|st| st.kept).unwrap();
    eprintln!("{:?}", s.starts);
    assert!(e < 0.05, "ATE {e}");
    for st in &s.starts {
        assert!(
            st.work <= gnc::RACE_WORK_LIMIT * 1.1 * kept.work,
            "{} did {:.3e} factor entries of work, the kept start {:.3e}",
            st.kernel,
            st.work,
            kept.work
        );
    }
}

/// M3500 with half its loop closures false, seed 7: TLS accepts one false closure (its own χ² 2.2, within
/// threshold; the map bends to fit it, ATE 0.20 m), and the other accepted closures' deleted residuals
/// are at most 29 times their spread while its is 173. The audit holds it out and the clean optimum returns.
#[test]
fn the_audit_holds_out_a_false_closure_that_tls_accepted() {
    let Some(clean) = g2o("M3500") else { return };
    let reference = solve::solve(&clean, &Options::default()).unwrap();
    let c = false_loops_seeded(&clean, 0.5, 7);
    let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
    eprintln!("{:?}", s.audited);
    let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
    assert!(!s.audited.is_empty());
    assert!(s.audited.iter().all(|a| planted.contains(&a.factor)));
    assert!(ate(&s.values, &reference.values) < 1e-3);
    assert!(rel(s.summary.chi2_final, reference.summary.chi2_final) < 1e-6);
    assert!(rejected(&s).is_superset(&planted));
    // Without the audit, the false closure stays in (the behaviour before).
    let options = Options {
        robust: RobustConfig {
            no_audit: true,
            ..RobustConfig::parse("auto").unwrap()
        },
        ..Options::default()
    };
    let plain = solve::solve(&c.problem, &options).unwrap();
    assert!(plain.audited.is_empty());
    assert!(ate(&plain.values, &reference.values) > 0.05);
    // The second round starts from the first's answer: 4 iterations there, 15 in all (from the file's
    // start it took 11, 22 in all).
    assert!(
        s.summary.iterations <= 18,
        "{} iterations",
        s.summary.iterations
    );
}

/// city10000 with half its loop closures false, seed 34: from the file's start both warm kernels end far
/// off, and the robust relaxation misjudges the closures (the solve over the 6 679 it held brings back
/// 2 315 of those it dropped). The path is then solved in five windows, and the clean optimum returns
/// with exactly the planted closures rejected. (Before: the relaxation's answer, TLS at its iteration
/// limit at χ² 1.07·10⁷.) About 40 s in a release build.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy solve: run with cargo test --release"
)]
fn a_misjudged_relaxation_gives_way_to_windows_of_the_path() {
    let Some(clean) = g2o("city10000") else {
        return;
    };
    let reference = solve::solve(&clean, &Options::default()).unwrap();
    let c = false_loops_seeded(&clean, 0.5, 34);
    let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
    let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
    assert!(s.summary.stop_reason.converged());
    assert!(rel(s.summary.chi2_final, reference.summary.chi2_final) < 1e-6);
    assert!(ate(&s.values, &reference.values) < 1e-3);
    assert_eq!(rejected(&s), planted);
}

/// The audit judges an optimum: an answer that ran out of iterations is returned as it is, not audited
/// and solved again (M3500 with half its closures false, seed 7, whose converged answer the audit
/// corrects in a second round, above).
#[test]
fn an_answer_that_did_not_converge_is_not_audited() {
    let Some(clean) = g2o("M3500") else { return };
    let c = false_loops_seeded(&clean, 0.5, 7);
    let options = Options {
        robust: RobustConfig::parse("auto").unwrap(),
        max_iterations: 6,
        ..Options::default()
    };
    let s = solve::solve(&c.problem, &options).unwrap();
    assert!(!s.summary.stop_reason.converged());
    assert!(s.audited.is_empty(), "{:?}", s.audited);
    assert!(
        s.summary.iterations <= 6,
        "{} iterations",
        s.summary.iterations
    );
}

/// intel with half its loop closures false, seed 22: TLS accepts one false closure and the map bends by
/// 0.098 m. At that answer its deleted residual stands at 85 times the closures' spread, where intel's
/// long tail of true scan matches reaches 46.5 and the body (below the quantile) 30.9: 2.76× the body, so
/// the audit's `BODY_GAP` of 2.5 holds it out (at 3× it stayed in). The clean optimum returns, and no true
/// closure is held out.
#[test]
fn the_audit_holds_out_a_false_closure_standing_over_a_long_tail() {
    let Some(clean) = g2o("intel") else { return };
    let reference = solve::solve(&clean, &Options::default()).unwrap();
    let c = false_loops_seeded(&clean, 0.5, 22);
    let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
    eprintln!("{:?}", s.audited);
    let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
    assert_eq!(s.audited.len(), 1);
    assert!(planted.contains(&s.audited[0].factor));
    let over_body = s.audited[0].scaled / 30.9;
    assert!(
        over_body > audit::BODY_GAP && over_body < 3.0,
        "{over_body}"
    );
    assert!(ate(&s.values, &reference.values) < 1e-3);
    assert!(rel(s.summary.chi2_final, reference.summary.chi2_final) < 1e-6);
    assert_eq!(rejected(&s), planted);
}

/// city10000 with 10 % false closures, seed 7: the composed odometry puts two poses 30.8 m apart 3.3 m
/// apart, as a false closure says, and both warm starts accept it. Their warm phases crept for 28 and 33
/// iterations, then 75 in all to a bent answer that the audit corrected by a second solve (85 iterations).
/// Now the creeping warm phase audits itself after `gnc::CREEP_ITERATIONS` and drops the false closure,
/// which stands alone at hundreds of times the closures' spread: one round to the clean optimum.
#[test]
fn a_creeping_warm_phase_audits_itself_and_drops_the_false_closure() {
    let Some(clean) = g2o("city10000") else {
        return;
    };
    let dropped_at = one_round_without_the_false_closure(&clean, 0.1, 7, 30);
    assert_eq!(dropped_at, gnc::CREEP_ITERATIONS);
}

/// `--robust auto` on `clean` with `fraction` false loop closures (seed `seed`): one false closure is
/// dropped within a start (not by a second round), and the clean optimum is reached in at most
/// `max_iterations`. Returns the iteration at which it was dropped.
fn one_round_without_the_false_closure(
    clean: &Problem,
    fraction: f64,
    seed: u64,
    max_iterations: usize,
) -> usize {
    let reference = solve::solve(clean, &Options::default()).unwrap();
    let c = false_loops_seeded(clean, fraction, seed);
    let s = solve_with(&c.problem, Algorithm::LevenbergMarquardt, "auto", false);
    let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
    eprintln!("{:?}, {} iterations", s.audited, s.summary.iterations);
    assert_eq!(s.audited.len(), 1);
    assert!(planted.contains(&s.audited[0].factor));
    assert!(rel(s.summary.chi2_final, reference.summary.chi2_final) < 1e-6);
    assert!(ate(&s.values, &reference.values) < 1e-3);
    assert!(rejected(&s).is_superset(&planted));
    assert!(
        s.summary.iterations <= max_iterations,
        "{} iterations",
        s.summary.iterations
    );
    s.audited[0].iteration.expect("dropped within the start")
}

/// The new kernels on clean files (`loops:KERNEL`, LM and dogleg): the plain χ² at the robust estimate is
/// the reference χ² raised by no more than the kernel's bias, and a plain pass after it (`refine`) reaches
/// the reference to 1e-6. Measured bias (plain χ² at the robust estimate − reference; LM and dogleg agree to
/// 0.01): intel (reference 359.996) gm:1 +8.36, dcs:1 +0.38, switchable:1 +8.36; M3500 (137.913) gm:1
/// +0.515, dcs:1 +0.0000, switchable:1 +0.515. Geman-McClure and switchable constraints (whose closed form
/// is Geman-McClure with c² = Φ = 1) down-weigh every loop closure, even a 1σ one, so the optimum moves a
/// little; DCS keeps full weight for s ≤ Φ, and every M3500 loop closure is within that at the optimum.
/// The bounds below are the measured bias with about 10 % margin.
#[test]
fn new_kernels_keep_the_clean_optimum_within_their_bias() {
    // (file, reference χ², bias bounds of gm:1, dcs:1, switchable:1)
    let cases = [
        ("intel", 359.996, [9.2, 0.42, 9.2]),
        ("M3500", 137.913, [0.57, 1e-4, 0.57]),
    ];
    for (name, reference_chi2, bounds) in cases {
        let Some(clean) = g2o(name) else { return };
        let reference = solve::solve(&clean, &Options::default())
            .unwrap()
            .summary
            .chi2_final;
        assert!(
            (reference - reference_chi2).abs() < 1e-3,
            "{name}: {reference}"
        );
        for algorithm in [Algorithm::LevenbergMarquardt, Algorithm::Dogleg] {
            for (kernel, bound) in ["gm:1", "dcs:1", "switchable:1"].into_iter().zip(bounds) {
                let s = solve_with(&clean, algorithm, &format!("loops:{kernel}"), true);
                // The plain pass's first row: the plain χ² of the robust estimate.
                let at_robust = s
                    .trace
                    .iterations
                    .iter()
                    .find(|i| i.pass == 2)
                    .unwrap()
                    .chi2;
                eprintln!(
                    "{name} {algorithm:?} {kernel}: χ² at the robust estimate {at_robust:.4} (bias {:+.4}), refined {:.6}",
                    at_robust - reference,
                    s.summary.chi2_final
                );
                let bias = at_robust - reference;
                assert!(
                    bias > -1e-6 * reference && bias <= bound,
                    "{name} {kernel}: {bias}"
                );
                assert!(
                    rel(s.summary.chi2_final, reference) < 1e-6,
                    "{name} {kernel}"
                );
            }
        }
    }
}

fn graphslam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = graphslam(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("graphslam-robust-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json_file(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The factor indices a sidecar `OUT.outliers.json` names.
fn planted(sidecar: &Path) -> BTreeSet<u64> {
    json_file(sidecar)["false_factors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["factor"].as_u64().unwrap())
        .collect()
}

/// Each wrong-id sighting of a `corrupt --kind sightings` sidecar and the landmark it really saw.
fn true_landmarks(sidecar: &Path) -> std::collections::BTreeMap<u64, i64> {
    json_file(sidecar)["false_factors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let ids = e["true_ids"].as_array().unwrap();
            (e["factor"].as_u64().unwrap(), ids[1].as_i64().unwrap())
        })
        .collect()
}

/// The factor indices `solve --json` reports rejected.
fn reported(report: &serde_json::Value) -> BTreeSet<u64> {
    report["outliers"]["factors"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["rejected"].as_bool().unwrap())
        .map(|f| f["factor"].as_u64().unwrap())
        .collect()
}

/// `graphslam simulate manhattan --poses POSES --seed SEED` into `DIR/NAME.g2o`, then 20 % false loop
/// closures (`corrupt --seed 1`) into `DIR/NAME-bad.g2o`, whose path is returned.
fn corrupted_world(dir: &Path, name: &str, poses: &str, seed: &str) -> PathBuf {
    let (clean, bad) = (
        dir.join(format!("{name}.g2o")),
        dir.join(format!("{name}-bad.g2o")),
    );
    let (clean_s, bad_s) = (clean.to_str().unwrap(), bad.to_str().unwrap());
    ok(&[
        "simulate",
        "manhattan",
        "--poses",
        poses,
        "--seed",
        seed,
        "--out",
        clean_s,
    ]);
    ok(&[
        "corrupt",
        clean_s,
        "--outliers",
        "0.2",
        "--seed",
        "1",
        "--out",
        bad_s,
    ]);
    bad
}

/// The outlier report of `solve --json --robust gnc` on a corrupted Manhattan world (600 poses, 20 % false
/// loop closures): each entry names the file line it came from (an `EDGE_SE2` line between the entry's ids),
/// its kind, weight and χ²; the rejected set is the planted one; the text summary counts them; a bad
/// `--robust` value exits 2 with a message. `--robust auto` rejects the same set: here both warm starts end
/// far from the composed odometry (Geman-McClure's alone used to reject 217 factors, 175 of them true loop
/// closures), so the run goes on from the robust relaxation, and the report names one start, `relaxation`.
/// On a 300-pose world one warm start ends far and its fallback wins: both starts are reported, the kept
/// one with the lower TLS objective.
#[test]
fn the_outlier_report_names_each_rejected_factor_by_its_file_line() {
    let dir = temp_dir("report");
    let bad = corrupted_world(&dir, "m", "600", "2");
    let bad_s = bad.to_str().unwrap();
    let false_factors = planted(&dir.join("m-bad.g2o.outliers.json"));
    assert!(false_factors.len() >= 5, "{false_factors:?}");
    let report: serde_json::Value =
        serde_json::from_str(&ok(&["solve", bad_s, "--robust", "gnc", "--json"])).unwrap();
    assert_eq!(reported(&report), false_factors);
    let o = &report["outliers"];
    assert_eq!(
        o["rejected"].as_u64().unwrap() as usize,
        false_factors.len()
    );
    let lines: Vec<String> = std::fs::read_to_string(&bad)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    for e in o["factors"].as_array().unwrap() {
        assert_eq!(e["kind"], "between", "{e}");
        let place = e["place"].as_str().unwrap();
        let (file, line) = place.rsplit_once(':').unwrap();
        assert!(file.ends_with("m-bad.g2o"), "{place}");
        let text = &lines[line.parse::<usize>().unwrap() - 1];
        let ids: Vec<String> = e["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap().to_string())
            .collect();
        let words: Vec<&str> = text.split_whitespace().collect();
        assert_eq!(
            words[..3],
            ["EDGE_SE2", &ids[0], &ids[1]],
            "{place}: {text}"
        );
        let (w, chi2) = (e["weight"].as_f64().unwrap(), e["chi2"].as_f64().unwrap());
        assert!((0.0..REJECTED).contains(&w) && chi2 > 16.266, "{e}");
    }
    let auto: serde_json::Value =
        serde_json::from_str(&ok(&["solve", bad_s, "--robust", "auto", "--json"])).unwrap();
    assert_eq!(reported(&auto), false_factors);
    let starts = auto["outliers"]["starts"].as_array().expect("starts");
    assert_eq!(starts.len(), 1, "{starts:?}");
    assert_eq!(starts[0]["kernel"], "relaxation");
    assert_eq!(starts[0]["kept"], true);
    let small_bad = corrupted_world(&dir, "s", "300", "1");
    let small_bad_s = small_bad.to_str().unwrap();
    let raced: serde_json::Value =
        serde_json::from_str(&ok(&["solve", small_bad_s, "--robust", "auto", "--json"])).unwrap();
    assert_eq!(
        reported(&raced),
        planted(&dir.join("s-bad.g2o.outliers.json"))
    );
    let starts = raced["outliers"]["starts"].as_array().expect("starts");
    assert_eq!(starts.len(), 2, "{starts:?}");
    assert_eq!(starts[0]["kept"], true);
    assert_eq!(starts[1]["kept"], false);
    let objective = |k: usize| starts[k]["tls_objective"].as_f64().unwrap();
    assert!(objective(0) <= objective(1), "{starts:?}");
    let text = ok(&["solve", bad_s, "--robust", "gnc"]);
    let line = text
        .lines()
        .find(|l| l.starts_with("robust: "))
        .expect("robust line");
    assert!(
        line.starts_with(&format!("robust: {} factors rejected", false_factors.len())),
        "{line}"
    );
    let out = graphslam(&["solve", bad_s, "--robust", "gnc:bogus"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown GNC loss 'bogus'"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The lab world lab1 with 5 % of its sightings given a wrong landmark id: `--robust auto` rejects at least
/// 90 % of them (measured: 17 of 17, and nothing else).
/// lab1 and a copy with 5 % of its sightings given wrong landmark ids (seed 1), in a fresh folder.
fn lab1_with_wrong_ids(name: &str) -> (PathBuf, String, String) {
    let dir = temp_dir(name);
    let (clean, bad) = (dir.join("lab1.g2o"), dir.join("lab1-bad.g2o"));
    let (clean_s, bad_s) = (clean.to_str().unwrap(), bad.to_str().unwrap());
    ok(&["simulate", "lab1", "--out", clean_s]);
    let args = [
        "corrupt",
        clean_s,
        "--outliers",
        "0.05",
        "--kind",
        "sightings",
    ];
    ok(&[&args[..], &["--seed", "1", "--out", bad_s]].concat());
    (dir, clean_s.to_string(), bad_s.to_string())
}

fn solve_json(args: &[&str]) -> serde_json::Value {
    serde_json::from_str(&ok(&[&["solve"], args, &["--json"]].concat())).unwrap()
}

#[test]
fn robust_auto_rejects_wrong_landmark_ids_in_a_lab_world() {
    let (dir, _, bad) = lab1_with_wrong_ids("lab1-reject");
    let wrong = planted(&dir.join("lab1-bad.g2o.outliers.json"));
    let report = solve_json(&[&bad, "--robust", "auto", "--no-reassociate"]);
    assert!(report["outliers"].get("reassociated").is_none());
    let out = reported(&report);
    let hit = out.intersection(&wrong).count();
    eprintln!(
        "lab1: {hit} of {} wrong sightings rejected, {} rejected in all",
        wrong.len(),
        out.len()
    );
    assert!(wrong.len() >= 10);
    assert!(10 * hit >= 9 * wrong.len(), "{hit} of {}", wrong.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rejected_sightings_move_to_their_true_landmark_and_the_clean_error_returns() {
    let (dir, clean, bad) = lab1_with_wrong_ids("lab1-move");
    let truth = true_landmarks(&dir.join("lab1-bad.g2o.outliers.json"));
    let plain = solve_json(&[&clean]);
    let report = solve_json(&[&bad, "--robust", "auto"]);
    let moves = report["outliers"]["reassociated"].as_array().unwrap();
    let kept: std::collections::BTreeMap<u64, i64> = moves
        .iter()
        .filter(|m| m["kept"].as_bool().unwrap())
        .map(|m| (m["factor"].as_u64().unwrap(), m["to"].as_i64().unwrap()))
        .collect();
    // Every wrong id is moved to the landmark the sighting really saw, and nothing else moves.
    assert_eq!(kept, truth);
    for k in 0..2 {
        let (a, b) = (
            report["mae"][k].as_f64().unwrap(),
            plain["mae"][k].as_f64().unwrap(),
        );
        assert!((a / b - 1.0).abs() < 0.1, "MAE {k}: {a} against clean {b}");
    }
    // Moved sightings are back in the problem, so none of them is listed as rejected.
    let rejected = reported(&report);
    assert!(truth.keys().all(|k| !rejected.contains(k)));
    let text = ok(&["solve", &bad, "--robust", "auto"]);
    assert!(
        text.contains(&format!(
            "re-associated: {} rejected sightings moved",
            truth.len()
        )),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn true_sightings_that_tls_rejects_are_restored_by_the_leave_one_out_test() {
    // lab3 seed 11 with its true noise: TLS rejects two true sightings (χ² 20.6 and 23.4 against the
    // threshold 13.8 at the estimate without them), whose innovation distances with the marginals are 6.1
    // and 8.1 (within χ²₂(0.99) = 9.21): restored, the robust run equals the plain one.
    let dir = temp_dir("lab3-restore");
    let file = dir.join("lab3.g2o");
    let f = file.to_str().unwrap();
    ok(&["simulate", "lab3", "--seed", "11", "--out", f]);
    let noise = ["--motion-noise", "0.05,0.05,0.01"];
    // The plain optimum, converged tightly: lab3's valley is flat enough that the default stop (χ² within
    // 3e-7 of it) leaves the MAE 1.7 % away.
    let tight = ["--relative-decrease", "1e-12", "--max-iterations", "100"];
    let plain = solve_json(&[&[f][..], &noise, &tight].concat());
    let robust = solve_json(&[&[f, "--robust", "auto"][..], &noise].concat());
    let moves = robust["outliers"]["reassociated"].as_array().unwrap();
    let restored = moves.iter().filter(|m| m["restored"] == true).count();
    assert_eq!(restored, 2, "{moves:?}");
    assert!(
        moves
            .iter()
            .all(|m| m["kept"] == true && m["from"] == m["to"])
    );
    assert_eq!(robust["outliers"]["rejected"], 0);
    // The same optimum.
    let chi2 = |r: &serde_json::Value| r["chi2_final"].as_f64().unwrap();
    assert!(rel(chi2(&robust), chi2(&plain)) < 1e-6);
    for k in 0..3 {
        let (a, b) = (
            robust["mae"][k].as_f64().unwrap(),
            plain["mae"][k].as_f64().unwrap(),
        );
        assert!((a / b - 1.0).abs() < 0.01, "MAE {k}: {a} against plain {b}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ambiguous_wrong_ids_move_through_the_cross_covariance() {
    // lab3 seed 4 with its default noise (odometry stated ten times too loose): every pose and the
    // landmarks near it are uncertain together, so without their cross-covariance each wrong id's true
    // landmark and one or two others came within the gate, and 14 of the 32 stayed rejected as ambiguous.
    let dir = temp_dir("lab3-cross");
    let (clean, bad) = (dir.join("lab3.g2o"), dir.join("lab3-bad.g2o"));
    let (clean_s, bad_s) = (clean.to_str().unwrap(), bad.to_str().unwrap());
    ok(&["simulate", "lab3", "--seed", "4", "--out", clean_s]);
    let corrupt = [
        "corrupt",
        clean_s,
        "--outliers",
        "0.05",
        "--kind",
        "sightings",
    ];
    ok(&[&corrupt[..], &["--seed", "4", "--out", bad_s]].concat());
    let truth = true_landmarks(&dir.join("lab3-bad.g2o.outliers.json"));
    assert_eq!(truth.len(), 32);
    let report = solve_json(&[bad_s, "--robust", "auto"]);
    let moved: std::collections::BTreeMap<u64, i64> = report["outliers"]["reassociated"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["kept"] == true && m["restored"] == false)
        .map(|m| (m["factor"].as_u64().unwrap(), m["to"].as_i64().unwrap()))
        .collect();
    assert_eq!(moved, truth);
    assert_eq!(report["outliers"]["rejected"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_true_sighting_beyond_the_gate_is_restored_by_the_test_over_all_sightings() {
    // lab2 seed 43: TLS rejects two true sightings whose distances to their own landmarks, marginals
    // counted, are 14.6 and 16.0, beyond χ²₂(0.99) = 9.21 but within χ²₂ at 1 − 0.01/1584 = 24.0, the
    // next landmark at 683 and 357. One is pose 0's sighting of landmark 44: left out, the map turned
    // 7.5 mrad about the first pose and the position MAE doubled (0.029 → 0.063 m in x).
    let dir = temp_dir("lab2-restore");
    let file = dir.join("lab2.g2o");
    let f = file.to_str().unwrap();
    ok(&["simulate", "lab2", "--seed", "43", "--out", f]);
    let plain = solve_json(&[f]);
    let robust = solve_json(&[f, "--robust", "auto"]);
    let moves = robust["outliers"]["reassociated"].as_array().unwrap();
    let wide: Vec<f64> = moves
        .iter()
        .filter(|m| m["restored"] == true)
        .map(|m| m["d2"].as_f64().unwrap())
        .filter(|&d2| d2 > 9.21)
        .collect();
    assert_eq!(wide.len(), 2, "{moves:?}");
    assert!(wide.iter().all(|&d2| d2 < 24.0), "{wide:?}");
    assert_eq!(robust["outliers"]["rejected"], 0);
    let chi2 = |r: &serde_json::Value| r["chi2_final"].as_f64().unwrap();
    assert!(rel(chi2(&robust), chi2(&plain)) < 1e-6);
    for k in 0..3 {
        let (a, b) = (
            robust["mae"][k].as_f64().unwrap(),
            plain["mae"][k].as_f64().unwrap(),
        );
        assert!((a / b - 1.0).abs() < 0.01, "MAE {k}: {a} against plain {b}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// city10000 with half its loop closures false, seed 7: both starts accept a false closure that the
/// composed odometry fits, and nothing stands out alone by the end of the warm phase. The bend then grew
/// through the TLS phase, each reclassification rejecting more true closures: 94 iterations to a bent
/// answer, then a second round (105 in all). Now a TLS phase still going after
/// `gnc::TLS_CREEP_ITERATIONS` audits itself, drops the closure that stands alone, and goes back to its
/// warm phase from there: one round to the clean optimum.
#[test]
fn a_creeping_tls_phase_audits_itself_and_drops_the_false_closure() {
    let Some(clean) = g2o("city10000") else {
        return;
    };
    let dropped_at = one_round_without_the_false_closure(&clean, 0.5, 7, 40);
    assert!(dropped_at > gnc::TLS_CREEP_ITERATIONS, "at {dropped_at}");
}

/// Dogleg inside `--robust auto`: its first step is Gauss-Newton's, not held to the first trust radius
/// (Δ₀ = 1). GNC weighs the factors again at each iteration from the estimate, and from steps of norm 1
/// around the file's start the warm phase settled in a wrong basin: intel with half its loop closures
/// false ended at χ² 16 466 (seed 1) and 11 432 (seed 2) against the clean 359.996.
#[test]
fn robust_auto_with_dogleg_reaches_the_clean_optimum() {
    let Some(clean) = g2o("intel") else { return };
    let reference = solve::solve(&clean, &Options::default()).unwrap();
    for seed in [1, 2] {
        let c = false_loops_seeded(&clean, 0.5, seed);
        let s = solve_with(&c.problem, Algorithm::Dogleg, "auto", false);
        let planted: BTreeSet<usize> = c.false_factors.iter().copied().collect();
        eprintln!(
            "seed {seed}: χ² {}, {} iterations",
            s.summary.chi2_final, s.summary.iterations
        );
        assert!(
            rel(s.summary.chi2_final, reference.summary.chi2_final) < 1e-6,
            "seed {seed}"
        );
        assert!(ate(&s.values, &reference.values) < 1e-3, "seed {seed}");
        assert!(rejected(&s).is_superset(&planted), "seed {seed}");
    }
}

/// A clean pose graph whose closures have a heavier tail than their stated noise
/// (`simulation-pose-pose`: 139 of its 1 559 closures beyond `χ²_3(0.999)` at the least-squares optimum,
/// up to 8.6 times it): `--robust auto` widens the closures' threshold through the tail
/// (`gnc::tail_scale`) and rejects at most 1 % of them, where under the stated threshold it rejected
/// 126; on a file whose closures fit their noise (M3500) the threshold stays.
#[test]
fn robust_auto_widens_the_threshold_through_a_heavy_tail_of_true_closures() {
    let Some(heavy) = g2o("simulation-pose-pose") else {
        return;
    };
    let closures = heavy.factors.iter().filter(|f| f.is_loop_closure()).count();
    let s = solve_with(&heavy, Algorithm::LevenbergMarquardt, "auto", false);
    let n = rejected(&s).len();
    eprintln!(
        "simulation-pose-pose: {n} of {closures} closures rejected, scale {:?}",
        s.loop_threshold_scale
    );
    let scale = s
        .loop_threshold_scale
        .expect("a heavy tail widens the threshold");
    assert!(scale > 1.0 && scale <= gnc::TAIL_MAX_SCALE, "{scale}");
    assert!(n * 100 <= closures, "{n} of {closures} closures rejected");
    let Some(m3500) = g2o("M3500") else { return };
    let s = solve_with(&m3500, Algorithm::LevenbergMarquardt, "auto", false);
    assert_eq!(s.loop_threshold_scale, None);
    assert!(rejected(&s).is_empty());
}
