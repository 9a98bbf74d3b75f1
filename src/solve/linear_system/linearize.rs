//! Filling the system at each iteration: every active factor linearized at the estimate, robustly weighted,
//! and its `JᵀWJ` blocks and `JᵀWe` added to `Ω` and `b` through the slots the pattern laid out; and `ξ`
//! alone, for a gradient without refilling `Ω`. The hot loop of a solve, kept apart from the building.

use super::pattern::{Slots, TRANSPOSED};
use super::{BlockMatrix, Layout, LinearSystem, NONE, active_factors};
use crate::factors::{Curvature, Factor, Linearized, MAX_VARS};
use crate::graph::{Problem, Values};
use crate::solve::block_matrix::Scatter;
use crate::solve::robust::{self, FactorWeights, RobustConfig, Term};

impl LinearSystem {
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
