//! Checks that keep a result honest: structure before solving (every part anchored, no part free to turn
//! about a single landmark), finiteness at every step, and the rank of the undamped system at the end
//! unless the structure proves it ([`Rigidity`]).
//!
//! A damped method (Levenberg-Marquardt, dogleg's short steps) converges on a rank-deficient problem to one
//! of infinitely many answers and calls it converged; a coordinate or information near the limits of double
//! precision makes χ² or `Ω` overflow. Both are errors here, naming the variable or factor, and numerical
//! breakdown is told apart from a missing constraint.

use super::RobustConfig;
use super::SolveError;
use super::driver::Linearization;
use super::linear_system::LinearSystem;
use crate::factors::{Factor, FactorKind, RobustKernel, Var};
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

/// Factor kinds whose rigidity the structural test below understands: pose-pose links fix the relative pose,
/// a point or range-bearing sighting fixes a landmark in the pose's frame, priors fix a pose or a landmark.
const RIGID_KINDS: [FactorKind; 6] = [
    FactorKind::Between,
    FactorKind::Odometry,
    FactorKind::Point,
    FactorKind::RangeBearing,
    FactorKind::PosePrior,
    FactorKind::LandmarkPrior,
];

/// What the structural test proves about the rank of the undamped `Ω`.
#[derive(Debug, Clone, PartialEq)]
pub enum Rigidity {
    /// Every pose is tied to a held pose or a pose prior through pose-pose links, and every landmark to a
    /// pose by a point or range-bearing sighting or to a prior, with plain least squares. Each such link's
    /// Jacobian in the variable it ties is invertible at every estimate (a rotation; for range-bearing a
    /// rotation scaled by the range), and every information matrix is positive definite, so `Ω` has full
    /// rank wherever it is finite and the listed range-bearing factors see their landmark at a range above
    /// zero. The numerical check is then redundant.
    Proven { range_bearing: Vec<usize> },
    /// The structure does not settle it (other factor kinds, biases, robust kernels, or a part fixed only
    /// through two landmarks, which fails when they coincide): the numerical check must run.
    Unproven,
}

impl Rigidity {
    /// With robust kernels a factor's weight can fall to (near) zero, so the structure no longer proves rank.
    pub fn under(self, robust: &RobustConfig) -> Self {
        let reweighted = robust
            .rules
            .iter()
            .any(|(_, k)| !matches!(k, RobustKernel::None));
        if reweighted { Rigidity::Unproven } else { self }
    }

    /// Whether the proof holds at `values`: every listed range-bearing sighting has a bearing (range clearly
    /// above zero, relative to the coordinates' size).
    pub fn holds_at(&self, problem: &Problem, values: &Values) -> bool {
        let Rigidity::Proven { range_bearing } = self else {
            return false;
        };
        range_bearing.iter().all(|&k| {
            let Factor::RangeBearing(f) = &problem.factors[k] else {
                return false;
            };
            let (x, m) = (&values.poses[f.pose], &values.landmarks[f.landmark]);
            let size = 1f64
                .max(x.x.abs())
                .max(x.y.abs())
                .max(m.x.abs())
                .max(m.y.abs());
            (m.x - x.x).hypot(m.y - x.y) > 1e-9 * size
        })
    }
}

/// Parts of the map joined to the rest only through one landmark can turn about it: nothing in the
/// measurements fixes that rotation, so the system is singular, and a damped method would hide it.
///
/// Poses linked by pose-pose factors form rigid *clusters*. Clusters holding a held pose or a pose prior, and
/// landmarks with a prior, are fixed; a cluster that sights two fixed landmarks becomes fixed, and so do the
/// landmarks it sights; repeated until nothing changes. A cluster left over sights at most one fixed
/// landmark. Problems with other kinds (GPS, compass, ranges, bearings, biases) are left to the numerical
/// check at the end, as the test cannot tell what those fix. When every cluster is fixed by its own anchor
/// the rank is proven ([`Rigidity::Proven`]).
pub fn check_rotation_freedom(problem: &Problem, fixed: &[bool]) -> Result<Rigidity, SolveError> {
    if !problem.initial.biases.is_empty()
        || problem
            .factors
            .iter()
            .any(|f| !RIGID_KINDS.contains(&f.kind()))
    {
        return Ok(Rigidity::Unproven);
    }
    let (np, nl) = (problem.num_poses(), problem.num_landmarks());
    let mut parent: Vec<usize> = (0..np).collect();
    let mut sightings = Vec::new();
    let mut known = vec![false; nl];
    let mut covered = vec![false; nl];
    let mut range_bearing = Vec::new();
    let mut rigid = vec![false; np];
    for (i, &f) in fixed.iter().enumerate() {
        rigid[i] |= f;
    }
    for (k, f) in problem.factors.iter().enumerate() {
        match (f.kind(), &f.vars()[..]) {
            (_, &[Var::Pose(a), Var::Pose(b)]) => {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
            (kind, &[Var::Pose(p), Var::Landmark(m)]) => {
                sightings.push((p, m));
                covered[m] = true;
                if kind == FactorKind::RangeBearing {
                    range_bearing.push(k);
                }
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
        return Ok(Rigidity::Proven { range_bearing });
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
    Ok(Rigidity::Unproven)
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
    robust: &RobustConfig,
    chi2: f64,
    when: &str,
) -> Result<(), SolveError> {
    if chi2.is_finite() {
        return Ok(());
    }
    let k = problem
        .factors
        .iter()
        .position(|f| !robust.kernel(f.kind()).rho(f.chi2(values)).0.is_finite());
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

/// `Ω` and `b` must be finite after a linearization; otherwise the error names the first factor whose
/// residual, Jacobian or `JᵀWJ` is not (or, when only the sum overflows, the variable where it does).
pub fn finite_linearization(lin: &Linearization, values: &Values) -> Result<(), SolveError> {
    let sys = &lin.sys;
    if sys.b.iter().chain(&sys.omega.values).all(|v| v.is_finite()) {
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
            .m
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
        let m = problem.factors[k].information().m;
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
/// as full rank. A well-posed graph's amplification grows with its size and conditioning but stays orders
/// of magnitude below this; a free direction gives the reciprocal of the rounding error, above it (docs/
/// has the figures measured on the data sets).
const MAX_AMPLIFICATION: f64 = 1e12;

/// The numerical rank check: factorize the undamped `Ω` of the last linearization (damping can hide a free
/// direction, and a singular `Ω` can round to a tiny positive pivot), then test it as
/// [`rank_of_factorization`] does. Costs one factorization and one solve.
pub fn undamped_rank(lin: &mut Linearization) -> Result<(), SolveError> {
    let (sys, problem) = (&lin.sys, lin.problem);
    lin.solver
        .factorize(sys, problem)
        .map_err(|e| diagnose(sys, problem, e))?;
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
    let err = SolveError::Singular {
        variable: problem.describe(var),
        coordinate,
    };
    Err(diagnose(sys, problem, err))
}
