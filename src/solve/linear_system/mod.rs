//! The information form `(Ω, ξ)` of the linearized problem, block-sparse, with a fill-reducing ordering and
//! symbolic Cholesky computed once per problem.
//!
//! Free variables are numbered into *blocks* (3 scalars for a pose, 1 for a sensor bias, 2 for a landmark;
//! poses first, then biases, then landmarks); held poses (the gauge) are not unknowns. `Ω` is stored as the lower triangle of a scalar CSC
//! matrix whose pattern is fixed by the factors: each factor adds `JᵀWJ` to the blocks of the variables it
//! touches and `JᵀWe` to `b`, where `W = ρ'(eᵀΩe)·Ω` is its (robustly reweighted) information. `ξ = −b`.
//!
//! Every block pair's position in the value array is precomputed, so refilling `Ω` is a scatter with no
//! search; faer's supernodal or simplicial Cholesky ([`super::cholesky`]) then refactors the numbers only.
//! The solver's own system ([`LinearSystem::in_place`]) is stored in its factor's block pattern instead and,
//! where faer would pick its simplicial kernel, factorized in place ([`super::in_place`]): `Ω` and `L` are
//! one array. `Ω`'s storage, in each of these forms, is [`super::block_matrix`].
//!
//! In files, in the order a solve uses them: this one holds the [`Layout`] of the unknowns, the
//! [`LinearSystem`] itself and its checks on `Ω`; `pattern` builds the system (`Ω`'s block pattern, where each
//! factor's blocks go, and in a robust solve which factors the pattern holds); `linearize` fills `Ω` and `b`
//! from the factors at each iteration.

mod linearize;
mod pattern;

use super::SolveError;
use crate::factors::{Factor, MAX_VARS, Var};
use crate::graph::{Problem, Values};
use pattern::Slots;

pub use super::block_matrix::BlockMatrix;
pub use super::cholesky::{Cholesky, Cholesky32, CholeskyOf, Precision};
pub use pattern::{PLACED_SLOTS_MAX, WEIGHT_IN, WEIGHT_OUT, WEIGHT_SOON, information_pattern};

const NONE: usize = usize::MAX;

/// Which scalar unknowns belong to which variable.
#[derive(Debug, Clone)]
pub struct Layout {
    pose_block: Vec<usize>,
    landmark_block: Vec<usize>,
    bias_block: Vec<usize>,
    /// The variable of each block.
    pub block_var: Vec<Var>,
    /// Scalar offset of each block.
    pub offset: Vec<usize>,
    /// Number of scalar unknowns.
    pub n: usize,
    /// Number of pose and bias blocks: everything but the landmarks, which come last (GraphSLAM's
    /// reduced system is over these).
    pub num_pose_blocks: usize,
}

impl Layout {
    /// Blocks for every free pose, every bias, then (if `with_landmarks`) every landmark.
    pub fn new(problem: &Problem, fixed: &[bool], with_landmarks: bool) -> Self {
        let free =
            fixed.iter().filter(|&&f| !f).count() + problem.num_poses().saturating_sub(fixed.len());
        let mut block_var = Vec::with_capacity(
            free + problem.initial.biases.len()
                + if with_landmarks {
                    problem.num_landmarks()
                } else {
                    0
                },
        );
        let mut pose_block = vec![NONE; problem.num_poses()];
        for (i, b) in pose_block.iter_mut().enumerate() {
            if !fixed.get(i).copied().unwrap_or(false) {
                *b = block_var.len();
                block_var.push(Var::Pose(i));
            }
        }
        let mut bias_block = vec![NONE; problem.initial.biases.len()];
        for (k, b) in bias_block.iter_mut().enumerate() {
            *b = block_var.len();
            block_var.push(Var::Bias(k));
        }
        let num_pose_blocks = block_var.len();
        let mut landmark_block = vec![NONE; problem.num_landmarks()];
        if with_landmarks {
            for (j, b) in landmark_block.iter_mut().enumerate() {
                *b = block_var.len();
                block_var.push(Var::Landmark(j));
            }
        }
        let mut offset = Vec::with_capacity(block_var.len());
        let mut n = 0;
        for v in &block_var {
            offset.push(n);
            n += v.dim();
        }
        Self {
            pose_block,
            landmark_block,
            bias_block,
            block_var,
            offset,
            n,
            num_pose_blocks,
        }
    }

    /// The block of a variable, `None` when it is held fixed or not in this system.
    #[inline]
    pub fn block(&self, v: Var) -> Option<usize> {
        let b = match v {
            Var::Pose(i) => self.pose_block[i],
            Var::Landmark(j) => self.landmark_block[j],
            Var::Bias(k) => self.bias_block[k],
        };
        (b != NONE).then_some(b)
    }

    /// Number of scalar unknowns of block `block`: 3 for a pose, 2 for a landmark, 1 for a bias.
    pub fn dim(&self, block: usize) -> usize {
        self.block_var[block].dim()
    }

    /// Apply a scalar step `delta` (in this layout) to `values`.
    pub fn apply(&self, values: &mut Values, delta: &[f64]) {
        for (b, v) in self.block_var.iter().enumerate() {
            let o = self.offset[b];
            values.apply(*v, &delta[o..o + v.dim()]);
        }
    }

    /// The variable a scalar unknown belongs to, and which coordinate.
    pub fn variable_of_scalar(&self, s: usize) -> (Var, usize) {
        let b = self.offset.partition_point(|&o| o <= s) - 1;
        (self.block_var[b], s - self.offset[b])
    }
}

/// The linearized problem: `Ω` and `b = Σ JᵀWe` (so `ξ = −b`) over one layout.
pub struct LinearSystem {
    /// Which block each variable occupies.
    pub layout: Layout,
    /// `Ω = Σ JᵀWJ`, the lower triangle (for a system factorized in place, its factor `L` after a
    /// factorization, until the next linearization).
    pub omega: BlockMatrix,
    /// The gradient `b = Σ JᵀWe` (`ξ = −b`), one entry per scalar unknown (the solver's driver moves it
    /// out as `ξ` after each linearization, leaving it empty).
    pub b: Vec<f64>,
    /// For each active factor in turn, where each `(v, u)`, `v ≤ u`, of its free variables goes in `Ω` (in
    /// the order [`accumulate`](linearize) visits them): its `JᵀWJ` blocks' places.
    slots: Slots,
    /// The factors in the system; empty: all. A pruned factor (a rejected outlier) is left out of the
    /// pattern, so it costs nothing in the factorization.
    active: Vec<bool>,
    /// Per factor, its robust weight `w_h` at the last linearization (for the factors outside the system
    /// too); empty in plain least squares.
    weight_seen: Vec<f32>,
    /// Whether [`LinearSystem::linearize`] adds the residuals' curvature ([`Factor::curvature`]) to `Ω`:
    /// Newton's system instead of Gauss-Newton's, for the factors whose models give it.
    pub curvature: bool,
    /// Whether the last linearization added any curvature (some model under [`LinearSystem::curvature`]
    /// gave it): the step is then Newton's.
    pub curvature_added: bool,
    /// Set by the driver at the end of a run: `Ω` is stored in place and its values hold the factor of
    /// the last linearization, Gauss-Newton's `JᵀWJ` with the final weights, damped by at most
    /// [`super::driver::ANSWER_FACTOR_DAMPING`] of its diagonal, made one converged step before the
    /// answer. What the audit's marginals may use instead of linearizing and factorizing again.
    pub factor_at_answer: bool,
    /// The same for a system that faer factorizes (stored in its order, not in place): the Cholesky of
    /// the last linearization, handed over by the solver at the end of the run.
    pub answer_factor: Option<Cholesky>,
}

impl LinearSystem {
    /// A variable whose own diagonal block is singular can move along the block's null vector without changing
    /// any residual, so the whole system is singular there, whatever the factorization's rounding says (one
    /// bearing to a landmark is the common case). Checked block by block with a pivot tolerance relative to the
    /// block's largest diagonal entry; Levenberg-Marquardt's damping would otherwise hide it.
    pub fn check_diagonal_blocks(&self, problem: &Problem) -> Result<(), SolveError> {
        // Read in storage order (a pass through memory); the error names the first failing variable in
        // the layout's order, as a pass in that order would.
        let mut failed: Option<(usize, usize)> = None;
        let mut seen = 0;
        for (b, m) in self.omega.diagonal_blocks() {
            seen += 1;
            if failed.is_some_and(|(fb, _)| fb < b) {
                continue;
            }
            let n = self.layout.block_var[b].dim();
            if let Some(j) = first_failing_pivot(&m, n) {
                failed = Some((b, j));
            }
        }
        assert_eq!(
            seen,
            self.layout.block_var.len(),
            "a diagonal block is missing"
        );
        match failed {
            Some((b, j)) => Err(SolveError::Singular {
                variable: problem.describe(self.layout.block_var[b]),
                coordinate: j,
            }),
            None => Ok(()),
        }
    }

    /// Turn a failed pivot into an error that names the unconstrained variable.
    pub fn singular(&self, problem: &Problem, scalar: usize) -> SolveError {
        let (var, coordinate) = self
            .layout
            .variable_of_scalar(scalar.min(self.layout.n.saturating_sub(1)));
        SolveError::Singular {
            variable: problem.describe(var),
            coordinate,
        }
    }
}

/// The first coordinate whose pivot in the Cholesky of the `n × n` block `m` is not positive (below 1e-10
/// of the block's largest diagonal entry, or NaN); every coordinate of a zero block. The pivots are those of
/// `m = LDLᵀ` (`D`'s entries are the squares of the Cholesky factor's diagonal), found without square roots
/// and with one division per pivot: this runs on every block at every linearization.
fn first_failing_pivot(m: &[[f64; 3]; 3], n: usize) -> Option<usize> {
    // The same operations for each size, unrolled where the size is known at compile time.
    match n {
        3 => first_failing_pivot_of::<3>(m),
        2 => first_failing_pivot_of::<2>(m),
        1 => first_failing_pivot_of::<1>(m),
        _ => first_failing_pivot_of::<0>(m),
    }
}

/// [`first_failing_pivot`] of an `N × N` block.
#[inline(always)]
fn first_failing_pivot_of<const N: usize>(m: &[[f64; 3]; 3]) -> Option<usize> {
    let n = N;
    let scale = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
    let tolerance = 1e-10 * scale;
    // `u[i][k] = l[i][k] · d[k]`, the unit factor's entries times their pivot.
    let mut u = [[0.0; 3]; 3];
    let mut inv = [0.0; 3];
    for j in 0..n {
        let d = m[j][j] - (0..j).map(|k| u[j][k] * u[j][k] * inv[k]).sum::<f64>();
        if d.is_nan() || d <= tolerance || scale == 0.0 {
            return Some(j);
        }
        inv[j] = 1.0 / d;
        for i in j + 1..n {
            u[i][j] = m[i][j] - (0..j).map(|k| u[i][k] * u[j][k] * inv[k]).sum::<f64>();
        }
    }
    None
}

/// The factors of `problem` marked in `active` (empty: all), with their indices.
fn active_factors<'a>(
    problem: &'a Problem,
    active: &'a [bool],
) -> impl Iterator<Item = (usize, &'a Factor)> + 'a {
    problem
        .factors
        .iter()
        .enumerate()
        .filter(move |(k, _)| active.get(*k).copied().unwrap_or(true))
}

/// The block of each of `f`'s variables in `layout` (`NONE` when held fixed, absent, or past its last).
#[inline]
fn free_blocks(f: &Factor, layout: &Layout) -> [usize; MAX_VARS] {
    let mut block = [NONE; MAX_VARS];
    for (b, v) in block.iter_mut().zip(f.vars()) {
        *b = layout.block(v).unwrap_or(NONE);
    }
    block
}
