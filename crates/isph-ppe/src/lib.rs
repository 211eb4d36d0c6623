//! Assembly and solution of the pressure Poisson equation (PPE) of the
//! incompressible SPH (ISPH) projection method.
//!
//! # Equation
//!
//! The crate never sees particles: it sees a *coupling graph* and its
//! coefficients. For every unknown `a` (one fluid particle) the caller passes a
//! list of couplings `(b, c_ab)` with `c_ab ≥ 0` and optionally a Dirichlet
//! diagonal `d_a ≥ 0`. The discrete operator is
//!
//! ```text
//! (L p)_a = Σ_k c_k (p_a − p_{col_k}) + d_a p_a
//! ```
//!
//! which is minus the SPH discretisation of `∇·(1/ρ ∇p)` of the projection
//! step (design baseline: Cummins & Rudman 1999,
//! [doi:10.1006/jcph.1999.6246](https://doi.org/10.1006/jcph.1999.6246);
//! Shao & Lo 2003,
//! [doi:10.1016/S0309-1708(03)00030-7](https://doi.org/10.1016/S0309-1708(03)00030-7)).
//! After [`assemble`] symmetrises the coefficients the matrix is symmetric
//! positive semi-definite, and when `d = 0` (pure Neumann / periodic problem)
//! every row sums to zero so the constant vector spans the null space.
//!
//! # Workflow
//!
//! 1. Build a [`Couplings`] view over the caller's CSR-like arrays (periodic
//!    images already mapped to their parent's unknown; duplicates and
//!    self-couplings are allowed).
//! 2. [`assemble`] it into an exactly symmetric [`PpeMatrix`].
//! 3. Solve with a long-lived [`PpeSolver`] (it caches the symbolic Cholesky
//!    factorisation, preconditioners and work vectors between time steps)
//!    using [`SolveParams`]: a sparse direct [`SolverKind::Cholesky`] or
//!    [`SolverKind::Pcg`] with a Jacobi, IC(0) or aggregation-AMG
//!    [`Preconditioner`].
//!
//! # Determinism
//!
//! Assembly and every solver are bit-for-bit reproducible independently of
//! the number of rayon threads: parallel loops only ever write disjoint
//! outputs, and every floating-point reduction is performed over fixed-size
//! chunks whose partial sums are combined in a fixed order.

#![warn(missing_docs)]

mod amg;
mod assemble;
mod chol;
mod error;
mod ic0;
mod kernels;
mod solver;

pub use assemble::{assemble, assemble_reusing, Couplings, PpeMatrix};
pub use error::PpeError;
pub use solver::{
    NullSpace, PpeSolver, Preconditioner, ReusedFineLevel, SolveInfo, SolveParams, SolverKind,
};
