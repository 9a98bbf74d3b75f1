//! Fill-reducing orderings computed on the variables (blocks), then expanded to their scalars.
//!
//! `Ω` of a pose graph is a matrix of 3×3 blocks: every scalar of a pose has the same neighbours as the
//! pose's other two. Minimum degree on the scalar pattern rediscovers that (AMD's supervariables), but only
//! after reading nine times the entries; on the block graph it reads one entry per block pair, and the
//! expanded ordering (each block's scalars kept together, in their order) has the same fill or a little less.
//!
//! Large graphs are ordered by nested dissection (METIS's `METIS_NodeND` on the block graph, each block
//! weighted by its scalars): on a 10⁶-pose Manhattan world AMD's factor has 5.0e8 entries (4 GB) and takes
//! 26 s to factorize, nested dissection's 2.5e8 and 7 s; on city10000 (3·10⁴ blocks) AMD's is as fast. So
//! [`fill_reducing`] takes nested dissection from [`NESTED_DISSECTION_MIN_BLOCKS`] blocks on, AMD below.
//! METIS costs seconds at 10⁶ blocks, and the chordal start's two systems and the solve's have the same
//! block graph (a pose graph's), so the last ordering is kept and reused when the same graph comes again
//! (the ordering is a function of the graph, so this changes no result). Measured: docs/BENCHMARKS.md
//! ("Scale").

use super::linear_system::BlockMatrix;
use dyn_stack::{MemBuffer, MemStack};
use faer::Index;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;
use std::sync::atomic::{AtomicBool, Ordering as AtomicOrdering};
use std::sync::{Mutex, mpsc};

/// AMD's order is kept on a large graph when its factor has at most this many times the graph's edges below
/// the diagonal ([`block_order_of`]).
pub const AMD_FILL_KEPT: f64 = 2.0;

/// From this many blocks on, [`fill_reducing`] orders by nested dissection.
pub const NESTED_DISSECTION_MIN_BLOCKS: usize = 50_000;

/// A fill-reducing permutation of scalars: `fwd[new] = old`, `inv[old] = new`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Permutation {
    /// The old index at each new position.
    pub fwd: Vec<u32>,
    /// The new position of each old index.
    pub inv: Vec<u32>,
}

/// The symmetric adjacency of a block graph: both triangles, no diagonal, rows ascending and unique.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlockGraph {
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
}

impl BlockGraph {
    /// The graph of `nb` blocks whose pairs `pairs()` lists (either order, repeats and diagonal pairs
    /// allowed). `pairs` is called twice (count, then fill), so nothing is collected.
    pub fn new<I: Iterator<Item = (usize, usize)>>(nb: usize, pairs: impl Fn() -> I) -> Self {
        let mut deg = vec![0u32; nb];
        for (r, c) in pairs() {
            if r != c {
                deg[r] += 1;
                deg[c] += 1;
            }
        }
        let mut col_ptr = Vec::with_capacity(nb + 1);
        let mut acc = 0u32;
        col_ptr.push(0);
        for d in &deg {
            acc += d;
            col_ptr.push(acc);
        }
        drop(deg);
        let mut next: Vec<u32> = col_ptr[..nb].to_vec();
        let mut row_idx = vec![0u32; acc as usize];
        for (r, c) in pairs() {
            if r != c {
                row_idx[next[c] as usize] = r as u32;
                next[c] += 1;
                row_idx[next[r] as usize] = c as u32;
                next[r] += 1;
            }
        }
        drop(next);
        // Sort and compact each column (a repeated pair is one edge).
        let mut w = 0usize;
        for c in 0..nb {
            let (s, e) = (col_ptr[c] as usize, col_ptr[c + 1] as usize);
            row_idx[s..e].sort_unstable();
            col_ptr[c] = w as u32;
            let mut last = u32::MAX;
            for k in s..e {
                let r = row_idx[k];
                if r != last {
                    row_idx[w] = r;
                    w += 1;
                    last = r;
                }
            }
        }
        col_ptr[nb] = w as u32;
        row_idx.truncate(w);
        row_idx.shrink_to_fit();
        Self { col_ptr, row_idx }
    }

    /// The block graph of `m`'s pattern.
    pub fn of(m: &BlockMatrix) -> Self {
        Self::new(m.num_blocks(), || m.block_pairs())
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.col_ptr.len() - 1
    }

    /// Whether the graph has no blocks.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Approximate minimum degree (faer's AMD): `perm[k]` is the block eliminated `k`-th.
    pub fn amd(&self) -> Vec<u32> {
        self.amd_with_fill().0
    }

    /// [`BlockGraph::amd`] and the number of blocks below the diagonal of its factor, as AMD counts them
    /// (`None` where it did not).
    pub fn amd_with_fill(&self) -> (Vec<u32>, Option<f64>) {
        let nb = self.len();
        if nb == 0 {
            return (Vec::new(), Some(0.0));
        }
        let a = SymbolicSparseColMatRef::new_checked(nb, nb, &self.col_ptr, None, &self.row_idx);
        let mut perm = vec![0u32; nb];
        let mut perm_inv = vec![0u32; nb];
        let mut mem = MemBuffer::new(amd::order_scratch::<u32>(nb, self.row_idx.len()));
        match amd::order(
            &mut perm,
            &mut perm_inv,
            a,
            amd::Control::default(),
            MemStack::new(&mut mem),
        ) {
            Ok(flops) => (perm, Some(flops.n_div)),
            // Only an index overflow can fail here; the natural order is still valid (if poor).
            Err(_) => ((0..nb as u32).collect(), None),
        }
    }

    /// Nested dissection by METIS (`METIS_NodeND` with its default options, whose fixed seed makes the
    /// same graph give the same ordering, the calls taken one at a time), each block weighted by its
    /// scalars `block_dim`: `perm[k]` is the block eliminated `k`-th. `None` where METIS fails.
    pub fn nested_dissection(&self, block_dim: &[u8]) -> Option<Vec<u32>> {
        use metis_sys::idx_t;
        let nb = self.len();
        if self.row_idx.is_empty() || block_dim.len() != nb {
            // No edges: every order is free of fill (and METIS wants at least one edge).
            return (block_dim.len() == nb).then(|| (0..nb as u32).collect());
        }
        let mut n = idx_t::try_from(nb).ok()?;
        idx_t::try_from(self.row_idx.len()).ok()?;
        let mut xadj: Vec<idx_t> = self.col_ptr.iter().map(|&v| v as idx_t).collect();
        let mut adjncy: Vec<idx_t> = self.row_idx.iter().map(|&v| v as idx_t).collect();
        let mut vwgt: Vec<idx_t> = block_dim.iter().map(|&d| d as idx_t).collect();
        let mut options = [0 as idx_t; metis_sys::METIS_NOPTIONS as usize];
        let mut perm = vec![0 as idx_t; nb];
        let mut iperm = vec![0 as idx_t; nb];
        // METIS draws from one random number generator for the whole process (GKlib's, seeded by each
        // call): two calls at once would interleave their draws, and the orders would change from run to
        // run. So one call at a time.
        let _one_at_a_time = METIS
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // SAFETY: the arrays have the lengths METIS reads or writes (n + 1, the adjacency's, n, its
        // option count, n, n), they outlive the call, and the graph is symmetric without self-loops.
        let status = unsafe {
            metis_sys::METIS_SetDefaultOptions(options.as_mut_ptr());
            metis_sys::METIS_NodeND(
                &mut n,
                xadj.as_mut_ptr(),
                adjncy.as_mut_ptr(),
                vwgt.as_mut_ptr(),
                options.as_mut_ptr(),
                perm.as_mut_ptr(),
                iperm.as_mut_ptr(),
            )
        };
        if status != metis_sys::rstatus_et_METIS_OK as std::os::raw::c_int {
            return None;
        }
        let perm: Vec<u32> = perm.into_iter().map(|v| v as u32).collect();
        let inv: Vec<u32> = iperm.into_iter().map(|v| v as u32).collect();
        is_valid(&perm, &inv).then_some(perm)
    }
}

/// Held while METIS runs ([`BlockGraph::nested_dissection`]).
static METIS: Mutex<()> = Mutex::new(());

/// The last ordering, with the graph it is for (and the block dimensions, where nested dissection weighs
/// by them and they differ): the chordal start orders the same pose graph that the solve then orders again
/// (city10000: 4–5 ms each time; 10⁶ poses: 6 s of METIS), and a robust solve's patterns repeat.
static LAST: Mutex<Option<OrderFor>> = Mutex::new(None);

/// An order with the graph, and the block dimensions where they matter, it was computed for.
type OrderFor = ((BlockGraph, Option<Vec<u8>>), Vec<u32>);

/// The block elimination order for `m`: nested dissection from [`NESTED_DISSECTION_MIN_BLOCKS`] blocks on,
/// AMD on the blocks below or where METIS fails; the last order is reused for the same block graph (the
/// same order as computing it again: both are deterministic).
pub fn block_order(m: &BlockMatrix) -> Vec<u32> {
    block_order_of(BlockGraph::of(m), &m.block_dims())
}

/// [`block_order`] of a block graph whose blocks have `block_dim` scalars each.
pub fn block_order_of(graph: BlockGraph, block_dim: &[u8]) -> Vec<u32> {
    // AMD reads the graph only; nested dissection weighs the blocks by their dimensions, and alike where
    // they are all equal (the chordal start's 2 × 2 system and the solve's 3 × 3 one of a pose graph: at
    // 10⁶ poses METIS takes 6 s, once).
    let uniform = block_dim.windows(2).all(|w| w[0] == w[1]);
    let dims =
        (graph.len() >= NESTED_DISSECTION_MIN_BLOCKS && !uniform).then(|| block_dim.to_vec());
    if let Ok(last) = LAST.lock()
        && let Some(((g, d), order)) = last.as_ref()
        && *g == graph
        && *d == dims
    {
        return order.clone();
    }
    let order = order_of(&graph, block_dim);
    if let Ok(mut last) = LAST.lock() {
        *last = Some(((graph, dims), order.clone()));
    }
    order
}

/// [`block_order_of`] without the reuse.
fn order_of(graph: &BlockGraph, block_dim: &[u8]) -> Vec<u32> {
    if graph.len() < NESTED_DISSECTION_MIN_BLOCKS {
        return graph.amd();
    }
    // Nested dissection pays where elimination fills; where AMD's factor keeps within twice the graph's
    // edges (a chain, a tree, a long corridor), AMD's order is the leaner one (a chain: no fill, where
    // nested dissection's separators double L's blocks). A graph with many cycles almost always fills, so
    // there METIS starts on a second thread at once and AMD's trial runs beside it instead of before it
    // (10⁶ poses: AMD's 1.7 s hidden behind METIS's 6 s). The order is the same either way.
    let edges = graph.row_idx.len() / 2;
    let early = (edges >= graph.len() + graph.len() / CYCLIC_EDGES_PER_BLOCK)
        .then(|| Background::start(graph, block_dim))
        .flatten();
    let (amd, fill) = graph.amd_with_fill();
    if fill.is_some_and(|f| f <= AMD_FILL_KEPT * edges as f64) {
        // A nested dissection still running is not needed: it finishes on its own, its order dropped.
        return amd;
    }
    drop(amd);
    early
        .and_then(Background::join)
        .unwrap_or_else(|| graph.nested_dissection(block_dim))
        .unwrap_or_else(|| graph.amd())
}

/// [`order_of`] starts nested dissection beside AMD's trial on graphs with at least one edge per this many
/// blocks beyond a tree's (cycle rank ≥ 10 % of the blocks; a Manhattan world's is 35 %, a chain's 0).
const CYCLIC_EDGES_PER_BLOCK: usize = 10;

/// Whether a nested dissection runs in the background: one at a time, so that repeated analyses of graphs
/// that AMD orders well (whose background order is dropped unused) cannot pile up threads.
static RUNNING: AtomicBool = AtomicBool::new(false);

/// A nested dissection on its own thread.
struct Background {
    result: mpsc::Receiver<Option<Vec<u32>>>,
}

impl Background {
    /// Start ordering a copy of `graph`; `None` (order on the calling thread) on one thread
    /// (`GRAPHSLAM_THREADS=1` or one core), when a thread cannot be had, or while another background
    /// nested dissection runs.
    fn start(graph: &BlockGraph, block_dim: &[u8]) -> Option<Self> {
        if threads() < 2 || RUNNING.swap(true, AtomicOrdering::AcqRel) {
            return None;
        }
        let (g, dims) = (graph.clone(), block_dim.to_vec());
        let (send, result) = mpsc::sync_channel(1);
        let spawned = std::thread::Builder::new()
            .name("nested-dissection".into())
            .spawn(move || {
                let order = g.nested_dissection(&dims);
                drop(g);
                RUNNING.store(false, AtomicOrdering::Release);
                // The receiver is gone where AMD's order was kept; the order is then dropped.
                let _ = send.send(order);
            });
        if spawned.is_err() {
            RUNNING.store(false, AtomicOrdering::Release);
            return None;
        }
        Some(Self { result })
    }

    /// The order, once computed (`None` where the thread died: the caller orders again).
    fn join(self) -> Option<Option<Vec<u32>>> {
        self.result.recv().ok()
    }
}

/// [`block_order`] expanded to `m`'s scalars: the ordering the solver's Cholesky uses.
pub fn fill_reducing(m: &BlockMatrix) -> Permutation {
    expand(&block_order(m), &m.block_dims())
}

/// From this many entries of `L` on, the numeric factorization runs on [`FACTOR_THREADS`] threads.
pub const PARALLEL_MIN_FACTOR_LEN: usize = 20_000_000;

/// Threads of a large numeric factorization (the machine this is measured on has two cores); the
/// environment variable `GRAPHSLAM_THREADS` overrides it (1: sequential, the ordering too).
pub const FACTOR_THREADS: usize = 2;

/// Threads for the numeric factorization of a factor with `factor_len` entries: one below
/// [`PARALLEL_MIN_FACTOR_LEN`] (thread start-up and the smaller dense blocks would cost more than they
/// save), otherwise up to [`FACTOR_THREADS`], never more than the machine has. faer splits the dense work by
/// block sizes only, so the factor is the same bit for bit on one thread or two (checked on a 10⁶-pose
/// world: the same solution, bit for bit).
pub fn parallelism(factor_len: usize) -> faer::Par {
    let threads = threads();
    if factor_len < PARALLEL_MIN_FACTOR_LEN || threads < 2 {
        faer::Par::Seq
    } else {
        faer::Par::rayon(threads)
    }
}

/// The threads the factorization and the ordering may use: [`FACTOR_THREADS`], or `GRAPHSLAM_THREADS`
/// where set, never more than the machine has.
fn threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let wanted = std::env::var("GRAPHSLAM_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&t| t >= 1)
        .unwrap_or(FACTOR_THREADS);
    wanted.min(cores)
}

/// The scalar permutation that eliminates the blocks in `block_order`, each block's scalars together.
pub fn expand(block_order: &[u32], block_dim: &[u8]) -> Permutation {
    let mut offset = Vec::with_capacity(block_dim.len());
    let mut n = 0u32;
    for &d in block_dim {
        offset.push(n);
        n += d as u32;
    }
    let mut fwd = Vec::with_capacity(n as usize);
    for &b in block_order {
        let o = offset[b as usize];
        fwd.extend(o..o + block_dim[b as usize] as u32);
    }
    let mut inv = vec![0u32; n as usize];
    for (new, &old) in fwd.iter().enumerate() {
        inv[old as usize] = new as u32;
    }
    Permutation { fwd, inv }
}

/// Whether `fwd` is a permutation of `0..n` with `inv` its inverse.
pub fn is_valid<I: Index>(fwd: &[I], inv: &[I]) -> bool {
    let n = fwd.len();
    inv.len() == n
        && fwd
            .iter()
            .enumerate()
            .all(|(k, &o)| o.zx() < n && inv[o.zx()].zx() == k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expanded_block_order_keeps_each_blocks_scalars_together() {
        // Blocks of 3, 2, 1 scalars, eliminated as 2, 0, 1.
        let p = expand(&[2, 0, 1], &[3, 2, 1]);
        assert_eq!(p.fwd, [5, 0, 1, 2, 3, 4]);
        assert!(is_valid(&p.fwd, &p.inv));
        assert_eq!(p.inv[5], 0);
    }

    #[test]
    fn block_amd_eliminates_the_leaves_of_a_star_before_its_centre() {
        // Block 0 is joined to every other: minimum degree keeps it for last (at most the one before).
        let pairs: Vec<(usize, usize)> = (1..8).map(|k| (k, 0)).collect();
        let perm = BlockGraph::new(8, || pairs.iter().copied()).amd();
        let mut sorted = perm.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..8).collect::<Vec<u32>>());
        let pos = perm.iter().position(|&b| b == 0).unwrap();
        assert!(pos >= 6, "centre eliminated at {pos}: {perm:?}");
    }

    /// A k×k grid of 3×3 blocks (a 2-D mesh, the shape of a city's pose graph).
    fn grid(k: usize) -> (Vec<usize>, Vec<usize>, Vec<(usize, usize)>) {
        let mut pairs = Vec::new();
        for r in 0..k {
            for c in 0..k {
                let v = r * k + c;
                if c + 1 < k {
                    pairs.push((v + 1, v));
                }
                if r + 1 < k {
                    pairs.push((v + k, v));
                }
            }
        }
        let dims = vec![3; k * k];
        let offsets = (0..k * k).map(|b| 3 * b).collect();
        (dims, offsets, pairs)
    }

    #[test]
    fn nested_dissection_is_a_deterministic_permutation_with_less_fill_than_amd_on_a_grid() {
        let (dims, offsets, pairs) = grid(60);
        let m = BlockMatrix::new(&dims, &offsets, pairs.iter().copied());
        let g = BlockGraph::of(&m);
        assert_eq!(g.len(), 3600);
        let nd = g
            .nested_dissection(&m.block_dims())
            .expect("METIS orders a grid");
        assert_eq!(nd, g.nested_dissection(&m.block_dims()).unwrap());
        let p = expand(&nd, &m.block_dims());
        assert!(is_valid(&p.fwd, &p.inv));
        // Fill of the factor with either ordering, through faer's symbolic factorization.
        let chol_nd = super::super::linear_system::Cholesky::with_ordering(&m, Some(&p)).unwrap();
        let amd = expand(&g.amd(), &m.block_dims());
        let chol_amd =
            super::super::linear_system::Cholesky::with_ordering(&m, Some(&amd)).unwrap();
        assert!(
            chol_nd.factor_len() < chol_amd.factor_len(),
            "nested dissection {} against AMD {}",
            chol_nd.factor_len(),
            chol_amd.factor_len()
        );
    }

    #[test]
    fn a_factorization_with_the_nested_dissection_order_solves_the_system() {
        let (dims, offsets, pairs) = grid(12);
        let mut m = BlockMatrix::new(&dims, &offsets, pairs.iter().copied());
        // A graph Laplacian (3 copies) plus the identity: symmetric positive definite.
        let eye = |s: f64| [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]];
        for &(a, b) in &pairs {
            m.add_block(m.pair(a, b).unwrap(), &eye(-1.0));
            m.add_block(m.pair(a, a).unwrap(), &eye(1.0));
            m.add_block(m.pair(b, b).unwrap(), &eye(1.0));
        }
        for b in 0..dims.len() {
            m.add_block(m.pair(b, b).unwrap(), &eye(1.0));
        }
        let g = BlockGraph::of(&m);
        let p = expand(
            &g.nested_dissection(&m.block_dims()).unwrap(),
            &m.block_dims(),
        );
        let mut chol = super::super::linear_system::Cholesky::with_ordering(&m, Some(&p)).unwrap();
        chol.factorize(&m).unwrap();
        let x: Vec<f64> = (0..m.n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut rhs = vec![0.0; m.n];
        m.multiply(&x, &mut rhs);
        chol.solve_in_place(&mut rhs);
        let err = rhs
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "largest error {err}");
    }

    #[test]
    fn nested_dissection_on_two_threads_at_once_gives_the_order_of_one() {
        // A robust solve's two starts (and tests) may order large graphs at the same time; METIS's one
        // random number generator would then serve both calls' draws in turn.
        let (dims, offsets, pairs) = grid(60);
        let m = BlockMatrix::new(&dims, &offsets, pairs.iter().copied());
        let g = BlockGraph::of(&m);
        let d = m.block_dims();
        let alone = g.nested_dissection(&d).expect("METIS orders a grid");
        for _ in 0..4 {
            let (a, b) = std::thread::scope(|s| {
                let a = s.spawn(|| g.nested_dissection(&d));
                let b = s.spawn(|| g.nested_dissection(&d));
                (a.join().unwrap(), b.join().unwrap())
            });
            assert_eq!(a.as_ref(), Some(&alone));
            assert_eq!(b.as_ref(), Some(&alone));
        }
    }

    #[test]
    fn nested_dissection_beside_amd_gives_the_order_of_one_thread() {
        // A grid of 5·10⁴ blocks has a cycle per block, so METIS starts beside AMD's trial; with the
        // background slot taken, the calling thread runs both in turn. Other tests may hold the slot at
        // the same time, which only moves where the order is computed.
        let k = 224;
        let (dims, _, pairs) = grid(k);
        let g = BlockGraph::new(k * k, || pairs.iter().copied());
        assert!(g.len() >= NESTED_DISSECTION_MIN_BLOCKS);
        let d: Vec<u8> = dims.iter().map(|&d| d as u8).collect();
        let beside = order_of(&g, &d);
        while RUNNING.swap(true, AtomicOrdering::SeqCst) {
            std::thread::yield_now();
        }
        let alone = order_of(&g, &d);
        RUNNING.store(false, AtomicOrdering::SeqCst);
        assert_eq!(beside, alone);
        // The grid fills under AMD, so the order is METIS's.
        assert_eq!(beside, g.nested_dissection(&d).unwrap());
        // A chain as long keeps AMD's order (it has no cycle: nothing starts in the background).
        let n = NESTED_DISSECTION_MIN_BLOCKS;
        let chain = BlockGraph::new(n, || (1..n).map(|b| (b, b - 1)));
        assert_eq!(order_of(&chain, &vec![3; n]), chain.amd());
    }

    #[test]
    fn repeated_and_reversed_pairs_are_one_edge() {
        let g = BlockGraph::new(3, || [(1, 0), (0, 1), (1, 0), (2, 2), (2, 1)].into_iter());
        assert_eq!(g.col_ptr, [0, 1, 3, 4]);
        assert_eq!(g.row_idx, [1, 0, 2, 1]);
    }
}
