//! Typed errors of the crate.

/// Errors returned by assembly and the solvers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PpeError {
    /// An array in the input has the wrong length.
    #[error("length mismatch for `{what}`: expected {expected}, got {got}")]
    LengthMismatch {
        /// Which array.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The CSR offsets are not a valid non-decreasing prefix array starting at 0.
    #[error("invalid offsets: {0}")]
    InvalidOffsets(String),
    /// A coupling refers to an unknown outside `0..n`.
    #[error("row {row}: column {col} out of range (n = {n})")]
    ColumnOutOfRange {
        /// Row of the offending coupling.
        row: usize,
        /// Offending column.
        col: usize,
        /// Number of unknowns.
        n: usize,
    },
    /// A coefficient (coupling or Dirichlet diagonal) is negative.
    #[error("{what} at index {index} is negative ({value})")]
    NegativeCoefficient {
        /// `"coupling"` or `"dirichlet_diag"`.
        what: &'static str,
        /// Index into the offending array.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A NaN or infinity was found in an input array.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which array (`"coupling"`, `"dirichlet_diag"`, `"rhs"`, `"x"`, ...).
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// Any other invalid input or parameter combination.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The (sparse direct or incomplete) factorisation failed, e.g. because the
    /// matrix is singular and no null-space treatment was requested.
    #[error("factorisation failed: {0}")]
    Factorisation(String),
    /// The iterative solver hit `max_iter` before reaching the tolerance.
    #[error(
        "not converged after {iterations} iterations: relative residual {residual:e} > rtol {rtol:e}"
    )]
    NotConverged {
        /// Iterations performed.
        iterations: usize,
        /// Relative residual `‖b − Ax‖₂ / ‖b‖₂` reached.
        residual: f64,
        /// Requested relative tolerance.
        rtol: f64,
    },
    /// The iteration broke down (non-positive curvature or a non-finite
    /// value appeared), which indicates an indefinite matrix or preconditioner.
    #[error("solver breakdown at iteration {iteration}: {reason}")]
    Breakdown {
        /// Iteration at which the breakdown was detected.
        iteration: usize,
        /// Description.
        reason: String,
    },
}
