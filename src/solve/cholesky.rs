//! The sparse Cholesky factorization `Ω = LLᵀ` through faer: the symbolic analysis once, then numeric
//! factorizations and solves of the same pattern, with `L` in double or single precision.

use super::SolveError;
use super::block_matrix::BlockMatrix;
use dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError as DenseLltError;
use faer::sparse::SparseColMatRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky, simplicial, supernodal,
};
use faer::{Conj, MatMut, Par, Side};
use std::sync::Arc;

/// Sparse Cholesky `Ω = LLᵀ` with the symbolic part (ordering, elimination tree, supernodes) computed once
/// and reused for every numeric factorization of the same pattern.
///
/// Of a matrix stored in a fill-reducing order ([`BlockMatrix::try_new_ordered`]) it takes the symbolic
/// analysis and factorizes the stored values directly with faer's simplicial or supernodal kernel; of any
/// other it computes an AMD ordering of the scalar pattern, and faer permutes a copy of the values into it at
/// each factorization.
///
/// `L` is held in the precision `T`: [`Cholesky`] (`f64`) for exact solves, [`Cholesky32`] (`f32`) for a
/// preconditioner of half the memory and bandwidth ([`super::mixed`]), whose solves take and give `f64`.
pub struct CholeskyOf<T: Precision> {
    symbolic: Arc<SymbolicCholesky<u32>>,
    l_values: Vec<T>,
    buffer: MemBuffer,
    factored: bool,
    /// For a matrix stored in the factor's order: the caller's scalar of each of the factor's unknowns.
    scalar: Option<Arc<[u32]>>,
    /// The size of `buffer`.
    buffer_bytes: usize,
    /// Threads of the numeric factorization ([`super::ordering::parallelism`]).
    par: Par,
    /// A right-hand side in the factor's order and precision: permuting in place follows the permutation's
    /// cycles, one cache miss after another (0.4 s each way for 3·10⁶ unknowns, where a gather into a
    /// second vector takes 0.02 s).
    permuted: Vec<T>,
    /// The same in double precision for the supernodal factor's substitutions ([`super::substitution`]),
    /// and their buffer.
    permuted64: Vec<f64>,
    work: Vec<f64>,
}

/// The sparse Cholesky factorization in double precision: every exact solve.
pub type Cholesky = CholeskyOf<f64>;

/// The same in single precision: half the memory, a preconditioner only ([`super::mixed`]).
pub type Cholesky32 = CholeskyOf<f32>;

/// The scalar `L` is stored in: `f64`, or `f32` for a preconditioner.
pub trait Precision: faer::traits::RealField + Copy {
    /// `v` rounded to this precision.
    fn narrow(v: f64) -> Self;
    /// `self` as `f64`.
    fn widen(self) -> f64;
    /// `Ω`'s values in this precision (borrowed where they already are).
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]>;
}

impl Precision for f64 {
    fn narrow(v: f64) -> Self {
        v
    }
    fn widen(self) -> f64 {
        self
    }
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]> {
        std::borrow::Cow::Borrowed(v)
    }
}

impl Precision for f32 {
    fn narrow(v: f64) -> Self {
        v as f32
    }
    fn widen(self) -> f64 {
        f64::from(self)
    }
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]> {
        std::borrow::Cow::Owned(v.iter().map(|&x| x as f32).collect())
    }
}

impl<T: Precision> CholeskyOf<T> {
    /// Entries of the factor `L` (its fill included): the memory, and a measure of the work, of one
    /// numeric factorization.
    pub fn factor_len(&self) -> usize {
        self.l_values.len()
    }

    /// Whether faer chose its supernodal factorization for this pattern.
    pub fn is_supernodal(&self) -> bool {
        matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// Bytes the factorization holds: `L`'s values, its symbolic structure's index arrays (the row indices
    /// and column or supernode pointers, and the permutation of an unordered matrix) and the work space.
    pub fn heap_bytes(&self) -> usize {
        let index = std::mem::size_of::<u32>();
        let symbolic = match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => (s.col_ptr().len() + s.row_idx().len()) * index,
            SymbolicCholeskyRaw::Supernodal(s) => {
                (s.supernode_begin().len()
                    + s.col_ptr_for_row_idx().len()
                    + s.col_ptr_for_val().len()
                    + s.row_idx().len())
                    * index
            }
        };
        // An ordered matrix's scalar map is shared with it and counted there.
        let perm = self.symbolic.perm().map_or(0, |p| 2 * p.len() * index);
        (self.l_values.capacity() + self.permuted.capacity()) * std::mem::size_of::<T>()
            + (self.permuted64.capacity() + self.work.capacity()) * std::mem::size_of::<f64>()
            + symbolic
            + perm
            + self.buffer_bytes
    }

    /// The symbolic factorization of `matrix`'s pattern; the numbers are factored later. A matrix stored in
    /// its fill-reducing order brings its own analysis; any other is ordered on its blocks
    /// ([`super::ordering::fill_reducing`]: AMD, or nested dissection for large graphs).
    pub fn new(matrix: &BlockMatrix) -> Result<Self, SolveError> {
        match matrix.stored_order() {
            Some(_) => Self::with_ordering(matrix, None),
            None => Self::with_ordering(matrix, Some(&super::ordering::fill_reducing(matrix))),
        }
    }

    /// The symbolic factorization of an unordered `matrix` with a given fill-reducing permutation of its
    /// scalars (`None`, or one that is not a permutation of them: faer's AMD on the scalar pattern). A
    /// matrix stored in its own order keeps that order's analysis.
    pub fn with_ordering(
        matrix: &BlockMatrix,
        perm: Option<&super::ordering::Permutation>,
    ) -> Result<Self, SolveError> {
        if let Some((symbolic, scalar)) = matrix.stored_order() {
            let Some(symbolic) = symbolic else {
                return Err(SolveError::LinearAlgebra(
                    "this matrix is factorized in place, not by faer".into(),
                ));
            };
            return Self::build(matrix, symbolic.clone(), Some(scalar.clone()));
        }
        let ordering = match perm {
            Some(p) if p.fwd.len() == matrix.n && super::ordering::is_valid(&p.fwd, &p.inv) => {
                SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(
                    &p.fwd, &p.inv, matrix.n,
                ))
            }
            _ => SymmetricOrdering::Amd,
        };
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            ordering,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolveError::LinearAlgebra(format!("{e:?}")))?;
        Self::build(matrix, Arc::new(symbolic), None)
    }

    /// The factorization's storage for `symbolic`; `scalar`: the matrix is stored in the factor's order.
    fn build(
        matrix: &BlockMatrix,
        symbolic: Arc<SymbolicCholesky<u32>>,
        scalar: Option<Arc<[u32]>>,
    ) -> Result<Self, SolveError> {
        let par = super::ordering::parallelism(symbolic.len_val());
        let factor_req = match (&scalar, symbolic.raw()) {
            (None, _) => symbolic.factorize_numeric_llt_scratch::<T>(par, Default::default()),
            (Some(_), SymbolicCholeskyRaw::Simplicial(_)) => {
                simplicial::factorize_simplicial_numeric_llt_scratch::<u32, T>(matrix.n)
            }
            (Some(_), SymbolicCholeskyRaw::Supernodal(s)) => {
                supernodal::factorize_supernodal_numeric_llt_scratch::<u32, T>(
                    s,
                    par,
                    Default::default(),
                )
            }
        };
        let req = factor_req.or(symbolic.solve_in_place_scratch::<T>(1, par));
        let l_values = vec![T::narrow(0.0); symbolic.len_val()];
        Ok(Self {
            buffer_bytes: req.size_bytes(),
            symbolic,
            l_values,
            buffer: MemBuffer::try_new(req).map_err(|_| {
                SolveError::LinearAlgebra("out of memory for the factorization".into())
            })?,
            factored: false,
            scalar,
            par,
            permuted: Vec::new(),
            permuted64: Vec::new(),
            work: Vec::new(),
        })
    }

    /// Numeric factorization. On failure returns the scalar index (in the matrix's own numbering) of the
    /// pivot that was not positive: an unknown the system does not constrain.
    pub fn factorize(&mut self, matrix: &BlockMatrix) -> Result<(), usize> {
        self.factored = false;
        let values = T::values(&matrix.values);
        let a = SparseColMatRef::new(matrix.symbolic(), &values[..]);
        let stack = MemStack::new(&mut self.buffer);
        let res = match (&self.scalar, self.symbolic.raw()) {
            (None, _) => self
                .symbolic
                .factorize_numeric_llt::<T>(
                    &mut self.l_values,
                    a,
                    Side::Lower,
                    Default::default(),
                    self.par,
                    stack,
                    Default::default(),
                )
                .map(|_| ()),
            (Some(_), SymbolicCholeskyRaw::Simplicial(s)) => {
                simplicial::factorize_simplicial_numeric_llt::<u32, T>(
                    &mut self.l_values,
                    a,
                    Default::default(),
                    s,
                    stack,
                )
                .map(|_| ())
            }
            (Some(_), SymbolicCholeskyRaw::Supernodal(s)) => {
                supernodal::factorize_supernodal_numeric_llt::<u32, T>(
                    &mut self.l_values,
                    a,
                    Default::default(),
                    s,
                    self.par,
                    stack,
                    Default::default(),
                )
                .map(|_| ())
            }
        };
        match res {
            Ok(()) => {
                self.factored = true;
                Ok(())
            }
            Err(DenseLltError::NonPositivePivot { index }) => {
                let index = index.min(matrix.n.saturating_sub(1));
                Err(match (&self.scalar, self.symbolic.perm()) {
                    (Some(s), _) => s[index] as usize,
                    (None, Some(p)) => p.arrays().0[index] as usize,
                    (None, None) => index,
                })
            }
        }
    }

    /// The symbolic factorization (ordering, simplicial or supernodal structure) and the values of `L` from
    /// the last successful [`Cholesky::factorize`]: what selected inversion ([`super::covariance`]) reads.
    pub fn factor(&self) -> Option<(&SymbolicCholesky<u32>, &[T])> {
        self.factored
            .then_some((&*self.symbolic, &self.l_values[..]))
    }

    /// For each unknown in the matrix's numbering, its index in the factor's numbering.
    pub fn factor_positions(&self) -> Vec<usize> {
        let n = self.symbolic.nrows();
        match (&self.scalar, self.symbolic.perm()) {
            (Some(s), _) => {
                let mut inv = vec![0; n];
                for (p, &i) in s.iter().enumerate() {
                    inv[i as usize] = p;
                }
                inv
            }
            (None, Some(p)) => p.arrays().1.iter().map(|&i| i as usize).collect(),
            (None, None) => (0..n).collect(),
        }
    }

    /// Solve `Ω x = rhs` in place with the last factorization (in `T`'s precision; with a supernodal
    /// factor in double precision whatever `L`'s, [`super::substitution`]).
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        debug_assert!(self.factored);
        if let SymbolicCholeskyRaw::Supernodal(s) = Arc::clone(&self.symbolic).raw() {
            return self.solve_supernodal(s, rhs);
        }
        let n = rhs.len();
        let llt = faer::sparse::linalg::cholesky::LltRef::<'_, u32, T>::new(
            &self.symbolic,
            &self.l_values,
        );
        // Into the factor's order and precision, and back. (faer permutes an unordered matrix's
        // right-hand side itself.)
        let x = &mut self.permuted;
        x.clear();
        match &self.scalar {
            Some(s) => x.extend(s.iter().map(|&i| T::narrow(rhs[i as usize]))),
            None => x.extend(rhs.iter().map(|&v| T::narrow(v))),
        }
        let mat = MatMut::from_column_major_slice_mut(x, n, 1);
        llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut self.buffer));
        match &self.scalar {
            Some(s) => {
                for (&i, &v) in s.iter().zip(x.iter()) {
                    rhs[i as usize] = v.widen();
                }
            }
            None => {
                for (r, &v) in rhs.iter_mut().zip(x.iter()) {
                    *r = v.widen();
                }
            }
        }
    }

    /// [`CholeskyOf::solve_in_place`] with a supernodal factor: the substitutions written out
    /// ([`super::substitution`]), in the factor's order.
    fn solve_supernodal(
        &mut self,
        symbolic: &faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky<u32>,
        rhs: &mut [f64],
    ) {
        // The caller's unknown of each of the factor's: the stored order's map, or faer's permutation.
        let order: Option<&[u32]> = match (&self.scalar, self.symbolic.perm()) {
            (Some(s), _) => Some(s),
            (None, Some(p)) => Some(p.arrays().0),
            (None, None) => None,
        };
        let x = &mut self.permuted64;
        x.clear();
        match order {
            Some(o) => x.extend(o.iter().map(|&i| rhs[i as usize])),
            None => x.extend_from_slice(rhs),
        }
        super::substitution::solve(symbolic, &self.l_values, x, &mut self.work);
        match order {
            Some(o) => {
                for (&i, &v) in o.iter().zip(x.iter()) {
                    rhs[i as usize] = v;
                }
            }
            None => rhs.copy_from_slice(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_and_names_singular_unknown() {
        let dims = [3, 3];
        let offs = [0, 3];
        let mut m = BlockMatrix::new(&dims, &offs, [(0, 1)]);
        let id = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        m.add_block(m.pair(0, 0).unwrap(), &id);
        m.add_block(m.pair(1, 1).unwrap(), &id);
        m.add_block(
            m.pair(0, 1).unwrap(),
            &[[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]],
        );
        let mut chol = Cholesky::new(&m).unwrap();
        chol.factorize(&m).unwrap();
        let x: Vec<f64> = (0..6).map(|i| i as f64 - 2.0).collect();
        let mut rhs = vec![0.0; 6];
        m.multiply(&x, &mut rhs);
        chol.solve_in_place(&mut rhs);
        for i in 0..6 {
            assert!((rhs[i] - x[i]).abs() < 1e-12);
        }
        // Make block 1's third coordinate unconstrained.
        let mut m2 = BlockMatrix::new(&dims, &offs, [(0, 1)]);
        m2.add_block(m2.pair(0, 0).unwrap(), &id);
        m2.add_block(
            m2.pair(1, 1).unwrap(),
            &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
        );
        let mut chol2 = Cholesky::new(&m2).unwrap();
        assert_eq!(chol2.factorize(&m2), Err(5));
    }
}
