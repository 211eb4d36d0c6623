//! Assembly of the exactly symmetric PPE matrix from a coupling graph.

use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use rayon::prelude::*;

use crate::error::PpeError;
use crate::kernels::{CsrRef, ROW_CHUNK};

/// Borrowed coupling graph of the PPE, in CSR-like layout.
///
/// Row `a` (one unknown) owns the couplings `offsets[a]..offsets[a + 1]` of
/// `cols` / `coeffs`; coupling `k` contributes `coeffs[k] · (p_a − p_{cols[k]})`
/// to `(L p)_a`. Duplicated columns are summed and self couplings
/// (`cols[k] == a`, e.g. a particle coupled to its own periodic image) are
/// dropped because they contribute `c (p_a − p_a) = 0`.
#[derive(Clone, Copy, Debug)]
pub struct Couplings<'a> {
    /// Number of unknowns.
    pub n: usize,
    /// Row offsets, length `n + 1`, non-decreasing, `offsets[0] == 0`,
    /// `offsets[n] == cols.len()`.
    pub offsets: &'a [usize],
    /// Column (neighbour unknown) of every coupling, each `< n`.
    pub cols: &'a [u32],
    /// Coupling coefficient `c_k ≥ 0` (finite) of every coupling.
    pub coeffs: &'a [f64],
    /// Optional Dirichlet diagonal `d_a ≥ 0` (finite), length `n`.
    pub dirichlet_diag: Option<&'a [f64]>,
}

/// The assembled PPE matrix: symmetric, full (upper and lower) storage with
/// sorted indices. Because it is symmetric, the CSR and CSC layouts coincide,
/// so [`row_ptr`](Self::row_ptr)/[`col_idx`](Self::col_idx) are also the
/// column pointers / row indices of [`as_faer`](Self::as_faer).
///
/// Diagonal entries are always stored (even when zero), off-diagonal entries
/// are `−c̄_ab ≤ 0` with `c̄` the symmetrised coefficient.
#[derive(Clone, Debug)]
pub struct PpeMatrix {
    mat: SparseColMat<usize, f64>,
    diag: Vec<f64>,
    diag_pos: Vec<usize>,
    has_dirichlet: bool,
}

impl PpeMatrix {
    /// Number of unknowns.
    pub fn n(&self) -> usize {
        self.diag.len()
    }

    /// Number of stored non-zeros (including the diagonal).
    pub fn nnz(&self) -> usize {
        self.col_idx().len()
    }

    /// Row pointers (length `n + 1`).
    pub fn row_ptr(&self) -> &[usize] {
        self.mat.symbolic().col_ptr()
    }

    /// Column indices, sorted within each row.
    pub fn col_idx(&self) -> &[usize] {
        self.mat.symbolic().row_idx()
    }

    /// Values matching [`col_idx`](Self::col_idx).
    pub fn values(&self) -> &[f64] {
        self.mat.val()
    }

    /// Diagonal `A_aa = Σ_b c̄_ab + d_a`.
    pub fn diag(&self) -> &[f64] {
        &self.diag
    }

    /// Position of the diagonal entry of each row inside
    /// [`values`](Self::values).
    pub fn diag_pos(&self) -> &[usize] {
        &self.diag_pos
    }

    /// Whether any Dirichlet diagonal entry is strictly positive. When false,
    /// every row sums to zero and the matrix is singular.
    pub fn has_dirichlet(&self) -> bool {
        self.has_dirichlet
    }

    /// The matrix as a faer sparse column matrix (symmetric, full storage).
    pub fn as_faer(&self) -> SparseColMatRef<'_, usize, f64> {
        self.mat.as_ref()
    }

    /// `y ← A x` (parallel over rows, deterministic).
    ///
    /// # Errors
    /// [`PpeError::LengthMismatch`] if `x` or `y` does not have length `n`.
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) -> Result<(), PpeError> {
        check_len("x", self.n(), x.len())?;
        check_len("y", self.n(), y.len())?;
        self.csr().matvec(x, y);
        Ok(())
    }

    pub(crate) fn csr(&self) -> CsrRef<'_> {
        CsrRef {
            nrows: self.n(),
            ncols: self.n(),
            ptr: self.row_ptr(),
            idx: self.col_idx(),
            val: self.values(),
        }
    }

    /// Builds a matrix from already validated CSR parts (sorted, in range,
    /// diagonal present in every row, pattern and values symmetric).
    pub(crate) fn from_parts(
        n: usize,
        ptr: Vec<usize>,
        idx: Vec<usize>,
        val: Vec<f64>,
        has_dirichlet: bool,
    ) -> Self {
        let diag_pos: Vec<usize> = (0..n)
            .into_par_iter()
            .map(|r| {
                let row = &idx[ptr[r]..ptr[r + 1]];
                // Invariant: the diagonal is stored in every row.
                ptr[r] + row.binary_search(&r).unwrap_or(0)
            })
            .collect();
        let diag = diag_pos.par_iter().map(|&p| val[p]).collect();
        // Invariant: `ptr`/`idx` come from our own assembly, which produces
        // sorted, in-range, duplicate-free rows, so `new_checked` cannot panic.
        let sym = SymbolicSparseColMat::new_checked(n, n, ptr, None, idx);
        Self {
            mat: SparseColMat::new(sym, val),
            diag,
            diag_pos,
            has_dirichlet,
        }
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), PpeError> {
    if expected == got {
        Ok(())
    } else {
        Err(PpeError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

fn validate(c: &Couplings<'_>) -> Result<(), PpeError> {
    let n = c.n;
    if n > u32::MAX as usize {
        return Err(PpeError::InvalidInput(format!(
            "n = {n} exceeds the u32 column index range"
        )));
    }
    check_len("offsets", n + 1, c.offsets.len())?;
    check_len("coeffs", c.cols.len(), c.coeffs.len())?;
    if c.offsets[0] != 0 {
        return Err(PpeError::InvalidOffsets(format!(
            "offsets[0] = {} (must be 0)",
            c.offsets[0]
        )));
    }
    if let Some(a) = c.offsets.windows(2).position(|w| w[1] < w[0]) {
        return Err(PpeError::InvalidOffsets(format!(
            "offsets decrease at row {a}: {} > {}",
            c.offsets[a],
            c.offsets[a + 1]
        )));
    }
    if c.offsets[n] != c.cols.len() {
        return Err(PpeError::InvalidOffsets(format!(
            "offsets[n] = {} but cols.len() = {}",
            c.offsets[n],
            c.cols.len()
        )));
    }
    if let Some(k) = c.cols.par_iter().position_first(|&j| j as usize >= n) {
        // Locate the row of coupling k (offsets are non-decreasing).
        let row = c.offsets.partition_point(|&o| o <= k).saturating_sub(1);
        return Err(PpeError::ColumnOutOfRange {
            row,
            col: c.cols[k] as usize,
            n,
        });
    }
    check_coeffs("coupling", c.coeffs)?;
    if let Some(d) = c.dirichlet_diag {
        check_len("dirichlet_diag", n, d.len())?;
        check_coeffs("dirichlet_diag", d)?;
    }
    Ok(())
}

fn check_coeffs(what: &'static str, v: &[f64]) -> Result<(), PpeError> {
    if let Some(index) = v.par_iter().position_first(|x| !x.is_finite()) {
        return Err(PpeError::NonFinite { what, index });
    }
    if let Some(index) = v.par_iter().position_first(|&x| x < 0.0) {
        return Err(PpeError::NegativeCoefficient {
            what,
            index,
            value: v[index],
        });
    }
    Ok(())
}

/// Runs `f(row, out_idx, out_val)` for every row in parallel blocks, where the
/// output of row `r` is the disjoint range `ptr[r]..ptr[r+1]`.
fn par_fill_rows<F>(ptr: &[usize], idx: &mut [usize], val: &mut [f64], f: F)
where
    F: Fn(usize, &mut [usize], &mut [f64]) + Sync,
{
    let n = ptr.len() - 1;
    // Split the outputs into per-block slices sequentially (O(n / ROW_CHUNK)).
    let mut parts = Vec::with_capacity(n.div_ceil(ROW_CHUNK));
    let (mut ri, mut rv) = (idx, val);
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + ROW_CHUNK).min(n);
        let len = ptr[r1] - ptr[r0];
        let (hi, ti) = ri.split_at_mut(len);
        let (hv, tv) = rv.split_at_mut(len);
        parts.push((r0, r1, hi, hv));
        ri = ti;
        rv = tv;
        r0 = r1;
    }
    parts.into_par_iter().for_each(|(r0, r1, bi, bv)| {
        let base = ptr[r0];
        for r in r0..r1 {
            let (s, e) = (ptr[r] - base, ptr[r + 1] - base);
            f(r, &mut bi[s..e], &mut bv[s..e]);
        }
    });
}

/// Assembles the PPE matrix from a coupling graph.
///
/// Steps (all O(nnz) for bounded neighbour counts, parallel over rows, and
/// free of scheduling-dependent floating-point reductions, hence bit-identical
/// for any number of threads):
///
/// 1. every row's couplings are stably sorted by column, self couplings are
///    dropped and duplicates are summed in input order, giving `m_ab`
///    (the per-row sort costs O(k log k) for a row of length k);
/// 2. the coefficients are symmetrised: `c̄_ab = c̄_ba = (m_ab + m_ba) / 2`.
///    **When only one side has the coupling, the other is taken as zero, so
///    the symmetrised coefficient is half of it.** (SPH neighbour lists are
///    normally symmetric, so this only matters for asymmetric input.)
///    The transpose needed for this is a sequential O(nnz) counting sort;
/// 3. off-diagonal entries are `−c̄_ab`; the diagonal is
///    `Σ_b c̄_ab + d_a` summed in increasing column order, so every row of
///    a `d = 0` matrix sums to zero up to the rounding of that sum.
///
/// Because `m_ab + m_ba` and `m_ba + m_ab` are bitwise equal in IEEE
/// arithmetic, the result is *exactly* symmetric: `A_ij == A_ji` bitwise.
///
/// # Errors
/// [`PpeError::LengthMismatch`], [`PpeError::InvalidOffsets`],
/// [`PpeError::ColumnOutOfRange`], [`PpeError::NonFinite`] or
/// [`PpeError::NegativeCoefficient`] for invalid input.
pub fn assemble(c: &Couplings<'_>) -> Result<PpeMatrix, PpeError> {
    validate(c)?;
    let n = c.n;
    let offsets = c.offsets;

    // Step 1: merged rows written into the prefix of each input row range.
    let nnz_in = c.cols.len();
    let mut m_idx = vec![0usize; nnz_in];
    let mut m_val = vec![0.0f64; nnz_in];
    par_fill_rows(offsets, &mut m_idx, &mut m_val, |r, oi, ov| {
        let (s, e) = (offsets[r], offsets[r + 1]);
        let mut pairs: Vec<(usize, f64)> = (s..e)
            .map(|q| (c.cols[q] as usize, c.coeffs[q]))
            .filter(|&(j, _)| j != r)
            .collect();
        // Stable sort: duplicates are summed in input order (deterministic).
        pairs.sort_by_key(|p| p.0);
        let mut w = 0usize;
        for (j, v) in pairs {
            if w > 0 && oi[w - 1] == j {
                ov[w - 1] += v;
            } else {
                oi[w] = j;
                ov[w] = v;
                w += 1;
            }
        }
        // Mark the end of the merged prefix with a sentinel column.
        if w < oi.len() {
            oi[w] = usize::MAX;
        }
    });
    let m_len: Vec<usize> = (0..n)
        .into_par_iter()
        .map(|r| {
            let row = &m_idx[offsets[r]..offsets[r + 1]];
            row.iter()
                .position(|&j| j == usize::MAX)
                .unwrap_or(row.len())
        })
        .collect();

    // Step 2a: transpose of the merged matrix m (sequential counting sort;
    // rows of the transpose come out sorted because rows are visited in order).
    let mut t_ptr = vec![0usize; n + 1];
    for r in 0..n {
        for &j in &m_idx[offsets[r]..offsets[r] + m_len[r]] {
            t_ptr[j + 1] += 1;
        }
    }
    for i in 0..n {
        t_ptr[i + 1] += t_ptr[i];
    }
    let t_nnz = t_ptr[n];
    let mut t_idx = vec![0usize; t_nnz];
    let mut t_val = vec![0.0f64; t_nnz];
    {
        let mut next = t_ptr.clone();
        for r in 0..n {
            let s = offsets[r];
            for q in s..s + m_len[r] {
                let j = m_idx[q];
                let p = next[j];
                next[j] += 1;
                t_idx[p] = r;
                t_val[p] = m_val[q];
            }
        }
    }

    // Step 2b: union pattern sizes (+1 for the diagonal).
    let row_m = |r: usize| {
        let s = offsets[r];
        (&m_idx[s..s + m_len[r]], &m_val[s..s + m_len[r]])
    };
    let row_t = |r: usize| {
        (
            &t_idx[t_ptr[r]..t_ptr[r + 1]],
            &t_val[t_ptr[r]..t_ptr[r + 1]],
        )
    };
    let counts: Vec<usize> = (0..n)
        .into_par_iter()
        .map(|r| {
            let (a, _) = row_m(r);
            let (b, _) = row_t(r);
            let (mut i, mut j, mut k) = (0, 0, 0);
            while i < a.len() || j < b.len() {
                let ca = a.get(i).copied().unwrap_or(usize::MAX);
                let cb = b.get(j).copied().unwrap_or(usize::MAX);
                if ca <= cb {
                    i += 1;
                }
                if cb <= ca {
                    j += 1;
                }
                k += 1;
            }
            k + 1
        })
        .collect();
    let mut ptr = vec![0usize; n + 1];
    for r in 0..n {
        ptr[r + 1] = ptr[r] + counts[r];
    }
    let nnz = ptr[n];
    let mut idx = vec![0usize; nnz];
    let mut val = vec![0.0f64; nnz];
    let dd = c.dirichlet_diag;

    // Step 3: fill the symmetrised rows and the diagonal.
    par_fill_rows(&ptr, &mut idx, &mut val, |r, oi, ov| {
        let (a, av) = row_m(r);
        let (b, bv) = row_t(r);
        let (mut i, mut j, mut k) = (0, 0, 0);
        let mut diag_at = usize::MAX;
        let mut diag_sum = 0.0;
        while i < a.len() || j < b.len() {
            let ca = a.get(i).copied().unwrap_or(usize::MAX);
            let cb = b.get(j).copied().unwrap_or(usize::MAX);
            let col = ca.min(cb);
            if diag_at == usize::MAX && col > r {
                diag_at = k;
                k += 1;
            }
            let mut s = 0.0;
            let mut t = 0.0;
            if ca == col {
                s = av[i];
                i += 1;
            }
            if cb == col {
                t = bv[j];
                j += 1;
            }
            // m_ab + m_ba is bitwise equal to m_ba + m_ab: exact symmetry.
            let cbar = 0.5 * (s + t);
            diag_sum += cbar;
            oi[k] = col;
            ov[k] = -cbar;
            k += 1;
        }
        if diag_at == usize::MAX {
            diag_at = k;
        }
        oi[diag_at] = r;
        ov[diag_at] = diag_sum + dd.map_or(0.0, |d| d[r]);
    });
    let has_dirichlet = dd.is_some_and(|d| d.iter().any(|&v| v > 0.0));
    Ok(PpeMatrix::from_parts(n, ptr, idx, val, has_dirichlet))
}
