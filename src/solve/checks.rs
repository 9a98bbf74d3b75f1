//! Checks that keep a result honest: structure before solving (every part anchored, no part free to turn
//! about a single landmark), finiteness at every step, and the rank of the undamped system at the end
//! unless the structure proves it ([`rank_proven`]).
//!
//! A damped method (Levenberg-Marquardt, dogleg's short steps) converges on a rank-deficient problem to one
//! of infinitely many answers and calls it converged; a coordinate or information near the limits of double
//! precision makes χ² or `Ω` overflow. Both are errors here, naming the variable or factor, and numerical
//! breakdown is told apart from a missing constraint.

use super::SolveError;
use super::driver::Linearization;
use super::linear_system::LinearSystem;
use super::robust::{self, FactorWeights, RobustConfig};
use crate::factors::{BetweenFactor, Factor, FactorKind, OdometryFactor, Var};
use crate::graph::{Problem, Values};

/// Every variable must be linked, through factors, to a held pose or to a factor on one variable (a prior, a
/// GPS fix, …): otherwise its part of the graph can move freely and the system is singular. Levenberg-Marquardt
/// would hide that behind its damping, so it is checked here, for every optimizer, by a union-find over factors.
pub fn check_anchored(problem: &Problem, fixed: &[bool]) -> Result<(), SolveError> {
    let (np, nl) = (problem.num_poses(), problem.num_landmarks());
    let n = np + nl + problem.initial.biases.len();
    let index = |v: Var| match v {
        Var::Pose(i) => i,
        Var::Landmark(j) => np + j,
        Var::Bias(k) => np + nl + k,
    };
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut anchored = vec![false; n];
    for (i, &f) in fixed.iter().enumerate() {
        anchored[i] |= f;
    }
    for f in &problem.factors {
        let vars = f.vars();
        if vars.len() == 1 {
            anchored[index(vars[0])] = true;
        }
        for w in vars.windows(2) {
            let (a, b) = (
                find(&mut parent, index(w[0])),
                find(&mut parent, index(w[1])),
            );
            parent[a] = b;
        }
    }
    let mut root_anchored = vec![false; n];
    for x in 0..n {
        if anchored[x] {
            let r = find(&mut parent, x);
            root_anchored[r] = true;
        }
    }
    // Biases are offsets of sensors, anchored by the measurements they enter; only poses and landmarks count.
    let mut first_free: Option<usize> = None;
    let mut count = 0;
    for x in 0..np + nl {
        let r = find(&mut parent, x);
        if !root_anchored[r] {
            let first = *first_free.get_or_insert(x);
            if find(&mut parent, first) == r {
                count += 1;
            }
        }
    }
    match first_free {
        None => Ok(()),
        Some(x) => {
            let var = if x < np {
                Var::Pose(x)
            } else {
                Var::Landmark(x - np)
            };
            Err(SolveError::Unanchored {
                variable: problem.describe(var),
                others: count - 1,
            })
        }
    }
}

/// Union-find root with path halving.
fn find(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}

/// Factor kinds whose rigidity [`check_rotation_freedom`] understands: pose-pose links fix the relative
/// pose, a point or range-bearing sighting fixes a landmark in the pose's frame, priors fix a pose or a
/// landmark.
const RIGID_KINDS: [FactorKind; 6] = [
    FactorKind::Between,
    FactorKind::Odometry,
    FactorKind::Point,
    FactorKind::RangeBearing,
    FactorKind::PosePrior,
    FactorKind::LandmarkPrior,
];

/// Whether the structure proves that the undamped `Ω` linearized at `values` has full rank, so the numerical
/// check is redundant. `Ω = Σ JᵀWJ` is a sum of positive semi-definite terms, so a subset of the factors
/// that gives full rank proves it for all of them; the subset used here:
///
/// - Between and odometry factors with a robust weight `ρ'` above zero at `values` join poses into rigid
///   *clusters*: each one's Jacobian in its second pose is invertible, so a spanning tree leaves a cluster
///   only the three degrees of freedom of a rigid motion. A kernel scales `Ω` by `ρ'`, so the rank is the
///   same for every weight above zero; a weight of exactly zero (Tukey beyond its threshold) drops the factor.
/// - A cluster is anchored by a held pose or a pose prior; by a compass (heading) with a GPS fix (position);
///   or by two GPS fixes at distinct positions (position and, through the baseline, heading).
/// - A landmark is fixed by a prior, a point sighting, or a range-bearing sighting at a range above zero
///   (whose Jacobian in the landmark is then invertible), once every cluster is anchored.
///
/// Anything else (biases, a landmark seen only by range or bearing, a cluster held only through landmarks,
/// which fails when they coincide) is not decided here: the numerical check runs. Gyro, range and bearing
/// factors, and factors beyond those needed, can only add rank.
pub fn rank_proven(
    problem: &Problem,
    fixed: &[bool],
    values: &Values,
    robust: &RobustConfig,
    weights: &FactorWeights,
) -> bool {
    if !problem.initial.biases.is_empty() {
        return false;
    }
    let np = problem.num_poses();
    // Plain least squares weighs 1 everywhere: no χ² to evaluate.
    let plain = robust.rules.is_empty() && weights.gnc.is_empty() && weights.warm.is_none();
    let weighs = |k: usize, f: &Factor| {
        plain || robust::term(robust, weights, k, f, f.chi2(values)).w_h > 0.0
    };
    let mut parent: Vec<usize> = (0..np).collect();
    let mut anchors = Vec::new();
    let weighing = problem
        .factors
        .iter()
        .enumerate()
        .filter(|(k, f)| weighs(*k, f));
    for (_, f) in weighing {
        match f {
            Factor::Between(BetweenFactor { i, j, .. })
            | Factor::Odometry(OdometryFactor { i, j, .. }) => {
                let (ra, rb) = (find(&mut parent, *i), find(&mut parent, *j));
                parent[ra] = rb;
            }
            Factor::PosePrior(g) => anchors.push((g.pose, Anchor::Held)),
            Factor::Compass(g) => anchors.push((g.pose, Anchor::Heading)),
            Factor::Gps(g) => anchors.push((g.pose, Anchor::Position)),
            _ => {}
        }
    }
    anchors.extend((0..np).filter(|&p| fixed[p]).map(|p| (p, Anchor::Held)));
    let mut clusters = vec![ClusterAnchor::default(); np];
    for (p, anchor) in anchors {
        let r = find(&mut parent, p);
        clusters[r].add(anchor, &values.poses[p]);
    }
    if !(0..np).all(|p| clusters[find(&mut parent, p)].anchored()) {
        return false;
    }
    landmarks_fixed(problem, values, &weighs)
}

/// Every landmark has a weighed prior, point sighting, or range-bearing sighting at a range above zero.
fn landmarks_fixed(
    problem: &Problem,
    values: &Values,
    weighs: &dyn Fn(usize, &Factor) -> bool,
) -> bool {
    let mut fixed = vec![false; problem.num_landmarks()];
    let weighing = problem
        .factors
        .iter()
        .enumerate()
        .filter(|(k, f)| weighs(*k, f));
    for (_, f) in weighing {
        match f {
            Factor::LandmarkPrior(g) => fixed[g.landmark] = true,
            Factor::Point(g) => fixed[g.landmark] = true,
            Factor::RangeBearing(g) => {
                let (x, m) = (&values.poses[g.pose], &values.landmarks[g.landmark]);
                fixed[g.landmark] |= apart((x.x, x.y), (m.x, m.y), 1e-9);
            }
            _ => {}
        }
    }
    fixed.iter().all(|&f| f)
}

/// Whether two points are apart by more than `rel` times the size of their coordinates (at least 1).
fn apart(a: (f64, f64), b: (f64, f64), rel: f64) -> bool {
    let size = 1f64
        .max(a.0.abs())
        .max(a.1.abs())
        .max(b.0.abs())
        .max(b.1.abs());
    (a.0 - b.0).hypot(a.1 - b.1) > rel * size
}

/// What a single-pose factor fixes of its cluster's rigid motion.
#[derive(Clone, Copy)]
enum Anchor {
    Held,
    Heading,
    Position,
}

/// The anchors a cluster has collected so far.
#[derive(Clone, Default)]
struct ClusterAnchor {
    held: bool,
    heading: bool,
    gps: Option<(f64, f64)>,
    baseline: bool,
}

impl ClusterAnchor {
    fn add(&mut self, anchor: Anchor, at: &crate::geometry::Pose2) {
        match anchor {
            Anchor::Held => self.held = true,
            Anchor::Heading => self.heading = true,
            // GPS fixes a pose's position; a second one at a distinct position fixes the heading too.
            Anchor::Position => match self.gps {
                None => self.gps = Some((at.x, at.y)),
                Some(first) => self.baseline |= apart(first, (at.x, at.y), 1e-6),
            },
        }
    }

    fn anchored(&self) -> bool {
        self.held || self.baseline || (self.heading && self.gps.is_some())
    }
}

/// Parts of the map joined to the rest only through one landmark can turn about it: nothing in the
/// measurements fixes that rotation, so the system is singular, and a damped method would hide it.
///
/// Poses linked by pose-pose factors form rigid *clusters*. Clusters holding a held pose or a pose prior, and
/// landmarks with a prior, are fixed; a cluster that sights two fixed landmarks becomes fixed, and so do the
/// landmarks it sights; repeated until nothing changes. A cluster left over sights at most one fixed
/// landmark. Problems with other kinds (GPS, compass, ranges, bearings, biases) are left to the checks at
/// the end ([`rank_proven`], then the numerical one), as this test cannot tell what those fix.
pub fn check_rotation_freedom(problem: &Problem, fixed: &[bool]) -> Result<(), SolveError> {
    if !problem.initial.biases.is_empty()
        || problem
            .factors
            .iter()
            .any(|f| !RIGID_KINDS.contains(&f.kind()))
    {
        return Ok(());
    }
    let (np, nl) = (problem.num_poses(), problem.num_landmarks());
    let mut parent: Vec<usize> = (0..np).collect();
    let mut sightings = Vec::new();
    let mut known = vec![false; nl];
    let mut covered = vec![false; nl];
    let mut rigid = vec![false; np];
    for (i, &f) in fixed.iter().enumerate() {
        rigid[i] |= f;
    }
    for f in &problem.factors {
        match (f.kind(), &f.vars()[..]) {
            (_, &[Var::Pose(a), Var::Pose(b)]) => {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
            (_, &[Var::Pose(p), Var::Landmark(m)]) => {
                sightings.push((p, m));
                covered[m] = true;
            }
            (_, &[Var::Pose(p)]) => rigid[p] = true,
            (_, &[Var::Landmark(m)]) => (known[m], covered[m]) = (true, true),
            _ => {}
        }
    }
    let mut cluster_rigid = vec![false; np];
    for p in 0..np {
        if rigid[p] {
            let r = find(&mut parent, p);
            cluster_rigid[r] = true;
        }
    }
    let anchored_alone = (0..np).all(|p| cluster_rigid[find(&mut parent, p)]);
    if anchored_alone && covered.iter().all(|&c| c) {
        return Ok(());
    }
    let sightings: Vec<(usize, usize)> = sightings
        .into_iter()
        .map(|(p, m)| (find(&mut parent, p), m))
        .collect();
    let pivot = spread_rigidity(&sightings, &mut cluster_rigid, &mut known, np);
    for p in 0..np {
        let r = find(&mut parent, p);
        if !cluster_rigid[r] {
            let others = (0..np)
                .filter(|&q| q != p && find(&mut parent, q) == r)
                .count();
            let around = pivot[r].map_or_else(
                || "the landmarks it shares with the rest of the map".to_string(),
                |m| problem.describe(Var::Landmark(m)),
            );
            return Err(SolveError::FreeRotation {
                variable: problem.describe(Var::Pose(p)),
                others,
                pivot: around,
            });
        }
    }
    Ok(())
}

/// The fixed-point spread of [`check_rotation_freedom`] over `(cluster, landmark)` sightings. Returns, for each
/// cluster left free, one fixed landmark it sights (the pivot it can turn about), if any.
fn spread_rigidity(
    sightings: &[(usize, usize)],
    cluster_rigid: &mut [bool],
    known: &mut [bool],
    np: usize,
) -> Vec<Option<usize>> {
    let mut by_landmark: Vec<Vec<usize>> = vec![Vec::new(); known.len()];
    let mut by_cluster: Vec<Vec<usize>> = vec![Vec::new(); np];
    for &(c, m) in sightings {
        by_landmark[m].push(c);
        by_cluster[c].push(m);
    }
    let mut seen: Vec<Vec<usize>> = vec![Vec::new(); np];
    let mut queue: Vec<usize> = (0..known.len()).filter(|&m| known[m]).collect();
    for c in 0..np {
        if cluster_rigid[c] {
            queue.extend(by_cluster[c].iter().copied());
        }
    }
    let mut done = vec![false; known.len()];
    while let Some(m) = queue.pop() {
        if std::mem::replace(&mut done[m], true) {
            continue;
        }
        known[m] = true;
        for &c in &by_landmark[m] {
            if cluster_rigid[c] || seen[c].contains(&m) {
                continue;
            }
            seen[c].push(m);
            if seen[c].len() >= 2 {
                cluster_rigid[c] = true;
                queue.extend(by_cluster[c].iter().copied());
            }
        }
    }
    seen.iter().map(|s| s.first().copied()).collect()
}

/// `chi2` (the robust χ² of `values`) must be finite; otherwise the error names the first factor whose term
/// is not.
pub fn finite_chi2(
    problem: &Problem,
    values: &Values,
    (robust, weights): (&RobustConfig, &FactorWeights),
    chi2: f64,
    when: &str,
) -> Result<(), SolveError> {
    if chi2.is_finite() {
        return Ok(());
    }
    let k = (0..problem.factors.len())
        .find(|&k| !robust::factor_cost(problem, robust, weights, k, values).is_finite());
    Err(non_finite(problem, "chi2", k, when))
}

fn non_finite(problem: &Problem, quantity: &str, factor: Option<usize>, when: &str) -> SolveError {
    SolveError::NonFinite {
        quantity: quantity.to_string(),
        place: factor.map_or_else(
            || "the sum over all factors".to_string(),
            |k| problem.describe_factor(k),
        ),
        when: when.to_string(),
    }
}

/// Whether every entry is finite. `v · 0` is 0 for a finite `v` and NaN otherwise, so the sum of those
/// products is NaN exactly when an entry is not: summed in eight lanes without a branch, it vectorizes, where
/// a short-circuiting scan does not (once per linearization, over every entry of `Ω`).
pub fn all_finite(s: &[f64]) -> bool {
    let mut lanes = [0.0f64; 8];
    let mut chunks = s.chunks_exact(8);
    for c in &mut chunks {
        for (acc, v) in lanes.iter_mut().zip(c) {
            *acc += v * 0.0;
        }
    }
    let total = chunks.remainder().iter().map(|v| v * 0.0).sum::<f64>() + lanes.iter().sum::<f64>();
    total == 0.0
}

/// `Ω` and `b` must be finite after a linearization; otherwise the error names the first factor whose
/// residual, Jacobian or `JᵀWJ` is not (or, when only the sum overflows, the variable where it does).
pub fn finite_linearization(lin: &Linearization, values: &Values) -> Result<(), SolveError> {
    let sys = &lin.sys;
    if all_finite(&sys.b) && all_finite(&sys.omega.values) {
        return Ok(());
    }
    let big = |f: &crate::factors::Factor| {
        let l = f.linearize(values);
        let jmax = l
            .jac
            .iter()
            .flatten()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let wmax = f
            .information()
            .m()
            .iter()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let s = f.information().mahalanobis2(&l.e);
        !(jmax * jmax * wmax).is_finite() || !s.is_finite() || !(jmax * wmax).is_finite()
    };
    let when = "in the linearization";
    if let Some(k) = lin.problem.factors.iter().position(big) {
        return Err(non_finite(
            lin.problem,
            "Jacobian or information",
            Some(k),
            when,
        ));
    }
    let s = sys.b.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(SolveError::NonFinite {
        quantity: "gradient".into(),
        place: lin.problem.describe(sys.layout.variable_of_scalar(s).0),
        when: when.into(),
    })
}

/// A proposed step must be finite; otherwise the error names the first variable where it is not.
pub fn finite_step(lin: &Linearization, delta: &[f64], iteration: usize) -> Result<(), SolveError> {
    match delta.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(s) => Err(SolveError::NonFinite {
            quantity: "step".into(),
            place: lin.problem.describe(lin.sys.layout.variable_of_scalar(s).0),
            when: format!("in iteration {iteration}"),
        }),
    }
}

/// A landmark this much nearer the sensor than its measured range (relative), or within this many metres of
/// a range-0 or bearing sighting's pose, is "on top of" it: the bearing's Jacobian `1/q` has blown up.
const ON_TOP: f64 = 1e-4;

/// A singular diagonal block of a variable that a sighting ties to a landmark sitting on its pose is the
/// degenerate geometry's doing ([`SolveError::Degenerate`]); any other error is returned as it is.
pub fn degenerate_sighting(problem: &Problem, values: &Values, err: SolveError) -> SolveError {
    let SolveError::Singular {
        variable,
        coordinate,
    } = err
    else {
        return err;
    };
    let degenerate = problem.factors.iter().enumerate().find_map(|(k, f)| {
        let (pose, landmark, range) = match f {
            Factor::RangeBearing(g) => (g.pose, g.landmark, g.range),
            Factor::Range(g) => (g.pose, g.landmark, g.range),
            Factor::Bearing(g) => (g.pose, g.landmark, f64::NAN),
            _ => return None,
        };
        let involved = [Var::Pose(pose), Var::Landmark(landmark)]
            .iter()
            .any(|&v| problem.describe(v) == variable);
        let (x, m) = (values.poses.get(pose)?, values.landmarks.get(landmark)?);
        let d = (m.x - x.x).hypot(m.y - x.y);
        let near = if range > 0.0 { ON_TOP * range } else { ON_TOP };
        (involved && d <= near).then_some((k, d, range))
    });
    match degenerate {
        Some((k, distance, range)) => SolveError::Degenerate {
            factor: problem.describe_factor(k),
            variable,
            coordinate,
            distance,
            range,
        },
        None => SolveError::Singular {
            variable,
            coordinate,
        },
    }
}

/// Orders of magnitude spanned by `Ω`'s positive diagonal beyond which a failed pivot is rounding, not a
/// missing constraint: double precision keeps about 16 digits.
const SCALE_ORDERS: f64 = 14.0;

/// A failed pivot on a badly scaled `Ω` is numerical breakdown, not rank deficiency: say which.
pub fn diagnose(sys: &LinearSystem, problem: &Problem, err: SolveError) -> SolveError {
    let SolveError::Singular {
        variable,
        coordinate,
    } = err
    else {
        return err;
    };
    if !sys.omega.represents_matrix() {
        // A factorization in place failed part way: the caller linearizes again and asks once more.
        return SolveError::Singular {
            variable,
            coordinate,
        };
    }
    let d = sys.omega.diagonal();
    let (mut lo, mut hi, mut at) = (f64::INFINITY, 0.0f64, 0);
    for (i, &v) in d.iter().enumerate() {
        if v > 0.0 {
            lo = lo.min(v);
        }
        if v > hi || v.is_nan() {
            (hi, at) = (v, i);
        }
    }
    let orders = (hi / lo).log10();
    if hi.is_finite() && orders < SCALE_ORDERS {
        return SolveError::Singular {
            variable,
            coordinate,
        };
    }
    let info_max = |k: usize| {
        let m = problem.factors[k].information().m();
        m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()))
    };
    let heaviest = (0..problem.factors.len()).max_by(|&a, &b| info_max(a).total_cmp(&info_max(b)));
    SolveError::BadlyScaled {
        variable,
        coordinate,
        orders: if orders.is_finite() {
            orders.round() as u32
        } else {
            308
        },
        largest: problem.describe(sys.layout.variable_of_scalar(at).0),
        heaviest: heaviest.map_or_else(String::new, |k| {
            format!(
                "{} (largest information {:.3e})",
                problem.describe_factor(k),
                info_max(k)
            )
        }),
    }
}

/// Largest amplification `‖D^½ Ω⁻¹ D^½ r‖∞ / ‖r‖∞` of the Jacobi-scaled undamped system that still counts
/// as full rank. A free direction gives about the reciprocal of the rounding error (of order 10¹⁶, a few
/// times 10¹⁵ at the least); a chain of N poses has a bending mode whose amplification grows about as N³ and
/// stays below this up to about 10⁵ poses. Between the two, double precision cannot tell "free" from "very
/// weakly constrained", and the message says so; the structural proof ([`rank_proven`]) spares most
/// large problems the question.
const MAX_AMPLIFICATION: f64 = 1e15;

/// The numerical rank check: factorize the undamped `Ω` of the last linearization (damping can hide a free
/// direction, and a singular `Ω` can round to a tiny positive pivot), then test it as
/// [`rank_of_factorization`] does. Costs one factorization and one solve.
pub fn undamped_rank(lin: &mut Linearization) -> Result<(), SolveError> {
    let problem = lin.problem;
    lin.solver
        .factorize(&mut lin.sys, problem)
        .map_err(|e| diagnose(&lin.sys, problem, e))?;
    rank_of_factorization(lin)
}

/// With the linear solver holding the factorization of the undamped `Ω` in `lin.sys`: solve the
/// Jacobi-scaled system for a fixed right-hand side. A free direction shows as a huge solution; its largest
/// entry names the variable. Costs one solve.
pub fn rank_of_factorization(lin: &mut Linearization) -> Result<(), SolveError> {
    let (sys, problem) = (&lin.sys, lin.problem);
    let sqrt_d: Vec<f64> = sys.omega.diagonal().iter().map(|d| d.sqrt()).collect();
    let r: Vec<f64> = (0..sys.layout.n)
        .map(|i| (1.7 * i as f64 + 0.3).sin())
        .collect();
    let rhs: Vec<f64> = r.iter().zip(&sqrt_d).map(|(r, s)| r * s).collect();
    let x = lin.solver.solve(sys, &rhs);
    let r_max = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (mut y_max, mut at) = (0.0f64, 0);
    for (i, (x, s)) in x.iter().zip(&sqrt_d).enumerate() {
        let y = (x * s).abs();
        if y > y_max || y.is_nan() {
            (y_max, at) = (y, i);
        }
    }
    if y_max <= MAX_AMPLIFICATION * r_max {
        return Ok(());
    }
    let (var, coordinate) = sys.layout.variable_of_scalar(at);
    let variable = problem.describe(var);
    let err = SolveError::Singular {
        variable: variable.clone(),
        coordinate,
    };
    Err(match diagnose(sys, problem, err) {
        SolveError::Singular { .. } => SolveError::WeaklyConstrained {
            variable,
            coordinate,
            amplification: y_max / r_max,
        },
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_finds_a_nan_or_an_infinity_anywhere() {
        let clean: Vec<f64> = (0..37).map(|i| (i as f64 - 18.0) * 1e300).collect();
        assert!(all_finite(&clean) && all_finite(&[]) && all_finite(&[-0.0, f64::MAX]));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            // In the eight lanes and in the remainder.
            for at in [0, 7, 8, 31, 32, 36] {
                let mut v = clean.clone();
                v[at] = bad;
                assert!(!all_finite(&v), "{bad} at {at}");
            }
        }
    }
}
