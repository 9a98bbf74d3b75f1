//! Data association on a file with landmark ids, beside the known-id solve (docs/BENCHMARKS.md, "Data
//! association"): the ids are dropped, the landmarks found, and the known-id problem's χ² evaluated at the
//! estimate (each true landmark at the estimated landmark holding most of its sightings), also after the
//! landmarks alone are re-fitted with the poses held, against the known-id optimum.
//!
//! `cargo run --release --example association -- FILE [MERGE_THRESHOLD [GATE [SOLVE_EVERY [nn|jcbb [K]]]]]`
//!
//! `K` scales the σ of every relative-pose factor (odometry) by `K` for the association and every solve
//! (information divided by `K²`), to try a file whose odometry covariance is too optimistic.

use graphslam::assoc::{AssocOptions, Method, associate};
use graphslam::io::{self, Format, ReadOptions};
use graphslam::sighting::hide_ids;
use graphslam::solve::{self, Options};
use std::collections::HashMap;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(file) = args.first() else {
        return Err(
            "usage: association FILE [MERGE_THRESHOLD [GATE [SOLVE_EVERY [nn|jcbb]]]]".into(),
        );
    };
    let mut opts = AssocOptions::default();
    if let Some(p) = args.get(1) {
        opts.merge_threshold = p.parse()?;
    }
    if let Some(g) = args.get(2) {
        opts.gate = g.parse()?;
    }
    if let Some(n) = args.get(3) {
        opts.solve_every = n.parse()?;
    }
    if args.get(4).map(String::as_str) == Some("nn") {
        opts.method = Method::Nn;
    }
    let (mut problem, _) =
        io::read_path_with_report(file.as_ref(), Format::Auto, &ReadOptions::default())?;
    if let Some(k) = args.get(5) {
        let k: f64 = k.parse()?;
        for f in &mut problem.factors {
            if f.kind() == graphslam::factors::FactorKind::Between {
                f.information_mut().divide(None, k * k);
            }
        }
    }
    let options = Options::default();
    let t0 = Instant::now();
    let known = solve::solve(&problem, &options)?;
    let t_known = t0.elapsed().as_secs_f64();
    for (kind, n) in problem.factor_counts() {
        let chi2: f64 = problem
            .factors
            .iter()
            .filter(|f| f.kind() == kind)
            .map(|f| f.chi2(&known.values))
            .sum();
        println!(
            "known-id optimum: {n} {} factors, chi2 {chi2:.1} ({:.2} per factor)",
            kind.name(),
            chi2 / n as f64
        );
    }
    let (base, sightings) = hide_ids(&problem)?;
    let t1 = Instant::now();
    let a = associate(&base, &sightings, &opts, &options)?;
    let t_assoc = t1.elapsed().as_secs_f64();
    // Principal estimated landmark of each true id: the one holding most of its sightings.
    let mut counts: HashMap<(i64, usize), usize> = HashMap::new();
    for (s, &j) in sightings.list.iter().zip(&a.assignment) {
        if let Some(id) = s.truth {
            *counts.entry((id, j)).or_insert(0) += 1;
        }
    }
    let mut principal: HashMap<i64, (usize, usize)> = HashMap::new();
    let mut keys: Vec<_> = counts.into_iter().collect();
    keys.sort_unstable();
    for ((id, j), n) in keys {
        let e = principal.entry(id).or_insert((n, j));
        if n > e.0 {
            *e = (n, j);
        }
    }
    let mut at = problem.initial.clone();
    at.poses = a.solution.values.poses.clone();
    let mut placed = 0;
    for (j, id) in problem.landmark_ids.iter().enumerate() {
        if let Some(&(_, e)) = principal.get(id)
            && e < a.solution.values.landmarks.len()
        {
            at.landmarks[j] = a.solution.values.landmarks[e];
            placed += 1;
        }
    }
    let chi2_at = problem.chi2(&at);
    let mut held = problem.clone();
    held.fixed = vec![true; held.num_poses()];
    held.initial = at.clone();
    let refit = solve::solve(&held, &options)?;
    let mut warm = problem.clone();
    warm.initial = refit.values.clone();
    let from_assoc = solve::solve(&warm, &options)?;
    // The known-id optimum from a robust start (Cauchy, then plain LM), which LM from odometry misses on
    // Victoria Park.
    let mut robust = Options {
        refine: true,
        ..Options::default()
    };
    robust.robust.add("all:cauchy:1")?;
    let known_robust = solve::solve(&problem, &robust)?;
    let r = &a.report;
    println!("file {file}");
    println!(
        "known ids: {} landmarks, chi2 {:.1} -> {:.1} in {} iterations, {:.3} s",
        problem.num_landmarks(),
        known.summary.chi2_initial,
        known.summary.chi2_final,
        known.summary.iterations,
        t_known
    );
    println!(
        "ids dropped ({}, gate {}, merge threshold {:e}, solve every {}): {} landmarks found ({} created, {} merges, \
         {} re-assignments, {} splits, {} pending, {} incremental solves), {:.3} s (front end {:.3}, back end {:.3})",
        r.method,
        r.gate,
        r.merge_threshold,
        opts.solve_every,
        r.landmarks,
        r.landmarks_created,
        r.merges,
        r.reassignments,
        r.splits,
        r.pending,
        r.incremental_solves,
        t_assoc,
        r.seconds_front_end,
        r.seconds_back_end
    );
    if let Some(t) = &r.truth {
        println!(
            "vs the file's ids: {:.2} % of sightings to their landmark, {} false merges, {} mixed, {} missed merges",
            100.0 * t.correct_fraction,
            t.false_merges,
            t.mixed_landmarks,
            t.missed_merges
        );
    }
    println!(
        "chi2 of the known-id problem: at the association's estimate {:.1} ({} of {} landmarks placed by it); \
         landmarks re-fitted, poses held {:.1}; known-id solve from there {:.1}; known-id optimum from the file's \
         start {:.1}, from a Cauchy start {:.1}",
        chi2_at,
        placed,
        problem.num_landmarks(),
        refit.summary.chi2_final,
        from_assoc.summary.chi2_final,
        known.summary.chi2_final,
        known_robust.summary.chi2_final
    );
    Ok(())
}
