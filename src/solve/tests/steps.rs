//! The step machinery: stops, reuse of the last factorization, in-place and single-precision factors,
//! the line search and Newton's steps.

use super::*;

/// The settled rule stops one factorization earlier than the relative-decrease test would, at the same χ²:
/// on a Manhattan world from the chordal start, against a run that iterates until χ² stops moving at all.
#[test]
fn settled_stop_saves_an_iteration_at_the_same_chi2() {
    let mut p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 3000,
        ..Default::default()
    })
    .unwrap();
    p.initial = chordal::chordal(&p, &p.initial).unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    let tight = solve(
        &p,
        &Options {
            relative_decrease: 1e-14,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(s.summary.stop_reason, StopReason::Settled);
    assert!(s.summary.converged);
    assert!(
        s.summary.iterations < tight.summary.iterations,
        "{} against {} iterations",
        s.summary.iterations,
        tight.summary.iterations
    );
    let (a, b) = (s.summary.chi2_final, tight.summary.chi2_final);
    assert!((a - b).abs() <= 1e-6 * b, "chi2 {a} against {b}");
    // The lab's exclusive rule is untouched by it.
    let lab = solve(
        &p,
        &Options {
            state_tolerance: Some(1e-3),
            ..Options::default()
        },
    )
    .unwrap();
    assert_ne!(lab.summary.stop_reason, StopReason::Settled);
}

/// Conjugate gradients preconditioned by the previous iteration's factorization give the new system's step
/// (the one a fresh factorization gives) to the tolerance, in a few iterations.
#[test]
fn a_step_from_the_previous_factorization_matches_a_fresh_one() {
    use super::linear_solver::analyse;
    use super::linear_system::{Layout, LinearSystem};
    let p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 2000,
        ..Default::default()
    })
    .unwrap();
    let start = chordal::chordal(&p, &p.initial).unwrap();
    let layout = Layout::new(&p, &p.gauge(), true);
    let mut sys = LinearSystem::new(&p, layout).unwrap();
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    sys.linearize(&p, &start, &robust, &weights);
    let mut old = analyse(LinearSolver::Cholesky, &sys, usize::MAX).unwrap();
    old.factorize(&mut sys, &p).unwrap();
    // One Gauss-Newton step later: Ω has changed a little.
    let step = old.solve(&sys, &sys.xi());
    let mut next = start.clone();
    sys.layout.apply(&mut next, &step);
    sys.linearize(&p, &next, &robust, &weights);
    let xi = sys.xi();
    let (x, iterations) = reuse::solve(&sys, &mut *old, &xi).expect("converges");
    assert!(iterations <= 3, "{iterations} CG iterations");
    let mut fresh = analyse(LinearSolver::Cholesky, &sys, usize::MAX).unwrap();
    fresh.factorize(&mut sys, &p).unwrap();
    let exact = fresh.solve(&sys, &xi);
    // The decrease each step predicts, ξᵀδ, agrees to the tolerance.
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
    let (d, d_exact) = (dot(&xi, &x), dot(&xi, &exact));
    assert!(
        (d - d_exact).abs() <= reuse::TOLERANCE * d_exact,
        "{d} against {d_exact}"
    );
}

#[test]
fn a_rejected_step_redamped_after_an_in_place_factorization_is_the_step_of_the_kept_omega() {
    use super::linear_system::{Cholesky, Layout, LinearSystem};
    let (p, _) = ring_world(0.05, 0.8);
    let layout = Layout::new(&p, &p.gauge(), true);
    let mut in_place = LinearSystem::in_place(&p, layout.clone(), Vec::new()).unwrap();
    assert!(in_place.omega.factorizes_in_place());
    let mut kept = LinearSystem::for_cholesky(&p, layout, Vec::new()).unwrap();
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    in_place.linearize(&p, &p.initial, &robust, &weights);
    kept.linearize(&p, &p.initial, &robust, &weights);
    let (base, xi) = (in_place.omega.diagonal(), in_place.xi());
    assert_eq!(base, kept.omega.diagonal());
    let scale = |d: f64| d.clamp(1e-6, 1e32);
    let mut chol = Cholesky::new(&kept.omega).unwrap();
    let mut steps = Vec::new();
    for (trial, lambda) in [1e-3, 2e-3, 8e-3].into_iter().enumerate() {
        if trial > 0 {
            // The step was rejected: the factor has taken Ω's place, and the same estimate gives Ω and ξ
            // back bit for bit.
            assert!(!in_place.omega.holds_matrix());
            in_place.linearize(&p, &p.initial, &robust, &weights);
            assert_eq!(in_place.omega.diagonal(), base);
            assert_eq!(in_place.xi(), xi);
        }
        in_place.omega.set_damped_diagonal(&base, lambda, scale);
        in_place.omega.factorize_in_place().unwrap();
        let mut step = xi.clone();
        in_place.omega.solve_with_factor(&mut step);
        // faer keeps Ω apart from its factor: damped, factorized, undamped again.
        kept.omega.set_damped_diagonal(&base, lambda, scale);
        chol.factorize(&kept.omega).unwrap();
        kept.omega.set_damped_diagonal(&base, 0.0, scale);
        let mut want = xi.clone();
        chol.solve_in_place(&mut want);
        let norm = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in step.iter().zip(&want) {
            assert!(
                (a - b).abs() <= 1e-12 * norm,
                "λ = {lambda}: {a} against {b}"
            );
        }
        steps.push(step);
    }
    // The damping did change the step.
    assert!(
        steps[0]
            .iter()
            .zip(&steps[2])
            .any(|(a, b)| (a - b).abs() > 1e-6)
    );
}

#[test]
fn levenberg_marquardt_with_rejections_is_the_same_in_place_as_with_omega_kept() {
    // A noisy Manhattan world from its odometry: five steps are rejected and re-damped in the second
    // iteration. The Schur solver keeps Ω (it reduces it; with no landmarks the reduced system is Ω), the
    // full Cholesky factorizes in place and linearizes again after each rejection.
    let problem = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 300,
        seed: 3,
        sigmas: [0.2, 0.2, 0.1],
        ..Default::default()
    })
    .unwrap();
    let layout = super::linear_system::Layout::new(&problem, &problem.gauge(), true);
    let sys = super::linear_system::LinearSystem::in_place(&problem, layout, Vec::new()).unwrap();
    assert!(sys.omega.factorizes_in_place());
    let o = opts(Algorithm::LevenbergMarquardt);
    let chol = solve(&problem, &o).unwrap();
    let schur = solve(
        &problem,
        &Options {
            linear_solver: LinearSolver::Schur,
            ..o.clone()
        },
    )
    .unwrap();
    let rejected: usize = chol.trace.iterations.iter().map(|i| i.rejected).sum();
    assert!(rejected > 0, "no step was rejected");
    assert_eq!(
        rejected,
        schur
            .trace
            .iterations
            .iter()
            .map(|i| i.rejected)
            .sum::<usize>()
    );
    assert_eq!(chol.summary.iterations, schur.summary.iterations);
    let rel = (chol.summary.chi2_final - schur.summary.chi2_final).abs() / schur.summary.chi2_final;
    assert!(rel < 1e-9, "{rel}");
    assert!(chol.values.max_change(&schur.values) < 1e-8);
}

#[test]
fn a_light_returning_factor_waits_for_a_heavier_one_or_the_stop() {
    use super::linear_system::{Layout, LinearSystem, WEIGHT_IN, WEIGHT_SOON};
    let (problem, _) = ring_world(0.0, 0.0);
    let n = problem.factors.len();
    // Factor 5 left out of the pattern, every other factor in and weighing 1.
    let out = 5;
    let mut active = vec![true; n];
    active[out] = false;
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = LinearSystem::with_factors(&problem, layout, active).unwrap();
    let weighed = |w: f32| {
        let mut ws = vec![1.0f32; n];
        ws[out] = w;
        ws
    };
    // Coming back lightly: the run goes on with the present pattern, but may not stop with it.
    sys.put_weights_seen(weighed(10.0 * WEIGHT_IN));
    assert!(sys.next_pattern(&problem, false).is_none());
    assert!(sys.lacks_weighing_factor());
    let strict = sys
        .next_pattern(&problem, true)
        .expect("the stop check lets it in");
    assert!(strict[out] && strict.iter().all(|&a| a));
    // Coming back heavily: in at once.
    sys.put_weights_seen(weighed(WEIGHT_SOON));
    assert!(sys.next_pattern(&problem, false).is_some());
    // Below the entry weight: it stays out, and the run may stop.
    sys.put_weights_seen(weighed(WEIGHT_IN / 10.0));
    assert!(sys.next_pattern(&problem, true).is_none());
    assert!(!sys.lacks_weighing_factor());
}

/// A world solved with its factor in single precision ([`super::mixed`], forced here from the first entry)
/// takes the iterations and reaches the χ² of the double solve. The world revisits a square of 16 × 16
/// cells, so that its factor is faer's (the single-precision factor is faer's only).
#[test]
fn a_single_precision_factor_gives_the_double_solve() {
    let p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 3000,
        side: Some(16),
        closure_probability: 1.0,
        ..Default::default()
    })
    .unwrap();
    let double = solve(&p, &Options::default()).unwrap();
    let single = solve(
        &p,
        &Options {
            single_precision_from: 0,
            ..Options::default()
        },
    )
    .unwrap();
    use super::linear_solver::FactorPrecision;
    assert_eq!(double.summary.factor_precision, FactorPrecision::Double);
    assert_eq!(single.summary.factor_precision, FactorPrecision::Single);
    assert_eq!(single.summary.iterations, double.summary.iterations);
    let (a, b) = (single.summary.chi2_final, double.summary.chi2_final);
    assert!((a - b).abs() <= 1e-9 * b, "{a} against {b}");
}

/// The stop predicted from the last factorization ([`super::driver`]'s `settled_by_chord`) ends within the
/// relative-decrease tolerance of the optimum, one factorization earlier than the relative-decrease test.
#[test]
fn the_chord_predicted_stop_is_within_tolerance_of_the_optimum() {
    // lab1 by Levenberg-Marquardt: 18593, 988, 640.580, 640.08308, and the fourth step would take 6e-5.
    let sim = crate::sim::SimOptions {
        seed: 1,
        ..Default::default()
    };
    let p = crate::sim::simulate(crate::sim::World::Lab1, &sim).unwrap();
    let default = solve(&p, &Options::default()).unwrap();
    let tight = solve(
        &p,
        &Options {
            relative_decrease: 1e-15,
            step_tolerance: 1e-15,
            max_iterations: 50,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(default.summary.stop_reason, StopReason::Settled);
    assert!(default.summary.iterations < tight.summary.iterations);
    let (a, b) = (default.summary.chi2_final, tight.summary.chi2_final);
    assert!(
        a >= b && a - b <= Options::default().relative_decrease * b,
        "{a} against the optimum {b}"
    );
}

/// Levenberg-Marquardt with the line search turned off, to compare against.
struct NoLineSearch<'a>(levenberg_marquardt::Marquardt<'a>);

impl driver::StepPolicy for NoLineSearch<'_> {
    fn prepare(&mut self, lin: &mut driver::Linearization, it: usize) -> Result<(), SolveError> {
        self.0.prepare(lin, it)
    }
    fn propose(&mut self, lin: &mut driver::Linearization) -> Result<driver::Proposal, SolveError> {
        self.0.propose(lin)
    }
    fn judge(&mut self, lin: &driver::Linearization, d: &[f64], a: f64, b: f64) -> driver::Verdict {
        self.0.judge(lin, d, a, b)
    }
    fn damping(&self) -> Option<Damping> {
        self.0.damping()
    }
    fn predicted_decrease(&self) -> Option<f64> {
        self.0.predicted_decrease()
    }
}

#[test]
fn the_parabola_along_a_step_is_least_at_one_over_two_minus_the_gain() {
    // An undamped step's ξᵀδ is its predicted decrease: α* = 1 / (2 − ϱ).
    let alpha = driver::extrapolation(10.0, 18.0).unwrap();
    assert!((alpha - 5.0).abs() < 1e-12, "{alpha}");
    // Where the model was right, or the step too long, the step stands.
    assert_eq!(driver::extrapolation(10.0, 10.0), None);
    assert_eq!(driver::extrapolation(10.0, 4.0), None);
    // Not convex along the step: the longest trial.
    assert_eq!(
        driver::extrapolation(10.0, 25.0),
        Some(driver::MAX_EXTRAPOLATION)
    );
    // No decrease, or a step uphill: nothing to extrapolate.
    assert_eq!(driver::extrapolation(10.0, -1.0), None);
    assert_eq!(driver::extrapolation(-1.0, 1.0), None);
}

#[test]
fn the_line_search_lowers_chi2_on_a_reweighted_kernel_and_ends_at_the_same_minimum() {
    // Cauchy on every factor with gross sightings: iteratively reweighted steps do more than their model
    // promises (the weights majorize the kernel), which is where the line search goes further.
    let (mut problem, _) = ring_world(0.01, 0.5);
    let mut k = 0;
    for f in problem.factors.iter_mut() {
        if let Factor::RangeBearing(f) = f {
            k += 1;
            if k % 4 == 0 {
                f.range += 3.0 * if k % 8 == 0 { 1.0 } else { -1.0 };
            }
        }
    }
    let mut o = opts(Algorithm::LevenbergMarquardt);
    o.robust = RobustConfig::parse("all:cauchy:1").unwrap();
    o.relative_decrease = 1e-12;
    o.max_iterations = 500;
    o.lm.newton = false;
    let searched = solve(&problem, &o).unwrap();
    let mut plain_policy = NoLineSearch(levenberg_marquardt::Marquardt::new(&o.lm).reweighted());
    let plain = driver::run(&problem, &o, &mut plain_policy).unwrap();
    let rows = &searched.trace.iterations;
    println!(
        "line search: {} iterations to {}, without: {} to {}",
        searched.summary.iterations,
        searched.summary.chi2_final,
        plain.summary.iterations,
        plain.summary.chi2_final
    );
    let longer: Vec<f64> = rows.iter().filter_map(|r| r.extrapolated).collect();
    assert!(!longer.is_empty(), "the line search never went further");
    assert!(
        longer
            .iter()
            .all(|&a| (driver::MIN_EXTRAPOLATION..=driver::MAX_EXTRAPOLATION).contains(&a)),
        "{longer:?}"
    );
    assert!(
        plain
            .trace
            .iterations
            .iter()
            .all(|r| r.extrapolated.is_none())
    );
    // Never worse than the step: χ² falls at every row.
    assert!(rows.windows(2).all(|w| w[1].chi2 <= w[0].chi2));
    let (a, b) = (searched.summary.chi2_final, plain.summary.chi2_final);
    assert!((a - b).abs() <= 1e-8 * b, "{a} against {b}");
    assert!(
        searched.summary.iterations < plain.summary.iterations,
        "{} against {} iterations",
        searched.summary.iterations,
        plain.summary.iterations
    );
}

#[test]
fn newtons_steps_take_over_where_gauss_newton_creeps_and_end_at_its_minimum() {
    // Sightings and odometry far off what the map allows: residuals stay large at the minimum, so
    // Gauss-Newton's model, without their curvature, mispredicts every step and converges linearly.
    let (mut problem, _) = ring_world(0.0, 0.5);
    let mut k = 0;
    for f in problem.factors.iter_mut() {
        k += 1;
        match f {
            Factor::RangeBearing(f) => {
                f.range *= 1.0 + 0.6 * ((k * 5) as f64).sin();
                f.bearing += 0.8 * ((k * 3) as f64).cos();
            }
            Factor::Odometry(f) => f.control.dtheta += 0.3 * ((k * 7) as f64).sin(),
            _ => {}
        }
    }
    let run = |newton: bool| {
        let mut o = opts(Algorithm::LevenbergMarquardt);
        o.relative_decrease = 1e-12;
        o.max_iterations = 1000;
        o.lm.newton = newton;
        solve(&problem, &o).unwrap()
    };
    let (newton, gauss) = (run(true), run(false));
    println!(
        "Newton: {} iterations to {}, Gauss-Newton: {} to {}",
        newton.summary.iterations,
        newton.summary.chi2_final,
        gauss.summary.iterations,
        gauss.summary.chi2_final
    );
    let rows = &newton.trace.iterations;
    let first = rows
        .iter()
        .position(|r| r.newton)
        .expect("Newton's steps were taken");
    // Once switched, every later step is Newton's, and χ² still falls at every row.
    assert!(rows[first..].iter().all(|r| r.newton));
    assert!(rows.windows(2).all(|w| w[1].chi2 <= w[0].chi2));
    assert!(gauss.trace.iterations.iter().all(|r| !r.newton));
    let (a, b) = (newton.summary.chi2_final, gauss.summary.chi2_final);
    assert!((a - b).abs() <= 1e-9 * b, "{a} against {b}");
    let moved = newton.values.max_change(&gauss.values);
    assert!(moved < 1e-3, "{moved}");
    assert!(
        newton.summary.iterations < gauss.summary.iterations,
        "{} against {} iterations",
        newton.summary.iterations,
        gauss.summary.iterations
    );
}

/// λ's factor after an accepted step of a plain solve is Nielsen's `max(1/3, 1 − (2ϱ − 1)³)` (a robust
/// solve's everywhere) wherever the gain ratio is more than 6 % off 1, falls below 1/3 only within it
/// (about `6·|1 − ϱ|`), symmetrically about 1, never below its floor, and is continuous where the
/// branches meet.
#[test]
fn lambda_falls_faster_only_where_the_model_predicted_within_a_few_percent() {
    use levenberg_marquardt::{MIN_LAMBDA_FACTOR, lambda_factor, nielsen_factor};
    let nielsen = |rho: f64| (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
    for rho in [1e-6, 0.01, 0.5, 0.94, 0.99, 1.0, 1.01, 1.06, 3.0] {
        assert_eq!(nielsen_factor(rho), nielsen(rho), "ϱ = {rho}");
    }
    for rho in [
        1e-6, 0.01, 0.25, 0.5, 0.75, 0.9, 0.93, 1.07, 1.2, 1.5, 2.0, 10.0, 1e6,
    ] {
        assert!(
            (lambda_factor(rho) - nielsen(rho)).abs() < 1e-15,
            "ϱ = {rho}: {} against Nielsen's {}",
            lambda_factor(rho),
            nielsen(rho)
        );
    }
    for eps in [0.05, 0.02, 0.01, 1e-3] {
        let (below, above) = (lambda_factor(1.0 - eps), lambda_factor(1.0 + eps));
        assert!(
            below < 1.0 / 3.0 && (below - above).abs() < 1e-12,
            "{eps}: {below} {above}"
        );
        assert!(
            (below - 6.0 * eps).abs() < 12.0 * eps * eps + 1e-12,
            "{eps}: {below}"
        );
    }
    assert_eq!(lambda_factor(1.0), MIN_LAMBDA_FACTOR);
    assert_eq!(lambda_factor(1.0 + 1e-5), MIN_LAMBDA_FACTOR);
    let edge = 1.0 - (1.0 - (2.0f64 / 3.0).cbrt()) / 2.0;
    assert!((lambda_factor(edge) - 1.0 / 3.0).abs() < 1e-12);
    assert!((lambda_factor(2.0 - edge) - 1.0 / 3.0).abs() < 1e-12);
}

/// Where λ falls faster than Nielsen's 1/3: in a plain solve, after a step whose gain ratio was within a
/// few per cent of 1 (near a minimum of a Manhattan world); never under a robust kernel, whose weights
/// follow the residuals (`Marquardt::reweighted`), even where its steps are as well predicted. Read
/// from the trace: λ after each step without a rejection over λ after the step before (λ₀ before the
/// first).
#[test]
fn lambda_falls_faster_than_a_third_in_plain_solves_only() {
    let p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 1500,
        ..Default::default()
    })
    .unwrap();
    let factors = |o: &Options| {
        let s = solve(&p, o).unwrap();
        assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
        let mut before = o.lm.initial_lambda;
        let mut out = Vec::new();
        for it in &s.trace.iterations[1..] {
            let lambda = it.lambda.unwrap();
            if it.rejected == 0 {
                out.push(lambda / before);
            }
            before = lambda;
        }
        out
    };
    let plain = factors(&opts(Algorithm::LevenbergMarquardt));
    assert!(
        plain.iter().any(|&f| f < 0.3),
        "plain: no step lowered λ below Nielsen's 1/3: {plain:?}"
    );
    // A Huber kernel wide enough that few residuals pass it: the steps are predicted as well as the plain
    // ones, and still λ keeps to Nielsen's factor.
    let mut o = opts(Algorithm::LevenbergMarquardt);
    o.robust = RobustConfig::parse("all:huber:3").unwrap();
    let robust = factors(&o);
    assert!(robust.len() >= 3, "{robust:?}");
    assert!(
        robust.iter().all(|&f| f >= (1.0 - 1e-12) / 3.0),
        "robust: λ fell faster than Nielsen's 1/3: {robust:?} (plain {plain:?})"
    );
}

/// lab3 with its default noise: the world whose assumed odometry is ten times too loose, so that its
/// estimate lies in a long, flat valley of χ², and the run from the simulated odometry (the file's start).
fn lab3_from_odometry(seed: u64) -> (Problem, Solution, Solution) {
    lab3_solved(seed, false)
}

/// lab3 of `seed` from its odometry or (`chordal`) the chordal start, solved with the default options and
/// to a relative decrease of 10⁻¹⁴ (its minimum).
fn lab3_solved(seed: u64, chordal: bool) -> (Problem, Solution, Solution) {
    let sim = crate::sim::SimOptions {
        seed,
        ..Default::default()
    };
    let mut p = crate::sim::simulate(crate::sim::World::Lab3, &sim).unwrap();
    if chordal {
        p.initial = crate::solve::chordal::chordal(&p, &p.initial).unwrap();
    }
    let default = solve(&p, &Options::default()).unwrap();
    let tight = solve(
        &p,
        &Options {
            relative_decrease: 1e-14,
            max_iterations: 300,
            ..Options::default()
        },
    )
    .unwrap();
    (p, default, tight)
}

/// The largest distance between the positions of two estimates of the same path.
fn largest_position_gap(a: &Values, b: &Values) -> f64 {
    a.poses
        .iter()
        .zip(&b.poses)
        .map(|(p, q)| (p.x - q.x).hypot(p.y - q.y))
        .fold(0.0, f64::max)
}

/// A small decrease from a step that did far less than its model promised does not settle a run (decision
/// 36's rule, which the relative-decrease test kept and the settled test did not): on lab3 seed 9 from
/// odometry the step at iteration 7 lowered χ² by 3.8·10⁻⁴ where its model promised 0.083, and the
/// settled test stopped there, 2·10⁻³ of χ² above the minimum and with the path's position MAE 1.03 m
/// against the minimum's 0.11 m.
#[test]
fn a_small_decrease_from_a_step_its_model_overpromised_does_not_settle() {
    let (_, default, tight) = lab3_from_odometry(9);
    let (a, b) = (default.summary.chi2_final, tight.summary.chi2_final);
    assert!(default.summary.converged);
    assert!(a - b <= 1e-6 * b, "stopped at {a} against the minimum {b}");
    let gap = largest_position_gap(&default.values, &tight.values);
    assert!(gap < 0.01, "a pose {gap} m from the minimum's");
}

/// Along a flat valley χ² falls by less than the relative-decrease threshold per step while the estimate
/// still moves by decimetres: the stop waits until the steps shrink (`Recorder::still_travelling`). lab3
/// seed 1 from odometry stopped after 40 iterations with poses 0.1–0.2 m from where the minimum's are.
#[test]
fn a_stop_waits_while_the_estimate_still_travels_along_a_flat_valley() {
    let (p, default, tight) = lab3_from_odometry(1);
    assert!(default.summary.converged);
    assert_ne!(default.summary.stop_reason, StopReason::FlatValley);
    let gap = largest_position_gap(&default.values, &tight.values);
    assert!(gap < 1e-3, "a pose {gap} m from the minimum's");
    let (a, b) = (default.summary.chi2_final, tight.summary.chi2_final);
    assert!(a - b <= 1e-9 * b, "stopped at {a} against the minimum {b}");
    // With a looser threshold the χ² test fires long before the steps shrink: after the stops it may put
    // off, the run says that its estimate was still moving.
    let loose = solve(
        &p,
        &Options {
            relative_decrease: 1e-3,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(loose.summary.stop_reason, StopReason::FlatValley);
    assert!(largest_position_gap(&loose.values, &tight.values) > 0.01);
    // A well-conditioned problem stops as before: lab1's steps shrink tenfold at the end.
    let lab1 =
        crate::sim::simulate(crate::sim::World::Lab1, &crate::sim::SimOptions::default()).unwrap();
    let s = solve(&lab1, &Options::default()).unwrap();
    assert!(
        s.summary.iterations <= 4,
        "{} iterations",
        s.summary.iterations
    );
}

/// Steps that change χ² by rounding only are not travel (`record::NEGLIGIBLE_DECREASE`): lab3 seed 5
/// from the chordal start reaches its minimum after 12 iterations, where its next steps, 0.1–0.8 long,
/// change χ² by 10⁻¹³ of itself; the stop used to wait for them until a step failed and every trial of
/// that iteration was rejected (a factorization each; a 10⁶-pose world: 33 s).
#[test]
fn steps_that_change_chi2_by_rounding_only_are_not_travel() {
    let (_, s, tight) = lab3_solved(5, true);
    assert_eq!(s.summary.stop_reason, StopReason::RelativeDecrease);
    let (a, b) = (s.summary.chi2_final, tight.summary.chi2_final);
    assert!(a - b <= 1e-11 * b, "stopped at {a} against the minimum {b}");
    assert!(largest_position_gap(&s.values, &tight.values) < 1e-3);
}
