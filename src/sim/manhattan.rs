//! An Olson-style Manhattan world: a large pose graph with ground truth, for scale and initialisation tests.
//!
//! The robot walks a square grid of unit cells (Olson, Leonard & Teller, *Fast iterative optimization of pose
//! graphs with poor initial estimates*, ICRA 2006, whose M3500 is such a walk). At every step it may turn by
//! ±90° (probability [`ManhattanOptions::turn_probability`]), and it always turns where the next cell would
//! leave the square, then moves one cell forward: the true relative pose from step `t` to `t + 1` is
//! `(cos Δθ, sin Δθ, Δθ)` with `Δθ ∈ {0, ±π/2, π}`.
//!
//! - **Odometry**: one `EDGE_SE2`-style between factor per step, the true relative pose plus Gaussian noise
//!   `σ = ManhattanOptions::sigmas` (x, y, θ in the frame of pose `t`), information `diag(σ⁻²)`.
//! - **Loop closures**: when pose `t` stands on a cell visited before by a pose at least
//!   [`MIN_CLOSURE_GAP`] steps earlier, with probability [`ManhattanOptions::closure_probability`] one between
//!   factor to one of those earlier poses (drawn uniformly), measured with the same noise.
//! - **Initial estimate**: the odometry composed from the true start, so it drifts as a real robot's would; at
//!   10⁵ steps the composed heading error is far outside any local method's basin.
//! - **Gauge**: pose 0 is held fixed at the origin.
//!
//! The side of the square defaults to `⌈√(N / 3)⌉` cells, so each cell is visited about three times and most
//! poses after the first sweep stand on visited cells; with the default closure probability of 0.5 the graph
//! has a loop closure for roughly every third pose, sparser than Olson's M3500 (one for about every second
//! pose) or city10000 (about one per pose); raise the probability for denser graphs. The counts per size are in
//! docs/BENCHMARKS.md.
//!
//! One `ChaCha8Rng` seeded with [`ManhattanOptions::seed`] draws, step by step, the turn, the odometry noise,
//! the closure decision, the closure's partner and its noise: the same seed gives the same graph bit for bit.

use crate::factors::{BetweenFactor, Factor, Information};
use crate::geometry::Pose2;
use crate::graph::{GroundTruth, Problem, Values};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::HashMap;
use std::f64::consts::FRAC_PI_2;

/// A loop closure links poses at least this many steps apart (nearer ones are the odometry's business).
pub const MIN_CLOSURE_GAP: usize = 10;

/// The most poses a Manhattan world may have (the memory of a 10⁷-pose graph is already several GB).
pub const MAX_POSES: usize = 10_000_000;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct ManhattanOptions {
    /// Number of poses (steps + 1), at least 2.
    pub poses: usize,
    /// Seed of the random track and noise; the same options give the same problem.
    pub seed: u64,
    /// Odometry and loop-closure noise, σx, σy (m), σθ (rad).
    pub sigmas: [f64; 3],
    /// Side of the square in cells (`None`: `⌈√(poses / 3)⌉`, at least 4).
    pub side: Option<usize>,
    /// Probability of a turn at a step (half left, half right).
    pub turn_probability: f64,
    /// Probability of a loop closure at a pose that stands on an earlier pose's cell.
    pub closure_probability: f64,
}

impl Default for ManhattanOptions {
    fn default() -> Self {
        Self {
            poses: 10_000,
            seed: 1,
            sigmas: [0.05, 0.05, 0.01],
            side: None,
            turn_probability: 0.2,
            closure_probability: 0.5,
        }
    }
}

/// Invalid options for [`manhattan`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ManhattanError {
    /// `poses` outside `2..=`[`MAX_POSES`].
    #[error("poses must be between 2 and {MAX_POSES}, got {0}")]
    Poses(usize),
    /// A σ (named `x`, `y` or `heading`) outside [1e-9, 1e6] (or NaN).
    #[error("the {0} noise must be a finite standard deviation in [1e-9, 1e6], got {1}")]
    Sigma(&'static str, f64),
    /// A probability (named by its field) outside [0, 1] (or NaN).
    #[error("{0} must be a probability in [0, 1], got {1}")]
    Probability(&'static str, f64),
    /// `side` outside 2..=10⁶ cells.
    #[error("side must be between 2 and 10⁶ cells, got {0}")]
    Side(usize),
}

impl ManhattanOptions {
    /// Checks every field against its stated range.
    pub fn validate(&self) -> Result<(), ManhattanError> {
        if !(2..=MAX_POSES).contains(&self.poses) {
            return Err(ManhattanError::Poses(self.poses));
        }
        for (name, s) in ["x", "y", "heading"].into_iter().zip(self.sigmas) {
            if !(1e-9..=1e6).contains(&s) {
                return Err(ManhattanError::Sigma(name, s));
            }
        }
        let probabilities = [
            ("turn_probability", self.turn_probability),
            ("closure_probability", self.closure_probability),
        ];
        for (name, p) in probabilities {
            if !(0.0..=1.0).contains(&p) {
                return Err(ManhattanError::Probability(name, p));
            }
        }
        match self.side {
            Some(s) if !(2..=1_000_000).contains(&s) => Err(ManhattanError::Side(s)),
            _ => Ok(()),
        }
    }

    fn side_cells(&self) -> i64 {
        self.side
            .unwrap_or_else(|| ((self.poses as f64 / 3.0).sqrt().ceil() as usize).max(4))
            as i64
    }
}

/// The true walk: cells and headings (in quarter turns) of every pose.
struct Walk {
    cells: Vec<(i64, i64)>,
    headings: Vec<i64>,
}

const STEPS: [(i64, i64); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];

/// Next heading: the drawn turn if it keeps the robot in the square, else the first of straight, left, right,
/// back that does.
fn next_heading(rng: &mut ChaCha8Rng, cell: (i64, i64), heading: i64, side: i64, p: f64) -> i64 {
    let inside = |h: i64| {
        let (dx, dy) = STEPS[h.rem_euclid(4) as usize];
        let (x, y) = (cell.0 + dx, cell.1 + dy);
        (0..side).contains(&x) && (0..side).contains(&y)
    };
    let drawn = if rng.random_bool(p) {
        heading + if rng.random_bool(0.5) { 1 } else { -1 }
    } else {
        heading
    };
    [drawn, heading, heading + 1, heading - 1, heading + 2]
        .into_iter()
        .find(|&h| inside(h))
        .unwrap_or(heading + 2)
        .rem_euclid(4)
}

fn noisy(rng: &mut ChaCha8Rng, z: Pose2, sigmas: &[f64; 3]) -> Pose2 {
    let mut draw = |s: f64| s * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng);
    let (ex, ey, et) = (draw(sigmas[0]), draw(sigmas[1]), draw(sigmas[2]));
    Pose2::new(z.x + ex, z.y + ey, z.theta + et)
}

fn true_pose(cell: (i64, i64), heading: i64) -> Pose2 {
    Pose2::new(cell.0 as f64, cell.1 as f64, heading as f64 * FRAC_PI_2)
}

/// Generate a Manhattan world (see the module documentation).
pub fn manhattan(opts: &ManhattanOptions) -> Result<Problem, ManhattanError> {
    opts.validate()?;
    let side = opts.side_cells();
    let n = opts.poses;
    let info = Information::from_sigmas(&opts.sigmas)
        .map_err(|_| ManhattanError::Sigma("x, y or heading", opts.sigmas[0]))?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut walk = Walk {
        cells: Vec::with_capacity(n),
        headings: Vec::with_capacity(n),
    };
    let mut visits: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut factors = Vec::with_capacity(n + n / 2);
    let mut odometry = Vec::with_capacity(n - 1);
    let start = (side / 2, side / 2);
    walk.cells.push(start);
    walk.headings.push(0);
    visits.entry(start).or_default().push(0);
    for t in 1..n {
        let (cell, h) = (walk.cells[t - 1], walk.headings[t - 1]);
        let h2 = next_heading(&mut rng, cell, h, side, opts.turn_probability);
        let (dx, dy) = STEPS[h2 as usize];
        let cell2 = (cell.0 + dx, cell.1 + dy);
        walk.cells.push(cell2);
        walk.headings.push(h2);
        let z = true_pose(cell, h).between(&true_pose(cell2, h2));
        let measured = noisy(&mut rng, z, &opts.sigmas);
        odometry.push(measured);
        factors.push(between(t - 1, t, measured, info));
        let earlier = visits.entry(cell2).or_default();
        let candidates = earlier.partition_point(|&k| k + MIN_CLOSURE_GAP <= t);
        if candidates > 0 && rng.random_bool(opts.closure_probability) {
            let k = earlier[rng.random_range(0..candidates)];
            let z = true_pose(walk.cells[k], walk.headings[k]).between(&true_pose(cell2, h2));
            factors.push(between(k, t, noisy(&mut rng, z, &opts.sigmas), info));
        }
        earlier.push(t);
    }
    Ok(problem(opts, walk, odometry, factors))
}

fn between(i: usize, j: usize, measurement: Pose2, information: Information) -> Factor {
    Factor::Between(BetweenFactor::new(i, j, measurement, information))
}

/// The problem: odometry composed from the true start as the initial estimate, pose 0 fixed.
fn problem(
    opts: &ManhattanOptions,
    walk: Walk,
    odometry: Vec<Pose2>,
    factors: Vec<Factor>,
) -> Problem {
    let n = walk.cells.len();
    let truth: Vec<Pose2> = (0..n)
        .map(|t| true_pose(walk.cells[t], walk.headings[t]))
        .collect();
    let mut initial = Vec::with_capacity(n);
    initial.push(truth[0]);
    for z in &odometry {
        let last = initial[initial.len() - 1];
        initial.push(Pose2::compose(&last, z));
    }
    let mut fixed = vec![false; n];
    fixed[0] = true;
    Problem {
        name: format!("manhattan-{}", opts.poses),
        initial: Values {
            poses: initial,
            ..Values::default()
        },
        pose_ids: (0..n as i64).collect(),
        fixed,
        factors,
        truth: Some(GroundTruth {
            poses: truth.into_iter().map(Some).collect(),
            landmarks: Vec::new(),
        }),
        ..Problem::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::FactorKind;

    fn world(poses: usize, seed: u64) -> Problem {
        manhattan(&ManhattanOptions {
            poses,
            seed,
            ..ManhattanOptions::default()
        })
        .unwrap()
    }

    #[test]
    fn the_true_poses_explain_every_noise_free_measurement() {
        let p = manhattan(&ManhattanOptions {
            poses: 2000,
            sigmas: [1e-9; 3],
            ..ManhattanOptions::default()
        })
        .unwrap();
        let truth = Values {
            poses: p
                .truth
                .as_ref()
                .unwrap()
                .poses
                .iter()
                .map(|t| t.unwrap())
                .collect(),
            ..Values::default()
        };
        // Residuals are of the order of the 1e-9 noise: χ² per factor of order one.
        let chi2 = p.chi2(&truth);
        assert!(chi2 < 10.0 * p.factors.len() as f64, "chi2 {chi2}");
        // Every pose stays on the grid, inside the square.
        let side = ManhattanOptions::default().side_cells() as f64;
        assert!(
            truth
                .poses
                .iter()
                .all(|q| q.x >= 0.0 && q.x < side && q.y >= 0.0 && q.y < side)
        );
    }

    #[test]
    fn a_walk_has_odometry_for_every_step_and_closures_like_olsons() {
        let p = world(10_000, 3);
        let n = p.num_poses();
        assert_eq!(n, 10_000);
        let odometry = p
            .factors
            .iter()
            .filter(|f| matches!(f, Factor::Between(b) if b.j == b.i + 1))
            .count();
        assert_eq!(odometry, n - 1);
        let per_pose = p.factors.len() as f64 / n as f64;
        assert!(
            (1.3..=1.7).contains(&per_pose),
            "{per_pose} factors per pose"
        );
        assert!(p.factors.iter().all(|f| f.kind() == FactorKind::Between));
        for f in &p.factors {
            if let Factor::Between(b) = f {
                assert!(
                    b.j == b.i + 1 || b.j >= b.i + MIN_CLOSURE_GAP,
                    "{} -> {}",
                    b.i,
                    b.j
                );
            }
        }
        assert!(p.fixed[0] && p.fixed.iter().filter(|&&f| f).count() == 1);
    }

    #[test]
    fn the_same_seed_gives_the_same_graph_and_another_seed_another() {
        let (a, b, c) = (world(3000, 7), world(3000, 7), world(3000, 8));
        assert_eq!(a.factors, b.factors);
        assert_eq!(a.initial, b.initial);
        assert_ne!(a.factors, c.factors);
    }

    #[test]
    fn composed_odometry_drifts_away_from_the_truth() {
        let p = world(20_000, 1);
        let truth = p.truth.as_ref().unwrap();
        let last = p.num_poses() - 1;
        let (a, b) = (p.initial.poses[last], truth.poses[last].unwrap());
        let drift = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
        assert!(drift > 5.0, "drift {drift} m after 20 000 steps");
        assert_eq!(p.initial.poses[0], truth.poses[0].unwrap());
    }

    #[test]
    fn invalid_options_are_errors_not_panics() {
        let bad = [
            ManhattanOptions {
                poses: 1,
                ..Default::default()
            },
            ManhattanOptions {
                sigmas: [f64::NAN, 0.1, 0.1],
                ..Default::default()
            },
            ManhattanOptions {
                sigmas: [0.1, 0.1, 1e300],
                ..Default::default()
            },
            ManhattanOptions {
                closure_probability: 1.5,
                ..Default::default()
            },
            ManhattanOptions {
                turn_probability: f64::NAN,
                ..Default::default()
            },
            ManhattanOptions {
                side: Some(1),
                ..Default::default()
            },
        ];
        for o in bad {
            assert!(manhattan(&o).is_err(), "{o:?}");
        }
    }
}
