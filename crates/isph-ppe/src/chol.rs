//! Thin wrapper around faer's sparse Cholesky (LLᵀ) with AMD ordering.
//!
//! The symbolic factorisation is computed once per sparsity pattern and
//! shared (`Arc`) between numeric factorisations. Numeric factorisation and
//! solves run with `faer::Par::Seq` (on few cores faer's rayon mode was
//! measured to be about 2× slower for this problem size).
//!
//! A singular pure-Neumann matrix is handled by *pinning* one unknown: its
//! row and column are replaced by `A_pp e_p` **inside the stored pattern**
//! (the off-diagonal entries become explicit zeros), so the same symbolic
//! factorisation can be reused.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use crate::error::PpeError;
use crate::kernels::CsrRef;

/// Shared symbolic factorisation.
pub(crate) type Symbolic = Arc<SymbolicCholesky<usize>>;

fn pattern(a: CsrRef<'_>) -> SymbolicSparseColMatRef<'_, usize> {
    // Invariant: every CsrRef passed here comes from this crate's assembly or
    // Galerkin products, which produce sorted, in-range rows, so the checked
    // constructor cannot panic. (Symmetric: CSR rows == CSC columns.)
    SymbolicSparseColMatRef::new_checked(a.nrows, a.ncols, a.ptr, None, a.idx)
}

/// Computes the AMD-ordered symbolic factorisation of a symmetric pattern
/// (faer picks the supernodal variant whenever its flop ratio heuristic
/// favours it, which is the case for PPE-sized matrices).
pub(crate) fn symbolic(a: CsrRef<'_>) -> Result<Symbolic, PpeError> {
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: SupernodalThreshold::AUTO,
        ..Default::default()
    };
    factorize_symbolic_cholesky(pattern(a), Side::Lower, SymmetricOrdering::Amd, params)
        .map(Arc::new)
        .map_err(|e| PpeError::Factorisation(format!("symbolic Cholesky: {e:?}")))
}

/// Numeric LLᵀ factor.
pub(crate) struct Chol {
    sym: Symbolic,
    l: Vec<f64>,
    pin: Option<usize>,
    mem: MemBuffer,
}

impl std::fmt::Debug for Chol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Chol")
            .field("n", &self.sym.nrows())
            .field("len_l", &self.l.len())
            .field("pin", &self.pin)
            .finish()
    }
}

/// Values of `a` with unknown `pin` decoupled (row and column replaced by the
/// diagonal entry only, pattern unchanged).
fn pinned_values(a: CsrRef<'_>, pin: usize) -> Vec<f64> {
    let mut v = a.val.to_vec();
    for k in a.ptr[pin]..a.ptr[pin + 1] {
        let j = a.idx[k];
        if j == pin {
            continue;
        }
        v[k] = 0.0;
        let row_j = &a.idx[a.ptr[j]..a.ptr[j + 1]];
        if let Ok(p) = row_j.binary_search(&pin) {
            v[a.ptr[j] + p] = 0.0;
        }
    }
    // A zero diagonal (isolated unknown) would make the pinned row singular.
    if let Ok(p) = a.idx[a.ptr[pin]..a.ptr[pin + 1]].binary_search(&pin) {
        let k = a.ptr[pin] + p;
        if v[k] <= 0.0 {
            v[k] = 1.0;
        }
    }
    v
}

impl Chol {
    /// Numeric factorisation of `a` (optionally pinned at `pin`) reusing the
    /// symbolic factorisation `sym` of its pattern.
    pub fn factor(sym: Symbolic, a: CsrRef<'_>, pin: Option<usize>) -> Result<Self, PpeError> {
        let pinned;
        let vals: &[f64] = match pin {
            Some(p) => {
                pinned = pinned_values(a, p);
                &pinned
            }
            None => a.val,
        };
        let mat = SparseColMatRef::new(pattern(a), vals);
        let mut l = vec![0.0f64; sym.len_val()];
        let par = Par::Seq;
        let fac_req = sym.factorize_numeric_llt_scratch::<f64>(par, Default::default());
        let solve_req = sym.solve_in_place_scratch::<f64>(1, par);
        let mut mem = MemBuffer::try_new(fac_req.or(solve_req))
            .map_err(|_| PpeError::Factorisation("out of memory".into()))?;
        sym.factorize_numeric_llt::<f64>(
            &mut l,
            mat,
            Side::Lower,
            LltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| {
            PpeError::Factorisation(format!(
                "numeric Cholesky: {e:?} (matrix not positive definite; \
                 singular systems need NullSpace::MeanZero)"
            ))
        })?;
        Ok(Self { sym, l, pin, mem })
    }

    /// Solves `A x = b` in place (`x` holds `b` on entry). With a pin, the
    /// pinned entry of `b` is ignored and the returned `x[pin]` is zero, which
    /// is the symmetric generalised inverse used for singular systems.
    pub fn solve_in_place(&mut self, x: &mut [f64]) {
        if let Some(p) = self.pin {
            x[p] = 0.0;
        }
        let n = x.len();
        let llt = LltRef::new(&self.sym, &self.l);
        let rhs = MatMut::from_column_major_slice_mut(x, n, 1);
        llt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.mem));
        if let Some(p) = self.pin {
            x[p] = 0.0;
        }
    }
}
