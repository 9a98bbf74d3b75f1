//! Where a block pair's entries go in [`BlockMatrix`]'s values, worked out once per pattern
//! ([`BlockMatrix::scatter`]), and the additions through it ([`BlockMatrix::add_scattered`]): what each
//! linearization does for every block of every factor (DESIGN 42).

use super::BlockMatrix;

/// A block pair's place in [`BlockMatrix`]'s values ([`BlockMatrix::scatter`]): the value index of each of
/// its columns' first stored entry, the top bit of the first telling that the stored block is the
/// transpose of what is added. The block's dimensions and whether it is a diagonal block are the caller's
/// to know (a factor's variables), so a slot costs 12 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scatter([u32; 3]);

/// The bit of [`Scatter`]'s first start that marks a transposed block.
const SCATTER_TRANSPOSED: u32 = 1 << 31;

impl Scatter {
    #[inline]
    fn start(&self, j: usize) -> usize {
        (self.0[j] & !SCATTER_TRANSPOSED) as usize
    }
    #[inline]
    fn transposed(&self) -> bool {
        self.0[0] & SCATTER_TRANSPOSED != 0
    }
}

/// [`BlockMatrix::add_scattered`] for an `R × C` block (a pose graph's 3 × 3: every loop unrolled).
#[inline]
fn add_scattered_dims<const R: usize, const C: usize>(
    values: &mut [f64],
    s: &Scatter,
    diagonal: Option<bool>,
    m: &[[f64; 3]; 3],
) {
    match diagonal {
        None if !s.transposed() => {
            for j in 0..C {
                let b = s.start(j);
                let col = &mut values[b..b + R];
                for i in 0..R {
                    col[i] += m[i][j];
                }
            }
        }
        None => {
            for j in 0..C {
                let b = s.start(j);
                let col = &mut values[b..b + R];
                for i in 0..R {
                    col[i] += m[j][i];
                }
            }
        }
        Some(false) => {
            for j in 0..C {
                let b = s.start(j);
                let col = &mut values[b..b + R - j];
                for i in j..R {
                    col[i - j] += m[i][j];
                }
            }
        }
        Some(true) => {
            for j in 0..C {
                let b = s.start(j);
                let col = &mut values[b..b + j + 1];
                for i in 0..=j {
                    col[i] += m[i][j];
                }
            }
        }
    }
}

/// [`add_scattered_dims`] for any dimensions `(dr, dc)` of the stored block.
fn add_scattered_any(
    values: &mut [f64],
    s: &Scatter,
    (dr, dc): (usize, usize),
    diagonal: Option<bool>,
    m: &[[f64; 3]; 3],
) {
    for j in 0..dc {
        let b = s.start(j);
        match diagonal {
            None if !s.transposed() => (0..dr).for_each(|i| values[b + i] += m[i][j]),
            None => (0..dr).for_each(|i| values[b + i] += m[j][i]),
            Some(false) => (j..dr).for_each(|i| values[b + i - j] += m[i][j]),
            Some(true) => (0..=j).for_each(|i| values[b + i] += m[i][j]),
        }
    }
}

impl BlockMatrix {
    /// Where [`BlockMatrix::add_block`] puts pair `pair`'s entries, worked out once: a linearization adds
    /// to the same blocks every time, and the lookups behind each addition (the pair's blocks, their
    /// dimensions, the storage's column starts) cost a fifth of a pose graph's linearization. `None` when a
    /// value index does not fit 31 bits.
    pub fn scatter(&self, pair: (usize, bool)) -> Option<Scatter> {
        let (p, transposed) = pair;
        let (dr, dc, diagonal) = self.pair_dims(p);
        let starts = self.starts(p);
        let mut s = [0u32; 3];
        for j in 0..dc {
            s[j] = u32::try_from(starts[j] + dr)
                .ok()
                .filter(|&end| end < SCATTER_TRANSPOSED)?
                - dr as u32;
        }
        if transposed && !diagonal {
            s[0] |= SCATTER_TRANSPOSED;
        }
        Some(Scatter(s))
    }

    /// Hints the processor to load the first value of each of `s`'s columns into the cache
    /// ([`super::super::linear_system::LinearSystem::linearize`] asks a few factors ahead).
    #[inline]
    pub fn prefetch_scattered(&self, s: &Scatter) {
        #[cfg(target_arch = "x86_64")]
        for j in 0..3 {
            if let Some(v) = self.values.get(s.start(j)) {
                use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
                // SAFETY: a prefetch only hints the cache; it reads nothing the program sees, and the
                // address is of a live element. SSE is part of every x86-64 target.
                unsafe { _mm_prefetch::<_MM_HINT_T0>((v as *const f64).cast::<i8>()) };
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = s;
    }

    /// [`BlockMatrix::add_block`] through its [`BlockMatrix::scatter`], for a block of `dims` (rows,
    /// columns), `diagonal` when it is a block of the diagonal.
    #[inline]
    pub fn add_scattered(
        &mut self,
        s: &Scatter,
        dims: (usize, usize),
        diagonal: bool,
        m: &[[f64; 3]; 3],
    ) {
        let diagonal = diagonal.then(|| self.upper());
        if dims == (3, 3) {
            add_scattered_dims::<3, 3>(&mut self.values, s, diagonal, m);
        } else {
            // The stored block's dimensions: those of `m`, or of its transpose.
            let stored = if s.transposed() {
                (dims.1, dims.0)
            } else {
                dims
            };
            add_scattered_any(&mut self.values, s, stored, diagonal, m);
        }
    }
}
