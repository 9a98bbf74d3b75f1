//! Building the system: `Ω`'s block pattern from the factors (in the caller's order, a fill-reducing one, or
//! its factor's pattern for the in-place Cholesky), each factor's slots (where its blocks go in `Ω`'s
//! values), and, in a robust solve, which factors the pattern should hold next as their weights change. All
//! of it is decided before a linearization and read by it ([`super::linearize`]).

use super::{BlockMatrix, Layout, LinearSystem, NONE, active_factors, free_blocks};
use crate::factors::{MAX_VARS, Var};
use crate::graph::{Problem, Values};
use crate::solve::SolveError;
use crate::solve::block_matrix::{Scatter, index32};
use crate::solve::robust::{self, FactorWeights, RobustConfig};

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

    /// [`LinearSystem::in_place`] in place whatever faer would choose
    /// ([`BlockMatrix::try_new_in_place_forced`]): for measurements.
    pub fn in_place_forced(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::InPlaceForced)
    }

    fn build(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
        storage: Storage,
    ) -> Result<Self, SolveError> {
        // Each factor's blocks once: the pattern, the count and the slots read them, and the factors
        // themselves are far larger than these four indices.
        let blocks = factor_blocks(problem, &layout, &active);
        let omega = pattern(&blocks, &layout, storage)?;
        let count: usize = blocks
            .iter()
            .map(|block| {
                let free = block.iter().filter(|&&b| b != FREE_NONE).count();
                free * (free + 1) / 2
            })
            .sum();
        let mut pairs = Vec::with_capacity(count);
        for block in &blocks {
            for v in 0..MAX_VARS {
                for u in v..MAX_VARS {
                    if block[v] != FREE_NONE && block[u] != FREE_NONE {
                        let (a, b) = (block[v] as usize, block[u] as usize);
                        pairs.push(omega.pair(a, b).expect("pair registered"));
                    }
                }
            }
        }
        drop(blocks);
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
}

/// The block pattern of the full information matrix of `problem` (every variable, none held): the number of
/// pose-and-bias blocks, the number of landmark blocks, and every nonzero block `(row, col)`, both triangles.
/// What the Ω figure draws.
pub fn information_pattern(problem: &Problem) -> (usize, usize, Vec<(usize, usize)>) {
    let layout = Layout::new(problem, &[], true);
    let np = layout.num_pose_blocks;
    let nl = layout.block_var.len() - np;
    let per_factor = factor_blocks(problem, &layout, &[]);
    let omega =
        pattern(&per_factor, &layout, Storage::Plain).expect("fewer than 2³² stored entries");
    let mut blocks = Vec::with_capacity(2 * omega.num_block_pairs());
    for (r, c) in omega.block_pairs() {
        blocks.push((r, c));
        if r != c {
            blocks.push((c, r));
        }
    }
    (np, nl, blocks)
}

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
    /// [`Storage::InPlace`] whatever faer would choose.
    InPlaceForced,
}

/// No free block ([`factor_blocks`]).
const FREE_NONE: u32 = u32::MAX;

/// The block of each variable of each factor in `active` (all when empty), [`FREE_NONE`] where held
/// fixed or absent.
fn factor_blocks(problem: &Problem, layout: &Layout, active: &[bool]) -> Vec<[u32; MAX_VARS]> {
    active_factors(problem, active)
        .map(|(_, f)| free_blocks(f, layout).map(|b| if b == NONE { FREE_NONE } else { b as u32 }))
        .collect()
}

/// `Ω`'s pattern over `layout`: every diagonal block and one block pair per pair of free variables sharing
/// a factor (`blocks`: [`factor_blocks`]).
fn pattern(
    blocks: &[[u32; MAX_VARS]],
    layout: &Layout,
    storage: Storage,
) -> Result<BlockMatrix, SolveError> {
    let pairs = blocks.iter().flat_map(|block| {
        (0..MAX_VARS).flat_map(move |v| {
            (v + 1..MAX_VARS)
                .filter(move |&u| block[v] != FREE_NONE && block[u] != FREE_NONE)
                .map(move |u| (block[v] as usize, block[u] as usize))
        })
    });
    let dims: Vec<usize> = (0..layout.block_var.len()).map(|b| layout.dim(b)).collect();
    match storage {
        Storage::Plain => BlockMatrix::try_new(&dims, &layout.offset, pairs),
        Storage::Ordered => BlockMatrix::try_new_ordered(&dims, &layout.offset, pairs),
        Storage::InPlace => BlockMatrix::try_new_in_place(&dims, &layout.offset, pairs),
        Storage::InPlaceForced => {
            BlockMatrix::try_new_in_place_forced(&dims, &layout.offset, pairs)
        }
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
pub(super) enum Slots {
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

/// The bit of a pair-id slot that says its stored block is the transpose of the factor's `(v, u)` block.
pub(super) const TRANSPOSED: u32 = 1 << 31;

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
