//! `graphslam view` in headless Chromium: the page loads without a console message or script error, draws
//! as many poses, landmarks, odometry, loop-closure and sighting lines and ellipses as the problem has,
//! and its iteration slider shows each iterate with the solver's χ².
//!
//! Chromium comes from Debian's packages (`.ci/run` installs it); without it this test prints why and
//! passes, except under `CI=true`.

use graphslam::io::{Format, ReadOptions};
use graphslam::view::{Link, link};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_graphslam");

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    path.exists().then_some(path)
}

/// Run headless Chromium on `page` with `args`; its stdout and stderr.
fn headless(chrome: &Path, profile: &Path, page: &str, args: &[&str]) -> (String, String) {
    let out = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1200,900",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(page)
        .output()
        .expect("run chromium");
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The page's state object from a DOM dump (`<pre id="state">`).
fn state(dom: &str) -> Value {
    let start = dom.find("<pre id=\"state\">").expect("state element") + "<pre id=\"state\">".len();
    let end = start + dom[start..].find("</pre>").expect("end of state");
    let text = dom[start..end]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    serde_json::from_str(&text).expect("state is JSON")
}

fn run(args: &[&str]) -> String {
    let out = Command::new(BIN)
        .args(args)
        .output()
        .expect("run graphslam");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Load `world`'s page, move the slider over `iterations`, check the counts and the χ² of each step.
fn check_world(chrome: &Path, dir: &Path, world: &str, solve_flags: &[&str], iterations: &[usize]) {
    let file = dir.join(format!("{world}.g2o"));
    let page = dir.join(format!("{world}.html"));
    let f = file.to_str().unwrap();
    run(&["simulate", world, "--seed", "1", "--out", f]);
    let mut view = vec!["view", f, "--out", page.to_str().unwrap()];
    view.extend_from_slice(solve_flags);
    run(&view);
    let mut solve = vec!["solve", f, "--json"];
    solve.extend_from_slice(solve_flags);
    let report: Value = serde_json::from_str(&run(&solve)).unwrap();
    let trace = report["trace"].as_array().unwrap();

    // What the page must draw, counted from the problem itself.
    let problem = graphslam::io::read_path(&file, Format::Auto, &ReadOptions::default()).unwrap();
    let count = |l: Link| problem.factors.iter().filter(|f| link(f).0 == l).count();
    let held = problem.gauge().iter().filter(|&&h| h).count();

    let slide: Vec<String> = iterations.iter().map(usize::to_string).collect();
    let url = format!("file://{}#slide={}", page.display(), slide.join(","));
    let (dom, log) = headless(
        chrome,
        &dir.join(format!("profile-{world}")),
        &url,
        &["--dump-dom"],
    );
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(console.is_empty(), "{world}: console output {console:?}");
    let s = state(&dom);
    assert_eq!(s["ready"], true, "{world}: page did not finish: {s}");
    assert_eq!(
        s["errors"].as_array().unwrap().len(),
        0,
        "{world}: {}",
        s["errors"]
    );
    let visited = s["visited"].as_array().unwrap();
    assert_eq!(visited.len(), iterations.len());
    for (v, &k) in visited.iter().zip(iterations) {
        let d = &v["drawn"];
        assert_eq!(v["iteration"].as_u64(), Some(k as u64));
        let chi2 = v["chi2"].as_f64().unwrap();
        let want = trace[k]["chi2"].as_f64().unwrap();
        assert!(
            (chi2 - want).abs() <= 1e-9 * want,
            "{world} iteration {k}: χ² {chi2} vs {want}"
        );
        assert_eq!(d["poses"].as_u64(), Some(problem.num_poses() as u64));
        assert_eq!(
            d["landmarks"].as_u64(),
            Some(problem.num_landmarks() as u64)
        );
        assert_eq!(d["odometry"].as_u64(), Some(count(Link::Odometry) as u64));
        assert_eq!(d["loops"].as_u64(), Some(count(Link::Loop) as u64));
        assert_eq!(d["sightings"].as_u64(), Some(count(Link::Sighting) as u64));
        assert_eq!(d["outliers"].as_u64(), Some(0));
        // Ellipses belong to the final estimate: every free pose and every landmark.
        let last = k == report["iterations"].as_u64().unwrap() as usize;
        let ellipses = if last {
            problem.num_poses() - held + problem.num_landmarks()
        } else {
            0
        };
        assert_eq!(
            d["ellipses"].as_u64(),
            Some(ellipses as u64),
            "{world} iteration {k}"
        );
    }
    println!(
        "{world}: {} poses, {} landmarks, {} odometry, {} loops, {} sightings drawn at iterations {iterations:?}; χ² {:?}",
        problem.num_poses(),
        problem.num_landmarks(),
        count(Link::Odometry),
        count(Link::Loop),
        count(Link::Sighting),
        visited
            .iter()
            .map(|v| v["chi2"].as_f64().unwrap())
            .collect::<Vec<_>>()
    );

    // Hovering the middle of the first drawn factor names its kind, its file line and its χ².
    let first = problem
        .factors
        .iter()
        .position(|f| link(f).0 != Link::Unary)
        .unwrap();
    let place = problem.origin.place(problem.origin.factors[first]).unwrap();
    let url = format!("file://{}#hover=0", page.display());
    let (dom, _) = headless(
        chrome,
        &dir.join(format!("hover-{world}")),
        &url,
        &["--dump-dom"],
    );
    let hover = state(&dom)["hover"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    let kind = problem.factors[first].kind().name();
    assert!(
        hover.starts_with(kind) && hover.contains(&place) && hover.contains("χ²"),
        "{world}: hover {hover:?}"
    );
    println!("{world}: hover on factor 0: {hover:?}");

    // A screenshot of the middle iterate: a PNG of the window's size.
    let shot = dir.join(format!("{world}.png"));
    let url = format!(
        "file://{}#iteration={}",
        page.display(),
        iterations[iterations.len() / 2]
    );
    let arg = format!("--screenshot={}", shot.display());
    headless(chrome, &dir.join(format!("shot-{world}")), &url, &[&arg]);
    let png = std::fs::read(&shot).expect("screenshot written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let (w, h) = (
        u32::from_be_bytes(png[16..20].try_into().unwrap()),
        u32::from_be_bytes(png[20..24].try_into().unwrap()),
    );
    assert_eq!((w, h), (1200, 900));
    assert!(
        png.len() > 20_000,
        "{world}: a blank screenshot ({} bytes)",
        png.len()
    );
}

#[test]
fn viewer_draws_lab1_and_lab3_in_headless_chromium() {
    let Some(chrome) = chromium() else {
        let msg =
            "no Chromium at /usr/bin/chromium (set CHROMIUM; .ci/run installs Debian's package)";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{msg}");
        println!("skipping: {msg}");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // From dead reckoning, so that the slider has three steps to show (the default chordal start converges
    // in two).
    check_world(&chrome, dir.path(), "lab1", &["--init", "file"], &[0, 2, 3]);
    check_world(
        &chrome,
        dir.path(),
        "lab3",
        &["--algorithm", "graphslam"],
        &[0, 5, 20],
    );
    rejected_loop_closures_are_red(&chrome, dir.path());
}

/// A Manhattan world with 21 false loop closures solved with `--robust auto`: the page draws exactly the
/// rejected ones as outliers.
fn rejected_loop_closures_are_red(chrome: &Path, dir: &Path) {
    let (clean, bad) = (dir.join("m.g2o"), dir.join("c.g2o"));
    let (clean, bad) = (clean.to_str().unwrap(), bad.to_str().unwrap());
    run(&[
        "simulate",
        "manhattan",
        "--poses",
        "300",
        "--seed",
        "1",
        "--out",
        clean,
    ]);
    run(&[
        "corrupt",
        clean,
        "--outliers",
        "0.2",
        "--seed",
        "1",
        "--out",
        bad,
    ]);
    let report: Value =
        serde_json::from_str(&run(&["solve", bad, "--robust", "auto", "--json"])).unwrap();
    let rejected = report["outliers"]["rejected"].as_u64().unwrap();
    assert_eq!(rejected, 21);
    let page = dir.join("c.html");
    run(&[
        "view",
        bad,
        "--robust",
        "auto",
        "--out",
        page.to_str().unwrap(),
    ]);
    let url = format!("file://{}", page.display());
    let (dom, _) = headless(chrome, &dir.join("profile-c"), &url, &["--dump-dom"]);
    let s = state(&dom);
    assert_eq!(s["errors"].as_array().unwrap().len(), 0);
    assert_eq!(s["drawn"]["outliers"].as_u64(), Some(rejected));
    println!("manhattan 300 with 21 false loop closures: {rejected} drawn red");
}
