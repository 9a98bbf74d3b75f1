//! Dev tool: the robust chordal relaxation on a corrupted file, scored against its sidecar and truth.
//! `cargo run --release --example relax_robust -- FILE.g2o`
use graphslam::solve::RobustConfig;
use graphslam::solve::chordal::robust_chordal_poses;
use std::time::Instant;

fn main() {
    let path = std::env::args().nth(1).expect("FILE");
    let problem = graphslam::io::read_path(
        std::path::Path::new(&path),
        graphslam::io::Format::Auto,
        &graphslam::io::ReadOptions::default(),
    )
    .expect("read");
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{path}.outliers.json")).unwrap())
            .unwrap();
    let false_set: std::collections::HashSet<usize> = side["false_factors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["factor"].as_u64().unwrap() as usize)
        .collect();
    let t = Instant::now();
    let r = robust_chordal_poses(&problem, &problem.initial, &RobustConfig::default()).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let (mut fr, mut tr) = (0, 0);
    for (k, w) in r.weights.iter().enumerate() {
        if *w < 0.5 {
            if false_set.contains(&k) {
                fr += 1
            } else {
                tr += 1
            }
        }
    }
    let mut rms = f64::NAN;
    if let Some(truth) = &problem.truth {
        let s: f64 = r
            .poses
            .iter()
            .zip(&truth.poses)
            .map(|(p, t)| {
                let t = t.unwrap();
                (p.x - t.x).powi(2) + (p.y - t.y).powi(2)
            })
            .sum();
        rms = (s / r.poses.len() as f64).sqrt();
    }
    println!(
        "{path}: {secs:.3} s, {} solves, false rejected {fr}/{}, true rejected {tr}, rms vs truth {rms:.3} m",
        r.solves,
        false_set.len()
    );
}
