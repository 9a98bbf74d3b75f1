//! Is the estimate as uncertain as it says? NEES against ground truth, and the Monte Carlo test over seeds
//! (`graphslam consistency`).
//!
//! A variable's *normalized estimation error squared* is `ε = (x̂ − x)ᵀ Σ⁻¹ (x̂ − x)`, with `x` the truth, `x̂`
//! the solution and `Σ` its marginal covariance at the solution ([`crate::solve::covariance`]; a pose's
//! heading error is normalized to (−π, π]). If the estimator is consistent — errors zero-mean and as large as
//! `Σ` says — `ε` is χ² with `d` degrees of freedom (3 for a pose, 2 for a landmark), mean `d`.
//!
//! Over `N` independent runs (seeds), the *average* NEES of one variable, `ε̄ = (1/N) Σ ε`, is `χ²_{Nd} / N`,
//! whose two-sided 95 % interval is `[χ²_{Nd}(0.025), χ²_{Nd}(0.975)] / N` (Bar-Shalom, Li & Kirubarajan,
//! *Estimation with Applications to Tracking and Navigation*, 2001, §5.4). [`monte_carlo`] computes `ε̄` for
//! every pose and every landmark and reports, per kind, their mean against that interval and the share of
//! variables inside it (95 % when consistent). The verdict reads the mean: above the interval the estimate
//! is **over-confident** (errors larger than `Σ` admits: a covariance too small, a bias, a wrong minimum),
//! below it **under-confident** (a covariance too large: noise assumed looser than it is).
//!
//! Poses are matched across runs by index (every seed drives the same number of steps), landmarks by file id
//! (a landmark never sighted in a run is not in it). Poses the solver holds have no covariance and are left
//! out.

use crate::factors::Information;
use crate::geometry::normalize_angle;
use crate::graph::{Problem, Values};
use crate::lab::{self, LabCase, LabError};
use crate::sim::World;
use crate::solve::SolveError;
use crate::solve::covariance::Marginals;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use std::collections::BTreeMap;
use std::time::Instant;

/// The NEES of each pose and landmark of one solution.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Nees {
    /// Per pose index; `None` for a held pose or one without truth.
    pub poses: Vec<Option<f64>>,
    /// Per landmark: its file id and NEES (`None` without truth).
    pub landmarks: Vec<(i64, Option<f64>)>,
}

/// `eᵀ Σ⁻¹ e` for a `dim`-dimensional error; `None` when `Σ` is not positive definite.
fn normalized(dim: usize, e: [f64; 3], cov: [[f64; 3]; 3]) -> Option<f64> {
    let info = Information::from_covariance(dim, cov).ok()?;
    Some(info.mahalanobis2(&e)).filter(|v| v.is_finite())
}

/// The NEES of every pose and landmark of `values` against `problem`'s ground truth, with the marginal
/// covariances `marginals` at `values` ([`Marginals::all`]).
pub fn nees(problem: &Problem, values: &Values, marginals: &Marginals) -> Nees {
    let Some(truth) = problem.truth.as_ref() else {
        return Nees::default();
    };
    let poses = values
        .poses
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let t = (*truth.poses.get(i)?)?;
            let m = marginals.get(crate::factors::Var::Pose(i))?;
            if m.held {
                return None;
            }
            let e = [x.x - t.x, x.y - t.y, normalize_angle(x.theta - t.theta)];
            normalized(3, e, m.covariance)
        })
        .collect();
    let landmarks = values
        .landmarks
        .iter()
        .enumerate()
        .map(|(j, l)| {
            let id = problem.file_id(crate::factors::Var::Landmark(j));
            let n = truth.landmarks.get(j).copied().flatten().and_then(|t| {
                let cov = marginals.landmark(j)?;
                let c = [
                    [cov[0][0], cov[0][1], 0.0],
                    [cov[1][0], cov[1][1], 0.0],
                    [0.0; 3],
                ];
                normalized(2, [l.x - t.x, l.y - t.y, 0.0], c)
            });
            (id, n)
        })
        .collect();
    Nees { poses, landmarks }
}

/// What the test says about one kind of variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// The mean average NEES lies inside the 95 % interval.
    Consistent,
    /// Errors larger than the covariance admits.
    OverConfident,
    /// Errors smaller than the covariance admits.
    UnderConfident,
}

impl Verdict {
    /// The kebab-case name the report prints (`consistent`, `over-confident`, `under-confident`).
    pub fn name(&self) -> &'static str {
        match self {
            Verdict::Consistent => "consistent",
            Verdict::OverConfident => "over-confident",
            Verdict::UnderConfident => "under-confident",
        }
    }
}

/// The two-sided 95 % interval of the average of `runs` χ² variables of `dim` degrees of freedom:
/// `[χ²_{N·d}(0.025), χ²_{N·d}(0.975)] / N`.
pub fn nees_bounds(runs: usize, dim: usize) -> [f64; 2] {
    let k = (runs * dim) as f64;
    match ChiSquared::new(k) {
        Ok(chi) if runs > 0 => [
            chi.inverse_cdf(0.025) / runs as f64,
            chi.inverse_cdf(0.975) / runs as f64,
        ],
        _ => [f64::NAN, f64::NAN],
    }
}

/// The Monte Carlo result for one kind of variable.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KindConsistency {
    /// `pose` or `landmark`.
    pub kind: &'static str,
    /// Degrees of freedom of one variable's NEES: 3 for a pose, 2 for a landmark.
    pub dim: usize,
    /// Variables with an average NEES (seen in at least one run).
    pub variables: usize,
    /// The mean over variables of each one's average NEES over the runs (d when consistent).
    pub mean_nees: f64,
    /// The median of those averages (robust to a few variables far off).
    pub median_nees: f64,
    /// The 95 % interval of one variable's average NEES over the runs.
    pub bounds: [f64; 2],
    /// Share of variables whose average NEES lies in its interval (its own number of runs).
    pub within: f64,
    /// `mean_nees` against `bounds`: above is over-confident, below under-confident.
    pub verdict: Verdict,
}

/// Which noise the runs assume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseChoice {
    /// The world's default assumed noise (lab3's is too loose).
    Default,
    /// The true noise typed in, with the lab's recommended iteration limit ([`LabCase::tuned`]).
    Tuned,
    /// Estimated from the residuals ([`LabCase::estimated`]).
    Estimated,
}

impl NoiseChoice {
    /// The lab case of `world` simulated with `seed`, its solver set up with this noise.
    pub fn case(&self, world: World, seed: u64) -> LabCase {
        match self {
            NoiseChoice::Default => LabCase::new(world, seed),
            NoiseChoice::Tuned => LabCase::tuned(world, seed),
            NoiseChoice::Estimated => LabCase::estimated(world, seed),
        }
    }
}

/// `graphslam consistency`: the report of [`monte_carlo`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConsistencyReport {
    /// The simulated world's name (`lab1`, `lab2`, `lab3`) or the caller's label.
    pub world: String,
    /// `default`, `tuned`, `estimated` ([`NoiseChoice`]) or the caller's label.
    pub noise: String,
    /// Simulated runs, one per seed.
    pub runs: usize,
    /// The seeds are `first_seed .. first_seed + runs` (wrapping).
    pub first_seed: u64,
    /// Runs whose solve converged.
    pub converged: usize,
    /// Mean position MAE over the runs (m).
    pub position_mae: f64,
    /// The test per kind: poses first, then landmarks.
    pub kinds: Vec<KindConsistency>,
    /// Wall-clock seconds of all runs (simulation, solve, marginals).
    pub seconds: f64,
}

/// Sum and count of one variable's NEES over the runs.
#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    sum: f64,
    n: usize,
}

fn kind_result(kind: &'static str, dim: usize, runs: usize, acc: &[Acc]) -> KindConsistency {
    let seen: Vec<(f64, usize)> = acc
        .iter()
        .filter(|a| a.n > 0)
        .map(|a| (a.sum / a.n as f64, a.n))
        .collect();
    let mut averages: Vec<f64> = seen.iter().map(|s| s.0).collect();
    averages.sort_by(f64::total_cmp);
    let mean = averages.iter().sum::<f64>() / averages.len().max(1) as f64;
    let median = averages
        .get(averages.len() / 2)
        .copied()
        .unwrap_or(f64::NAN);
    let within = seen
        .iter()
        .filter(|(v, n)| {
            let [lo, hi] = nees_bounds(*n, dim);
            (lo..=hi).contains(v)
        })
        .count() as f64
        / seen.len().max(1) as f64;
    let bounds = nees_bounds(runs, dim);
    let verdict = if mean > bounds[1] {
        Verdict::OverConfident
    } else if mean < bounds[0] {
        Verdict::UnderConfident
    } else {
        Verdict::Consistent
    };
    KindConsistency {
        kind,
        dim,
        variables: seen.len(),
        mean_nees: mean,
        median_nees: median,
        bounds,
        within,
        verdict,
    }
}

/// Simulate and solve `world` for seeds `first_seed .. first_seed + runs` with `noise`, compute every
/// variable's NEES at the solution, and compare each kind's average with its χ² interval. A run whose
/// covariances cannot be computed (a singular system at the solution) is an error naming the seed.
pub fn monte_carlo(
    world: World,
    noise: NoiseChoice,
    runs: usize,
    first_seed: u64,
) -> Result<ConsistencyReport, LabError> {
    let label = serde_json::to_value(noise)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default();
    monte_carlo_with(world.name(), &label, runs, first_seed, |seed| {
        noise.case(world, seed)
    })
}

/// [`monte_carlo`] over the cases `case(seed)` makes (any world, noise or sensors), reported as `world`
/// with `noise`.
pub fn monte_carlo_with(
    world: &str,
    noise: &str,
    runs: usize,
    first_seed: u64,
    case: impl Fn(u64) -> LabCase,
) -> Result<ConsistencyReport, LabError> {
    let t0 = Instant::now();
    let mut poses: Vec<Acc> = Vec::new();
    let mut landmarks: BTreeMap<i64, Acc> = BTreeMap::new();
    let (mut converged, mut mae) = (0, 0.0);
    for k in 0..runs {
        let seed = first_seed.wrapping_add(k as u64);
        let run = lab::run_case(&case(seed))?;
        let marginals = Marginals::all(
            &run.problem,
            &run.solution.values,
            run.solution.weights.as_deref(),
        )
        .map_err(|e| at_seed(seed, e))?;
        let n = nees(&run.problem, &run.solution.values, &marginals);
        if poses.len() < n.poses.len() {
            poses.resize(n.poses.len(), Acc::default());
        }
        for (a, v) in poses.iter_mut().zip(&n.poses) {
            if let Some(v) = v {
                a.sum += v;
                a.n += 1;
            }
        }
        for (id, v) in &n.landmarks {
            if let Some(v) = v {
                let a = landmarks.entry(*id).or_default();
                a.sum += v;
                a.n += 1;
            }
        }
        converged += usize::from(run.solution.summary.converged);
        mae += run
            .errors
            .as_ref()
            .map_or(f64::NAN, |e| 0.5 * (e.mae[0] + e.mae[1]));
    }
    let landmarks: Vec<Acc> = landmarks.into_values().collect();
    Ok(ConsistencyReport {
        world: world.to_owned(),
        noise: noise.to_owned(),
        runs,
        first_seed,
        converged,
        position_mae: mae / runs.max(1) as f64,
        kinds: vec![
            kind_result("pose", 3, runs, &poses),
            kind_result("landmark", 2, runs, &landmarks),
        ],
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn at_seed(seed: u64, e: SolveError) -> LabError {
    LabError::Solve(match e {
        SolveError::LinearAlgebra(m) => SolveError::LinearAlgebra(format!("seed {seed}: {m}")),
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_chi_square_quantiles_over_runs() {
        // χ²₃(0.025) = 0.2158, χ²₃(0.975) = 9.348 (tables).
        let [lo, hi] = nees_bounds(1, 3);
        assert!(
            (lo - 0.2158).abs() < 1e-3 && (hi - 9.348).abs() < 1e-3,
            "{lo} {hi}"
        );
        // N = 50, d = 2: χ²₁₀₀(0.025) = 74.22, χ²₁₀₀(0.975) = 129.56.
        let [lo, hi] = nees_bounds(50, 2);
        assert!((lo - 74.22 / 50.0).abs() < 1e-3, "{lo}");
        assert!((hi - 129.56 / 50.0).abs() < 1e-3, "{hi}");
        assert!(nees_bounds(0, 3)[0].is_nan());
    }

    #[test]
    fn verdict_reads_the_mean_against_the_interval() {
        let acc = |v: f64| {
            vec![
                Acc {
                    sum: v * 10.0,
                    n: 10
                };
                5
            ]
        };
        assert_eq!(
            kind_result("pose", 3, 10, &acc(3.0)).verdict,
            Verdict::Consistent
        );
        assert_eq!(
            kind_result("pose", 3, 10, &acc(6.0)).verdict,
            Verdict::OverConfident
        );
        assert_eq!(
            kind_result("pose", 3, 10, &acc(1.0)).verdict,
            Verdict::UnderConfident
        );
        let r = kind_result("pose", 3, 10, &acc(3.0));
        assert_eq!((r.variables, r.within), (5, 1.0));
    }

    #[test]
    fn nees_of_a_known_error() {
        // One pose 0.1 m off in x with σx = 0.1: ε = 1; a landmark off by (0.2, 0) with σ = 0.1: ε = 4.
        use crate::factors::Var;
        use crate::geometry::{Point2, Pose2};
        use crate::graph::GroundTruth;
        let mut p = crate::sim::simulate(World::Lab1, &Default::default()).unwrap();
        let truth = GroundTruth {
            poses: vec![Some(Pose2::identity()); p.num_poses()],
            landmarks: vec![Some(Point2::new(0.0, 0.0)); p.num_landmarks()],
        };
        p.truth = Some(truth);
        let mut values = p.initial.clone();
        values
            .poses
            .iter_mut()
            .for_each(|x| *x = Pose2::new(0.1, 0.0, 0.0));
        values
            .landmarks
            .iter_mut()
            .for_each(|l| *l = Point2::new(0.2, 0.0));
        let mut m = Marginals::all(&p, &values, None).unwrap();
        for e in &mut m.entries {
            e.held = false;
            e.covariance = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]];
        }
        let n = nees(&p, &values, &m);
        assert!(n.poses.iter().all(|v| (v.unwrap() - 1.0).abs() < 1e-12));
        assert!(
            n.landmarks
                .iter()
                .all(|(_, v)| (v.unwrap() - 4.0).abs() < 1e-12)
        );
        assert_eq!(n.landmarks[0].0, p.file_id(Var::Landmark(0)));
    }
}
