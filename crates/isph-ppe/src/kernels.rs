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

/// `y ← y + alpha x`.
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(yc, xc)| {
            for (yi, xi) in yc.iter_mut().zip(xc) {
                *yi += alpha * xi;
            }
        });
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
    /// `y ← A x`, parallel over rows; each row is summed sequentially.
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        debug_assert_eq!(x.len(), self.ncols);
        debug_assert_eq!(y.len(), self.nrows);
        let (ptr, idx, val) = (self.ptr, self.idx, self.val);
        y.par_chunks_mut(ROW_CHUNK).enumerate().for_each(|(c, yc)| {
            let r0 = c * ROW_CHUNK;
            for (k, yi) in yc.iter_mut().enumerate() {
                let r = r0 + k;
                let mut s = 0.0;
                for j in ptr[r]..ptr[r + 1] {
                    s += val[j] * x[idx[j]];
                }
                *yi = s;
            }
        });
    }

    /// `r ← b − A x`.
    pub fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        let (ptr, idx, val) = (self.ptr, self.idx, self.val);
        r.par_chunks_mut(ROW_CHUNK).enumerate().for_each(|(c, rc)| {
            let r0 = c * ROW_CHUNK;
            for (k, ri) in rc.iter_mut().enumerate() {
                let row = r0 + k;
                let mut s = 0.0;
                for j in ptr[row]..ptr[row + 1] {
                    s += val[j] * x[idx[j]];
                }
                *ri = b[row] - s;
            }
        });
    }

    /// Transpose (sequential counting sort, O(nnz); output rows sorted).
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
        let mut next = cnt.clone();
        for r in 0..self.nrows {
            for k in self.ptr[r]..self.ptr[r + 1] {
                let c = self.idx[k];
                let p = next[c];
                next[c] += 1;
                idx[p] = r;
                val[p] = self.val[k];
            }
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
/// deterministic). Output rows are sorted.
pub(crate) fn spgemm(a: CsrRef<'_>, b: CsrRef<'_>) -> Csr {
    debug_assert_eq!(a.ncols, b.nrows);
    let ncols = b.ncols;
    let blocks: Vec<(Vec<usize>, Vec<usize>, Vec<f64>)> = (0..a.nrows.div_ceil(ROW_CHUNK))
        .into_par_iter()
        .map(|blk| {
            let r0 = blk * ROW_CHUNK;
            let r1 = (r0 + ROW_CHUNK).min(a.nrows);
            let mut acc = vec![0.0f64; ncols];
            let mut mark = vec![usize::MAX; ncols];
            let mut lens = Vec::with_capacity(r1 - r0);
            let mut idx = Vec::new();
            let mut val = Vec::new();
            let mut touched: Vec<usize> = Vec::new();
            for r in r0..r1 {
                touched.clear();
                for ka in a.ptr[r]..a.ptr[r + 1] {
                    let j = a.idx[ka];
                    let av = a.val[ka];
                    for kb in b.ptr[j]..b.ptr[j + 1] {
                        let c = b.idx[kb];
                        if mark[c] != r {
                            mark[c] = r;
                            acc[c] = 0.0;
                            touched.push(c);
                        }
                        acc[c] += av * b.val[kb];
                    }
                }
                touched.sort_unstable();
                lens.push(touched.len());
                for &c in &touched {
                    idx.push(c);
                    val.push(acc[c]);
                }
            }
            (lens, idx, val)
        })
        .collect();
    let mut ptr = Vec::with_capacity(a.nrows + 1);
    ptr.push(0);
    let nnz: usize = blocks.iter().map(|b| b.1.len()).sum();
    let mut idx = Vec::with_capacity(nnz);
    let mut val = Vec::with_capacity(nnz);
    for (lens, bi, bv) in blocks {
        for l in lens {
            let last = ptr[ptr.len() - 1];
            ptr.push(last + l);
        }
        idx.extend_from_slice(&bi);
        val.extend_from_slice(&bv);
    }
    Csr {
        nrows: a.nrows,
        ncols,
        ptr,
        idx,
        val,
    }
}

/// Makes a square CSR matrix with a symmetric pattern exactly symmetric by
/// averaging `A_ij` and `A_ji` (both get the bitwise identical value).
pub(crate) fn symmetrize_values(m: &mut Csr) {
    let n = m.nrows;
    let ptr = &m.ptr;
    let idx = &m.idx;
    let old = m.val.clone();
    let new: Vec<f64> = (0..n)
        .into_par_iter()
        .flat_map_iter(|r| {
            let old = &old;
            (ptr[r]..ptr[r + 1]).map(move |k| {
                let c = idx[k];
                let row_c = &idx[ptr[c]..ptr[c + 1]];
                match row_c.binary_search(&r) {
                    // (a + b) and (b + a) are bitwise equal in IEEE arithmetic.
                    Ok(p) => 0.5 * (old[k] + old[ptr[c] + p]),
                    Err(_) => 0.5 * old[k],
                }
            })
        })
        .collect();
    m.val = new;
}
