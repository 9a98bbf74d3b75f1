//! Initial values for variables a file did not give (Thrun's `GraphSLAM_initialize`, done by composing
//! measurements instead of integrating controls only).
//!
//! Poses: a breadth-first spanning tree over the relative pose factors, each edge used in either direction:
//!
//! ```text
//! Between  Z:  Xⱼ = Xᵢ · Z            Xᵢ = Xⱼ · Z⁻¹
//! Odometry u:  Xⱼ = g(u, Xᵢ)          θᵢ = θⱼ − Δθ,  tᵢ = tⱼ − Δs (cos θᵢ, sin θᵢ)
//! ```
//!
//! The tree grows from every known pose (fixed ones first, then by index). When no pose is known, the root is
//! the first fixed pose, else pose 0, placed at its pose prior if it has one, else at the identity. A part of
//! the graph the tree does not reach but that a pose prior anchors starts from that prior. Each pose takes its
//! value from the first edge (in BFS order) that reaches it, so the result is deterministic.
//!
//! Landmarks: from their first observation in factor order: a point `z` seen from `X` gives `X · z`, a
//! range-bearing sighting gives [`crate::factors::range_bearing::invert`], a landmark prior gives its measurement. A landmark
//! with none of these is placed by least squares from all its bearings (intersecting the lines of sight, two
//! or more not parallel) or else all its ranges (intersecting the circles, linearised; three or more poses
//! not collinear), each range corrected by the current value of its bias variable.
//!
//! A variable nothing reaches is an error naming it.

use std::collections::VecDeque;

use crate::factors::{LandmarkHint, PoseHint, Var};
use crate::geometry::{Point2, Pose2};
use crate::graph::Problem;

/// Why initialisation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitError {
    /// Given initial values whose count does not match the problem's variables of that kind.
    #[error("{what} has {got} entries, the problem has {expected} variables of that kind")]
    LengthMismatch {
        /// Which values: poses or landmarks.
        what: &'static str,
        /// How many values were given.
        got: usize,
        /// How many variables of that kind the problem has.
        expected: usize,
    },
    /// A pose no chain of relative pose factors links to a known pose, and no prior anchors.
    #[error(
        "cannot initialise {name}: no chain of relative pose measurements (between / odometry) links it to an \
         initialised pose, and no pose prior anchors it"
    )]
    UnreachablePose {
        /// The pose.
        var: Var,
        /// The pose as [`Problem::describe`] names it (index, file id, line).
        name: String,
    },
    /// A landmark no factor observes from a pose and no prior places.
    #[error(
        "cannot initialise {name}: no factor observes it from a pose, and no landmark prior places it"
    )]
    UnreachableLandmark {
        /// The landmark.
        var: Var,
        /// The landmark as [`Problem::describe`] names it (index, file id, line).
        name: String,
    },
    /// A landmark seen only by bearings or ranges that do not fix its position.
    #[error(
        "cannot initialise {name}: it has no point, range-bearing or prior measurement, and its {bearings} \
         bearing(s) and {ranges} range(s) do not fix it (needs two bearings along distinct lines of sight or \
         three ranges from non-collinear poses)"
    )]
    Underdetermined {
        /// The landmark.
        var: Var,
        /// The landmark as [`Problem::describe`] names it (index, file id, line).
        name: String,
        /// How many bearing factors observe it.
        bearings: usize,
        /// How many range factors observe it.
        ranges: usize,
    },
}

impl InitError {
    /// The variable that could not be initialised.
    pub fn var(&self) -> Option<Var> {
        match self {
            InitError::LengthMismatch { .. } => None,
            InitError::UnreachablePose { var, .. }
            | InitError::UnreachableLandmark { var, .. }
            | InitError::Underdetermined { var, .. } => Some(*var),
        }
    }
}

/// Fill in every pose and landmark not marked known, from the known ones and the factors.
pub fn initialize_missing(
    problem: &mut Problem,
    known_poses: &[bool],
    known_landmarks: &[bool],
) -> Result<(), InitError> {
    check_len("known_poses", known_poses.len(), problem.num_poses())?;
    check_len(
        "known_landmarks",
        known_landmarks.len(),
        problem.num_landmarks(),
    )?;
    initialize_poses(problem, known_poses)?;
    initialize_landmarks(problem, known_landmarks)
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), InitError> {
    if got == expected {
        Ok(())
    } else {
        Err(InitError::LengthMismatch {
            what,
            got,
            expected,
        })
    }
}

/// The relative pose factors at each pose, in factor order, as compressed rows: those of pose `i` are
/// `factors[start[i]..start[i + 1]]` (a few bytes per pose and factor, however large the graph).
struct Links {
    start: Vec<usize>,
    factors: Vec<u32>,
}

impl Links {
    fn new(problem: &Problem) -> Self {
        let n = problem.num_poses();
        let ends = |k: usize| match problem.factors[k].pose_hint() {
            PoseHint::Link(i, j) if i < n && j < n => Some((i, j)),
            _ => None,
        };
        let mut start = vec![0usize; n + 1];
        for (i, j) in (0..problem.factors.len()).filter_map(ends) {
            start[i + 1] += 1;
            start[j + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut next = start.clone();
        let mut factors = vec![0u32; start[n]];
        for k in 0..problem.factors.len() {
            if let Some((i, j)) = ends(k) {
                for v in [i, j] {
                    factors[next[v]] = k as u32;
                    next[v] += 1;
                }
            }
        }
        Self { start, factors }
    }
    fn at(&self, i: usize) -> &[u32] {
        &self.factors[self.start[i]..self.start[i + 1]]
    }
}

/// The first pose prior of each pose.
fn priors(problem: &Problem) -> Vec<Option<Pose2>> {
    let mut prior: Vec<Option<Pose2>> = vec![None; problem.num_poses()];
    for f in &problem.factors {
        if let PoseHint::Prior(i, z) = f.pose_hint()
            && i < prior.len()
            && prior[i].is_none()
        {
            prior[i] = Some(z);
        }
    }
    prior
}

/// Poses: the breadth-first spanning tree from the known poses (fixed first), then from pose priors of the
/// parts it does not reach.
fn initialize_poses(problem: &mut Problem, known: &[bool]) -> Result<(), InitError> {
    let n = problem.num_poses();
    let (links, prior) = (Links::new(problem), priors(problem));
    let mut done = known.to_vec();
    let mut queue: VecDeque<usize> = VecDeque::new();
    let fixed = |i: usize| problem.fixed.get(i).copied().unwrap_or(false);
    queue.extend((0..n).filter(|&i| done[i] && fixed(i)));
    queue.extend((0..n).filter(|&i| done[i] && !fixed(i)));
    if queue.is_empty() && n > 0 {
        let root = (0..n).find(|&i| fixed(i)).unwrap_or(0);
        problem.initial.poses[root] = prior[root].unwrap_or_else(Pose2::identity);
        done[root] = true;
        queue.push_back(root);
    }
    let mut next_unreached = 0;
    loop {
        grow_tree(problem, &links, &mut done, &mut queue);
        // A component the tree did not reach: start it from its pose prior, or give up.
        while next_unreached < n && done[next_unreached] {
            next_unreached += 1;
        }
        if next_unreached == n {
            return Ok(());
        }
        let Some(i) = (next_unreached..n).find(|&i| !done[i] && prior[i].is_some()) else {
            let var = Var::Pose(next_unreached);
            return Err(InitError::UnreachablePose {
                var,
                name: problem.describe(var),
            });
        };
        problem.initial.poses[i] = prior[i].unwrap_or_else(Pose2::identity);
        done[i] = true;
        queue.push_back(i);
    }
}

/// Breadth-first: each pose takes its value from the first link (in queue order) that reaches it.
fn grow_tree(problem: &mut Problem, links: &Links, done: &mut [bool], queue: &mut VecDeque<usize>) {
    while let Some(a) = queue.pop_front() {
        let xa = problem.initial.poses[a];
        for &k in links.at(a) {
            let Some((b, xb)) = problem.factors[k as usize].propagate(a, &xa) else {
                continue;
            };
            if !done[b] {
                problem.initial.poses[b] = xb;
                done[b] = true;
                queue.push_back(b);
            }
        }
    }
}

/// Landmarks: from their first placing observation, else by intersecting all their lines of sight or circles.
fn initialize_landmarks(problem: &mut Problem, known: &[bool]) -> Result<(), InitError> {
    let m = problem.num_landmarks();
    let mut done = known.to_vec();
    let mut lines: Vec<Vec<(Point2, f64)>> = vec![Vec::new(); m];
    let mut circles: Vec<Vec<(Point2, f64)>> = vec![Vec::new(); m];
    for f in &problem.factors {
        match f.landmark_hint(&problem.initial) {
            Some((j, LandmarkHint::At(p))) if j < m && !done[j] => {
                problem.initial.landmarks[j] = p;
                done[j] = true;
            }
            Some((j, LandmarkHint::Line { origin, angle })) if j < m => {
                lines[j].push((origin, angle))
            }
            Some((j, LandmarkHint::Circle { centre, radius })) if j < m => {
                circles[j].push((centre, radius))
            }
            _ => {}
        }
    }
    for j in (0..m).filter(|&j| !done[j]) {
        match triangulate(&lines[j]).or_else(|| trilaterate(&circles[j])) {
            Some(p) => problem.initial.landmarks[j] = p,
            None => return Err(unplaced(problem, j, lines[j].len(), circles[j].len())),
        }
    }
    Ok(())
}

/// Why landmark `j` could not be placed.
fn unplaced(problem: &Problem, j: usize, bearings: usize, ranges: usize) -> InitError {
    let var = Var::Landmark(j);
    let name = problem.describe(var);
    if bearings + ranges == 0 {
        InitError::UnreachableLandmark { var, name }
    } else {
        InitError::Underdetermined {
            var,
            name,
            bearings,
            ranges,
        }
    }
}

/// Solve the 2×2 normal equations `A m = c`; `None` when `A` is (nearly) singular relative to its size.
fn solve2(a: [[f64; 2]; 2], c: [f64; 2]) -> Option<Point2> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let scale = (a[0][0] + a[1][1]).powi(2);
    if !(det.is_finite() && scale > 0.0 && det > 1e-9 * scale) {
        return None;
    }
    let p = Point2::new(
        (a[1][1] * c[0] - a[0][1] * c[1]) / det,
        (a[0][0] * c[1] - a[1][0] * c[0]) / det,
    );
    p.is_finite().then_some(p)
}

/// Least-squares intersection of lines of sight `(origin, world angle)`: each gives `n·m = n·p` with
/// `n = (−sin a, cos a)`. Needs two lines that are not parallel.
fn triangulate(lines: &[(Point2, f64)]) -> Option<Point2> {
    if lines.len() < 2 {
        return None;
    }
    let (mut a, mut c) = ([[0.0; 2]; 2], [0.0; 2]);
    for (p, ang) in lines {
        let (s, co) = ang.sin_cos();
        let n = [-s, co];
        let d = n[0] * p.x + n[1] * p.y;
        for r in 0..2 {
            for k in 0..2 {
                a[r][k] += n[r] * n[k];
            }
            c[r] += n[r] * d;
        }
    }
    solve2(a, c)
}

/// Least-squares intersection of circles `(centre, radius)`, linearised by subtracting the first:
/// `2(pₖ − p₀)·m = ρ₀² − ρₖ² + |pₖ|² − |p₀|²`. Needs three centres that are not collinear.
fn trilaterate(circles: &[(Point2, f64)]) -> Option<Point2> {
    if circles.len() < 3 {
        return None;
    }
    let (p0, r0) = circles[0];
    let (mut a, mut c) = ([[0.0; 2]; 2], [0.0; 2]);
    for (p, r) in &circles[1..] {
        let d = [2.0 * (p.x - p0.x), 2.0 * (p.y - p0.y)];
        let rhs = r0 * r0 - r * r + (p.x * p.x + p.y * p.y) - (p0.x * p0.x + p0.y * p0.y);
        for i in 0..2 {
            for k in 0..2 {
                a[i][k] += d[i] * d[k];
            }
            c[i] += d[i] * rhs;
        }
    }
    solve2(a, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::odometry::Control;
    use crate::factors::range_bearing;
    use crate::factors::{
        BetweenFactor, Factor, Information, LandmarkPriorFactor, OdometryFactor, PointFactor,
        PosePriorFactor, RangeBearingFactor,
    };
    use crate::geometry::normalize_angle;
    use crate::graph::Values;

    fn i3() -> Information {
        Information::from_upper3([1.0, 0.0, 0.0, 1.0, 0.0, 1.0]).unwrap()
    }
    fn i2() -> Information {
        Information::from_upper2([1.0, 0.0, 1.0]).unwrap()
    }
    fn close(a: &Pose2, b: &Pose2) -> bool {
        (a.x - b.x).abs() < 1e-12
            && (a.y - b.y).abs() < 1e-12
            && normalize_angle(a.theta - b.theta).abs() < 1e-12
    }
    fn truth() -> Vec<Pose2> {
        vec![
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(1.0, 0.2, 0.5),
            Pose2::new(1.5, 1.2, 2.0),
            Pose2::new(0.3, 1.9, -2.8),
        ]
    }
    fn problem(poses: usize, landmarks: usize, factors: Vec<Factor>) -> Problem {
        Problem {
            pose_times: Vec::new(),
            name: "t".into(),
            origin: Default::default(),
            initial: Values {
                poses: vec![Pose2::identity(); poses],
                landmarks: vec![Point2::default(); landmarks],
                biases: vec![],
            },
            pose_ids: (0..poses as i64).map(|i| 10 + i).collect(),
            landmark_ids: (0..landmarks as i64).map(|j| 100 + j).collect(),
            bias_names: vec![],
            fixed: vec![false; poses],
            factors,
            truth: None,
        }
    }

    #[test]
    fn composes_between_edges_in_both_directions() {
        let t = truth();
        // 0→1 forward, 2→1 backward, 2→3 forward: the tree from pose 0 uses edges both ways.
        let f = |i: usize, j: usize| {
            Factor::Between(BetweenFactor::new(i, j, t[i].between(&t[j]), i3()))
        };
        let mut p = problem(4, 0, vec![f(0, 1), f(2, 1), f(2, 3)]);
        initialize_missing(&mut p, &[false; 4], &[]).unwrap();
        for (a, b) in p.initial.poses.iter().zip(&t) {
            assert!(close(a, b), "{a:?} vs {b:?}");
        }
        assert!(p.chi2(&p.initial) < 1e-20);
    }

    #[test]
    fn composes_controls_in_both_directions() {
        let t0 = Pose2::new(2.0, -1.0, 0.3);
        let u1 = Control {
            ds: 1.5,
            dtheta: 0.4,
        };
        let u2 = Control {
            ds: -0.7,
            dtheta: -1.1,
        };
        let x1 = u1.apply(&t0);
        let x2 = u2.apply(&x1);
        let odo = |i, j, control| {
            Factor::Odometry(OdometryFactor {
                i,
                j,
                control,
                information: i3(),
            })
        };
        // Pose 1 known: pose 0 comes from inverting u1, pose 2 from applying u2.
        let mut p = problem(3, 0, vec![odo(0, 1, u1), odo(1, 2, u2)]);
        p.initial.poses[1] = x1;
        initialize_missing(&mut p, &[false, true, false], &[]).unwrap();
        assert!(close(&p.initial.poses[0], &t0), "{:?}", p.initial.poses[0]);
        assert!(close(&p.initial.poses[1], &x1));
        assert!(close(&p.initial.poses[2], &x2));
    }

    #[test]
    fn landmarks_from_first_observation() {
        let x0 = Pose2::identity();
        let x1 = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
        let between = Factor::Between(BetweenFactor::new(0, 1, x0.between(&x1), i3()));
        // Landmark 0 seen as a point from pose 1 first (at (1, 2)), then from pose 0 with a wrong value.
        let pt1 = Factor::Point(PointFactor {
            pose: 1,
            landmark: 0,
            measurement: Point2::new(2.0, 0.0),
            information: i2(),
        });
        let pt0 = Factor::Point(PointFactor {
            pose: 0,
            landmark: 0,
            measurement: Point2::new(9.0, 9.0),
            information: i2(),
        });
        // Landmark 1 by range 2 at bearing +90° from pose 1 (heading +90°): at (−1, 0).
        let rb = Factor::RangeBearing(RangeBearingFactor {
            pose: 1,
            landmark: 1,
            range: 2.0,
            bearing: std::f64::consts::FRAC_PI_2,
            information: i2(),
        });
        let lp = Factor::LandmarkPrior(LandmarkPriorFactor {
            landmark: 2,
            measurement: Point2::new(5.0, 6.0),
            information: i2(),
        });
        let mut p = problem(2, 3, vec![between, pt1, pt0, rb, lp]);
        initialize_missing(&mut p, &[false; 2], &[false; 3]).unwrap();
        let l = &p.initial.landmarks;
        assert!(
            (l[0].x - 1.0).abs() < 1e-12 && (l[0].y - 2.0).abs() < 1e-12,
            "{:?}",
            l[0]
        );
        assert!(
            (l[1].x + 1.0).abs() < 1e-12 && l[1].y.abs() < 1e-12,
            "{:?}",
            l[1]
        );
        assert_eq!(l[2], Point2::new(5.0, 6.0));
    }

    #[test]
    fn known_values_are_kept_and_fixed_pose_is_the_root() {
        let t = truth();
        let f = |i: usize, j: usize| {
            Factor::Between(BetweenFactor::new(i, j, t[i].between(&t[j]), i3()))
        };
        // No pose known, pose 2 fixed: it becomes the identity and the rest follow from it.
        let mut p = problem(4, 0, vec![f(0, 1), f(1, 2), f(2, 3)]);
        p.fixed[2] = true;
        initialize_missing(&mut p, &[false; 4], &[]).unwrap();
        assert_eq!(p.initial.poses[2], Pose2::identity());
        let rel = p.initial.poses[0].between(&p.initial.poses[3]);
        assert!(close(&rel, &t[0].between(&t[3])));
        // A known landmark keeps its value.
        let mut q = problem(
            1,
            1,
            vec![Factor::Point(PointFactor {
                pose: 0,
                landmark: 0,
                measurement: Point2::new(1.0, 1.0),
                information: i2(),
            })],
        );
        q.initial.landmarks[0] = Point2::new(-3.0, 4.0);
        initialize_missing(&mut q, &[false], &[true]).unwrap();
        assert_eq!(q.initial.landmarks[0], Point2::new(-3.0, 4.0));
    }

    #[test]
    fn pose_prior_anchors_root_and_separate_components() {
        let t = truth();
        let f = |i: usize, j: usize| {
            Factor::Between(BetweenFactor::new(i, j, t[i].between(&t[j]), i3()))
        };
        let pr = |pose: usize| {
            Factor::PosePrior(PosePriorFactor {
                pose,
                measurement: t[pose],
                information: i3(),
            })
        };
        // Two components {0, 1} and {2, 3}, each with a prior: every pose lands on the truth.
        let mut p = problem(4, 0, vec![f(0, 1), f(2, 3), pr(3), pr(0)]);
        initialize_missing(&mut p, &[false; 4], &[]).unwrap();
        for (a, b) in p.initial.poses.iter().zip(&t) {
            assert!(close(a, b), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn unreachable_variables_are_named() {
        let t = truth();
        let f = Factor::Between(BetweenFactor::new(0, 1, t[0].between(&t[1]), i3()));
        let mut p = problem(3, 0, vec![f.clone()]);
        let e = initialize_missing(&mut p, &[false; 3], &[]).unwrap_err();
        assert_eq!(
            e,
            InitError::UnreachablePose {
                var: Var::Pose(2),
                name: "pose 2 (id 12)".into()
            }
        );
        assert!(
            e.to_string().contains("cannot initialise pose 2 (id 12)"),
            "{e}"
        );

        let mut q = problem(2, 2, vec![f]);
        let e = initialize_missing(&mut q, &[false; 2], &[false; 2]).unwrap_err();
        assert!(e.to_string().contains("landmark 0 (id 100)"), "{e}");

        let e = initialize_missing(&mut q, &[false; 1], &[false; 2]).unwrap_err();
        assert!(matches!(
            e,
            InitError::LengthMismatch {
                what: "known_poses",
                got: 1,
                expected: 2
            }
        ));
    }

    #[test]
    fn bearing_and_range_only_landmarks() {
        use crate::factors::{BearingFactor, RangeFactor};
        let poses = [
            Pose2::new(0.0, 0.0, 0.3),
            Pose2::new(4.0, 0.0, -1.0),
            Pose2::new(0.0, 5.0, 2.0),
        ];
        let lm = [Point2::new(2.0, 3.0), Point2::new(-1.0, 1.5)];
        let mut factors = Vec::new();
        for i in 0..2 {
            factors.push(Factor::Between(BetweenFactor::new(
                i,
                i + 1,
                poses[i].between(&poses[i + 1]),
                i3(),
            )));
        }
        let one = Information::new(1, [[1.0, 0.0, 0.0], [0.0; 3], [0.0; 3]]).unwrap();
        for (i, x) in poses.iter().enumerate().take(2) {
            let (_, b) = range_bearing::predict(x, &lm[0]);
            factors.push(Factor::Bearing(BearingFactor {
                pose: i,
                landmark: 0,
                bearing: b,
                information: one,
            }));
        }
        // Ranges measured with a +0.5 offset, estimated as bias 0 (already at its true value).
        for (i, x) in poses.iter().enumerate() {
            let (r, _) = range_bearing::predict(x, &lm[1]);
            factors.push(Factor::Range(RangeFactor {
                pose: i,
                landmark: 1,
                bias: Some(0),
                scale: None,
                range: r + 0.5,
                information: one,
            }));
        }
        let mut p = problem(3, 2, factors);
        p.initial.biases = vec![0.5];
        p.initial.poses[0] = poses[0];
        initialize_missing(&mut p, &[true, false, false], &[false; 2]).unwrap();
        for (a, b) in p.initial.landmarks.iter().zip(&lm) {
            assert!(
                (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9,
                "{a:?} vs {b:?}"
            );
        }
        assert!(p.chi2(&p.initial) < 1e-15);

        // Two ranges (or one bearing) do not place a landmark.
        p.factors.truncate(5);
        let e = initialize_missing(&mut p, &[true, false, false], &[true, false]).unwrap_err();
        assert!(
            matches!(
                e,
                InitError::Underdetermined {
                    bearings: 0,
                    ranges: 1,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("landmark 1 (id 101)"), "{e}");
    }
}
