//! Assembly of the exactly symmetric PPE matrix from a coupling graph.

use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use rayon::prelude::*;
use std::mem::MaybeUninit;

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

    /// A matrix from our own assembly: rows with the `u32` copy of the
    /// column indices, the diagonal values and their positions.
    #[allow(clippy::too_many_arguments)]
    fn from_assembled(
        n: usize,
        ptr: Vec<usize>,
        idx: Vec<usize>,
        idx32: Vec<u32>,
        val: Vec<f64>,
        diag: Vec<f64>,
        diag_pos: Vec<usize>,
        has_dirichlet: bool,
    ) -> Self {
        debug_assert_eq!(idx32.len(), idx.len());
        // Invariant: `ptr`/`idx` come from our own assembly, which produces
        // sorted, in-range, duplicate-free rows, so `new_checked` cannot panic.
        let sym = if cfg!(debug_assertions) {
            SymbolicSparseColMat::new_checked(n, n, ptr, None, idx)
        } else {
            // SAFETY: as above (checked in debug builds and by the tests):
            // `ptr` is non-decreasing with `ptr[n] == idx.len()`, and every
            // column of `idx` is `< n`, sorted and unique within its row.
            unsafe { SymbolicSparseColMat::new_unchecked(n, n, ptr, None, idx) }
        };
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
    // Fast path: branch-free (vectorised) maximum per chunk.
    let in_range = |ch: &[u32]| (ch.iter().fold(0u32, |m, &j| m.max(j)) as usize) < n;
    let all_in_range = c
        .cols
        .par_chunks(crate::kernels::CHUNK)
        .all(|ch| ch.is_empty() || in_range(ch));
    if !all_in_range {
        if let Some(k) = first_index(c.cols, |&j| j as usize >= n) {
            // Locate the row of coupling k (offsets are non-decreasing).
            let row = c.offsets.partition_point(|&o| o <= k).saturating_sub(1);
            return Err(PpeError::ColumnOutOfRange {
                row,
                col: c.cols[k] as usize,
                n,
            });
        }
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
    // Non-short-circuiting `&` so that the per-chunk scan vectorises.
    let good = |ch: &[f64]| {
        ch.iter()
            .fold(true, |ok, &x| ok & (0.0..=f64::MAX).contains(&x))
    };
    if v.par_chunks(crate::kernels::CHUNK).all(good) {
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

/// Large arrays of a [`PpeMatrix`], recycled by [`assemble_reusing`].
#[derive(Default)]
struct Storage {
    idx: Vec<usize>,
    idx32: Vec<u32>,
    val: Vec<f64>,
}

impl PpeMatrix {
    fn into_storage(self) -> Storage {
        let (sym, val) = self.mat.into_parts();
        let (_, _, _, _, idx) = sym.into_parts();
        Storage {
            idx,
            idx32: self.idx32,
            val,
        }
    }
}

/// `v`'s allocation as a vector of `len` uninitialised elements (grown if
/// needed). Reusing the allocation of the previous step's matrix saves the
/// first-touch page faults of fresh arrays (they were ≈ 40 % of the assembly).
fn recycle_uninit<T: Copy>(v: Vec<T>, len: usize) -> Vec<MaybeUninit<T>> {
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, cap) = (v.as_mut_ptr(), v.capacity());
    // SAFETY: `MaybeUninit<T>` has the layout of `T`; the vector keeps the
    // same allocation and capacity with length 0 (nothing to drop: T: Copy).
    let mut u: Vec<MaybeUninit<T>> = unsafe { Vec::from_raw_parts(ptr.cast(), 0, cap) };
    u.reserve(len);
    // SAFETY: `MaybeUninit<T>` needs no initialisation and the capacity is ≥ `len`.
    unsafe { u.set_len(len) };
    u
}

/// Converts a fully initialised vector.
///
/// # Safety
/// Every element of `v` must have been written.
unsafe fn assume_init_vec<T: Copy>(v: Vec<MaybeUninit<T>>) -> Vec<T> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: same layout, allocation and capacity; initialised per contract.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<T>(), v.len(), v.capacity()) }
}

/// Sort keys `(column, input position)` of row `r` (self couplings dropped)
/// into `keys`, sorted: a sort of them is a stable sort by column.
#[inline]
fn sort_row(r: usize, ci: &[u32], keys: &mut Vec<u64>) {
    let r32 = r as u32; // r < n ≤ u32::MAX
    let mut has_self = false;
    keys.clear();
    keys.extend(ci.iter().enumerate().map(|(i, &j)| {
        has_self |= j == r32;
        (u64::from(j) << 32) | i as u64
    }));
    if has_self {
        keys.retain(|&k| (k >> 32) as u32 != r32);
    }
    insertion_sort(keys);
}

/// Merged row from the sorted `keys` of [`sort_row`] into `(si, sv)`:
/// duplicated columns summed in input order.
#[inline]
fn merge_sorted(keys: &[u64], cv: &[f64], si: &mut Vec<u32>, sv: &mut Vec<f64>) {
    si.clear();
    sv.clear();
    for &k in keys {
        let (j, v) = ((k >> 32) as u32, cv[k as u32 as usize]);
        match si.last() {
            Some(&l) if l == j => *sv.last_mut().unwrap_or(&mut 0.0) += v,
            _ => {
                si.push(j);
                sv.push(v);
            }
        }
    }
}

/// Insertion sort (rows are short and partly sorted; faster here than
/// `sort_unstable` for ~20–30 keys).
#[inline]
fn insertion_sort(v: &mut [u64]) {
    for i in 1..v.len() {
        let k = v[i];
        if v[i - 1] <= k {
            continue;
        }
        let mut j = i;
        while j > 0 && v[j - 1] > k {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = k;
    }
}

/// Assembles the PPE matrix from a coupling graph.
///
/// Steps (all O(nnz) for bounded neighbour counts, and free of
/// scheduling-dependent floating-point reductions, hence bit-identical for
/// any number of threads):
///
/// 1. every row's couplings are stably sorted by column (insertion sort of
///    `(column, input position)` keys), self couplings are dropped and
///    duplicates are summed in input order, giving `m_ab` (parallel over
///    blocks of rows);
/// 2. the coefficients are symmetrised: `c̄_ab = c̄_ba = (m_ab + m_ba) / 2`.
///    **When only one side has the coupling, the other is taken as zero, so
///    the symmetrised coefficient is half of it.** (SPH neighbour lists are
///    normally symmetric, so this only matters for asymmetric input.)
///    Step 1 writes straight into the final arrays, and one sequential
///    pass with a per-row cursor pairs `(a, b)` with `(b, a)` and writes
///    `c̄` in place; the couplings present on one side only (an open
///    boundary's link, a segmented body's corner images) are collected in
///    the same pass and their partners inserted into the other rows in one
///    backward in-place pass (see `assemble_in_place`);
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
    assemble_reusing(c, None)
}

/// [`assemble`], reusing the storage of a matrix that is no longer needed
/// (e.g. the previous time step's): the result is identical, but the large
/// output arrays are not allocated and page-faulted in again.
///
/// # Errors
/// As [`assemble`].
pub fn assemble_reusing(c: &Couplings<'_>, old: Option<PpeMatrix>) -> Result<PpeMatrix, PpeError> {
    validate(c)?;
    Ok(assemble_in_place(
        c,
        old.map(PpeMatrix::into_storage).unwrap_or_default(),
    ))
}

/// Steps 1–3 of [`assemble`] written directly into the final arrays.
///
/// Step 1 sorts/merges every row in a scratch buffer and writes it to its
/// slot of `len + 1` entries at `offsets[r] + r`, leaving a gap for the
/// diagonal (rows shortened by self couplings or duplicates are compacted
/// afterwards). The partner `m_ba` of every upper entry `(a, b)`, `b > a`,
/// is then found with a per-row cursor: rows `a` are visited in increasing
/// order and their columns are sorted, so the lower entries of row `b` are
/// met in order. A lower entry of row `b` passed over by the cursor (its
/// column `c` is below the current row, so row `c` had no `(c, b)`), a lower
/// entry left when row `b`'s own turn comes, and an upper entry whose
/// partner is not the cursor's entry are one-sided. The symmetrised value is
/// written in place to both positions of a pair (`m_ab + m_ba` is bitwise
/// `m_ba + m_ab`), `0.5 (m + 0)` to a one-sided entry, whose partner is
/// inserted afterwards ([`insert_partners`]), and the diagonal is summed in
/// column order in a last parallel pass. The result is bitwise that of the
/// reference assembly (per-row sort and a full transpose) in the tests, for
/// symmetric and asymmetric input alike.
fn assemble_in_place(c: &Couplings<'_>, old: Storage) -> PpeMatrix {
    let n = c.n;
    let dd = c.dirichlet_diag;
    let MergedRows {
        slot,
        mut idx,
        mut idx32,
        mut val,
        m_len,
        m_lo,
    } = merge_rows(c, old);
    let ptr = compact_rows(slot, &m_len, c.cols.len(), &mut idx, &mut idx32, &mut val);
    let mut missing = symmetrise(n, &ptr, &m_lo, &idx32, &mut val);
    // `missing` holds (row that has it, column, c̄): the partner goes to row
    // `column` at column `row`.
    let ptr = if missing.is_empty() {
        ptr
    } else {
        insert_partners(n, &ptr, &mut idx32, &mut val, &mut missing)
    };
    let (diag, diag_pos) = diagonal(&ptr, &mut idx32, &mut val, dd);
    // (without insertions step 1 wrote idx and idx32 together)
    if !missing.is_empty() {
        idx.clear();
        idx.extend(idx32.iter().map(|&j| j as usize));
    }
    let has_dirichlet = dd.is_some_and(|d| d.iter().any(|&v| v > 0.0));
    PpeMatrix::from_assembled(n, ptr, idx, idx32, val, diag, diag_pos, has_dirichlet)
}

/// The rows of step 1 of [`assemble_in_place`] ([`merge_rows`]), row `r`
/// in its slot `slot[r]..slot[r + 1]`.
struct MergedRows {
    slot: Vec<usize>,
    idx: Vec<usize>,
    idx32: Vec<u32>,
    val: Vec<f64>,
    /// Number of merged columns of every row (its diagonal not counted).
    m_len: Vec<usize>,
    /// Number of merged columns `< r` of every row `r` (its lower part).
    m_lo: Vec<usize>,
}

/// Step 1 of [`assemble_in_place`], parallel over blocks of rows: row `r`
/// sorted and merged ([`sort_row`], [`merge_sorted`]) into its slot of
/// `len + 1` entries at `slot[r] = offsets[r] + r`, its diagonal `(r, 0)`
/// in the gap after its columns `< r`, the rest of the slot zero-filled,
/// in the arrays of `old` ([`recycle_uninit`]). They are not zero-filled
/// first: every slot is fully written (a zero fill of these ~20 bytes per
/// coupling costs as much as the sort itself).
fn merge_rows(c: &Couplings<'_>, old: Storage) -> MergedRows {
    let n = c.n;
    let offsets = c.offsets;
    let cap = c.cols.len() + n;
    let slot: Vec<usize> = (0..=n).map(|r| offsets[r] + r).collect();
    let mut idx = recycle_uninit(old.idx, cap);
    let mut idx32 = recycle_uninit(old.idx32, cap);
    let mut val = recycle_uninit(old.val, cap);
    let mut m_len = vec![0usize; n];
    // Number of merged columns `< r` of every row `r` (its lower part).
    let mut m_lo = vec![0usize; n];
    let mut unit = vec![(); cap];
    let slot_ref = &slot;
    split_rows(&slot, &mut idx, &mut val)
        .into_par_iter()
        .zip(split_rows(&slot, &mut idx32, &mut unit))
        .zip(m_len.par_chunks_mut(ROW_CHUNK))
        .zip(m_lo.par_chunks_mut(ROW_CHUNK))
        .for_each(|((((r0, r1, bi, bv), (_, _, b32, _)), lens), los)| {
            let base = slot_ref[r0];
            let (mut si, mut sv) = (Vec::<u32>::new(), Vec::<f64>::new());
            let mut keys = Vec::<u64>::new();
            for r in r0..r1 {
                let (s, e) = (offsets[r], offsets[r + 1]);
                let (ci, cv) = (&c.cols[s..e], &c.coeffs[s..e]);
                let (o0, o1) = (slot_ref[r] - base, slot_ref[r + 1] - base);
                let (oi, ov, o32) = (&mut bi[o0..o1], &mut bv[o0..o1], &mut b32[o0..o1]);
                // Entry k of the merged row goes to k + (k >= lo): a gap for
                // the diagonal after the `lo` columns < r.
                sort_row(r, ci, &mut keys);
                let rk = (r as u64) << 32;
                let lo = keys.iter().map(|&k| usize::from(k < rk)).sum();
                let mut prev = u32::MAX; // columns are < n ≤ u32::MAX
                let mut dup = false;
                let mut put = |keys: &[u64],
                               oi: &mut [MaybeUninit<usize>],
                               o32: &mut [MaybeUninit<u32>],
                               ov: &mut [MaybeUninit<f64>]| {
                    for (&key, (di, (d32, dv))) in keys
                        .iter()
                        .zip(oi.iter_mut().zip(o32.iter_mut().zip(ov.iter_mut())))
                    {
                        let j = (key >> 32) as u32;
                        dup |= j == prev;
                        prev = j;
                        di.write(j as usize);
                        d32.write(j);
                        dv.write(cv[key as u32 as usize]);
                    }
                };
                let m0 = keys.len();
                put(&keys[..lo], &mut oi[..lo], &mut o32[..lo], &mut ov[..lo]);
                put(
                    &keys[lo..],
                    &mut oi[lo + 1..m0 + 1],
                    &mut o32[lo + 1..m0 + 1],
                    &mut ov[lo + 1..m0 + 1],
                );
                let (m, lo) = if dup {
                    // Rare (wall images): overwrite with the merged row.
                    merge_sorted(&keys, cv, &mut si, &mut sv);
                    let lo = si.iter().map(|&j| usize::from((j as usize) < r)).sum();
                    for (k, (&j, &v)) in si.iter().zip(&sv).enumerate() {
                        let pos = k + usize::from(k >= lo);
                        oi[pos].write(j as usize);
                        o32[pos].write(j);
                        ov[pos].write(v);
                    }
                    (si.len(), lo)
                } else {
                    (keys.len(), lo)
                };
                lens[r - r0] = m;
                los[r - r0] = lo;
                oi[lo].write(r);
                o32[lo].write(r as u32);
                ov[lo].write(0.0);
                for k in m + 1..oi.len() {
                    oi[k].write(0);
                    o32[k].write(0);
                    ov[k].write(0.0);
                }
            }
        });
    drop(unit);
    // SAFETY: the row slots `slot[r]..slot[r + 1]` (length `len + 1 ≥ m + 1`)
    // cover `0..cap` and were fully written above.
    let (idx, idx32, val) = unsafe {
        (
            assume_init_vec(idx),
            assume_init_vec(idx32),
            assume_init_vec(val),
        )
    };
    MergedRows {
        slot,
        idx,
        idx32,
        val,
        m_len,
        m_lo,
    }
}

/// Row pointers of the merged rows of [`merge_rows`]: `slot` itself when no
/// row is shorter than its input (`n_couplings` couplings in all), else the
/// rows shortened by self couplings or duplicates compacted in place.
fn compact_rows(
    slot: Vec<usize>,
    m_len: &[usize],
    n_couplings: usize,
    idx: &mut Vec<usize>,
    idx32: &mut Vec<u32>,
    val: &mut Vec<f64>,
) -> Vec<usize> {
    let n = m_len.len();
    if m_len.iter().sum::<usize>() == n_couplings {
        return slot;
    }
    let mut ptr = Vec::with_capacity(n + 1);
    ptr.push(0usize);
    for r in 0..n {
        let (from, len) = (slot[r], m_len[r] + 1);
        let to = ptr[r];
        idx.copy_within(from..from + len, to);
        idx32.copy_within(from..from + len, to);
        val.copy_within(from..from + len, to);
        ptr.push(to + len);
    }
    idx.truncate(ptr[n]);
    idx32.truncate(ptr[n]);
    val.truncate(ptr[n]);
    ptr
}

/// Step 2 of [`assemble_in_place`]: the values `−c̄` in place (sequential:
/// the cursors link different rows). Each matched pair of positions is read
/// and overwritten together, once; a coupling present in one row only gets
/// `c̄ = m/2` there and is returned for insertion into the other row, as
/// (row, column, c̄).
fn symmetrise(
    n: usize,
    ptr: &[usize],
    m_lo: &[usize],
    idx32: &[u32],
    val: &mut [f64],
) -> Vec<(u32, u32, f64)> {
    let mut missing: Vec<(u32, u32, f64)> = Vec::new();
    let diag_pos: Vec<usize> = (0..n).map(|r| ptr[r] + m_lo[r]).collect();
    let mut cur: Vec<usize> = ptr[..n].to_vec();
    // one-sided: the value the general formula 0.5 (m_ab + m_ba) gives
    // with the absent side taken as zero (bitwise, also for m = −0)
    let mut one_sided = |p: usize, row: u32, val: &mut [f64]| {
        let cbar = 0.5 * (val[p] + 0.0);
        val[p] = -cbar;
        missing.push((row, idx32[p], cbar));
    };
    for a in 0..n {
        let dp = diag_pos[a];
        // lower entries of row `a` that no earlier row claimed
        while cur[a] < dp {
            one_sided(cur[a], a as u32, val);
            cur[a] += 1;
        }
        for q in dp + 1..ptr[a + 1] {
            let b = idx32[q] as usize;
            // lower entries (b, c), c < a, of row b: row c is done
            while cur[b] < diag_pos[b] && (idx32[cur[b]] as usize) < a {
                one_sided(cur[b], b as u32, val);
                cur[b] += 1;
            }
            let p = cur[b];
            if p < diag_pos[b] && idx32[p] as usize == a {
                cur[b] = p + 1;
                // m_ab + m_ba is bitwise equal to m_ba + m_ab: exact symmetry.
                let cbar = 0.5 * (val[q] + val[p]);
                val[q] = -cbar;
                val[p] = -cbar;
            } else {
                one_sided(q, a as u32, val);
            }
        }
    }
    missing
}

/// Step 3 of [`assemble_in_place`], parallel over blocks of rows: the
/// diagonal `Σ_b c̄_ab + d_a`, summed in increasing column order (the
/// off-diagonal entries are −c̄ exactly), written to its slot; returns the
/// diagonal values and their positions.
fn diagonal(
    ptr: &[usize],
    idx32: &mut [u32],
    val: &mut [f64],
    dd: Option<&[f64]>,
) -> (Vec<f64>, Vec<usize>) {
    let n = ptr.len() - 1;
    let mut diag = vec![0.0f64; n];
    let mut diag_pos = vec![0usize; n];
    split_rows(ptr, idx32, val)
        .into_par_iter()
        .zip(diag.par_chunks_mut(ROW_CHUNK))
        .zip(diag_pos.par_chunks_mut(ROW_CHUNK))
        .for_each(|(((r0, r1, bi, bv), dg), dpos)| {
            let base = ptr[r0];
            for r in r0..r1 {
                let (s, e) = (ptr[r] - base, ptr[r + 1] - base);
                let mut sum = 0.0;
                let mut at = usize::MAX;
                for k in s..e {
                    if bi[k] as usize == r {
                        at = k;
                    } else {
                        sum += -bv[k];
                    }
                }
                let d = sum + dd.map_or(0.0, |d| d[r]);
                bv[at] = d;
                dg[r - r0] = d;
                dpos[r - r0] = base + at;
            }
        });
    (diag, diag_pos)
}

/// Inserts the partners `(column, row)` of the one-sided couplings
/// `missing = [(row, column, c̄)]` into the compacted rows `ptr` (sorted, with
/// their diagonal slot) in place, keeping every row sorted; returns the new
/// row pointers. One backward pass: row `r` moves right by the number of
/// insertions into the rows before it, so a row is written only at or to
/// the right of where it is read, and never over a row not yet moved.
fn insert_partners(
    n: usize,
    ptr: &[usize],
    idx32: &mut Vec<u32>,
    val: &mut Vec<f64>,
    missing: &mut [(u32, u32, f64)],
) -> Vec<usize> {
    // by destination row, then column: (row, column) pairs are unique
    missing.sort_unstable_by_key(|&(row, col, _)| (col, row));
    let mut count = vec![0usize; n];
    for &(_, col, _) in missing.iter() {
        count[col as usize] += 1;
    }
    let mut new_ptr = Vec::with_capacity(n + 1);
    let mut shift = 0;
    for r in 0..n {
        new_ptr.push(ptr[r] + shift);
        shift += count[r];
    }
    new_ptr.push(ptr[n] + shift);
    let total = new_ptr[n];
    idx32.resize(total, 0);
    val.resize(total, 0.0);
    let mut k = missing.len();
    for r in (0..n).rev() {
        let (s, e, ns) = (ptr[r], ptr[r + 1], new_ptr[r]);
        let mut j = k;
        while j > 0 && missing[j - 1].1 as usize == r {
            j -= 1;
        }
        let ins = &missing[j..k];
        k = j;
        if ins.is_empty() {
            if ns != s {
                idx32.copy_within(s..e, ns);
                val.copy_within(s..e, ns);
            }
            continue;
        }
        // merge backwards: the entries read (< i) stay left of the write
        // position w, since w − i is the number of insertions left
        let (mut i, mut m, mut w) = (e, ins.len(), new_ptr[r + 1]);
        while m > 0 {
            w -= 1;
            let (row, _, cbar) = ins[m - 1];
            if i > s && idx32[i - 1] > row {
                i -= 1;
                idx32[w] = idx32[i];
                val[w] = val[i];
            } else {
                m -= 1;
                idx32[w] = row;
                val[w] = -cbar;
            }
        }
        if ns != s {
            idx32.copy_within(s..i, ns);
            val.copy_within(s..i, ns);
        }
    }
    new_ptr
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

    fn assert_same(cp: &Couplings<'_>) {
        let x = assemble(cp).unwrap();
        let y = reference::assemble(cp).unwrap();
        assert_eq!(x.row_ptr(), y.row_ptr());
        assert_eq!(x.col_idx(), y.col_idx());
        let bits = |v: &[f64]| v.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(x.values()), bits(y.values()));
        assert_eq!(bits(x.diag()), bits(y.diag()));
        assert_eq!(x.diag_pos(), y.diag_pos());
        assert_eq!(x.has_dirichlet(), y.has_dirichlet());
        let x32: Vec<usize> = x.idx32.iter().map(|&j| j as usize).collect();
        assert_eq!(x32, x.col_idx());
    }

    /// Symmetric pattern in shuffled (neighbour-list) order. With `walls`,
    /// some rows get self couplings and duplicated columns and the mirrored
    /// coefficient differs by rounding; `one_sided` drops one coupling.
    fn symmetric_input(
        n: usize,
        per_row: usize,
        spread: u64,
        walls: bool,
        one_sided: &[usize],
    ) -> (Vec<usize>, Vec<u32>, Vec<f64>) {
        let mut seed = 17 + n as u64;
        let mut rows: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        let mut seen = std::collections::HashSet::new();
        for a in 0..n {
            for _ in 0..per_row / 2 {
                let b = (a as u64 + 1 + lcg(&mut seed) % spread) as usize % n;
                if b == a || !seen.insert((a.min(b), a.max(b))) {
                    continue;
                }
                let v = (lcg(&mut seed) % 1000 + 1) as f64 * 0.0137;
                let w = if walls && a % 7 == 0 {
                    v * (1.0 + 1e-15)
                } else {
                    v
                };
                rows[a].push((b as u32, v));
                rows[b].push((a as u32, w));
                if walls && a % 5 == 0 {
                    // image of the same parent: duplicate on both sides
                    rows[a].push((b as u32, 0.5 * v));
                    rows[b].push((a as u32, 0.5 * w));
                }
            }
            if walls && a % 3 == 0 {
                rows[a].push((a as u32, 0.7));
            }
        }
        for &a in one_sided {
            // every copy of one column
            if let Some(&(t, _)) = rows[a].iter().find(|&&(b, _)| b as usize != a) {
                rows[a].retain(|&(b, _)| b != t);
            }
        }
        let (mut off, mut cols, mut coeffs) = (vec![0], Vec::new(), Vec::new());
        for row in &mut rows {
            for i in (1..row.len()).rev() {
                let j = (lcg(&mut seed) % (i as u64 + 1)) as usize;
                row.swap(i, j);
            }
            for &(b, v) in row.iter() {
                cols.push(b);
                coeffs.push(v);
            }
            off.push(cols.len());
        }
        (off, cols, coeffs)
    }

    #[test]
    fn fast_path_matches_reference_bitwise() {
        // many one-sided couplings, upper and lower, some adjacent
        let many: Vec<usize> = (0..2000).filter(|a| a % 7 == 0 || a % 11 == 3).collect();
        for (n, per_row, spread, walls, one_sided, dir) in [
            // pattern-symmetric, bitwise symmetric, no duplicates / self
            (3000usize, 28usize, 90u64, false, &[][..], false),
            (2000, 20, 40, false, &[], true),
            // with duplicates, self couplings, rounding asymmetry
            (3000, 28, 90, true, &[], false),
            (2000, 20, 40, true, &[], true),
            // one coupling missing (at the first / the last rows)
            (2000, 20, 40, false, &[0], false),
            (2000, 20, 40, true, &[1999], true),
            (2000, 20, 40, true, &many, true),
            (2000, 20, 40, false, &many, false),
            (1, 2, 1, true, &[], false),
            (0, 0, 1, false, &[], false),
        ] {
            let (off, cols, coeffs) = symmetric_input(n, per_row, spread, walls, one_sided);
            let d: Vec<f64> = (0..n)
                .map(|i| if i % 13 == 0 { 1.5 } else { 0.0 })
                .collect();
            let cp = Couplings {
                n,
                offsets: &off,
                cols: &cols,
                coeffs: &coeffs,
                dirichlet_diag: dir.then_some(&d[..]),
            };
            assert_same(&cp);
            // and reusing the storage of the previous matrix
            let big = assemble(&cp).unwrap();
            let again = assemble_reusing(&cp, Some(big)).unwrap();
            let y = reference::assemble(&cp).unwrap();
            let bits = |v: &[f64]| v.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(again.values()), bits(y.values()));
            assert_eq!(again.col_idx(), y.col_idx());
        }
    }
}
