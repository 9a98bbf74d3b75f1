//! How a block pattern is laid out: its distinct pairs, the stored arrays of one storage order and triangle,
//! the scalar pattern they imply, and the blocks' elimination order.

use super::{SolveError, index32};

/// The distinct off-diagonal block pairs `(min, max)` of `pairs`, sorted.
///
/// A counting sort by the smaller block, then each bucket's larger blocks sorted: linear in the pairs
/// but for the buckets, which hold a block's few neighbours. A comparison sort of all the pairs was
/// most of this function's time, and this function 3 % of a robust solve's, which re-analyses its
/// pattern as the weights change (docs/DESIGN.md, decision 56).
pub(super) fn off_diagonal_pairs(
    nb: usize,
    pairs: impl IntoIterator<Item = (usize, usize)>,
) -> Result<Vec<(u32, u32)>, SolveError> {
    index32(nb)?;
    let mut raw: Vec<(u32, u32)> = Vec::new();
    for (a, b) in pairs {
        if a != b {
            raw.push((a.min(b) as u32, a.max(b) as u32));
        }
    }
    index32(raw.len())?;
    // start[a]..start[a + 1]: where the pairs of smaller block a go.
    let mut start = vec![0u32; nb + 1];
    for &(a, _) in &raw {
        start[a as usize + 1] += 1;
    }
    for a in 0..nb {
        start[a + 1] += start[a];
    }
    let mut next = start.clone();
    let mut larger = vec![0u32; raw.len()];
    for &(a, b) in &raw {
        let slot = &mut next[a as usize];
        larger[*slot as usize] = b;
        *slot += 1;
    }
    drop((raw, next));
    let mut off = Vec::with_capacity(larger.len());
    for a in 0..nb {
        let bucket = &mut larger[start[a] as usize..start[a + 1] as usize];
        bucket.sort_unstable();
        let mut last = None;
        for &b in bucket.iter() {
            if last != Some(b) {
                off.push((a as u32, b));
                last = Some(b);
            }
        }
    }
    off.shrink_to_fit();
    Ok(off)
}

/// The stored arrays of a block pattern in one storage order and triangle.
pub(super) struct Arrays {
    pub(super) col_ptr: Vec<u32>,
    pub(super) row_idx: Vec<u32>,
    pub(super) pair_blocks: Vec<(u32, u32)>,
    pub(super) col_pairs: Vec<u32>,
    pub(super) pair_rel: Vec<u32>,
    /// Scalar offset of each storage position.
    pub(super) soff: Vec<usize>,
}

/// Lay out the pattern with the off-diagonal pairs `off` (`(min, max)` in the caller's numbering), block
/// `block_at[p]` at storage position `p`, storing the upper triangle if `upper`.
pub(super) fn arrays(
    block_dim: &[usize],
    off: &[(u32, u32)],
    pos: Option<&[u32]>,
    block_at: Option<&[u32]>,
    upper: bool,
) -> Result<Arrays, SolveError> {
    let at = |p: usize| block_at.map_or(p, |b| b[p] as usize);
    let dim = |p: usize| block_dim[at(p)];
    let (pair_blocks, col_pairs) = block_columns(block_dim.len(), off, pos, upper)?;
    let nnz: usize = pair_blocks
        .iter()
        .map(|&(r, c)| {
            let (dr, dc) = (dim(r as usize), dim(c as usize));
            if r == c { dc * (dc + 1) / 2 } else { dr * dc }
        })
        .sum();
    index32(nnz)?;
    let mut soff = Vec::with_capacity(block_dim.len());
    let mut n = 0;
    for p in 0..block_dim.len() {
        soff.push(n);
        n += dim(p);
    }
    index32(n)?;
    let blocks = Blocks {
        pair_blocks: &pair_blocks,
        col_pairs: &col_pairs,
        soff: &soff,
        dim: &dim,
        upper,
    };
    let (col_ptr, row_idx, pair_rel) = blocks.scalar_pattern(n, nnz);
    Ok(Arrays {
        col_ptr,
        row_idx,
        pair_blocks,
        col_pairs,
        pair_rel,
        soff,
    })
}

/// Each stored pair `(row, col)`, column by column, and where each column's pairs start.
type BlockColumns = (Vec<(u32, u32)>, Vec<u32>);

/// The stored pairs `(row, col)` in storage positions, column by column with the diagonal first (last
/// when `upper`), and where each column's pairs start.
fn block_columns(
    nb: usize,
    off: &[(u32, u32)],
    pos: Option<&[u32]>,
    upper: bool,
) -> Result<BlockColumns, SolveError> {
    // Stored off-diagonal pairs as (col, row) in storage positions, sorted.
    let mut stored: Vec<(u32, u32)> = off
        .iter()
        .map(|&(a, b)| {
            let (pa, pb) = match pos {
                Some(pos) => (pos[a as usize], pos[b as usize]),
                None => (a, b),
            };
            let (lo, hi) = (pa.min(pb), pa.max(pb));
            if upper { (hi, lo) } else { (lo, hi) }
        })
        .collect();
    if pos.is_some() || upper {
        stored.sort_unstable();
    }
    let mut pair_blocks = Vec::with_capacity(nb + stored.len());
    let mut col_pairs = Vec::with_capacity(nb + 1);
    let mut k = 0;
    for c in 0..nb as u32 {
        col_pairs.push(index32(pair_blocks.len())?);
        if !upper {
            pair_blocks.push((c, c));
        }
        while k < stored.len() && stored[k].0 == c {
            pair_blocks.push((stored[k].1, c));
            k += 1;
        }
        if upper {
            pair_blocks.push((c, c));
        }
    }
    col_pairs.push(index32(pair_blocks.len())?);
    Ok((pair_blocks, col_pairs))
}

/// The block columns of [`arrays`], read to lay out the scalar pattern.
struct Blocks<'a, D: Fn(usize) -> usize> {
    pair_blocks: &'a [(u32, u32)],
    col_pairs: &'a [u32],
    soff: &'a [usize],
    dim: &'a D,
    upper: bool,
}

impl<D: Fn(usize) -> usize> Blocks<'_, D> {
    /// The scalar CSC pattern (`n` columns, `nnz` entries: column pointers and row indices) and each
    /// off-diagonal pair's first row within its block column's stack of rows.
    fn scalar_pattern(&self, n: usize, nnz: usize) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let (dim, upper) = (self.dim, self.upper);
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(nnz);
        let mut pair_rel = vec![0u32; self.pair_blocks.len()];
        col_ptr.push(0);
        for c in 0..self.col_pairs.len() - 1 {
            let pairs = self.col_pairs[c] as usize..self.col_pairs[c + 1] as usize;
            let dc = dim(c);
            // Each column of the block holds the off-diagonal pairs' rows in the same places.
            let mut rel = 0;
            for p in pairs.clone() {
                let r = self.pair_blocks[p].0 as usize;
                if r == c {
                    if upper {
                        pair_rel[p] = rel;
                    }
                } else {
                    pair_rel[p] = rel;
                    rel += dim(r) as u32;
                }
            }
            for j in 0..dc {
                for p in pairs.clone() {
                    let r = self.pair_blocks[p].0 as usize;
                    let (first, last) = if r != c {
                        (self.soff[r], self.soff[r] + dim(r))
                    } else if upper {
                        (self.soff[c], self.soff[c] + j + 1)
                    } else {
                        (self.soff[c] + j, self.soff[c] + dc)
                    };
                    row_idx.extend(first as u32..last as u32);
                }
                col_ptr.push(row_idx.len() as u32);
            }
        }
        (col_ptr, row_idx, pair_rel)
    }
}

/// The elimination order of the blocks (AMD, or nested dissection for large graphs) as positions: the
/// position of each block and the block at each position.
pub(super) fn block_order(block_dim: &[usize], off: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
    let nb = block_dim.len();
    let graph = crate::solve::ordering::BlockGraph::new(nb, || {
        off.iter().map(|&(a, b)| (a as usize, b as usize))
    });
    let dims: Vec<u8> = block_dim.iter().map(|&d| d as u8).collect();
    let mut pos = vec![0u32; nb];
    for (k, &b) in crate::solve::ordering::block_order_of(graph, &dims)
        .iter()
        .enumerate()
    {
        pos[b as usize] = k as u32;
    }
    let mut block_at = vec![0u32; nb];
    for (b, &p) in pos.iter().enumerate() {
        block_at[p as usize] = b as u32;
    }
    (pos, block_at)
}

/// The lower triangle of the pattern of `off` with the blocks at positions `pos`, by column position: each
/// column's first entry in `rows` (`start`, `nb + 1` of them) and the row position of each entry.
pub(super) fn lower_pattern(nb: usize, off: &[(u32, u32)], pos: &[u32]) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; nb + 1];
    for &(a, b) in off {
        start[pos[a as usize].min(pos[b as usize]) as usize + 1] += 1;
    }
    for c in 0..nb {
        start[c + 1] += start[c];
    }
    let mut rows = vec![0u32; off.len()];
    let mut fill_at = start.clone();
    for &(a, b) in off {
        let (pa, pb) = (pos[a as usize], pos[b as usize]);
        let c = pa.min(pb) as usize;
        rows[fill_at[c]] = pa.max(pb);
        fill_at[c] += 1;
    }
    (start, rows)
}

/// The position of each block in `order`, when `order` is a permutation of `nb` blocks.
pub(super) fn positions(order: &[u32], nb: usize) -> Option<Vec<u32>> {
    if order.len() != nb {
        return None;
    }
    let mut pos = vec![u32::MAX; nb];
    for (k, &b) in order.iter().enumerate() {
        let slot = pos.get_mut(b as usize)?;
        if *slot != u32::MAX {
            return None;
        }
        *slot = k as u32;
    }
    Some(pos)
}
