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

use super::SolveError;
use super::robust::{self, FactorWeights, RobustConfig, Term};
use crate::factors::{Curvature, Factor, Linearized, MAX_VARS, Var};
use crate::graph::{Problem, Values};

pub use super::block_matrix::BlockMatrix;
use super::block_matrix::{Scatter, index32};
pub use super::cholesky::{Cholesky, Cholesky32, CholeskyOf, Precision};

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
    /// the order [`accumulate`] visits them): its `JᵀWJ` blocks' places.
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
    /// The pattern for `problem` over `layout`: one block pair per pair of free variables sharing a factor.
    pub fn new(problem: &Problem, layout: Layout) -> Result<Self, SolveError> {
        Self::with_factors(problem, layout, Vec::new())
    }

    /// The pattern of the factors marked in `active` only (empty: all).
    pub fn with_factors(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::Plain)
    }

    /// [`LinearSystem::with_factors`] with `Ω` stored in its fill-reducing order and its symbolic Cholesky
    /// done ([`BlockMatrix::try_new_ordered`]): for a solver that factorizes the full system.
    pub fn for_cholesky(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::Ordered)
    }

    /// [`LinearSystem::for_cholesky`] with `Ω` stored in its factor's block pattern, to be factorized in
    /// place ([`BlockMatrix::try_new_in_place`]; faer's layout where its supernodal kernel would be used):
    /// for the solver's own full Cholesky, where `Ω` is rebuilt from the factors whenever it is needed
    /// again after a factorization.
    pub fn in_place(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::InPlace)
    }

    fn build(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
        storage: Storage,
    ) -> Result<Self, SolveError> {
        let omega = pattern(problem, &layout, &active, storage)?;
        let mut count = 0;
        for (_, f) in active_factors(problem, &active) {
            let free = free_blocks(f, &layout)
                .iter()
                .filter(|&&b| b != NONE)
                .count();
            count += free * (free + 1) / 2;
        }
        let mut pairs = Vec::with_capacity(count);
        for (_, f) in active_factors(problem, &active) {
            let block = free_blocks(f, &layout);
            for v in 0..MAX_VARS {
                for u in v..MAX_VARS {
                    if block[v] != NONE && block[u] != NONE {
                        pairs.push(omega.pair(block[v], block[u]).expect("pair registered"));
                    }
                }
            }
        }
        let slots = if count <= PLACED_SLOTS_MAX {
            let placed: Option<Vec<Scatter>> = pairs.iter().map(|&p| omega.scatter(p)).collect();
            Slots::Placed(placed.ok_or_else(too_large)?)
        } else {
            let ids: Result<Vec<u32>, SolveError> =
                pairs.iter().map(|&(p, t)| slot(p, t)).collect();
            Slots::Pairs(ids?)
        };
        Ok(Self {
            layout,
            omega,
            // Sized by the first linearization.
            b: Vec::new(),
            slots,
            active,
            weight_seen: Vec::new(),
            curvature: false,
            curvature_added: false,
            factor_at_answer: false,
            answer_factor: None,
        })
    }

    /// Bytes held by the system's own arrays (capacities): `Ω`, `b`, the slots, the layout, the masks. What
    /// a solve holds beside the problem, the factor and the step policy's vectors.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        let l = &self.layout;
        self.omega.heap_bytes()
            + self.b.capacity() * size_of::<f64>()
            + self.slots.heap_bytes()
            + self.active.capacity()
            + self.weight_seen.capacity() * size_of::<f32>()
            + (l.pose_block.capacity() + l.landmark_block.capacity() + l.bias_block.capacity())
                * size_of::<usize>()
            + l.block_var.capacity() * size_of::<Var>()
            + l.offset.capacity() * size_of::<usize>()
    }

    /// The factors a robust solve should factorize next: every factor whose weight at the last linearization
    /// is at least [`WEIGHT_IN`], or that is in the system and still weighs [`WEIGHT_OUT`] or more, and for
    /// each variable at least its heaviest factor (so that no variable loses all its factors). `None` when
    /// the present pattern will do: no left-out factor came back, and fewer than 1 % of the factors could
    /// leave. Factors below [`WEIGHT_IN`] change a step by about that fraction; the accept test still
    /// counts their cost.
    ///
    /// While the run goes on (`strict` false), factors that come back weighing less than [`WEIGHT_SOON`]
    /// wait until one heavier comes back or the run would stop: in a warm start a few dozen such factors
    /// come back per iteration, each time for the price of a re-analysis (city10000 with 50 % false
    /// closures: ten of its 22), and they change the step by less than 1e-3 of their own pull. Before the
    /// run may stop, the pattern is checked with `strict` true, so the optimum holds every factor from
    /// [`WEIGHT_IN`] up.
    pub fn next_pattern(&self, problem: &Problem, strict: bool) -> Option<Vec<bool>> {
        let w = &self.weight_seen;
        if w.is_empty() {
            return None;
        }
        // The empty pattern a robust solve starts with is always replaced, as if it held every factor.
        let empty = !self.active.is_empty() && self.active.iter().all(|a| !a);
        let soon = if strict { WEIGHT_IN } else { WEIGHT_SOON };
        let returning = (0..w.len()).any(|k| !self.is_active(k) && w[k] >= soon);
        let leaving = (0..w.len())
            .filter(|&k| self.is_active(k) && w[k] < WEIGHT_OUT)
            .count();
        if !empty && !returning && (leaving == 0 || leaving * 100 < w.len()) {
            return None;
        }
        // The empty pattern stands for all factors: they leave as they would leave a full one.
        let mut mask: Vec<bool> = (0..w.len())
            .map(|k| w[k] >= WEIGHT_IN || ((empty || self.is_active(k)) && w[k] >= WEIGHT_OUT))
            .collect();
        keep_every_variable(problem, &self.layout, w, &mut mask);
        Some(mask)
    }

    /// Whether a factor left out of the system weighs [`WEIGHT_IN`] or more at the last [`Self::weigh`]:
    /// then the present pattern's optimum is not the problem's.
    pub fn lacks_weighing_factor(&self) -> bool {
        let w = &self.weight_seen;
        (0..w.len()).any(|k| !self.is_active(k) && w[k] >= WEIGHT_IN)
    }

    /// The weights seen at the last [`Self::weigh`], to carry over to a rebuilt system.
    pub fn take_weights_seen(&mut self) -> Vec<f32> {
        std::mem::take(&mut self.weight_seen)
    }
    /// Restore weights taken with [`LinearSystem::take_weights_seen`] (from a system with the same factors).
    pub fn put_weights_seen(&mut self, w: Vec<f32>) {
        self.weight_seen = w;
    }

    /// How many factors are left out of the system.
    pub fn pruned_count(&self) -> usize {
        self.active.iter().filter(|a| !**a).count()
    }

    /// Whether factor `k` is in the system.
    pub fn is_active(&self, k: usize) -> bool {
        self.active.get(k).copied().unwrap_or(true)
    }

    /// In a robust solve, every factor's weight at `values` (from its residual alone), for
    /// [`LinearSystem::next_pattern`] to decide the pattern before the linearization fills it.
    /// `chi2`, when given, holds each factor's χ² at `values` (one residual pass saved).
    pub fn weigh(
        &mut self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
        chi2: Option<&[f64]>,
    ) {
        if robust.is_plain() {
            return;
        }
        self.weight_seen.resize(problem.factors.len(), 0.0);
        for (k, (f, w)) in problem
            .factors
            .iter()
            .zip(&mut self.weight_seen)
            .enumerate()
        {
            let s = chi2.map_or_else(|| f.chi2(values), |c| c[k]);
            *w = robust::term(robust, weights, k, f, s).w_h as f32;
        }
    }

    /// Linearize every active factor at `values` into `Ω` and `b`. Returns the robust cost at `values`.
    pub fn linearize(
        &mut self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
    ) -> f64 {
        self.omega.zero();
        self.b.clear();
        self.b.resize(self.layout.n, 0.0);
        // Moved out for the pass, which borrows the rest of the system mutably.
        let slots = std::mem::replace(&mut self.slots, Slots::Pairs(Vec::new()));
        let (chi2, curvature_added) = match &slots {
            Slots::Placed(s) => self.accumulate_all(problem, values, robust, weights, s),
            Slots::Pairs(s) => self.accumulate_all(problem, values, robust, weights, s),
        };
        self.slots = slots;
        self.curvature_added = curvature_added;
        chi2
    }

    /// [`LinearSystem::linearize`]'s pass over the active factors, adding through `slots`; returns the
    /// robust cost and whether any curvature was added.
    fn accumulate_all<S: Slot>(
        &mut self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
        slots: &[S],
    ) -> (f64, bool) {
        let mut chi2 = 0.0;
        let mut slot = 0;
        let mut fetched = 0;
        let mut curvature_added = false;
        for (k, f) in active_factors(problem, &self.active) {
            // Ask for the places the next factors add to while this one is computed: Ω is larger than
            // the cache, and the additions' loads would otherwise wait on memory one after another.
            let ahead = (slot + PREFETCH_SLOTS).min(slots.len());
            for s in &slots[fetched.min(ahead)..ahead] {
                s.prefetch(&self.omega);
            }
            fetched = ahead;
            let lin = f.linearize(values);
            let s = f.information().mahalanobis2(&lin.e);
            let t = robust::term(robust, weights, k, f, s);
            let curvature = if self.curvature && t.w_b != 0.0 {
                let info = f.information().m();
                let q = std::array::from_fn(|r| {
                    t.w_b * (0..lin.dim).map(|c| info[r][c] * lin.e[c]).sum::<f64>()
                });
                let c = f.curvature(values, &q);
                curvature_added |= c.is_some();
                c
            } else {
                None
            };
            let (rho, used) = accumulate(
                f,
                (&lin, curvature.as_ref()),
                t,
                &slots[slot..],
                &self.layout,
                &mut self.omega,
                &mut self.b,
            );
            chi2 += rho;
            slot += used;
        }
        (chi2, curvature_added)
    }

    /// `ξ = −Σ w JᵀΩe` at `values`, `Ω` left as it is (the factorization it may hold stays): one pass over
    /// the active factors, each weighted as [`LinearSystem::linearize`] weighs its gradient (`w = 1` in
    /// plain least squares). Exact for weights that do not move with the residual (GNC's, frozen); under
    /// a kernel it is the gradient of the linearization's reweighted model.
    pub fn gradient(
        &self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
    ) -> Vec<f64> {
        let mut xi = vec![0.0; self.layout.n];
        for (k, f) in active_factors(problem, &self.active) {
            let lin = f.linearize(values);
            let w = if robust.is_plain() {
                1.0
            } else {
                robust::term(robust, weights, k, f, f.information().mahalanobis2(&lin.e)).w_b
            };
            if w == 0.0 {
                continue;
            }
            let info = f.information().m();
            for (v, var) in lin.vars[..lin.nvars].iter().enumerate() {
                let Some(block) = self.layout.block(*var) else {
                    continue;
                };
                let o = self.layout.offset[block];
                let (_, g) = jt_omega(&lin.jac[v], &info, &lin.e);
                for c in 0..var.dim() {
                    xi[o + c] -= w * g[c];
                }
            }
        }
        xi
    }

    /// `ξ = −b`.
    pub fn xi(&self) -> Vec<f64> {
        self.b.iter().map(|v| -v).collect()
    }

    /// A variable whose own diagonal block is singular can move along the block's null vector without changing
    /// any residual, so the whole system is singular there, whatever the factorization's rounding says (one
    /// bearing to a landmark is the common case). Checked block by block with a pivot tolerance relative to the
    /// block's largest diagonal entry; Levenberg-Marquardt's damping would otherwise hide it.
    pub fn check_diagonal_blocks(&self, problem: &Problem) -> Result<(), SolveError> {
        for (b, var) in self.layout.block_var.iter().enumerate() {
            let n = var.dim();
            let m = self.omega.diagonal_block(b).expect("diagonal block");
            let scale = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
            let mut l = [[0.0; 3]; 3];
            for j in 0..n {
                let d = m[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
                if d.is_nan() || d <= 1e-10 * scale || scale == 0.0 {
                    return Err(SolveError::Singular {
                        variable: problem.describe(*var),
                        coordinate: j,
                    });
                }
                l[j][j] = d.sqrt();
                for i in j + 1..n {
                    l[i][j] = (m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / l[j][j];
                }
            }
        }
        Ok(())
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

/// The block pattern of the full information matrix of `problem` (every variable, none held): the number of
/// pose-and-bias blocks, the number of landmark blocks, and every nonzero block `(row, col)`, both triangles.
/// What the Ω figure draws.
pub fn information_pattern(problem: &Problem) -> (usize, usize, Vec<(usize, usize)>) {
    let layout = Layout::new(problem, &[], true);
    let np = layout.num_pose_blocks;
    let nl = layout.block_var.len() - np;
    let omega =
        pattern(problem, &layout, &[], Storage::Plain).expect("fewer than 2³² stored entries");
    let mut blocks = Vec::with_capacity(2 * omega.num_block_pairs());
    for (r, c) in omega.block_pairs() {
        blocks.push((r, c));
        if r != c {
            blocks.push((c, r));
        }
    }
    (np, nl, blocks)
}

/// `Ω`'s pattern over `layout`: every diagonal block and one block pair per pair of free variables sharing
/// a factor (streamed from the factors, never collected).
/// How a [`LinearSystem`] stores `Ω`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Storage {
    /// In the layout's order.
    Plain,
    /// In a fill-reducing order, for faer's factorization ([`BlockMatrix::try_new_ordered`]).
    Ordered,
    /// In a fill-reducing order by block columns, factorized in place where faer would not go supernodal
    /// ([`BlockMatrix::try_new_in_place`]).
    InPlace,
}

fn pattern(
    problem: &Problem,
    layout: &Layout,
    active: &[bool],
    storage: Storage,
) -> Result<BlockMatrix, SolveError> {
    let pairs = active_factors(problem, active).flat_map(|(_, f)| {
        let block = free_blocks(f, layout);
        (0..MAX_VARS).flat_map(move |v| {
            (v + 1..MAX_VARS)
                .filter(move |&u| block[v] != NONE && block[u] != NONE)
                .map(move |u| (block[v], block[u]))
        })
    });
    let dims: Vec<usize> = (0..layout.block_var.len()).map(|b| layout.dim(b)).collect();
    match storage {
        Storage::Plain => BlockMatrix::try_new(&dims, &layout.offset, pairs),
        Storage::Ordered => BlockMatrix::try_new_ordered(&dims, &layout.offset, pairs),
        Storage::InPlace => BlockMatrix::try_new_in_place(&dims, &layout.offset, pairs),
    }
}

/// A factor outside the system comes back when its weight reaches this.
pub const WEIGHT_IN: f32 = 1e-5;
/// A factor coming back with at least this weight is let in at once ([`LinearSystem::next_pattern`]).
pub const WEIGHT_SOON: f32 = 1e-3;
/// A factor in the system may leave when its weight falls below this.
pub const WEIGHT_OUT: f32 = 1e-6;

/// Up to this many slots a system holds each block's place in `Ω`'s values ([`Scatter`], 12 bytes a slot:
/// a fifth off a pose graph's linearization); above it, each block's pair id (4 bytes, the places looked
/// up at each addition), so that a large chain keeps within issue 8's 500 bytes per factor (measured at
/// 10⁶ edges: 484 with pair ids, 508 with places). 3·10⁵ slots are about 10⁵ factors, 3.6 MB.
pub const PLACED_SLOTS_MAX: usize = 300_000;

/// Where each factor's blocks go in `Ω` ([`LinearSystem`]'s slots).
enum Slots {
    /// Each block's place in the values.
    Placed(Vec<Scatter>),
    /// Each block's pair id, its top bit [`TRANSPOSED`].
    Pairs(Vec<u32>),
}

impl Slots {
    fn heap_bytes(&self) -> usize {
        match self {
            Slots::Placed(s) => s.capacity() * std::mem::size_of::<Scatter>(),
            Slots::Pairs(s) => s.capacity() * std::mem::size_of::<u32>(),
        }
    }
}

/// How many slots ahead [`LinearSystem::linearize`] prefetches `Ω`'s values.
const PREFETCH_SLOTS: usize = 16;

/// A slot: adds a factor's block to `Ω`.
trait Slot {
    /// Add `h` (`dims`: rows, columns; `diagonal`: a diagonal block) to `omega` at this slot.
    fn add(&self, omega: &mut BlockMatrix, dims: (usize, usize), diagonal: bool, h: &[[f64; 3]; 3]);
    /// Start loading the values this slot adds to into the cache (a hint; nothing where the places are
    /// not known without a lookup).
    fn prefetch(&self, _omega: &BlockMatrix) {}
}

impl Slot for Scatter {
    #[inline]
    fn add(
        &self,
        omega: &mut BlockMatrix,
        dims: (usize, usize),
        diagonal: bool,
        h: &[[f64; 3]; 3],
    ) {
        omega.add_scattered(self, dims, diagonal, h);
    }

    #[inline]
    fn prefetch(&self, omega: &BlockMatrix) {
        omega.prefetch_scattered(self);
    }
}

impl Slot for u32 {
    #[inline]
    fn add(&self, omega: &mut BlockMatrix, _: (usize, usize), _: bool, h: &[[f64; 3]; 3]) {
        // The stored block is (max, min): transposed when v's block comes first.
        omega.add_block(((self & !TRANSPOSED) as usize, self & TRANSPOSED != 0), h);
    }
}

/// The bit of a pair-id slot that says its stored block is the transpose of the factor's `(v, u)` block.
const TRANSPOSED: u32 = 1 << 31;

/// A pair-id slot: pair id `p`, and whether the stored block is transposed.
fn slot(p: usize, transposed: bool) -> Result<u32, SolveError> {
    let p = index32(p)?;
    if p & TRANSPOSED != 0 {
        return Err(SolveError::LinearAlgebra(format!(
            "the linear system is too large: {p} block pairs exceed the 2³¹ that its slots hold"
        )));
    }
    Ok(if transposed { p | TRANSPOSED } else { p })
}

/// The error of a system whose values outgrow the 31-bit indices of its slots.
fn too_large() -> SolveError {
    SolveError::LinearAlgebra(
        "the linear system is too large: its values exceed the 2³¹ that its slots can index".into(),
    )
}

/// Mark in `mask` the heaviest factor of every free variable that has none marked.
fn keep_every_variable(problem: &Problem, layout: &Layout, w: &[f32], mask: &mut [bool]) {
    let nb = layout.block_var.len();
    let mut has = vec![false; nb];
    let mut best: Vec<Option<(f32, usize)>> = vec![None; nb];
    for (k, f) in problem.factors.iter().enumerate() {
        for v in f.vars() {
            let Some(b) = layout.block(v) else { continue };
            has[b] |= mask[k];
            if best[b].is_none_or(|(bw, _)| w[k] > bw) {
                best[b] = Some((w[k], k));
            }
        }
    }
    for b in 0..nb {
        if let (false, Some((_, k))) = (has[b], best[b]) {
            mask[k] = true;
        }
    }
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

/// One variable's `JᵀΩ` (rows: the variable's coordinates) and `JᵀΩe`. The products run over all three rows
/// and columns: `Ω`'s entries outside its `d × d` block are zero and a Jacobian's columns past its variable's
/// dimension are never read back, so the extra terms add exact zeros (the same sums bit for bit) while every
/// loop has a constant trip count and unrolls.
#[inline]
fn jt_omega(jac: &[[f64; 3]; 3], info: &[[f64; 3]; 3], e: &[f64; 3]) -> ([[f64; 3]; 3], [f64; 3]) {
    let mut jo = [[0.0; 3]; 3];
    let mut g = [0.0; 3];
    for c in 0..3 {
        for k in 0..3 {
            let mut s = 0.0;
            for r in 0..3 {
                s += jac[r][c] * info[r][k];
            }
            jo[c][k] = s;
            g[c] += s * e[k];
        }
    }
    (jo, g)
}

/// Add one linearized factor's `w_h·JᵀΩJ − rank1·g gᵀ` and `w_b·g` (`g = JᵀΩe`; the weights from its robust
/// [`Term`]), and Newton's `curvature` where given, its blocks going to the pairs at the head of `slot`.
/// Returns its cost and how many of `slot`'s pairs it used.
#[inline]
fn accumulate<S: Slot>(
    f: &Factor,
    (lin, curvature): (&Linearized, Option<&Curvature>),
    t: Term,
    slot: &[S],
    layout: &Layout,
    omega: &mut BlockMatrix,
    b: &mut [f64],
) -> (f64, usize) {
    let info = f.information().m();
    let mut block = [NONE; MAX_VARS];
    for (b, v) in block.iter_mut().zip(&lin.vars[..lin.nvars]) {
        *b = layout.block(*v).unwrap_or(NONE);
    }
    let w = t.w_h;
    // JᵀW for each variable: (var dim × d), and g_v = (JᵀΩe)_v for the switch's rank-one term.
    let mut jtw = [[[0.0; 3]; 3]; MAX_VARS];
    let mut g = [[0.0; 3]; MAX_VARS];
    for v in 0..lin.nvars {
        if block[v] == NONE {
            continue;
        }
        // (JᵀΩ)_v once: JᵀW = w_h·JᵀΩ and g_v = JᵀΩe both come from it.
        let jo;
        (jo, g[v]) = jt_omega(&lin.jac[v], &info, &lin.e);
        for c in 0..3 {
            for k in 0..3 {
                jtw[v][c][k] = w * jo[c][k];
            }
        }
        // b_v += w_b · JᵀΩe
        let o = layout.offset[block[v]];
        for c in 0..lin.vars[v].dim() {
            b[o + c] += t.w_b * g[v][c];
        }
    }
    let mut used = 0;
    for v in 0..lin.nvars {
        if block[v] == NONE {
            continue;
        }
        for u in v..lin.nvars {
            if block[u] == NONE {
                continue;
            }
            // H_vu = (JᵀW)_v J_u
            let mut h = [[0.0; 3]; 3];
            let t_rank1 = t.rank1;
            for i in 0..3 {
                for j in 0..3 {
                    let mut t = 0.0;
                    for k in 0..3 {
                        t += jtw[v][i][k] * lin.jac[u][k][j];
                    }
                    h[i][j] = t - t_rank1 * g[v][i] * g[u][j];
                }
            }
            if let Some(c) = curvature {
                let extra = &c.blocks[Curvature::pair(v, u, lin.nvars)];
                for (row, add) in h.iter_mut().zip(extra) {
                    for (x, a) in row.iter_mut().zip(add) {
                        *x += a;
                    }
                }
            }
            let dims = (lin.vars[v].dim(), lin.vars[u].dim());
            slot[used].add(omega, dims, u == v, &h);
            used += 1;
        }
    }
    (t.cost, used)
}
