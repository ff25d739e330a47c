//! Sparse LU of the Newton matrix `I - gamma J` by faer.
//!
//! Three rates, three calls (as diffsol's linear-solver trait has them): the symbolic
//! analysis (fill-reducing ordering, elimination structure) once per run in
//! [`SparseLu::new`]; the numeric factorisation per Newton-matrix update in
//! [`SparseLu::factor`]; the solve per Newton iteration in [`SparseLu::solve_in_place`].
//! Scratch memory is allocated once; the factor values are reused in place.

use crate::newton::pattern::Pattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

/// Why a factorisation or solve failed.
#[derive(Clone, Debug, PartialEq)]
pub struct LuFailure(pub String);

impl std::fmt::Display for LuFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "sparse LU: {}", self.0)
    }
}

/// Sparse LU with a fixed pattern.
pub struct SparseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    factor_mem: MemBuffer,
    solve_mem: MemBuffer,
    factored: bool,
}

impl std::fmt::Debug for SparseLu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseLu")
            .field("n", &self.n)
            .field("nnz", &self.row_idx.len())
            .field("factored", &self.factored)
            .finish()
    }
}

impl SparseLu {
    /// Symbolic analysis of `pattern`, done once.
    pub fn new(pattern: &Pattern) -> Result<Self, LuFailure> {
        let n = pattern.dim();
        let col_ptr = pattern.col_ptr().to_vec();
        let row_idx = pattern.row_idx().to_vec();
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_lu(sym, Default::default())
            .map_err(|e| LuFailure(format!("symbolic analysis failed: {e:?}")))?;
        let factor_mem = MemBuffer::try_new(
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|_| LuFailure("out of memory for the factorisation scratch".into()))?;
        let solve_mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
            .map_err(|_| LuFailure("out of memory for the solve scratch".into()))?;
        Ok(SparseLu {
            n,
            col_ptr,
            row_idx,
            symbolic,
            numeric: NumericLu::new(),
            factor_mem,
            solve_mem,
            factored: false,
        })
    }

    /// Numeric factorisation of the matrix with `values` on the pattern.
    pub fn factor(&mut self, values: &[f64]) -> Result<(), LuFailure> {
        debug_assert_eq!(values.len(), self.row_idx.len());
        self.factored = false;
        let sym = SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(sym, values);
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                a,
                Par::Seq,
                MemStack::new(&mut self.factor_mem),
                Default::default(),
            )
            .map_err(|e| LuFailure(format!("numeric factorisation failed: {e:?}")))?;
        self.factored = true;
        Ok(())
    }

    /// Solves `A x = b` in place (`b` becomes `x`) with the last factorisation.
    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), LuFailure> {
        if !self.factored {
            return Err(LuFailure("solve before a successful factorisation".into()));
        }
        let lu = faer::sparse::linalg::lu::LuRef::new_unchecked(&self.symbolic, &self.numeric);
        let rhs = MatMut::from_column_major_slice_mut(b, self.n, 1);
        lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.solve_mem));
        if b.iter().any(|v| !v.is_finite()) {
            return Err(LuFailure(
                "the solution is not finite (singular matrix)".into(),
            ));
        }
        Ok(())
    }
}
