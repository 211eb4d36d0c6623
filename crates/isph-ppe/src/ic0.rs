//! Zero fill-in incomplete Cholesky, IC(0).
//!
//! `L` has the pattern of the lower triangle of `A` and satisfies
//! `(L Lᵀ)_ij = A_ij` on that pattern. For M-matrices (our Laplacian:
//! positive diagonal, non-positive off-diagonals, weak diagonal dominance) the
//! factorisation exists (Meijerink & van der Vorst 1977). For robustness, if a
//! pivot becomes non-positive or tiny (`≤ 1e-12 · A_ii`, which can happen
//! for the last pivot of a singular pure-Neumann matrix when no fill is
//! dropped), the factorisation is restarted on the shifted matrix
//! `A + α diag(A)` (Manteuffel 1980) with α = 1e-3, 4e-3, 1.6e-2, … up to ten
//! attempts. The shift only changes the preconditioner, never the system
//! solved by CG.

use crate::error::PpeError;
use crate::kernels::CsrRef;

/// IC(0) factor stored by rows (columns sorted, diagonal last in each row).
#[derive(Debug, Clone)]
pub(crate) struct Ic0 {
    ptr: Vec<usize>,
    idx: Vec<usize>,
    val: Vec<f64>,
    /// Shift α used (0 when none was needed).
    pub shift: f64,
}

impl Ic0 {
    /// Factorises the lower triangle of the symmetric matrix `a`.
    pub fn new(a: CsrRef<'_>) -> Result<Self, PpeError> {
        let n = a.nrows;
        // Lower-triangle pattern (including the diagonal, last in each row).
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        let mut idx = Vec::new();
        let mut aval = Vec::new();
        for r in 0..n {
            let mut has_diag = false;
            for k in a.ptr[r]..a.ptr[r + 1] {
                let c = a.idx[k];
                if c < r {
                    idx.push(c);
                    aval.push(a.val[k]);
                } else if c == r {
                    has_diag = true;
                    idx.push(c);
                    aval.push(a.val[k]);
                }
            }
            if !has_diag {
                return Err(PpeError::Factorisation(format!(
                    "IC(0): row {r} has no diagonal entry"
                )));
            }
            ptr.push(idx.len());
        }
        let mut shift = 0.0;
        for _attempt in 0..10 {
            if let Some(val) = factor(n, &ptr, &idx, &aval, shift) {
                return Ok(Self {
                    ptr,
                    idx,
                    val,
                    shift,
                });
            }
            shift = if shift == 0.0 { 1e-3 } else { shift * 4.0 };
        }
        Err(PpeError::Factorisation(
            "IC(0) broke down even with diagonal shift".into(),
        ))
    }

    /// `z ← (L Lᵀ)⁻¹ r` (sequential triangular solves).
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        let n = r.len();
        let (ptr, idx, val) = (&self.ptr, &self.idx, &self.val);
        // Forward: L y = r.
        for i in 0..n {
            let (s, e) = (ptr[i], ptr[i + 1]);
            let mut t = r[i];
            for k in s..e - 1 {
                t -= val[k] * z[idx[k]];
            }
            z[i] = t / val[e - 1];
        }
        // Backward: Lᵀ z = y (column-oriented sweep over the rows of L).
        for i in (0..n).rev() {
            let (s, e) = (ptr[i], ptr[i + 1]);
            let zi = z[i] / val[e - 1];
            z[i] = zi;
            for k in s..e - 1 {
                z[idx[k]] -= val[k] * zi;
            }
        }
    }
}

/// One IC(0) attempt with diagonal shift `alpha`; `None` on breakdown.
fn factor(n: usize, ptr: &[usize], idx: &[usize], aval: &[f64], alpha: f64) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; aval.len()];
    // pos[c] = position of column c in the current row, or usize::MAX.
    let mut pos = vec![usize::MAX; n];
    for i in 0..n {
        let (s, e) = (ptr[i], ptr[i + 1]);
        for k in s..e {
            pos[idx[k]] = k;
        }
        let mut diag_acc = 0.0;
        for k in s..e - 1 {
            let j = idx[k];
            // L_ij = (A_ij − Σ_{m<j} L_im L_jm) / L_jj over the common pattern.
            let mut t = aval[k];
            let (sj, ej) = (ptr[j], ptr[j + 1]);
            for q in sj..ej - 1 {
                let p = pos[idx[q]];
                if p != usize::MAX && p < k {
                    t -= l[p] * l[q];
                }
            }
            let lij = t / l[ej - 1];
            l[k] = lij;
            diag_acc += lij * lij;
        }
        let aii = aval[e - 1];
        let piv = aii * (1.0 + alpha) - diag_acc;
        for k in s..e {
            pos[idx[k]] = usize::MAX;
        }
        let ok = piv.is_finite() && piv > 1e-12 * aii;
        if !ok {
            return None;
        }
        l[e - 1] = piv.sqrt();
    }
    Some(l)
}
