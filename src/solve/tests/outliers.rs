//! Robust estimation: switchable constraints and graduated non-convexity.

use super::*;

/// Six poses held at pose 0, odometry between neighbours, a true loop closure 0 → 5 and a false one 1 → 4
/// (off by (0.7, −0.5, 0.2); the true one is off by (0.25, −0.2, 0.08), so both switches move); the loop closures carry a switch (`loops:switchable:1`).
fn switched_loops() -> Problem {
    let n = 6;
    let step = Pose2::new(1.0, 0.2, 0.35);
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    for k in 1..n {
        truth.push(truth[k - 1].compose(&step));
    }
    let odo = Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
    let loop_info = Information::from_sigmas(&[0.5, 0.5, 0.2]).unwrap();
    let wobble = |k: usize| 0.03 * ((k * 5 + 1) as f64).sin();
    let mut factors: Vec<Factor> = (0..n - 1)
        .map(|k| {
            let z = step;
            Factor::Between(BetweenFactor::new(
                k,
                k + 1,
                Pose2::new(
                    z.x + wobble(k),
                    z.y - wobble(k + 7),
                    z.theta + wobble(k + 3),
                ),
                odo,
            ))
        })
        .collect();
    factors.push(Factor::Between(BetweenFactor::new(
        0,
        5,
        {
            let z = truth[0].between(&truth[5]);
            Pose2::new(z.x + 0.25, z.y - 0.2, z.theta + 0.08)
        },
        loop_info,
    )));
    let z = truth[1].between(&truth[4]);
    factors.push(Factor::Between(BetweenFactor::new(
        1,
        4,
        Pose2::new(z.x + 0.7, z.y - 0.5, z.theta + 0.2),
        loop_info,
    )));
    let initial = Values {
        poses: truth
            .iter()
            .enumerate()
            .map(|(k, p)| Pose2::new(p.x + 0.05 * k as f64, p.y - 0.04 * k as f64, p.theta + 0.02))
            .collect(),
        landmarks: vec![],
        biases: vec![],
    };
    let mut fixed = vec![false; n];
    fixed[0] = true;
    Problem {
        pose_times: Vec::new(),
        name: "switched loops".into(),
        origin: Default::default(),
        initial,
        pose_ids: (0..n as i64).collect(),
        landmark_ids: vec![],
        bias_names: vec![],
        fixed,
        factors,
        truth: None,
    }
}

/// The whitened residual of the augmented problem over (x, σ): `L e` for plain factors, `σ L e` and
/// `√Φ (1 − σ)` for switched ones (`Ω = diag` here, so `L = √Ω`).
fn augmented_residual(
    problem: &Problem,
    values: &Values,
    switched: &[(usize, f64)],
    phi: f64,
) -> Vec<f64> {
    let mut r = vec![];
    for (k, f) in problem.factors.iter().enumerate() {
        let e = f.residual(values);
        let info = f.information();
        let sigma = switched.iter().find(|(i, _)| *i == k).map(|(_, s)| *s);
        for (d, e) in e.iter().enumerate().take(info.dim) {
            r.push(sigma.unwrap_or(1.0) * info.get(d, d).sqrt() * e);
        }
        if let Some(s) = sigma {
            r.push(phi.sqrt() * (1.0 - s));
        }
    }
    r
}

/// `A x = b` by Gaussian elimination with partial pivoting (a small dense system).
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let m = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= m * a[c][k];
            }
            b[r] -= m * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

/// The Gauss-Newton step `δ = −(JᵀJ)⁻¹ Jᵀr` of the residual `res` over `n` unknowns at zero, the Jacobian
/// by central differences.
fn dense_gauss_newton_step(res: impl Fn(&[f64]) -> Vec<f64>, n: usize) -> Vec<f64> {
    let r0 = res(&vec![0.0; n]);
    let h = 1e-6;
    let jac: Vec<Vec<f64>> = (0..n)
        .map(|c| {
            let (mut p, mut m) = (vec![0.0; n], vec![0.0; n]);
            p[c] = h;
            m[c] = -h;
            res(&p)
                .iter()
                .zip(res(&m))
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect()
        })
        .collect();
    let jtj: Vec<Vec<f64>> = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| (0..r0.len()).map(|i| jac[a][i] * jac[b][i]).sum())
                .collect()
        })
        .collect();
    let jtr: Vec<f64> = (0..n)
        .map(|a| -(0..r0.len()).map(|i| jac[a][i] * r0[i]).sum::<f64>())
        .collect();
    dense_solve(jtj, jtr)
}

/// Switchable constraints are exact joint Gauss-Newton over the map and the switches: eliminating each
/// switch inside the linear system and recovering it after the step (`robust::switch_step`) gives the same
/// step as Gauss-Newton on the dense augmented least-squares problem (Jacobian by central differences).
#[test]
fn switchable_constraints_take_the_joint_gauss_newton_step() {
    let problem = switched_loops();
    let phi = 1.0;
    let x0 = problem.initial.clone();
    let switched = [(5usize, 1.0), (6usize, 1.0)];
    let nx = 3 * (problem.num_poses() - 1);
    let n = nx + switched.len();
    // The residual after moving the free poses by `d[..nx]` and the switches by `d[nx..]`.
    let res = |d: &[f64]| {
        let mut v = x0.clone();
        for i in 1..problem.num_poses() {
            v.apply(crate::factors::Var::Pose(i), &d[3 * (i - 1)..3 * i]);
        }
        let s: Vec<(usize, f64)> = switched
            .iter()
            .enumerate()
            .map(|(q, (k, s))| (*k, s + d[nx + q]))
            .collect();
        augmented_residual(&problem, &v, &s, phi)
    };
    let delta = dense_gauss_newton_step(res, n);
    let sigma: Vec<f64> = (0..switched.len()).map(|q| 1.0 + delta[nx + q]).collect();
    // A case where neither switch is clamped: the step is the unconstrained Gauss-Newton step.
    for s in &sigma {
        assert!(*s > 0.05 && *s < 0.999, "switch would clamp: {sigma:?}");
    }
    let options = Options {
        algorithm: Algorithm::GaussNewton,
        max_iterations: 1,
        robust: RobustConfig::parse("loops:switchable:1").unwrap(),
        ..Options::default()
    };
    let s = solve(&problem, &options).unwrap();
    assert_eq!(s.summary.iterations, 1);
    let mut expected = x0.clone();
    for i in 1..problem.num_poses() {
        expected.apply(crate::factors::Var::Pose(i), &delta[3 * (i - 1)..3 * i]);
    }
    for (a, b) in s.values.poses.iter().zip(&expected.poses) {
        let d = (a.x - b.x)
            .abs()
            .max((a.y - b.y).abs())
            .max((a.theta - b.theta).abs());
        assert!(d < 1e-8, "pose {a:?} vs joint Gauss-Newton {b:?}");
    }
    let w = s.weights.unwrap();
    for (q, (k, _)) in switched.iter().enumerate() {
        // `Solution::weights` holds σ².
        assert!(
            (w[*k].sqrt() - sigma[q]).abs() < 1e-8,
            "switch {k}: {} vs {}",
            w[*k].sqrt(),
            sigma[q]
        );
    }
    // The false loop closure is switched off further than the true one.
    assert!(sigma[1] < sigma[0], "{sigma:?}");
}

/// A GNC policy that records, at each reweighting, the ratios `r = s / c̄²` it was given and the weights it
/// set (and whether they changed), and whether the factors' χ² the driver kept for the iteration
/// (`Linearization::chi2`, taken over from the accepted trial's cost) were those of the estimate, bit
/// for bit.
struct WatchGnc<'a> {
    inner: gnc::Gnc<'a>,
    seen: Vec<(Vec<f64>, Vec<f64>, bool)>,
    kept_exact: Vec<bool>,
}

impl driver::StepPolicy for WatchGnc<'_> {
    fn prepare(&mut self, lin: &mut driver::Linearization, it: usize) -> Result<(), SolveError> {
        self.inner.prepare(lin, it)
    }
    fn propose(&mut self, lin: &mut driver::Linearization) -> Result<driver::Proposal, SolveError> {
        self.inner.propose(lin)
    }
    fn judge(&mut self, lin: &driver::Linearization, d: &[f64], a: f64, b: f64) -> driver::Verdict {
        self.inner.judge(lin, d, a, b)
    }
    fn damping(&self) -> Option<Damping> {
        self.inner.damping()
    }
    fn holds_undamped_factorization(&self) -> bool {
        self.inner.holds_undamped_factorization()
    }
    fn relative_decrease(&self) -> Option<f64> {
        self.inner.relative_decrease()
    }
    fn may_stop(&mut self, lin: &mut driver::Linearization, values: &Values) -> bool {
        self.inner.may_stop(lin, values)
    }
    fn reweight(&mut self, lin: &mut driver::Linearization, values: &Values) -> bool {
        // The documented thresholds: c̄² = χ²_d(0.999), d = 3 for every loop closure here.
        let r = lin
            .problem
            .factors
            .iter()
            .map(|f| {
                if robust::outlier_prone(f) {
                    f.chi2(values) / 16.266
                } else {
                    f64::NAN
                }
            })
            .collect();
        let exact: Vec<f64> = lin.problem.factors.iter().map(|f| f.chi2(values)).collect();
        let same = lin.chi2.len() == exact.len()
            && lin
                .chi2
                .iter()
                .zip(&exact)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        self.kept_exact.push(same);
        let changed = self.inner.reweight(lin, values);
        self.seen.push((r, lin.weights.gnc.clone(), changed));
        changed
    }
}

/// TLS's weight as the GNC module documents it.
fn tls(r: f64, mu: f64) -> f64 {
    if r <= mu / (mu + 1.0) {
        1.0
    } else if r >= (mu + 1.0) / mu {
        0.0
    } else {
        (mu * (mu + 1.0) / r).sqrt() - mu
    }
}

/// GNC-TLS from the convex end on a Manhattan world with 20 % planted false loop closures: every weight it
/// sets is the documented TLS weight at `μ_k = 1.4^k / (2 r_max − 1)` (so μ grows by 1.4 per step from the
/// convex start), intermediate weights occur on the way, the final weights are binary, the known inliers
/// (odometry) weigh 1 throughout, and the rejected set is exactly the planted one.
#[test]
fn gnc_tls_follows_its_schedule_and_rejects_exactly_the_planted_loops() {
    let default_seed = crate::sim::manhattan::ManhattanOptions::default().seed;
    let (_, c) = crate::corrupt::corrupted_manhattan(300, default_seed, 0.2, 1);
    let problem = &c.problem;
    let options = Options {
        robust: RobustConfig::parse("gnc").unwrap(),
        ..Options::default()
    };
    let gnc_options = options.robust.gnc.unwrap();
    let inner = Box::new(levenberg_marquardt::Marquardt::new(&options.lm).reweighted());
    let mut watch = WatchGnc {
        inner: gnc::Gnc::new(problem, gnc_options, &[], None, inner),
        seen: vec![],
        kept_exact: vec![],
    };
    let s = driver::run(problem, &options, &mut watch).unwrap();
    // Each iteration's factor χ² come from the accepted trial's cost (one residual pass fewer): they
    // are the estimate's, exactly, at every reweighting.
    assert!(
        watch.kept_exact.len() >= 3 && watch.kept_exact.iter().all(|&e| e),
        "{:?}",
        watch.kept_exact
    );
    let r_max = watch.seen[0]
        .0
        .iter()
        .copied()
        .filter(|r| !r.is_nan())
        .fold(0.0, f64::max);
    let mu0 = 1.0 / (2.0 * r_max - 1.0);
    let (mut graded, mut checked) = (0, 0);
    for (k, (r, w, changed)) in watch.seen.iter().enumerate() {
        if !changed {
            continue;
        }
        checked += 1;
        let mu = mu0 * 1.4f64.powi(k as i32);
        for (i, (&r, &w)) in r.iter().zip(w).enumerate() {
            let expected = if r.is_nan() { 1.0 } else { tls(r, mu) };
            assert!(
                (w - expected).abs() < 1e-12,
                "step {k}, factor {i}: {w} vs {expected} (μ {mu})"
            );
        }
        graded += w.iter().any(|&w| w > 0.0 && w < 1.0) as usize;
    }
    assert!(
        checked >= 3 && graded >= 2,
        "{checked} reweightings, {graded} with graded weights"
    );
    let w = s.weights.unwrap();
    assert!(w.iter().all(|&w| w == 0.0 || w == 1.0));
    for (f, w) in problem.factors.iter().zip(&w) {
        if !robust::outlier_prone(f) {
            assert_eq!(*w, 1.0);
        }
    }
    let rejected: Vec<usize> = (0..w.len()).filter(|&k| w[k] == 0.0).collect();
    assert_eq!(rejected, c.false_factors);
}

/// A converged GNC run ends on the factor of its final weights, and the audit's marginals taken from it
/// are those of the answer to within the damping and the last step: the same as linearizing and
/// factorizing again there, to 10⁻³ (2·10⁻⁴ on the dense world, whose run stops on the chord's prediction
/// one step before the answer; the audit's gaps are factors of 2.5 and 3). Stored in place (`LinearSystem::factor_at_answer`) on a small
/// world, in faer's supernodal factor (`LinearSystem::answer_factor`) on one dense with closures.
#[test]
fn the_audit_reads_the_marginals_from_the_factor_the_run_ended_on() {
    use crate::corrupt::{CorruptOptions, OutlierKind, corrupt};
    use crate::sim::manhattan::{ManhattanOptions, manhattan};
    // The second world revisits a square of 16 × 16 cells: fill enough for faer's factorization.
    for (poses, closure_probability, side, in_place) in
        [(300, 0.5, None, true), (3000, 1.0, Some(16), false)]
    {
        let clean = manhattan(&ManhattanOptions {
            poses,
            closure_probability,
            side,
            ..ManhattanOptions::default()
        })
        .unwrap();
        let corruption = CorruptOptions {
            fraction: 0.2,
            kind: OutlierKind::Loops,
            seed: 1,
        };
        let problem = &corrupt(&clean, &corruption).unwrap().problem;
        let options = Options {
            robust: RobustConfig::parse("gnc").unwrap(),
            ..Options::default()
        };
        let inner = Box::new(levenberg_marquardt::Marquardt::new(&options.lm).reweighted());
        let mut policy = gnc::Gnc::new(problem, options.robust.gnc.unwrap(), &[], None, inner);
        let (s, mut sys) = driver::run_keeping(problem, &options, &mut policy).unwrap();
        assert_eq!(sys.omega.factorizes_in_place(), in_place, "{poses} poses");
        assert!(
            sys.factor_at_answer || sys.answer_factor.is_some(),
            "{poses} poses: no factor kept"
        );
        let weights = s.weights.clone().unwrap();
        let closures: Vec<usize> = (0..problem.factors.len())
            .filter(|&k| problem.factors[k].is_loop_closure() && weights[k] >= 0.5)
            .collect();
        let from_factor = if in_place {
            covariance::predicted_covariances_in(&mut sys, problem, &s.values, &weights, &closures)
        } else {
            covariance::predicted_covariances_from_answer(&mut sys, problem, &s.values)
        };
        let from_factor = from_factor.unwrap().unwrap();
        assert!(
            !sys.factor_at_answer && sys.answer_factor.is_none(),
            "the factor is taken"
        );
        let fresh =
            covariance::predicted_covariances_of_kept(problem, &s.values, &weights).unwrap();
        let mut compared = 0;
        for &k in &closures {
            let (Some(a), Some(b)) = (from_factor[k], fresh[k]) else {
                continue;
            };
            for i in 0..3 {
                for j in 0..3 {
                    let scale = (b[i][i] * b[j][j]).sqrt();
                    assert!(
                        (a[i][j] - b[i][j]).abs() <= 1e-3 * scale,
                        "{poses} poses, factor {k}: {a:?} vs {b:?}"
                    );
                }
            }
            compared += 1;
        }
        assert!(
            compared >= 10,
            "{poses} poses: {compared} closures compared"
        );
    }
}

/// `--robust auto` on a long walk from its composed odometry, where every closure is far off and both warm
/// phases end with most closures beyond threshold: it goes on from the robust chordal relaxation
/// (`solve_relaxed`) and ends at the clean solve's optimum, every false closure rejected and no true one.
#[test]
fn auto_from_far_off_starts_from_the_robust_relaxation_and_ends_at_the_clean_optimum() {
    let (clean, c) = crate::corrupt::corrupted_manhattan(2000, 6, 0.3, 2);
    let reference = solve(&clean, &Options::default()).unwrap();
    let options = Options {
        robust: RobustConfig::parse("auto").unwrap(),
        ..Options::default()
    };
    let s = solve(&c.problem, &options).unwrap();
    let kernels: Vec<&str> = s.starts.iter().map(|s| s.kernel.as_str()).collect();
    assert_eq!(kernels, ["relaxation"], "{:?}", s.starts);
    let w = s.weights.as_ref().unwrap();
    let rejected: Vec<usize> = (0..w.len()).filter(|&k| w[k] < robust::REJECTED).collect();
    assert_eq!(rejected, c.false_factors);
    let (a, b) = (s.summary.chi2_final, reference.summary.chi2_final);
    assert!((a - b).abs() <= 1e-6 * b, "χ² {a} against the clean {b}");
    // Every stage is counted: the first attempt, the solves over the relaxation's factors, the last.
    assert!(s.summary.iterations > s.starts[0].iterations);
    assert_eq!(s.summary.chi2_initial, c.problem.chi2(&c.problem.initial));
}

/// The path in windows (`solve_windowed`), called directly on a corrupted long walk: every planted closure
/// is rejected, at most 1 % of the true ones, and the path is within a centimetre of the clean solve's on
/// average; with `record_estimates` every row of its trace, the run before it and the windows' included,
/// has an estimate of the whole path. (Here the windows reject two true closures standing at 2.8× and 3×
/// their threshold, at a TLS objective 1.7 below the clean optimum's: a neighbouring TLS minimum.)
#[test]
fn the_windows_reject_the_planted_closures_with_an_estimate_of_the_whole_path_per_row() {
    let (clean, c) = crate::corrupt::corrupted_manhattan(2000, 6, 0.3, 2);
    let reference = solve(&clean, &Options::default()).unwrap();
    let options = Options {
        robust: RobustConfig::parse("auto").unwrap(),
        record_estimates: true,
        ..Options::default()
    };
    let before = Options {
        max_iterations: 2,
        record_estimates: true,
        ..Options::default()
    };
    let spent = solve(&c.problem, &before).unwrap();
    let (s, _, _) =
        super::super::windowed::solve_windowed(&c.problem, &options, Some(0), spent).unwrap();
    let w = s.weights.as_ref().unwrap();
    let rejected: Vec<usize> = (0..w.len()).filter(|&k| w[k] < robust::REJECTED).collect();
    let planted = c
        .false_factors
        .iter()
        .filter(|k| rejected.contains(k))
        .count();
    assert_eq!(planted, c.false_factors.len());
    let closures = c.problem.factors.len() - (c.problem.num_poses() - 1);
    let true_rejected = rejected.len() - planted;
    assert!(
        100 * true_rejected <= closures - planted,
        "{true_rejected} true closures rejected"
    );
    let off: f64 = (s.values.poses.iter().zip(&reference.values.poses))
        .map(|(p, q)| (p.x - q.x).hypot(p.y - q.y))
        .sum::<f64>()
        / reference.values.poses.len() as f64;
    assert!(off < 0.01, "{off} m from the clean solve on average");
    assert_eq!(s.trace.estimates.len(), s.trace.iterations.len());
    assert!(s.trace.iterations.len() > 3 + super::super::windowed::WINDOWS);
    let n = c.problem.num_poses();
    assert!(s.trace.estimates.iter().all(|v| v.poses.len() == n));
    assert_eq!(s.trace.estimates.last().unwrap().max_change(&s.values), 0.0);
    assert_eq!(s.summary.chi2_initial, c.problem.chi2(&c.problem.initial));
}

/// Once GNC's TLS weights are final, a robust run stops on the chord's prediction (DESIGN 49) instead of
/// taking an iteration that only confirms the stop, and loses nothing by it: run on under a
/// relative-decrease test of 10⁻¹⁴ (where the prediction no longer stops it), the same solve ends at the
/// same χ² to 10⁻⁷ (a tenth of the default test, as the prediction promises) with the same factors
/// rejected, later. (Under that test the last run of `auto` on seed 3, TLS from the relaxation's answer,
/// takes no step at all; it used to report its cost before its first reweighting, χ² 2.8·10⁶, every
/// false closure at full weight, for an answer at 438.4.)
#[test]
fn a_robust_run_stops_on_the_prediction_once_its_weights_are_final_and_loses_nothing() {
    let mut settled = 0;
    for (mode, seed) in [("gnc", 1), ("gnc", 2), ("auto", 1), ("auto", 3)] {
        let (_, c) = crate::corrupt::corrupted_manhattan(500, seed, 0.2, seed);
        let options = Options {
            robust: RobustConfig::parse(mode).unwrap(),
            ..Options::default()
        };
        let s = solve(&c.problem, &options).unwrap();
        let tight = Options {
            relative_decrease: 1e-14,
            ..options.clone()
        };
        let t = solve(&c.problem, &tight).unwrap();
        let rejected = |w: &[f64]| -> Vec<usize> {
            (0..w.len()).filter(|&k| w[k] < robust::REJECTED).collect()
        };
        let (a, b) = (s.summary.chi2_final, t.summary.chi2_final);
        assert!(
            (a - b).abs() <= 1e-7 * b,
            "{mode} seed {seed}: χ² {a} against {b}"
        );
        assert_eq!(
            rejected(s.weights.as_ref().unwrap()),
            rejected(t.weights.as_ref().unwrap()),
            "{mode} seed {seed}"
        );
        if s.summary.stop_reason == StopReason::Settled {
            settled += 1;
            assert!(
                t.summary.iterations > s.summary.iterations,
                "{mode} seed {seed}: {} against {}",
                t.summary.iterations,
                s.summary.iterations
            );
        }
    }
    assert!(
        settled >= 2,
        "{settled} of 4 runs stopped on the prediction"
    );
}
