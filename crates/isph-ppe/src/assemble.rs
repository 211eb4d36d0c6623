//! Assembly of the exactly symmetric PPE matrix from a coupling graph.

use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use rayon::prelude::*;

use crate::error::PpeError;
use crate::kernels::{Csr32Ref, CsrRef, ROW_CHUNK};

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
    /// `u32` copy of the column indices for the iteration kernels.
    idx32: Vec<u32>,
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
        self.csr32().matvec(x, y);
        Ok(())
    }

    pub(crate) fn csr32(&self) -> Csr32Ref<'_> {
        // SAFETY: `idx32` mirrors the validated (in-range, n ≤ u32::MAX)
        // column indices of `mat`.
        unsafe {
            Csr32Ref::new_unchecked(
                self.n(),
                self.n(),
                self.row_ptr(),
                &self.idx32,
                self.values(),
            )
        }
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

    /// Like [`from_parts`](Self::from_parts) with the diagonal values and
    /// positions already known.
    pub(crate) fn from_parts_with_diag(
        n: usize,
        ptr: Vec<usize>,
        idx: Vec<usize>,
        val: Vec<f64>,
        diag: Vec<f64>,
        diag_pos: Vec<usize>,
        has_dirichlet: bool,
    ) -> Self {
        // Invariant: `ptr`/`idx` come from our own assembly, which produces
        // sorted, in-range, duplicate-free rows, so `new_checked` cannot panic.
        let idx32 = to_u32(n, &idx);
        let sym = SymbolicSparseColMat::new_checked(n, n, ptr, None, idx);
        Self {
            mat: SparseColMat::new(sym, val),
            idx32,
            diag,
            diag_pos,
            has_dirichlet,
        }
    }

    /// Builds a matrix from already validated CSR parts (sorted, in range,
    /// diagonal present in every row, pattern and values symmetric).
    #[allow(dead_code)]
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
        let idx32 = to_u32(n, &idx);
        let sym = SymbolicSparseColMat::new_checked(n, n, ptr, None, idx);
        Self {
            mat: SparseColMat::new(sym, val),
            idx32,
            diag,
            diag_pos,
            has_dirichlet,
        }
    }
}

/// Column indices (all `< n`, sorted rows from our assembly) as `u32`.
fn to_u32(n: usize, idx: &[usize]) -> Vec<u32> {
    assert!(n <= u32::MAX as usize);
    idx.par_iter().map(|&j| j as u32).collect()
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
    if let Some(k) = first_index(c.cols, |&j| j as usize >= n) {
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

/// Index of the first element satisfying `bad` (parallel over chunks: a
/// per-element `position_first` has a much higher constant).
fn first_index<T: Sync>(v: &[T], bad: impl Fn(&T) -> bool + Sync) -> Option<usize> {
    let c = v
        .par_chunks(crate::kernels::CHUNK)
        .position_first(|ch| ch.iter().any(&bad))?;
    let o = c * crate::kernels::CHUNK;
    v[o..].iter().position(&bad).map(|k| o + k)
}

fn check_coeffs(what: &'static str, v: &[f64]) -> Result<(), PpeError> {
    // Fast path: one fused pass (`!(x >= 0)` catches NaN and negatives,
    // infinities are caught by the `is_finite` test).
    if first_index(v, |&x| !(x >= 0.0 && x.is_finite())).is_none() {
        return Ok(());
    }
    if let Some(index) = first_index(v, |x| !x.is_finite()) {
        return Err(PpeError::NonFinite { what, index });
    }
    if let Some(index) = first_index(v, |&x| x < 0.0) {
        return Err(PpeError::NegativeCoefficient {
            what,
            index,
            value: v[index],
        });
    }
    Ok(())
}

/// Splits the row-aligned outputs `idx`/`val` (row `r` owns
/// `ptr[r]..ptr[r+1]`) into blocks of [`ROW_CHUNK`] rows, returned as
/// `(r0, r1, idx_block, val_block)` in row order.
#[allow(clippy::type_complexity)]
fn split_rows<'a, I, V>(
    ptr: &[usize],
    idx: &'a mut [I],
    val: &'a mut [V],
) -> Vec<(usize, usize, &'a mut [I], &'a mut [V])> {
    let n = ptr.len() - 1;
    let mut parts = Vec::with_capacity(n.div_ceil(ROW_CHUNK));
    let (mut ri, mut rv) = (idx, val);
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + ROW_CHUNK).min(n);
        let len = ptr[r1] - ptr[r0];
        let (hi, ti) = std::mem::take(&mut ri).split_at_mut(len);
        let (hv, tv) = std::mem::take(&mut rv).split_at_mut(len);
        parts.push((r0, r1, hi, hv));
        ri = ti;
        rv = tv;
        r0 = r1;
    }
    parts
}

/// Position of `key` in the sorted short slice `row` (branch-free counting
/// scan for short rows, which vectorises; binary search for long ones).
#[inline]
fn find_sorted(row: &[u32], key: u32) -> Option<usize> {
    let p = if row.len() <= 64 {
        row.iter().map(|&c| usize::from(c < key)).sum()
    } else {
        row.partition_point(|&c| c < key)
    };
    (p < row.len() && row[p] == key).then_some(p)
}

/// Sorts the first `w` entries of `(oi, ov)` by column (stable insertion
/// sort: rows are short and usually already sorted), then sums duplicated
/// columns in input order. Returns the merged length.
#[inline]
fn sort_merge_row(oi: &mut [u32], ov: &mut [f64], w: usize) -> usize {
    let mut sorted = true;
    for i in 1..w {
        if oi[i] < oi[i - 1] {
            sorted = false;
            break;
        }
    }
    if !sorted {
        for i in 1..w {
            let (ki, vi) = (oi[i], ov[i]);
            let mut j = i;
            while j > 0 && oi[j - 1] > ki {
                oi[j] = oi[j - 1];
                ov[j] = ov[j - 1];
                j -= 1;
            }
            oi[j] = ki;
            ov[j] = vi;
        }
    }
    let mut m = 0usize;
    for i in 0..w {
        if m > 0 && oi[m - 1] == oi[i] {
            ov[m - 1] += ov[i];
        } else {
            oi[m] = oi[i];
            ov[m] = ov[i];
            m += 1;
        }
    }
    m
}

/// Assembles the PPE matrix from a coupling graph.
///
/// Steps (all O(nnz) for bounded neighbour counts, parallel over blocks of
/// rows, and free of scheduling-dependent floating-point reductions, hence
/// bit-identical for any number of threads):
///
/// 1. every row's couplings are stably sorted by column (an insertion sort
///    that is skipped for already sorted rows), self couplings are dropped
///    and duplicates are summed in input order, giving `m_ab`;
/// 2. the coefficients are symmetrised: `c̄_ab = c̄_ba = (m_ab + m_ba) / 2`.
///    **When only one side has the coupling, the other is taken as zero, so
///    the symmetrised coefficient is half of it.** (SPH neighbour lists are
///    normally symmetric, so this only matters for asymmetric input.)
///    `m_ba` is found by a binary search in the (sorted, short) row `b`;
///    couplings present on one side only are collected and inserted into the
///    other side's row (sequential sort of that usually empty list);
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
    let mut m_idx = vec![0u32; nnz_in];
    let mut m_val = vec![0.0f64; nnz_in];
    let mut m_len = vec![0usize; n];
    split_rows(offsets, &mut m_idx, &mut m_val)
        .into_par_iter()
        .zip(m_len.par_chunks_mut(ROW_CHUNK))
        .for_each(|((r0, r1, bi, bv), lens)| {
            let base = offsets[r0];
            for r in r0..r1 {
                let (s, e) = (offsets[r], offsets[r + 1]);
                let (oi, ov) = (&mut bi[s - base..e - base], &mut bv[s - base..e - base]);
                let mut w = 0;
                for q in s..e {
                    let j = c.cols[q];
                    if j as usize != r {
                        oi[w] = j;
                        ov[w] = c.coeffs[q];
                        w += 1;
                    }
                }
                lens[r - r0] = sort_merge_row(oi, ov, w);
            }
        });
    let m_idx = &m_idx;
    let m_val = &m_val;
    let m_len = &m_len;
    let row_m = |r: usize| {
        let s = offsets[r];
        (&m_idx[s..s + m_len[r]], &m_val[s..s + m_len[r]])
    };

    // Step 2: transposed values t_ab = m_ba (0 when absent), and the list of
    // couplings (a, b) missing from row b, as (b, a, m_ab).
    let mut t_val = vec![0.0f64; nnz_in];
    let mut dummy = vec![(); nnz_in];
    let missing_parts: Vec<Vec<(u32, u32, f64)>> = split_rows(offsets, &mut t_val, &mut dummy)
        .into_par_iter()
        .map(|(r0, r1, bt, _)| {
            let base = offsets[r0];
            let mut missing = Vec::new();
            for r in r0..r1 {
                let (a, av) = row_m(r);
                let ot = &mut bt[offsets[r] - base..];
                for (k, &j) in a.iter().enumerate() {
                    let (bj, bvj) = row_m(j as usize);
                    match find_sorted(bj, r as u32) {
                        Some(p) => ot[k] = bvj[p],
                        None => {
                            ot[k] = 0.0;
                            missing.push((j, r as u32, av[k]));
                        }
                    }
                }
            }
            missing
        })
        .collect();
    drop(dummy);
    let t_val = &t_val;
    let mut missing: Vec<(u32, u32, f64)> = missing_parts.into_iter().flatten().collect();
    // (row, col) pairs are unique: sort by row, then column.
    missing.sort_unstable_by_key(|&(b, a, _)| (b, a));
    let mut x_ptr = vec![0usize; if missing.is_empty() { 0 } else { n + 1 }];
    if !missing.is_empty() {
        for &(b, _, _) in &missing {
            x_ptr[b as usize + 1] += 1;
        }
        for i in 0..n {
            x_ptr[i + 1] += x_ptr[i];
        }
    }
    let extra = |r: usize| -> &[(u32, u32, f64)] {
        if missing.is_empty() {
            &[]
        } else {
            &missing[x_ptr[r]..x_ptr[r + 1]]
        }
    };

    let mut ptr = vec![0usize; n + 1];
    for r in 0..n {
        ptr[r + 1] = ptr[r] + m_len[r] + 1 + extra(r).len();
    }
    let nnz = ptr[n];
    let mut idx = vec![0usize; nnz];
    let mut val = vec![0.0f64; nnz];
    let mut diag = vec![0.0f64; n];
    let mut diag_pos = vec![0usize; n];
    let dd = c.dirichlet_diag;

    // Step 3: fill the symmetrised rows and the diagonal.
    let ptr_ref = &ptr;
    split_rows(&ptr, &mut idx, &mut val)
        .into_par_iter()
        .zip(diag.par_chunks_mut(ROW_CHUNK))
        .zip(diag_pos.par_chunks_mut(ROW_CHUNK))
        .for_each(|(((r0, r1, bi, bv), dg), dp)| {
            let base = ptr_ref[r0];
            for r in r0..r1 {
                let (s, e) = (ptr_ref[r] - base, ptr_ref[r + 1] - base);
                let (oi, ov) = (&mut bi[s..e], &mut bv[s..e]);
                let (a, av) = row_m(r);
                let at = &t_val[offsets[r]..offsets[r] + a.len()];
                let x = extra(r);
                let (mut i, mut j, mut k) = (0, 0, 0);
                let mut diag_at = usize::MAX;
                let mut diag_sum = 0.0;
                while i < a.len() || j < x.len() {
                    let ca = a.get(i).map_or(u32::MAX as usize + 1, |&v| v as usize);
                    let cb = x.get(j).map_or(u32::MAX as usize + 1, |v| v.1 as usize);
                    let (col, sv, tv) = if ca < cb {
                        i += 1;
                        (ca, av[i - 1], at[i - 1])
                    } else {
                        j += 1;
                        (cb, 0.0, x[j - 1].2)
                    };
                    if diag_at == usize::MAX && col > r {
                        diag_at = k;
                        k += 1;
                    }
                    // m_ab + m_ba is bitwise equal to m_ba + m_ab: exact symmetry.
                    let cbar = 0.5 * (sv + tv);
                    diag_sum += cbar;
                    oi[k] = col;
                    ov[k] = -cbar;
                    k += 1;
                }
                if diag_at == usize::MAX {
                    diag_at = k;
                }
                let d = diag_sum + dd.map_or(0.0, |d| d[r]);
                oi[diag_at] = r;
                ov[diag_at] = d;
                dg[r - r0] = d;
                dp[r - r0] = ptr_ref[r] + diag_at;
            }
        });
    let has_dirichlet = dd.is_some_and(|d| d.iter().any(|&v| v > 0.0));
    Ok(PpeMatrix::from_parts_with_diag(
        n,
        ptr,
        idx,
        val,
        diag,
        diag_pos,
        has_dirichlet,
    ))
}

#[cfg(test)]
mod tests {
    //! Bitwise comparison with the straightforward reference assembly
    //! (per-row sort, sequential transpose) it replaced.
    use super::*;

    mod reference {
        use super::super::*;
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
        pub(super) fn assemble(c: &Couplings<'_>) -> Result<PpeMatrix, PpeError> {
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
    }

    fn lcg(s: &mut u64) -> u64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *s >> 33
    }

    #[test]
    fn matches_reference_bitwise() {
        for (n, per_row, spread, dir) in [
            (3000usize, 9usize, 7u64, false),
            (5000, 24, 60, true),
            (1, 2, 1, false),
            (0, 0, 1, false),
        ] {
            let mut seed = n as u64 + 1;
            let mut off = vec![0];
            let mut cols = Vec::new();
            let mut coeffs = Vec::new();
            for a in 0..n {
                for _ in 0..per_row {
                    let o = (lcg(&mut seed) % (2 * spread + 1)) as i64 - spread as i64;
                    // ~10 % of the couplings one-sided (dropped on the other side).
                    if lcg(&mut seed).is_multiple_of(10) && o > 0 {
                        continue;
                    }
                    cols.push((a as i64 + o).rem_euclid(n as i64) as u32);
                    coeffs.push((lcg(&mut seed) % 1000) as f64 * 0.0137);
                }
                off.push(cols.len());
            }
            let d: Vec<f64> = (0..n)
                .map(|i| if i % 17 == 0 { 2.5 } else { 0.0 })
                .collect();
            let cp = Couplings {
                n,
                offsets: &off,
                cols: &cols,
                coeffs: &coeffs,
                dirichlet_diag: dir.then_some(&d[..]),
            };
            let x = assemble(&cp).unwrap();
            let y = reference::assemble(&cp).unwrap();
            assert_eq!(x.row_ptr(), y.row_ptr());
            assert_eq!(x.col_idx(), y.col_idx());
            let bits = |v: &[f64]| v.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(x.values()), bits(y.values()));
            assert_eq!(bits(x.diag()), bits(y.diag()));
            assert_eq!(x.diag_pos(), y.diag_pos());
            assert_eq!(x.has_dirichlet(), y.has_dirichlet());
        }
    }
}
