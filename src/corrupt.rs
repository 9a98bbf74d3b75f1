//! Planted outliers: false loop closures and wrong landmark ids, with a record of which factors are false.
//!
//! Robust back ends are judged on graphs with known outliers (Sünderhauf & Protzel's *vertigo* suite,
//! ICRA 2012; GNC, Yang et al., RA-L 2020). [`corrupt`] adds them to any problem and says which factors they
//! are, so an outlier report can be scored for precision and recall:
//!
//! - [`OutlierKind::Loops`]: `⌈fraction × L⌉` false loop closures, where `L` is the number of true loop
//!   closures (between factors linking poses that are not consecutive in index; when the graph has none,
//!   the number of poses is used). Each links a random pair of poses at least two apart, with a relative pose
//!   drawn uniformly from ±10 m in x and y and ±π in heading, and the information of the problem's first
//!   relative-pose factor (its between factors', else its odometry's), so it is as confident as a real edge.
//! - [`OutlierKind::Sightings`]: `⌈fraction × S⌉` of the `S` landmark sightings (point, range-bearing, range,
//!   bearing) are given another landmark, drawn uniformly among the others: a wrong association.
//!
//! One `ChaCha8Rng` seeded with [`CorruptOptions::seed`] draws everything: the same problem, options and
//! seed give the same corruption.

use crate::factors::{BetweenFactor, Factor, Information};
use crate::geometry::Pose2;
use crate::graph::Problem;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// What to corrupt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutlierKind {
    /// Add false loop closures.
    Loops,
    /// Give sightings a wrong landmark.
    Sightings,
}

impl OutlierKind {
    /// The kind's name on the command line: `loops` or `sightings`.
    pub fn name(&self) -> &'static str {
        match self {
            OutlierKind::Loops => "loops",
            OutlierKind::Sightings => "sightings",
        }
    }
    /// The kind with this [`OutlierKind::name`]; `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Self> {
        [OutlierKind::Loops, OutlierKind::Sightings]
            .into_iter()
            .find(|k| k.name() == s)
    }
}

/// How much to corrupt, and with which seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorruptOptions {
    /// Outliers as a fraction of the true loop closures or sightings, in (0, 10].
    pub fraction: f64,
    /// False loop closures or wrong landmark ids.
    pub kind: OutlierKind,
    /// Seed of the outliers' random choices; the same seed and problem give the same corruption.
    pub seed: u64,
}

/// Why a problem could not be corrupted as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorruptError {
    /// [`CorruptOptions::fraction`] outside (0, 10] (or NaN).
    #[error("the outlier fraction must be a number in (0, 10], got {0}")]
    Fraction(f64),
    /// False loop closures asked of a problem with fewer than 3 poses or no relative-pose factor; the pose count.
    #[error(
        "false loop closures need at least 3 poses and a relative-pose factor to copy, the problem has {0} poses"
    )]
    NoLoops(usize),
    /// Wrong landmark ids asked of a problem without sightings or with fewer than 2 landmarks.
    #[error(
        "wrong landmark ids need landmark sightings and at least 2 landmarks; the problem has {sightings} sightings of {landmarks} landmarks"
    )]
    NoSightings {
        /// How many landmark sightings the problem has.
        sightings: usize,
        /// How many landmarks the problem has.
        landmarks: usize,
    },
}

/// A corrupted problem and which of its factors are false.
#[derive(Debug, Clone)]
pub struct Corruption {
    /// The input problem with the false factors appended (loops) or the wrong landmark ids written in (sightings).
    pub problem: Problem,
    /// Indices into `problem.factors` of the false factors, ascending.
    pub false_factors: Vec<usize>,
}

fn count(fraction: f64, of: usize) -> usize {
    ((fraction * of as f64).ceil() as usize).max(1)
}

/// Add planted outliers to a copy of `problem` (see the module documentation).
pub fn corrupt(problem: &Problem, opts: &CorruptOptions) -> Result<Corruption, CorruptError> {
    if !(opts.fraction > 0.0 && opts.fraction <= 10.0) {
        return Err(CorruptError::Fraction(opts.fraction));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    match opts.kind {
        OutlierKind::Loops => false_loops(problem, opts.fraction, &mut rng),
        OutlierKind::Sightings => wrong_ids(problem, opts.fraction, &mut rng),
    }
}

/// The information a false loop closure carries: that of the first between factor, else of the first
/// odometry factor.
fn edge_information(problem: &Problem) -> Option<Information> {
    let between = problem.factors.iter().find_map(|f| match f {
        Factor::Between(b) => Some(b.information),
        _ => None,
    });
    between.or_else(|| {
        problem.factors.iter().find_map(|f| match f {
            Factor::Odometry(o) => Some(o.information),
            _ => None,
        })
    })
}

fn false_loops(
    problem: &Problem,
    fraction: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Corruption, CorruptError> {
    let n = problem.num_poses();
    let information = match edge_information(problem) {
        Some(info) if n >= 3 => info,
        _ => return Err(CorruptError::NoLoops(n)),
    };
    let loops = problem
        .factors
        .iter()
        .filter(|f| f.is_loop_closure())
        .count();
    let k = count(fraction, if loops > 0 { loops } else { n });
    let mut out = problem.clone();
    let first = out.factors.len();
    out.factors.reserve(k);
    while out.factors.len() < first + k {
        let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
        if i.abs_diff(j) < 2 {
            continue;
        }
        let measurement = Pose2::new(
            rng.random_range(-10.0..=10.0),
            rng.random_range(-10.0..=10.0),
            rng.random_range(-PI..PI),
        );
        out.factors.push(Factor::Between(BetweenFactor::new(
            i.min(j),
            i.max(j),
            measurement,
            information,
        )));
    }
    Ok(Corruption {
        problem: out,
        false_factors: (first..first + k).collect(),
    })
}

fn set_landmark(f: &mut Factor, landmark: usize) -> usize {
    let slot = match f {
        Factor::Point(p) => &mut p.landmark,
        Factor::RangeBearing(p) => &mut p.landmark,
        Factor::Range(p) => &mut p.landmark,
        Factor::Bearing(p) => &mut p.landmark,
        _ => return usize::MAX,
    };
    std::mem::replace(slot, landmark)
}

fn wrong_ids(
    problem: &Problem,
    fraction: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Corruption, CorruptError> {
    let sightings: Vec<usize> = (0..problem.factors.len())
        .filter(|&i| problem.factors[i].is_sighting())
        .collect();
    let m = problem.num_landmarks();
    if sightings.is_empty() || m < 2 {
        return Err(CorruptError::NoSightings {
            sightings: sightings.len(),
            landmarks: m,
        });
    }
    let k = count(fraction, sightings.len()).min(sightings.len());
    // A partial Fisher-Yates shuffle picks k distinct sightings.
    let mut pool = sightings;
    for a in 0..k {
        let b = rng.random_range(a..pool.len());
        pool.swap(a, b);
    }
    let mut chosen = pool[..k].to_vec();
    chosen.sort_unstable();
    let mut out = problem.clone();
    for &i in &chosen {
        let other = rng.random_range(0..m - 1);
        let old = set_landmark(&mut out.factors[i], other);
        // Skip over the true landmark, so the new one is always wrong.
        if other >= old {
            set_landmark(&mut out.factors[i], other + 1);
        }
    }
    Ok(Corruption {
        problem: out,
        false_factors: chosen,
    })
}

/// A Manhattan world of `poses` poses (seed `seed`) with `fraction` of its loop closures false ones added
/// (seed `corrupt_seed`), and the world itself: what the robust solver's tests start from.
#[cfg(test)]
pub(crate) fn corrupted_manhattan(
    poses: usize,
    seed: u64,
    fraction: f64,
    corrupt_seed: u64,
) -> (Problem, Corruption) {
    use crate::sim::manhattan::{ManhattanOptions, manhattan};
    let world = manhattan(&ManhattanOptions {
        poses,
        seed,
        ..ManhattanOptions::default()
    })
    .unwrap();
    let opts = CorruptOptions {
        fraction,
        kind: OutlierKind::Loops,
        seed: corrupt_seed,
    };
    let c = corrupt(&world, &opts).unwrap();
    (world, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::manhattan::{ManhattanOptions, manhattan};
    use crate::sim::{SimOptions, World, simulate};

    fn landmark_of(f: &Factor) -> Option<usize> {
        match f {
            Factor::Point(p) => Some(p.landmark),
            Factor::RangeBearing(p) => Some(p.landmark),
            Factor::Range(p) => Some(p.landmark),
            Factor::Bearing(p) => Some(p.landmark),
            _ => None,
        }
    }

    #[test]
    fn false_loops_are_counted_from_the_true_ones_and_recorded() {
        let p = manhattan(&ManhattanOptions {
            poses: 2000,
            ..ManhattanOptions::default()
        })
        .unwrap();
        let loops = p.factors.iter().filter(|f| f.is_loop_closure()).count();
        let opts = CorruptOptions {
            fraction: 0.5,
            kind: OutlierKind::Loops,
            seed: 3,
        };
        let c = corrupt(&p, &opts).unwrap();
        assert_eq!(c.false_factors.len(), loops.div_ceil(2));
        assert_eq!(
            c.problem.factors.len(),
            p.factors.len() + c.false_factors.len()
        );
        assert_eq!(c.problem.factors[..p.factors.len()], p.factors[..]);
        for &i in &c.false_factors {
            let Factor::Between(b) = &c.problem.factors[i] else {
                panic!("not a between factor")
            };
            assert!(b.j >= b.i + 2);
            assert!(b.measurement().x.abs() <= 10.0 && b.measurement().y.abs() <= 10.0);
        }
        // The same seed, the same corruption; another seed, another.
        let again = corrupt(&p, &opts).unwrap();
        assert_eq!(again.problem.factors, c.problem.factors);
        let other = corrupt(&p, &CorruptOptions { seed: 4, ..opts }).unwrap();
        assert_ne!(other.problem.factors, c.problem.factors);
    }

    #[test]
    fn wrong_ids_always_name_another_landmark() {
        let p = simulate(World::Lab2, &SimOptions::default()).unwrap();
        let c = corrupt(
            &p,
            &CorruptOptions {
                fraction: 0.05,
                kind: OutlierKind::Sightings,
                seed: 1,
            },
        )
        .unwrap();
        let sightings = p.factors.iter().filter(|f| f.is_sighting()).count();
        assert_eq!(
            c.false_factors.len(),
            (sightings as f64 * 0.05).ceil() as usize
        );
        for (i, (a, b)) in p.factors.iter().zip(&c.problem.factors).enumerate() {
            let changed = landmark_of(a) != landmark_of(b);
            assert_eq!(changed, c.false_factors.contains(&i), "factor {i}");
            if let Some(l) = landmark_of(b) {
                assert!(l < p.num_landmarks());
            }
        }
    }

    #[test]
    fn impossible_requests_are_errors() {
        let p = simulate(World::Lab1, &SimOptions::default()).unwrap();
        for fraction in [0.0, -1.0, f64::NAN, 11.0] {
            let o = CorruptOptions {
                fraction,
                kind: OutlierKind::Loops,
                seed: 1,
            };
            assert!(
                matches!(corrupt(&p, &o), Err(CorruptError::Fraction(_))),
                "{fraction}"
            );
        }
        let poses_only = manhattan(&ManhattanOptions {
            poses: 100,
            ..ManhattanOptions::default()
        })
        .unwrap();
        let o = CorruptOptions {
            fraction: 0.1,
            kind: OutlierKind::Sightings,
            seed: 1,
        };
        assert!(matches!(
            corrupt(&poses_only, &o),
            Err(CorruptError::NoSightings { .. })
        ));
    }
}
