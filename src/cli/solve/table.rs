//! `solve`'s report: the human-readable table, and the JSON with the association beside it.

use graphslam::assoc::AssociationReport;
use graphslam::report::{OutlierReport, SolveReport};
use graphslam::solve::gnc::GiveUp;
use graphslam::solve::vce::{Grouping, NoiseReport};
use std::fmt::Write as _;

/// The solve report with the association's beside it (`association`, absent without association).
#[derive(serde::Serialize)]
pub(crate) struct WithAssociation<'a> {
    #[serde(flatten)]
    pub report: &'a SolveReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub association: Option<&'a AssociationReport>,
}

/// The association in the table: one line, and one more with the score where the truth is known.
pub(crate) fn association_line(a: &AssociationReport) -> String {
    let mut s = format!(
        "association ({}): {} sightings -> {} landmarks ({} created, {} merges, {} re-assignments of which {} \
         splits, {} poses through JCBB, {} incremental solves, {} rounds); front end {:.3} s, back end {:.3} s\n",
        a.method,
        a.sightings,
        a.landmarks,
        a.landmarks_created,
        a.merges,
        a.reassignments,
        a.splits,
        a.jcbb_poses,
        a.incremental_solves,
        a.rounds,
        a.seconds_front_end,
        a.seconds_back_end
    );
    if let Some(t) = &a.truth {
        s.push_str(&format!(
            "association vs true ids: {:.2} % of sightings to their true landmark ({} of {}), {} true landmarks, \
             {} false merges, {} mixed landmarks, {} missed merges\n",
            100.0 * t.correct_fraction,
            t.correct,
            a.sightings,
            t.true_landmarks,
            t.false_merges,
            t.mixed_landmarks,
            t.missed_merges
        ));
    }
    s
}

/// The human-readable summary of a solve.
pub(crate) fn table(r: &SolveReport) -> String {
    // Writing to a String cannot fail.
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} poses, {} landmarks, {} factors; {}",
        r.dataset, r.poses, r.landmarks, r.factors, r.algorithm
    );
    let _ = writeln!(
        s,
        "{:>5}  {:>16}  {:>12}  {:>12}  {:>10}  {:>8}",
        "iter", "chi2", "step max", "step norm", "λ or Δ", "time s"
    );
    for it in &r.trace {
        let lambda = it
            .lambda
            .or(it.radius)
            .map(|l| format!("{l:.3e}"))
            .unwrap_or_else(|| "-".into());
        let searched = it
            .extrapolated
            .map(|a| format!("  line search ×{a:.2}"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{:>5}  {:>16.6}  {:>12.3e}  {:>12.3e}  {:>10}  {:>8.4}{searched}",
            it.iteration, it.chi2, it.step_max, it.step_norm, lambda, it.seconds
        );
    }
    let _ = writeln!(
        s,
        "stopped: {} after {} iterations",
        r.stop_description, r.iterations
    );
    let _ = writeln!(
        s,
        "chi2 {:.6} -> {:.6} (start: {}, {:.4} s); optimize {:.4} s (symbolic {:.4}, linearize {:.4}, factorize+solve {:.4}); total {:.4} s",
        r.chi2_initial,
        r.chi2_final,
        r.init,
        r.seconds_init,
        r.seconds_optimize,
        r.seconds_symbolic,
        r.seconds_linearize,
        r.seconds_factorize,
        r.seconds_total
    );
    if let Some(o) = &r.outliers {
        robust_lines(&mut s, o, r.reanalyses);
    }
    if let (Some(me), Some(mae), Some(ate)) = (r.mean_error, r.mae, r.ate) {
        truth_lines(&mut s, r, me, mae, ate);
    }
    if let Some(l) = r.landmark_error {
        let _ = writeln!(s, "landmark error (mean) {l:.4} m");
    }
    for b in &r.biases {
        let _ = writeln!(s, "estimated {}: {:.4}", b.name, b.value);
    }
    if let Some(n) = &r.noise_estimate {
        s.push_str(&noise_table(n));
    }
    if let Some(d) = &r.diagnosis {
        s.push_str(&crate::cli::diagnose::table(d));
    }
    s
}

/// The table's robust lines: rejected and pruned factors, the second chance for sightings, the audit and
/// `--robust auto`'s starts.
pub(crate) fn robust_lines(s: &mut String, o: &OutlierReport, reanalyses: usize) {
    let _ = writeln!(
        s,
        "robust: {} factors rejected (weight < 0.1), {} down-weighted (weight < 0.9), {} pruned from the \
         system; {} re-analyses",
        o.rejected, o.downweighted, o.pruned, reanalyses
    );
    reassociation_line(s, o);
    auto_decision_lines(s, o);
    audit_lines(s, o);
    start_lines(s, o);
}

/// The second chance for rejected sightings, where it moved or restored any.
fn reassociation_line(s: &mut String, o: &OutlierReport) {
    if o.reassociated.is_empty() {
        return;
    }
    let moves = o.reassociated.iter().filter(|m| !m.restored);
    let tried = moves.clone().count();
    let kept = moves.filter(|m| m.kept).count();
    let restored = o.reassociated.len() - tried;
    let _ = writeln!(
        s,
        "re-associated: {kept} rejected sightings moved to the one landmark that explains them and kept \
         ({tried} tried, {} rejected again and put back); {restored} restored to their own landmark \
         (within the gate once the marginals are counted)",
        tried - kept
    );
}

/// What `--robust auto` decided for the whole run: which of a landmark graph's two starts it kept, and a
/// threshold widened through the closures' heavy tail.
fn auto_decision_lines(s: &mut String, o: &OutlierReport) {
    if let Some(c) = o.compared_starts {
        let kept = if c.kept == "file" {
            "file's start"
        } else {
            "relaxation"
        };
        let _ = writeln!(
            s,
            "robust auto: from the file's start TLS objective {:.3}, from the joint relaxation {:.3}; \
             kept the answer from the {kept}",
            c.file, c.relaxation
        );
    }
    if let Some(scale) = o.loop_threshold_scale {
        let _ = writeln!(
            s,
            "robust auto: the loop closures beyond χ²(0.999) formed a continuous tail; their threshold \
             widened {scale:.2} times and solved again from the answer"
        );
    }
}

/// Each closure the audit held out.
fn audit_lines(s: &mut String, o: &OutlierReport) {
    for a in &o.audited {
        let (when, then) = match a.iteration {
            Some(i) => (
                format!(", a start still creeping after {i} iterations"),
                "the start went on without it",
            ),
            None => (String::new(), "solved again without it"),
        };
        let _ = writeln!(
            s,
            "audit (round {}{when}): loop closure {}{} held out: deleted residual {:.3e}, {:.1} times \
             the closures' spread (quantile {:.1}); {then}",
            a.round,
            a.factor,
            a.place
                .as_deref()
                .map(|p| format!(" ({p})"))
                .unwrap_or_default(),
            a.d2,
            a.scaled,
            a.threshold
        );
    }
}

/// `--robust auto`'s starts, the kept one first.
fn start_lines(s: &mut String, o: &OutlierReport) {
    if o.starts.len() == 1 && o.starts[0].kernel == "relaxation" {
        let _ = writeln!(
            s,
            "robust auto: both warm starts ended with most closures beyond threshold; went on from the \
             robust chordal relaxation, then TLS over every factor"
        );
    }
    for st in &o.starts {
        let _ = writeln!(
            s,
            "robust auto: start {}{}: TLS objective {:.6}, {} iterations, {:.3} s{}",
            st.kernel,
            if st.kept { " (kept)" } else { "" },
            st.tls_objective,
            st.iterations,
            st.seconds,
            match st.given_up {
                Some(GiveUp::Lost) => " (given up: the other had finished lower)",
                Some(GiveUp::SameInliers) => {
                    " (given up: the other had ended first over the same inliers)"
                }
                Some(GiveUp::Stalled) => {
                    " (given up: its TLS schedule stalled above the other's end)"
                }
                Some(GiveUp::Agreed) => {
                    " (given up: it had reached the other's inliers, twice in a row)"
                }
                None => "",
            }
        );
    }
}

/// The table's lines against ground truth.
pub(crate) fn truth_lines(s: &mut String, r: &SolveReport, me: [f64; 3], mae: [f64; 3], ate: f64) {
    let _ = writeln!(
        s,
        "vs ground truth: mean error [{:.4}, {:.4}, {:.4}], MAE [{:.4}, {:.4}, {:.4}] (m, m, rad), ATE {:.4} m \
         (aligned), position RMSE {:.4} m (raw, in the anchor's frame)",
        me[0],
        me[1],
        me[2],
        mae[0],
        mae[1],
        mae[2],
        ate,
        r.rmse_position.unwrap_or(f64::NAN)
    );
    if let Some(dr) = r.dead_reckoning_ate {
        let _ = writeln!(s, "initial estimate ATE {dr:.4} m");
    }
}

/// The estimated noise scales, one line per group.
pub(crate) fn noise_table(n: &NoiseReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "noise estimated (variance components by {}): {} after {} rounds ({} iterations, {:.3} s)",
        match n.grouping {
            Grouping::Component => "component",
            Grouping::Kind => "kind",
        },
        if n.settled { "settled" } else { "NOT settled" },
        n.rounds,
        n.iterations,
        n.seconds
    );
    for st in &n.starts {
        let _ = writeln!(
            s,
            "  start {}{}: -2 ln L_R {:.3}, {} after {} rounds",
            st.start,
            if st.kept { " (kept)" } else { "" },
            st.score,
            if st.settled { "settled" } else { "not settled" },
            st.rounds
        );
    }
    let _ = writeln!(
        s,
        "  {:<22} {:>8} {:>12} {:>12} {:>8} {:>12} {:>9}",
        "factors", "count", "redundancy", "chi2", "chi2/r", "cov. scale", "σ scale"
    );
    for g in &n.groups {
        let name = match (g.component, g.component_name) {
            (_, Some(c)) => format!("{} {c}", g.kind),
            (Some(c), None) => format!("{} [{c}]", g.kind),
            (None, None) => g.kind.to_string(),
        };
        // A group nothing checks (the anchor) keeps its noise: no ratio to show.
        let (ratio, scale, sigma) = if g.estimated {
            (
                format!("{:.3}", g.chi2 / g.redundancy),
                format!("{:.5}", g.scale),
                format!("{:.4}", g.sigma_scale),
            )
        } else {
            ("-".into(), "kept".into(), "1".into())
        };
        let _ = writeln!(
            s,
            "  {:<22} {:>8} {:>12.1} {:>12.2} {:>8} {:>12} {:>9}",
            name, g.factors, g.redundancy, g.chi2, ratio, scale, sigma
        );
    }
    s
}
