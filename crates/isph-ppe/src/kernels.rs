//! Deterministic parallel vector and sparse-matrix kernels.
//!
//! Reductions are computed over fixed-size chunks ([`CHUNK`]); the per-chunk
//! partial sums are collected in chunk order and added sequentially, so the
//! result is bit-identical whatever the number of rayon threads.

use rayon::prelude::*;

/// Chunk length of the deterministic reductions and of the parallel loops.
pub(crate) const CHUNK: usize = 4096;

/// Rows per parallel task in sparse kernels.
pub(crate) const ROW_CHUNK: usize = 1024;

/// Sequential dot product with four accumulators (fixed order).
#[inline]
fn dot_seq(a: &[f64], b: &[f64]) -> f64 {
    let mut s = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// Sums per-chunk partials in chunk order.
#[inline]
fn ordered_sum(parts: Vec<f64>) -> f64 {
    parts.into_iter().fold(0.0, |acc, v| acc + v)
}

/// Thread-count independent dot product.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    if a.len() <= CHUNK {
        return ordered_sum(vec![dot_seq(a, b)]);
    }
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| dot_seq(x, y))
        .collect();
    ordered_sum(parts)
}

/// Euclidean norm (deterministic).
pub(crate) fn norm2(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Thread-count independent sum of the entries.
pub(crate) fn sum(a: &[f64]) -> f64 {
    let f = |x: &[f64]| x.iter().fold(0.0, |acc, v| acc + v);
    if a.len() <= CHUNK {
        return ordered_sum(vec![f(a)]);
    }
    let parts: Vec<f64> = a.par_chunks(CHUNK).map(f).collect();
    ordered_sum(parts)
}

/// Subtracts the mean so that the entries sum to (approximately) zero.
pub(crate) fn project_mean_zero(a: &mut [f64]) {
    if a.is_empty() {
        return;
    }
    let mean = sum(a) / a.len() as f64;
    a.par_chunks_mut(CHUNK)
        .for_each(|c| c.iter_mut().for_each(|v| *v -= mean));
}

/// `p ← z + beta p`.
pub(crate) fn xpby(z: &[f64], beta: f64, p: &mut [f64]) {
    p.par_chunks_mut(CHUNK)
        .zip(z.par_chunks(CHUNK))
        .for_each(|(pc, zc)| {
            for (pi, zi) in pc.iter_mut().zip(zc) {
                *pi = zi + beta * *pi;
            }
        });
}

/// Index of the first non-finite entry, if any.
pub(crate) fn first_non_finite(a: &[f64]) -> Option<usize> {
    a.par_iter().position_first(|v| !v.is_finite())
}

/// Below this many stored entries a sparse kernel runs sequentially: rayon's
/// task overhead is larger than the work on the small coarse AMG levels.
pub(crate) const PAR_NNZ: usize = 32 * 1024;

/// `x ← x + alpha p`, `r ← r − alpha q` and returns `r·r` (fused; the same
/// chunking and summation order as [`dot`], so bit-identical to
/// `axpy; axpy; dot(r, r)`).
pub(crate) fn cg_update(alpha: f64, p: &[f64], q: &[f64], x: &mut [f64], r: &mut [f64]) -> f64 {
    fn chunk(alpha: f64, p: &[f64], q: &[f64], x: &mut [f64], r: &mut [f64]) -> f64 {
        for (xi, pi) in x.iter_mut().zip(p) {
            *xi += alpha * pi;
        }
        for (ri, qi) in r.iter_mut().zip(q) {
            *ri += -alpha * qi;
        }
        dot_seq(r, r)
    }
    if x.len() <= CHUNK {
        return ordered_sum(vec![chunk(alpha, p, q, x, r)]);
    }
    let parts: Vec<f64> = x
        .par_chunks_mut(CHUNK)
        .zip(r.par_chunks_mut(CHUNK))
        .zip(p.par_chunks(CHUNK).zip(q.par_chunks(CHUNK)))
        .map(|((xc, rc), (pc, qc))| chunk(alpha, pc, qc, xc, rc))
        .collect();
    ordered_sum(parts)
}

/// Stored value type of a [`Csr32`]: `f64`, or `f32` for preconditioner
/// hierarchies (half the memory traffic of the values; widened to `f64`
/// before every multiplication, so the arithmetic stays `f64`).
pub(crate) trait Val: Copy + Send + Sync + Into<f64> + std::fmt::Debug {
    /// Narrowing conversion from `f64` (identity for `f64`).
    fn from_f64(v: f64) -> Self;
}

impl Val for f64 {
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
}

impl Val for f32 {
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

/// `Σ_k val_k x_{idx_k}`, summed sequentially in storage order.
///
/// # Safety
/// Every `idx_k` must be `< x.len()`.
#[inline(always)]
unsafe fn row_dot32<V: Val>(idx: &[u32], val: &[V], x: &[f64]) -> f64 {
    debug_assert_eq!(idx.len(), val.len());
    let n = idx.len().min(val.len());
    let mut s = 0.0;
    let mut k = 0;
    // SAFETY: k + 3 < n ≤ idx.len(), val.len(); idx[k] < x.len() by contract.
    // Unrolled by four; the additions stay strictly sequential.
    unsafe {
        while k + 4 <= n {
            let i0 = *idx.get_unchecked(k) as usize;
            let i1 = *idx.get_unchecked(k + 1) as usize;
            let i2 = *idx.get_unchecked(k + 2) as usize;
            let i3 = *idx.get_unchecked(k + 3) as usize;
            s += (*val.get_unchecked(k)).into() * *x.get_unchecked(i0);
            s += (*val.get_unchecked(k + 1)).into() * *x.get_unchecked(i1);
            s += (*val.get_unchecked(k + 2)).into() * *x.get_unchecked(i2);
            s += (*val.get_unchecked(k + 3)).into() * *x.get_unchecked(i3);
            k += 4;
        }
        while k < n {
            s += (*val.get_unchecked(k)).into() * *x.get_unchecked(*idx.get_unchecked(k) as usize);
            k += 1;
        }
    }
    s
}

/// Borrowed CSR matrix with `u32` column indices, all `< ncols` (checked when
/// the owner is built), used by the iteration kernels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Csr32Ref<'a, V: Val = f64> {
    pub nrows: usize,
    pub ncols: usize,
    pub ptr: &'a [usize],
    pub idx: &'a [u32],
    pub val: &'a [V],
}

/// Owned CSR matrix with `u32` column indices (all `< ncols`).
#[derive(Clone, Debug, Default)]
pub(crate) struct Csr32<V: Val = f64> {
    nrows: usize,
    ncols: usize,
    ptr: Vec<usize>,
    idx: Vec<u32>,
    val: Vec<V>,
}

impl<V: Val> Csr32<V> {
    /// Converts (and validates) a CSR matrix, rounding the values to `V`.
    pub fn from_csr(m: CsrRef<'_>) -> Self {
        assert!(
            m.ncols <= u32::MAX as usize,
            "column index range exceeds u32"
        );
        assert_eq!(m.ptr.len(), m.nrows + 1);
        assert_eq!(m.ptr[m.nrows], m.idx.len());
        assert_eq!(m.idx.len(), m.val.len());
        let idx: Vec<u32> = m.idx.par_iter().map(|&c| c as u32).collect();
        assert!(m.idx.par_iter().all(|&c| c < m.ncols));
        Self {
            nrows: m.nrows,
            ncols: m.ncols,
            ptr: m.ptr.to_vec(),
            idx,
            val: m.val.par_iter().map(|&v| V::from_f64(v)).collect(),
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.idx.len()
    }

    pub fn as_ref(&self) -> Csr32Ref<'_, V> {
        // Invariant: validated in `from_csr`.
        unsafe { Csr32Ref::new_unchecked(self.nrows, self.ncols, &self.ptr, &self.idx, &self.val) }
    }
}

impl<'a, V: Val> Csr32Ref<'a, V> {
    /// # Safety
    /// `ptr` must be non-decreasing with `ptr[nrows] == idx.len() == val.len()`
    /// and every `idx` entry `< ncols`.
    pub unsafe fn new_unchecked(
        nrows: usize,
        ncols: usize,
        ptr: &'a [usize],
        idx: &'a [u32],
        val: &'a [V],
    ) -> Self {
        debug_assert_eq!(ptr.len(), nrows + 1);
        debug_assert_eq!(ptr[nrows], idx.len());
        debug_assert_eq!(idx.len(), val.len());
        Self {
            nrows,
            ncols,
            ptr,
            idx,
            val,
        }
    }

    /// `(A x)_r`; `x.len()` must equal `ncols`.
    #[inline(always)]
    fn row_dot(&self, r: usize, x: &[f64]) -> f64 {
        let (s, e) = (self.ptr[r], self.ptr[r + 1]);
        // SAFETY: the constructor guarantees idx < ncols; callers assert
        // x.len() == ncols.
        unsafe { row_dot32(&self.idx[s..e], &self.val[s..e], x) }
    }

    /// Runs `f(r0, out[r0..r0 + len])` over row blocks covering all rows:
    /// one block on small matrices, parallel fixed [`ROW_CHUNK`] blocks
    /// otherwise (row results do not depend on the split).
    #[inline]
    fn for_rows(&self, out: &mut [f64], f: impl Fn(usize, &mut [f64]) + Sync + Send) {
        assert_eq!(out.len(), self.nrows);
        if self.idx.len() < PAR_NNZ {
            f(0, out);
        } else {
            out.par_chunks_mut(ROW_CHUNK)
                .enumerate()
                .for_each(|(c, oc)| f(c * ROW_CHUNK, oc));
        }
    }

    /// `y ← A x`.
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.ncols);
        self.for_rows(y, |r0, yc| {
            for (k, yi) in yc.iter_mut().enumerate() {
                *yi = self.row_dot(r0 + k, x);
            }
        });
    }

    /// `y ← y + A x`.
    pub fn matvec_add(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.ncols);
        self.for_rows(y, |r0, yc| {
            for (k, yi) in yc.iter_mut().enumerate() {
                *yi += self.row_dot(r0 + k, x);
            }
        });
    }

    /// `r ← b − A x`.
    pub fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        assert_eq!(x.len(), self.ncols);
        assert_eq!(b.len(), self.nrows);
        self.for_rows(r, |r0, rc| {
            let bc = &b[r0..r0 + rc.len()];
            for (k, (ri, bi)) in rc.iter_mut().zip(bc).enumerate() {
                *ri = bi - self.row_dot(r0 + k, x);
            }
        });
    }

    /// Damped-Jacobi sweep into a separate output:
    /// `out ← x + w D⁻¹ (b − A x)`.
    pub fn jacobi(&self, w_dinv: &[f64], b: &[f64], x: &[f64], out: &mut [f64]) {
        assert_eq!(x.len(), self.ncols);
        assert_eq!(b.len(), self.nrows);
        assert_eq!(w_dinv.len(), self.nrows);
        self.for_rows(out, |r0, oc| {
            let m = oc.len();
            let (bc, xc, wc) = (&b[r0..r0 + m], &x[r0..r0 + m], &w_dinv[r0..r0 + m]);
            for (k, o) in oc.iter_mut().enumerate() {
                *o = xc[k] + wc[k] * (bc[k] - self.row_dot(r0 + k, x));
            }
        });
    }

    /// `y ← A x` and returns `x·y` (requires a square matrix), fused per
    /// [`CHUNK`] rows; bit-identical to `matvec` followed by [`dot`].
    pub fn matvec_dot(&self, x: &[f64], y: &mut [f64]) -> f64 {
        assert_eq!(x.len(), self.ncols);
        assert_eq!(y.len(), self.nrows);
        assert_eq!(self.nrows, self.ncols);
        let f = |(c, yc): (usize, &mut [f64])| {
            let r0 = c * CHUNK;
            for (k, yi) in yc.iter_mut().enumerate() {
                *yi = self.row_dot(r0 + k, x);
            }
            dot_seq(&x[r0..r0 + yc.len()], yc)
        };
        if y.len() <= CHUNK {
            return ordered_sum(vec![f((0, y))]);
        }
        let parts: Vec<f64> = y.par_chunks_mut(CHUNK).enumerate().map(f).collect();
        ordered_sum(parts)
    }
}

/// Borrowed compressed-sparse-row matrix (sorted column indices).
#[derive(Clone, Copy, Debug)]
pub(crate) struct CsrRef<'a> {
    pub nrows: usize,
    pub ncols: usize,
    pub ptr: &'a [usize],
    pub idx: &'a [usize],
    pub val: &'a [f64],
}

/// Owned compressed-sparse-row matrix (sorted column indices).
#[derive(Clone, Debug, Default)]
pub(crate) struct Csr {
    pub nrows: usize,
    pub ncols: usize,
    pub ptr: Vec<usize>,
    pub idx: Vec<usize>,
    pub val: Vec<f64>,
}

impl Csr {
    pub fn as_ref(&self) -> CsrRef<'_> {
        CsrRef {
            nrows: self.nrows,
            ncols: self.ncols,
            ptr: &self.ptr,
            idx: &self.idx,
            val: &self.val,
        }
    }
}

impl CsrRef<'_> {
    /// Transpose (counting sort, O(nnz); output rows sorted). Large
    /// matrices are split into one block of output rows (input columns)
    /// per thread; every block scans the whole input in row order and
    /// places the entries of its columns, so each output row lists its
    /// entries in increasing input row exactly as the sequential pass does
    /// and the result does not depend on the number of blocks.
    pub fn transpose(&self) -> Csr {
        let mut cnt = vec![0usize; self.ncols + 1];
        for &j in self.idx {
            cnt[j + 1] += 1;
        }
        for i in 0..self.ncols {
            cnt[i + 1] += cnt[i];
        }
        let nnz = self.idx.len();
        let mut idx = vec![0usize; nnz];
        let mut val = vec![0.0; nnz];
        let nblocks = if nnz < PAR_NNZ {
            1
        } else {
            rayon::current_num_threads().clamp(1, self.ncols.max(1))
        };
        // column ranges [c0, c1) of equal width
        let col_bounds: Vec<usize> = (0..=nblocks).map(|t| t * self.ncols / nblocks).collect();
        let lens = || col_bounds.windows(2).map(|w| cnt[w[1]] - cnt[w[0]]);
        let fill = |(t, (bi, bv)): (usize, (&mut [usize], &mut [f64]))| {
            let (c0, c1) = (col_bounds[t], col_bounds[t + 1]);
            let base = cnt[c0];
            let mut next: Vec<usize> = cnt[c0..c1].iter().map(|&p| p - base).collect();
            for r in 0..self.nrows {
                for k in self.ptr[r]..self.ptr[r + 1] {
                    let c = self.idx[k];
                    if c >= c0 && c < c1 {
                        let p = &mut next[c - c0];
                        bi[*p] = r;
                        bv[*p] = self.val[k];
                        *p += 1;
                    }
                }
            }
        };
        let parts: Vec<_> = split_lengths_mut(&mut idx, lens())
            .into_iter()
            .zip(split_lengths_mut(&mut val, lens()))
            .enumerate()
            .collect();
        if nblocks == 1 {
            parts.into_iter().for_each(fill);
        } else {
            parts.into_par_iter().for_each(fill);
        }
        Csr {
            nrows: self.ncols,
            ncols: self.nrows,
            ptr: cnt,
            idx,
            val,
        }
    }
}

/// Sparse product `A · B` (Gustavson, row-parallel over fixed row blocks; each
/// output row is accumulated sequentially in a fixed order, so the result is
/// deterministic). Output rows are in first-touch order (unsorted).
pub(crate) fn spgemm_unsorted(a: CsrRef<'_>, b: CsrRef<'_>) -> Csr {
    debug_assert_eq!(a.ncols, b.nrows);
    let ncols = b.ncols;
    assert!(b.idx.par_iter().all(|&c| c < ncols));
    let blocks: Vec<(Vec<usize>, Vec<usize>, Vec<f64>)> = (0..a.nrows.div_ceil(ROW_CHUNK))
        .into_par_iter()
        .map(|blk| {
            let r0 = blk * ROW_CHUNK;
            let r1 = (r0 + ROW_CHUNK).min(a.nrows);
            // (row that last touched the column, accumulated value)
            let mut slot = vec![(usize::MAX, 0.0f64); ncols];
            let mut lens = Vec::with_capacity(r1 - r0);
            let mut idx = Vec::new();
            let mut val = Vec::new();
            let mut touched: Vec<usize> = Vec::new();
            for r in r0..r1 {
                touched.clear();
                let (sa, ea) = (a.ptr[r], a.ptr[r + 1]);
                for (&j, &av) in a.idx[sa..ea].iter().zip(&a.val[sa..ea]) {
                    let (sb, eb) = (b.ptr[j], b.ptr[j + 1]);
                    for (&c, &bv) in b.idx[sb..eb].iter().zip(&b.val[sb..eb]) {
                        // SAFETY: every column of `b` is < ncols (checked above).
                        let e = unsafe { slot.get_unchecked_mut(c) };
                        if e.0 != r {
                            *e = (r, av * bv);
                            touched.push(c);
                        } else {
                            e.1 += av * bv;
                        }
                    }
                }
                lens.push(touched.len());
                idx.extend_from_slice(&touched);
                val.extend(touched.iter().map(|&c| slot[c].1));
            }
            (lens, idx, val)
        })
        .collect();
    concat_rows(a.nrows, ncols, blocks)
}

/// Concatenates row blocks `(row lengths, indices, values)` into one CSR
/// (the copies run in parallel into disjoint slices).
pub(crate) fn concat_rows(
    nrows: usize,
    ncols: usize,
    blocks: Vec<(Vec<usize>, Vec<usize>, Vec<f64>)>,
) -> Csr {
    let mut ptr = Vec::with_capacity(nrows + 1);
    ptr.push(0);
    let nnz: usize = blocks.iter().map(|b| b.1.len()).sum();
    for (lens, _, _) in &blocks {
        for &l in lens {
            let last = ptr[ptr.len() - 1];
            ptr.push(last + l);
        }
    }
    let mut idx = vec![0usize; nnz];
    let mut val = vec![0.0; nnz];
    let lens = || blocks.iter().map(|b| b.1.len());
    crate::kernels::split_lengths_mut(&mut idx, lens())
        .into_par_iter()
        .zip(crate::kernels::split_lengths_mut(&mut val, lens()))
        .zip(&blocks)
        .for_each(|((i, v), (_, bi, bv))| {
            i.copy_from_slice(bi);
            v.copy_from_slice(bv);
        });
    debug_assert_eq!(ptr.len(), nrows + 1);
    Csr {
        nrows,
        ncols,
        ptr,
        idx,
        val,
    }
}

/// Split `data` into consecutive mutable chunks of the given lengths.
fn split_lengths_mut<T>(mut data: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for len in lens {
        let (head, tail) = std::mem::take(&mut data).split_at_mut(len);
        out.push(head);
        data = tail;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked parallel transpose equals a sequential counting sort,
    /// for any number of threads.
    #[test]
    fn transpose_matches_sequential_reference() {
        let (nrows, ncols) = (3000, 2000);
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as usize
        };
        let mut ptr = vec![0];
        let (mut idx, mut val) = (Vec::new(), Vec::new());
        for _ in 0..nrows {
            let mut cols: Vec<usize> = (0..20).map(|_| next() % ncols).collect();
            cols.sort_unstable();
            cols.dedup();
            for c in cols {
                idx.push(c);
                val.push(next() as f64);
            }
            ptr.push(idx.len());
        }
        assert!(idx.len() >= PAR_NNZ);
        let m = Csr {
            nrows,
            ncols,
            ptr,
            idx,
            val,
        };
        // sequential reference
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); ncols];
        for r in 0..nrows {
            for k in m.ptr[r]..m.ptr[r + 1] {
                rows[m.idx[k]].push((r, m.val[k]));
            }
        }
        for threads in [1, 2, 3] {
            let t = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| m.as_ref().transpose());
            assert_eq!((t.nrows, t.ncols), (ncols, nrows));
            for (c, row) in rows.iter().enumerate() {
                let got: Vec<(usize, f64)> = (t.ptr[c]..t.ptr[c + 1])
                    .map(|k| (t.idx[k], t.val[k]))
                    .collect();
                assert_eq!(&got, row);
            }
        }
    }
}
