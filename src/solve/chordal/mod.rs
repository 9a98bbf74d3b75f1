//! Chordal initialisation: headings first, by a linear relaxation, then positions by one linear solve.
//!
//! Local methods started from composed odometry fail on long paths because the heading error of the
//! composition grows without bound (a Manhattan world of 10⁵ steps is many radians off). The chordal
//! relaxation (Martinec & Pajdla, CVPR 2007; Carlone, Tron, Daniilidis & Dellaert, *Initialization techniques
//! for 3D SLAM*, ICRA 2015, who found it the best of the estimators they compared) estimates every rotation at
//! once from all relative-rotation measurements, loop closures included, without any start:
//!
//! 1. **Headings.** Each heading `θᵢ` becomes a vector `rᵢ = (cos θᵢ, sin θᵢ)`, relaxed to any vector of ℝ².
//!    A relative rotation `θⱼ = θᵢ + Δθ` is the linear constraint `rⱼ − Rot(Δθ) rᵢ = 0` (the first column of
//!    `Rⱼ = Rᵢ R_Δθ`), an absolute one (prior, compass) `rᵢ = (cos θ, sin θ)`. Each is weighted by the
//!    information of its heading: for small errors `‖rⱼ − Rot(Δθ) rᵢ‖² ≈ (θⱼ − θᵢ − Δθ)²`. The weighted
//!    least-squares solution is projected back, `θᵢ = atan2(rᵢ.y, rᵢ.x)`.
//! 2. **Positions.** With the headings fixed, every translational part is linear in the pose positions: a
//!    between factor `tⱼ − tᵢ = Rᵢ t_z`, odometry `tⱼ − tᵢ = Δs (cos θᵢ, sin θᵢ)`, GPS and priors `tᵢ = p`.
//!    Each is weighted by its translational information turned into the world frame. One sparse solve gives
//!    every position.
//!
//! A graph whose every landmark has a range-bearing or point sighting is relaxed whole instead, headings,
//! positions and landmarks together ([`joint`]): its loops close through the landmarks, which the
//! rotations alone do not see. Landmarks of other graphs (range-only, bearing-only) are placed from their
//! first sightings from the new poses, as for a file without landmark vertices (the lab's
//! `GraphSLAM_initialize`). Held poses (the problem's gauge) keep their value and enter as known terms; a variable that nothing in a step constrains
//! keeps its current estimate, through a tiny pull (`1e-10` of the largest weight) towards it that also keeps
//! every system positive definite. Biases are left as they are.

pub mod joint;
mod robust;

pub use robust::{RobustRelaxation, relaxation_judges, robust_chordal_poses};

use super::SolveError;
use super::linear_system::{BlockMatrix, Cholesky};
use crate::factors::{Factor, Information, PoseHint};
use crate::geometry::{Pose2, normalize_angle};
use crate::graph::{Problem, Values};

type M2 = [[f64; 2]; 2];

const I2: M2 = [[1.0, 0.0], [0.0, 1.0]];

/// The strength of the pull towards the current estimate, relative to the largest weight.
const PULL: f64 = 1e-10;

fn rot(t: f64) -> M2 {
    let (s, c) = t.sin_cos();
    [[c, -s], [s, c]]
}

fn mul(a: &M2, b: &M2) -> M2 {
    let mut m = [[0.0; 2]; 2];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j];
        }
    }
    m
}

fn transpose(a: &M2) -> M2 {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}

fn apply(a: &M2, x: [f64; 2]) -> [f64; 2] {
    [
        a[0][0] * x[0] + a[0][1] * x[1],
        a[1][0] * x[0] + a[1][1] * x[1],
    ]
}

fn scale(a: &M2, s: f64) -> M2 {
    [[a[0][0] * s, a[0][1] * s], [a[1][0] * s, a[1][1] * s]]
}

/// `A W Aᵀ`: a weight given in the frame `A` turned into the world frame.
fn to_world(a: &M2, w: &M2) -> M2 {
    mul(&mul(a, w), &transpose(a))
}

fn xy_block(info: &Information) -> M2 {
    [
        [info.get(0, 0), info.get(0, 1)],
        [info.get(1, 0), info.get(1, 1)],
    ]
}

/// One 2-vector of a linear least-squares problem: an unknown (its index) or a known value.
#[derive(Debug, Clone, Copy)]
enum Term {
    Unknown(usize),
    Known([f64; 2]),
}

/// A weighted linear least-squares problem over 2-vectors: `Σ (Σₖ Jₖ xₖ − c)ᵀ W (Σₖ Jₖ xₖ − c)`, solved by
/// its normal equations with the engine's block Cholesky. The normal equations' blocks are collected as
/// they come (one diagonal block per unknown, a list for the rest) and summed into the pattern once.
struct LinearLeastSquares {
    current: Vec<[f64; 2]>,
    diagonal: Vec<M2>,
    off: Vec<(u32, u32, M2)>,
    rhs: Vec<[f64; 2]>,
    max_weight: f64,
}

/// The last solve's matrix, kept with its pattern: the headings' and the positions' systems of a pose graph
/// have the same one, so the second solve refills and refactors the numbers only. The matrix is stored in its
/// factor's block pattern and factorized in place ([`BlockMatrix::try_new_in_place`]: the 2 × 2 blocks'
/// own kernel), or, where the fill is large, in its fill-reducing order beside faer's factor `chol`.
#[derive(Default)]
struct Reuse {
    pairs: Vec<(u32, u32)>,
    matrix: Option<BlockMatrix>,
    chol: Option<Cholesky>,
    /// Whether `matrix` (or `chol`) holds the last system's factor.
    factored: bool,
    /// The elimination order of the unknowns for the next pattern (`None`: the matrix's own).
    order: Option<Vec<u32>>,
}

impl LinearLeastSquares {
    fn new(current: Vec<[f64; 2]>) -> Self {
        let n = current.len();
        Self {
            current,
            diagonal: vec![[[0.0; 2]; 2]; n],
            off: Vec::new(),
            rhs: vec![[0.0; 2]; n],
            max_weight: 0.0,
        }
    }

    /// Add the residual `Σₖ Jₖ xₖ − c` with weight `w`.
    fn add(&mut self, terms: &[(Term, M2)], c: [f64; 2], w: M2) {
        if !w.iter().flatten().all(|v| v.is_finite()) {
            return;
        }
        self.max_weight = self.max_weight.max(w[0][0]).max(w[1][1]);
        let mut c = c;
        for (t, j) in terms {
            if let Term::Known(x) = t {
                let jx = apply(j, *x);
                c = [c[0] - jx[0], c[1] - jx[1]];
            }
        }
        for (ta, ja) in terms {
            let Term::Unknown(a) = *ta else { continue };
            let jtw = mul(&transpose(ja), &w);
            let g = apply(&jtw, c);
            self.rhs[a] = [self.rhs[a][0] + g[0], self.rhs[a][1] + g[1]];
            for (tb, jb) in terms {
                let Term::Unknown(b) = *tb else { continue };
                let h = mul(&jtw, jb);
                if b == a {
                    let e = &mut self.diagonal[a];
                    for (r, row) in e.iter_mut().enumerate() {
                        for (col, v) in row.iter_mut().enumerate() {
                            *v += h[r][col];
                        }
                    }
                } else if b < a {
                    self.off.push((a as u32, b as u32, h));
                }
            }
        }
    }

    /// The least-squares solution, with the pull towards the current values; `reuse` carries the symbolic
    /// factorization from one solve to the next.
    fn solve(self, reuse: &mut Reuse) -> Result<Vec<[f64; 2]>, SolveError> {
        let rhs = self.factorize(reuse)?;
        solve_factored(reuse, &rhs)
    }

    /// Factorize the normal equations (with the pull towards the current values) into `reuse`, for
    /// [`solve_factored`]; returns their right-hand side.
    fn factorize(mut self, reuse: &mut Reuse) -> Result<Vec<[f64; 2]>, SolveError> {
        let n = self.current.len();
        if n == 0 {
            reuse.factored = false;
            return Ok(Vec::new());
        }
        let eps = PULL * self.max_weight.max(1.0);
        for (a, x) in self.current.iter().enumerate() {
            let e = &mut self.diagonal[a];
            e[0][0] += eps;
            e[1][1] += eps;
            self.rhs[a] = [self.rhs[a][0] + eps * x[0], self.rhs[a][1] + eps * x[1]];
        }
        let pairs: Vec<(u32, u32)> = self.off.iter().map(|&(a, b, _)| (a, b)).collect();
        // Every change of the pattern is analysed again: a robust relaxation's first steps take out
        // random false edges ([`robust`]), whose fill can be most of the factor however few they are
        // (keeping the pattern while 95 % of its entries remained made a 2·10⁴-pose world's relaxation
        // 3× slower); an analysis costs about one numeric factorization.
        if reuse.matrix.is_none() || reuse.pairs != pairs {
            reuse.matrix = None;
            reuse.chol = None;
            let dims = vec![2; n];
            let offsets: Vec<usize> = (0..n).map(|a| 2 * a).collect();
            let m = BlockMatrix::try_new_in_place_in_order(
                &dims,
                &offsets,
                pairs.iter().map(|&(a, b)| (a as usize, b as usize)),
                reuse.order.as_deref(),
            )?;
            if !m.factorizes_in_place() {
                reuse.chol = Some(Cholesky::new(&m)?);
            }
            reuse.matrix = Some(m);
            reuse.pairs = pairs;
        }
        let missing = || SolveError::LinearAlgebra("chordal: missing block".into());
        let m = reuse.matrix.as_mut().ok_or_else(missing)?;
        m.zero();
        let lift = |h: &M2| {
            let mut full = [[0.0; 3]; 3];
            for r in 0..2 {
                full[r][..2].copy_from_slice(&h[r]);
            }
            full
        };
        for (a, h) in self.diagonal.iter().enumerate() {
            m.add_block(m.diagonal_pair(a).ok_or_else(missing)?, &lift(h));
        }
        for (a, b, h) in &self.off {
            let pair = m.pair(*a as usize, *b as usize).ok_or_else(missing)?;
            m.add_block(pair, &lift(h));
        }
        drop(std::mem::take(&mut self.off));
        let not_positive = |s| {
            SolveError::LinearAlgebra(format!("chordal initialisation: pivot {s} is not positive"))
        };
        reuse.factored = false;
        match reuse.chol.as_mut() {
            None => m.factorize_in_place().map_err(not_positive)?,
            Some(chol) => chol.factorize(m).map_err(not_positive)?,
        }
        reuse.factored = true;
        Ok(self.rhs)
    }
}

/// The solution of the system last factorized into `reuse` for the right-hand side `rhs`.
fn solve_factored(reuse: &mut Reuse, rhs: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, SolveError> {
    if rhs.is_empty() {
        return Ok(Vec::new());
    }
    let m = reuse.matrix.as_ref().filter(|_| reuse.factored);
    let Some(m) = m else {
        return Err(SolveError::LinearAlgebra(
            "chordal: no factorization to solve with".into(),
        ));
    };
    let mut x: Vec<f64> = rhs.iter().flatten().copied().collect();
    match reuse.chol.as_mut() {
        None => {
            m.solve_with_factor(&mut x);
        }
        Some(chol) => chol.solve_in_place(&mut x),
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::LinearAlgebra(
            "chordal initialisation: the solution is not finite".into(),
        ));
    }
    Ok(x.chunks(2).map(|c| [c[0], c[1]]).collect())
}

/// The unknown index of each free pose (`None`: held by the gauge).
fn free_poses(problem: &Problem) -> (Vec<Option<usize>>, usize) {
    let gauge = problem.gauge();
    let mut next = 0;
    let index = gauge
        .iter()
        .map(|&held| {
            (!held).then(|| {
                next += 1;
                next - 1
            })
        })
        .collect();
    (index, next)
}

/// Step 1: every heading from the relative and absolute rotation measurements, each factor's information
/// scaled by its weight in `weights` (empty: every factor weighs 1; a factor of weight 0 is left out).
fn headings(
    problem: &Problem,
    values: &Values,
    reuse: &mut Reuse,
    weights: &[f64],
) -> Result<Vec<f64>, SolveError> {
    let (index, n) = free_poses(problem);
    let unit = |t: f64| [t.cos(), t.sin()];
    let mut current = vec![[0.0; 2]; n];
    for (i, k) in index.iter().enumerate() {
        if let Some(k) = k {
            current[*k] = unit(values.poses[i].theta);
        }
    }
    let mut ls = LinearLeastSquares::new(current);
    let term = |i: usize| match index[i] {
        Some(k) => Term::Unknown(k),
        None => Term::Known(unit(values.poses[i].theta)),
    };
    let relative = |ls: &mut LinearLeastSquares, i: usize, j: usize, d: f64, w: f64| {
        let r = rot(d);
        ls.add(
            &[(term(j), I2), (term(i), scale(&r, -1.0))],
            [0.0; 2],
            scale(&I2, w),
        );
    };
    for (k, f) in problem.factors.iter().enumerate() {
        let wk = weights.get(k).copied().unwrap_or(1.0);
        if wk == 0.0 {
            continue;
        }
        match f {
            Factor::Between(b) => relative(
                &mut ls,
                b.i,
                b.j,
                b.measurement().theta,
                wk * b.information.get(2, 2),
            ),
            Factor::Odometry(o) => relative(
                &mut ls,
                o.i,
                o.j,
                o.control.dtheta,
                wk * o.information.get(2, 2),
            ),
            Factor::Gyro(g) => relative(
                &mut ls,
                g.i,
                g.j,
                g.rate * g.dt,
                wk * g.information.get(0, 0),
            ),
            Factor::PosePrior(p) => {
                let w = scale(&I2, wk * p.information.get(2, 2));
                ls.add(&[(term(p.pose), I2)], unit(p.measurement.theta), w);
            }
            Factor::Compass(c) => {
                let w = scale(&I2, wk * c.information.get(0, 0));
                ls.add(&[(term(c.pose), I2)], unit(c.measurement), w);
            }
            _ => {}
        }
    }
    let r = ls.solve(reuse)?;
    Ok(index
        .iter()
        .enumerate()
        .map(|(i, k)| match k {
            Some(k) if r[*k][0].hypot(r[*k][1]) > 0.0 => r[*k][1].atan2(r[*k][0]),
            _ => normalize_angle(values.poses[i].theta),
        })
        .collect())
}

/// Step 2: every pose position, with the headings fixed; `weights` as for [`headings`].
fn positions(
    problem: &Problem,
    values: &Values,
    theta: &[f64],
    reuse: &mut Reuse,
    weights: &[f64],
) -> Result<Vec<Pose2>, SolveError> {
    let (index, n) = free_poses(problem);
    let mut current = vec![[0.0; 2]; n];
    for (i, k) in index.iter().enumerate() {
        if let Some(k) = k {
            current[*k] = [values.poses[i].x, values.poses[i].y];
        }
    }
    let mut ls = LinearLeastSquares::new(current);
    let pose = |i: usize| match index[i] {
        Some(k) => Term::Unknown(k),
        None => Term::Known([values.poses[i].x, values.poses[i].y]),
    };
    let minus = scale(&I2, -1.0);
    for (k, f) in problem.factors.iter().enumerate() {
        let wk = weights.get(k).copied().unwrap_or(1.0);
        if wk == 0.0 {
            continue;
        }
        match f {
            Factor::Between(b) => {
                let ri = rot(theta[b.i]);
                let a = mul(&ri, &rot(b.measurement().theta));
                let c = apply(&ri, [b.measurement().x, b.measurement().y]);
                let w = scale(&to_world(&a, &xy_block(&b.information)), wk);
                ls.add(&[(pose(b.j), I2), (pose(b.i), minus)], c, w);
            }
            Factor::Odometry(o) => {
                let c = [
                    o.control.ds * theta[o.i].cos(),
                    o.control.ds * theta[o.i].sin(),
                ];
                ls.add(
                    &[(pose(o.j), I2), (pose(o.i), minus)],
                    c,
                    scale(&xy_block(&o.information), wk),
                );
            }
            Factor::Gps(g) => {
                let c = [g.measurement.x, g.measurement.y];
                ls.add(
                    &[(pose(g.pose), I2)],
                    c,
                    scale(&xy_block(&g.information), wk),
                );
            }
            Factor::PosePrior(p) => {
                let w = scale(
                    &to_world(&rot(p.measurement.theta), &xy_block(&p.information)),
                    wk,
                );
                ls.add(&[(pose(p.pose), I2)], [p.measurement.x, p.measurement.y], w);
            }
            _ => {}
        }
    }
    let x = ls.solve(reuse)?;
    Ok(index
        .iter()
        .enumerate()
        .map(|(i, k)| match k {
            Some(k) => Pose2::new(x[*k][0], x[*k][1], theta[i]),
            None => values.poses[i],
        })
        .collect())
}

/// The chordal estimate of every pose (headings, then positions), starting from (and, where nothing
/// constrains a pose, falling back to) `values`.
pub fn chordal_poses(problem: &Problem, values: &Values) -> Result<Vec<Pose2>, SolveError> {
    problem.validate_values(values)?;
    let mut reuse = Reuse::default();
    let theta = headings(problem, values, &mut reuse, &[])?;
    positions(problem, values, &theta, &mut reuse, &[])
}

/// The chordal estimate of every pose and landmark: where every landmark has a point-giving sighting, the
/// joint relaxation ([`joint`]); otherwise [`chordal_poses`], then every landmark from its first sightings
/// from those poses (as a file without landmark vertices is initialised). Biases are kept.
pub fn chordal(problem: &Problem, values: &Values) -> Result<Values, SolveError> {
    if joint::applies(problem) {
        return joint::joint(problem, values);
    }
    let poses = chordal_poses(problem, values)?;
    place_landmarks(problem, values, poses)
}

/// [`chordal`] for a robust solve: the poses from [`robust_chordal_poses`] (each linear stage under
/// GNC-TLS, so false loop closures do not bend it), then every landmark from its first sightings. The
/// joint relaxation of a landmark graph is not made robust: such a graph gets the poses' relaxation,
/// whose loops are the pose graph's alone.
pub fn chordal_robust(
    problem: &Problem,
    values: &Values,
    robust: &super::RobustConfig,
) -> Result<Values, SolveError> {
    let poses = robust_chordal_poses(problem, values, robust)?.poses;
    place_landmarks(problem, values, poses)
}

/// `values` with `poses`, and every landmark placed from its first sightings from them.
fn place_landmarks(
    problem: &Problem,
    values: &Values,
    poses: Vec<Pose2>,
) -> Result<Values, SolveError> {
    if problem.num_landmarks() == 0 {
        return Ok(Values {
            poses,
            ..values.clone()
        });
    }
    let mut placed = Problem {
        initial: Values {
            poses,
            ..values.clone()
        },
        ..problem.clone()
    };
    let known_poses = vec![true; placed.num_poses()];
    let known_landmarks = vec![false; placed.num_landmarks()];
    crate::init::initialize_missing(&mut placed, &known_poses, &known_landmarks)
        .map_err(|e| SolveError::LinearAlgebra(format!("chordal initialisation: {e}")))?;
    Ok(placed.initial)
}

/// Where the optimizer starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitMethod {
    /// The lower-χ² of the file's estimate and the chordal one, where the problem has loop closures or
    /// landmarks the joint relaxation places, and the solve is plain least squares; the file's estimate
    /// otherwise ([`auto_estimate`]).
    #[default]
    Auto,
    /// The estimate the file gives (its vertex lines; without them, the reader's spanning tree).
    File,
    /// Every pose composed again along a breadth-first spanning tree of the relative-pose factors from the
    /// gauge, landmarks from their first sightings.
    SpanningTree,
    /// [`chordal`]: headings by the chordal relaxation over every relative rotation (and, with landmarks,
    /// every sighting), then positions and landmarks.
    Chordal,
    /// Dead reckoning: every pose composed along the relative-pose factors between consecutive poses only
    /// (odometry, controls, `i → i+1` edges), from the gauge; loop closures are not used. Landmarks from
    /// their first sightings.
    Odometry,
}

impl InitMethod {
    /// Every method, `auto` first.
    pub const ALL: [InitMethod; 5] = [
        InitMethod::Auto,
        InitMethod::File,
        InitMethod::SpanningTree,
        InitMethod::Chordal,
        InitMethod::Odometry,
    ];
    /// The method's name as `--init` takes it and reports print it.
    pub fn name(&self) -> &'static str {
        match self {
            InitMethod::Auto => "auto",
            InitMethod::File => "file",
            InitMethod::SpanningTree => "spanning-tree",
            InitMethod::Chordal => "chordal",
            InitMethod::Odometry => "odometry",
        }
    }
    /// The method with this [`InitMethod::name`]; `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// `--init auto`: the start a plain solve of `problem` should take, and which it is. With loop closures
/// (relative poses between non-consecutive poses) the chordal estimate is computed and kept when its χ² is
/// below the file's: measured on M3500, intel and city10000 it starts at χ² 176, 383 and 607 against the
/// file's 2.6e6, 1.8e6 and 6.5e8, and reaches the same optimum in 3 iterations instead of 5–7; on a
/// 10⁵-pose Manhattan world it reaches the optimum where the file's odometry start stays in a local minimum
/// (docs/BENCHMARKS.md). A file that holds a good estimate (an earlier solve) keeps it. Landmarks close
/// loops too: where the joint relaxation places every landmark ([`joint::applies`]) it is computed and
/// compared the same way (Victoria Park: χ² 6 611 against the file's 1.3·10⁸, and the optimum at 6 184
/// where the file's start stops at 503 458; UTIAS: 7 983 where the file's stops at 316 887). Without loop
/// closures or such landmarks the chordal estimate is the composed odometry, and under a robust kernel (`robust`) the file's
/// estimate is kept: the relaxation weighs every loop closure fully, so false ones bend it (measured: with
/// 10–50 % false closures `--robust auto` from the chordal start rejects hundreds of true closures).
pub fn auto_estimate(problem: &Problem, robust: bool) -> Result<(InitMethod, Values), SolveError> {
    let loops = problem
        .factors
        .iter()
        .any(|f| matches!(f.pose_hint(), PoseHint::Link(i, j) if i.abs_diff(j) != 1));
    if robust || !(loops || joint::applies(problem)) {
        return Ok((InitMethod::File, problem.initial.clone()));
    }
    // A relaxation that cannot be computed (nothing relative to relax) leaves the file's estimate.
    let Ok(relaxed) = chordal(problem, &problem.initial) else {
        return Ok((InitMethod::File, problem.initial.clone()));
    };
    if problem.chi2(&relaxed) < problem.chi2(&problem.initial) {
        Ok((InitMethod::Chordal, relaxed))
    } else {
        Ok((InitMethod::File, problem.initial.clone()))
    }
}

/// The initial estimate `method` gives for `problem` (`Auto` as for a plain solve).
pub fn initial_estimate(problem: &Problem, method: InitMethod) -> Result<Values, SolveError> {
    match method {
        InitMethod::Auto => auto_estimate(problem, false).map(|(_, v)| v),
        InitMethod::File => Ok(problem.initial.clone()),
        InitMethod::Chordal => chordal(problem, &problem.initial),
        InitMethod::Odometry => {
            // The spanning tree over the consecutive links alone, then the landmarks from every factor.
            let consecutive = |f: &Factor| match f.pose_hint() {
                PoseHint::Link(i, j) => i.abs_diff(j) == 1,
                PoseHint::Prior(..) => true,
                PoseHint::None => false,
            };
            let mut chain = Problem {
                factors: problem
                    .factors
                    .iter()
                    .filter(|f| consecutive(f))
                    .cloned()
                    .collect(),
                ..problem.clone()
            };
            let known_landmarks = vec![true; problem.num_landmarks()];
            crate::init::initialize_missing(&mut chain, &problem.gauge(), &known_landmarks)
                .map_err(|e| SolveError::LinearAlgebra(format!("odometry initialisation: {e}")))?;
            let mut placed = Problem {
                initial: Values {
                    poses: chain.initial.poses,
                    ..problem.initial.clone()
                },
                ..problem.clone()
            };
            let known_poses = vec![true; problem.num_poses()];
            let known_landmarks = vec![false; problem.num_landmarks()];
            crate::init::initialize_missing(&mut placed, &known_poses, &known_landmarks)
                .map_err(|e| SolveError::LinearAlgebra(format!("odometry initialisation: {e}")))?;
            Ok(placed.initial)
        }
        InitMethod::SpanningTree => {
            let mut placed = problem.clone();
            let known_poses = problem.gauge();
            let known_landmarks = vec![false; problem.num_landmarks()];
            crate::init::initialize_missing(&mut placed, &known_poses, &known_landmarks).map_err(
                |e| SolveError::LinearAlgebra(format!("spanning-tree initialisation: {e}")),
            )?;
            Ok(placed.initial)
        }
    }
}

#[cfg(test)]
mod tests;
