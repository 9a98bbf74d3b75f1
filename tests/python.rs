//! The Python package's pytest suite (python/tests), run against the CLI binary this test build made.
//!
//! `.ci/run` makes the virtual environment (`target/venv`, or `GRAPHSLAM_PYTHON` naming its python) with
//! the package, pytest, numpy and evo installed. Without it this test prints why and passes, except under
//! `CI=true`, where it fails.

use std::path::PathBuf;
use std::process::Command;

fn python() -> Option<PathBuf> {
    let path = std::env::var_os("GRAPHSLAM_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/venv/bin/python")
        });
    let ok = Command::new(&path)
        .args(["-c", "import graphslam, pytest, numpy"])
        .status()
        .is_ok_and(|s| s.success());
    ok.then_some(path)
}

#[test]
fn pytest_suite_passes() {
    let Some(py) = python() else {
        let msg = "no Python environment with graphslam, pytest and numpy (target/venv; .ci/run makes it)";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{msg}");
        println!("skipping: {msg}");
        return;
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(&py)
        .args(["-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider"])
        .arg(root.join("python/tests"))
        .env("GRAPHSLAM_BIN", env!("CARGO_BIN_EXE_graphslam"))
        .current_dir(root.join("python/tests"))
        .output()
        .expect("run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
    assert!(text.contains(" passed"), "pytest ran no test:\n{text}");
}
