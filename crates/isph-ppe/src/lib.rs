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
//! # Example
//!
//! The 5-point Laplacian on the `m × m` interior nodes of the unit square
//! (spacing `h = 1/(m+1)`), with homogeneous Dirichlet data: a coupling to a
//! missing neighbour becomes a Dirichlet diagonal term. The right-hand side
//! `2π² sin πx sin πy` has the solution `sin πx sin πy`.
//!
//! ```rust
//! use isph_ppe::{assemble, Couplings, PpeSolver, SolveParams, SolverKind};
//! use std::f64::consts::PI;
//!
//! let m = 15;
//! let h = 1.0 / (m + 1) as f64;
//! let c = 1.0 / (h * h);
//! let (mut offsets, mut cols, mut coeffs) = (vec![0], vec![], vec![]);
//! let mut diag = vec![0.0; m * m];
//! let (mut rhs, mut exact) = (vec![], vec![]);
//! for j in 0..m {
//!     for i in 0..m {
//!         for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
//!             let (ii, jj) = (i as i64 + di, j as i64 + dj);
//!             if (0..m as i64).contains(&ii) && (0..m as i64).contains(&jj) {
//!                 cols.push((jj * m as i64 + ii) as u32);
//!                 coeffs.push(c);
//!             } else {
//!                 diag[j * m + i] += c; // the boundary node holds p = 0
//!             }
//!         }
//!         offsets.push(cols.len());
//!         let (x, y) = ((i + 1) as f64 * h, (j + 1) as f64 * h);
//!         exact.push((PI * x).sin() * (PI * y).sin());
//!         rhs.push(2.0 * PI * PI * exact[j * m + i]);
//!     }
//! }
//! let a = assemble(&Couplings {
//!     n: m * m,
//!     offsets: &offsets,
//!     cols: &cols,
//!     coeffs: &coeffs,
//!     dirichlet_diag: Some(&diag),
//! })
//! .unwrap();
//! assert!(a.has_dirichlet());
//!
//! let mut solver = PpeSolver::new();
//! // AMG-preconditioned CG (the default) from a zero initial guess
//! let params = SolveParams { rtol: 1e-10, ..SolveParams::default() };
//! let mut p = vec![0.0; m * m];
//! let info = solver.solve(&a, &rhs, &mut p, &params).unwrap();
//! // the returned residual is recomputed from the solution: within rtol
//! assert!(info.residual <= 1e-10, "{info:?}");
//! let err = p.iter().zip(&exact).map(|(p, e)| (p - e).abs()).fold(0.0, f64::max);
//! // second-order discretisation error π²h²/12 = 0.32 % of the peak at h = 1/16
//! assert!(err < 5e-3, "max error {err}");
//!
//! // the sparse direct solver gives the same discrete solution
//! let mut q = vec![0.0; m * m];
//! let direct = SolveParams { solver: SolverKind::Cholesky, ..params };
//! PpeSolver::new().solve(&a, &rhs, &mut q, &direct).unwrap();
//! let diff = p.iter().zip(&q).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
//! // both solves stop at rtol 1e-10 on a matrix of condition number ≈ 100
//! assert!(diff < 1e-7, "PCG vs Cholesky {diff}");
//! ```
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
