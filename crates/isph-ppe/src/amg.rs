//! Smoothed-aggregation algebraic multigrid (SA-AMG) V-cycle preconditioner
//! (Vaněk, Mandel & Brezina 1996).
//!
//! * **Strength of connection**: `j` is strongly coupled to `i` when
//!   `a_ij² ≥ θ² a_ii a_jj` with `θ = 0.08`.
//! * **Aggregation**: the classical three-pass greedy algorithm — (1) a node
//!   whose strong neighbours are all free forms an aggregate with them;
//!   (2) remaining nodes join the aggregate of their strongest aggregated
//!   neighbour; (3) leftovers form aggregates with their free strong
//!   neighbours. Nodes without strong neighbours stay unaggregated (they are
//!   handled by the smoother alone).
//! * **Prolongation**: `P = (I − ω D_F⁻¹A_F) P_tent`, with `P_tent` the
//!   piecewise-constant (normalised) aggregate indicator, which reproduces
//!   the constant null space, `ω = 4 / (3 ρ(D⁻¹A))`, and `A_F` the filtered
//!   matrix (couplings with `a_ij² < θ_F² a_ii a_jj`, `θ_F = 0.005`, lumped
//!   into the diagonal, which keeps the row sums): SPH weights fade out at
//!   the kernel radius, and the many tiny couplings would otherwise inflate
//!   `P` and the coarse operators without improving convergence.
//! * **Coarse operators**: Galerkin `A_c = Pᵀ A P`, computed unsorted and
//!   then sorted and symmetrised exactly by two counting-sort transposes.
//! * **Iteration storage**: every level keeps `A`, `P`, `R = Pᵀ` with `u32`
//!   column indices; levels with few entries run sequentially (no rayon
//!   overhead), and the V-cycle fuses prolongation with the correction and
//!   each Jacobi sweep with its residual, and allocates nothing.
//! * **Smoother**: damped Jacobi with `ω = 4 / (3 ρ(D⁻¹A))`, the same number
//!   of sweeps before and after the coarse correction, so the V-cycle is a
//!   symmetric positive definite operator and CG remains valid.
//! * **Coarsest level**: sparse direct Cholesky; for singular (pure Neumann)
//!   hierarchies one coarse unknown is pinned, which yields a *symmetric*
//!   generalised inverse.
//!
//! Every setup step (strength, aggregation, products with ~bounded row
//! lengths, transposes) is O(nnz) per level and the number of unknowns drops
//! geometrically, so the setup is O(nnz) overall.

use rayon::prelude::*;

use crate::chol::{self, Chol};
use crate::error::PpeError;
use crate::kernels::{
    self, spgemm_unsorted, Csr, Csr32, Csr32Ref, CsrRef, CHUNK, PAR_NNZ, ROW_CHUNK,
};

/// Strength threshold θ.
const THETA: f64 = 0.08;
/// Stop coarsening below this many unknowns.
const COARSE_SIZE: usize = 400;
/// Maximum number of levels.
const MAX_LEVELS: usize = 20;
/// Smoothing sweeps before and after the coarse correction.
const SWEEPS: usize = 1;
/// Power iterations of the spectral-radius estimate.
const POWER_ITERS: usize = 8;
/// Filter threshold θ_F of the prolongation smoother: weaker couplings are
/// lumped into the diagonal (about a third fewer entries in `P` and `A_1` on
/// SPH-like graphs at unchanged iteration counts).
const FILTER_THETA: f64 = 0.005;
/// Marker of an unaggregated node.
const NONE: usize = usize::MAX;

/// One level of the hierarchy, stored for the iteration (`u32` indices,
/// `f32` values: the V-cycle is only a preconditioner and is memory-bound,
/// and rounding `A`, `P` and `R = Pᵀ` entrywise keeps `A` exactly symmetric
/// and `R` exactly `Pᵀ`, so the V-cycle stays a symmetric operator; the
/// arithmetic is `f64`).
#[derive(Debug)]
struct Level {
    a: Csr32<f32>,
    /// `ω D⁻¹` of the damped-Jacobi smoother.
    w_dinv: Vec<f64>,
    /// Its ω.
    omega: f64,
    p: Csr32<f32>,
    r: Csr32<f32>,
}

/// SA-AMG hierarchy.
#[derive(Debug)]
pub(crate) struct Amg {
    levels: Vec<Level>,
    /// Smoothing sweeps (`SWEEPS`, ≥ 1).
    sweeps: usize,
    coarse: Chol,
    coarse_nnz: usize,
    xs: Vec<Vec<f64>>,
    bs: Vec<Vec<f64>>,
    tmp: Vec<Vec<f64>>,
}

impl Amg {
    /// Builds the hierarchy. `singular` indicates a matrix with zero row sums
    /// (pure Neumann), whose coarse operators are singular as well.
    pub fn new(a: CsrRef<'_>, singular: bool) -> Result<Self, PpeError> {
        // the finest level is read straight from `a` (no copy); coarser
        // levels are owned Galerkin products
        let mut owned: Option<Csr> = None;
        let mut levels = Vec::new();
        loop {
            let cur = owned.as_ref().map_or(a, Csr::as_ref);
            if !(cur.nrows > COARSE_SIZE && levels.len() + 1 < MAX_LEVELS) {
                break;
            }
            let inv_diag = inverse_diagonal(cur)?;
            let (agg, nc) = aggregate(cur);
            if nc == 0 || nc as f64 > 0.85 * cur.nrows as f64 {
                break;
            }
            // ρ(D⁻¹A) of the stored (f32) matrix the smoother applies
            let a32 = Csr32::<f32>::from_csr(cur);
            let rho = spectral_radius(cur, &a32, &inv_diag);
            let omega = 4.0 / (3.0 * rho);
            let p = smoothed_prolongator(cur, &inv_diag, omega, &agg, nc);
            let r = p.as_ref().transpose();
            let ap = spgemm_unsorted(cur, p.as_ref());
            let next = galerkin(&r, &ap);
            levels.push(Level {
                a: a32,
                w_dinv: inv_diag.iter().map(|d| omega * d).collect(),
                omega,
                p: Csr32::from_csr(p.as_ref()),
                r: Csr32::from_csr(r.as_ref()),
            });
            owned = Some(next);
        }
        let cur = owned.as_ref().map_or(a, Csr::as_ref);
        let sym = chol::symbolic(cur)?;
        let coarse = if singular {
            Chol::factor(sym, cur, Some(0))?
        } else {
            match Chol::factor(sym.clone(), cur, None) {
                Ok(c) => c,
                // A Dirichlet diagonal confined to a few nodes can leave a
                // numerically singular coarse operator; a pinned generalised
                // inverse keeps the preconditioner symmetric positive definite.
                Err(_) => Chol::factor(sym, cur, Some(0))?,
            }
        };
        let sizes: Vec<usize> = levels
            .iter()
            .map(|l| l.a.as_ref().nrows)
            .chain(std::iter::once(cur.nrows))
            .collect();
        Ok(Self {
            levels,
            sweeps: SWEEPS.max(1),
            coarse,
            coarse_nnz: cur.idx.len(),
            xs: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            bs: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            tmp: sizes.iter().map(|&n| vec![0.0; n]).collect(),
        })
    }

    /// Number of levels including the coarsest.
    pub fn num_levels(&self) -> usize {
        self.levels.len() + 1
    }

    /// Number of unknowns on every level, finest first.
    pub fn level_sizes(&self) -> Vec<usize> {
        self.xs.iter().map(Vec::len).collect()
    }

    /// Operator complexity Σ nnz(A_l) / nnz(A_0).
    pub fn operator_complexity(&self) -> f64 {
        let total: usize = self.levels.iter().map(|l| l.a.nnz()).sum::<usize>() + self.coarse_nnz;
        let fine = self.levels.first().map_or(self.coarse_nnz, |l| l.a.nnz());
        total as f64 / fine.max(1) as f64
    }

    /// `z ← V(r)`: one symmetric V-cycle with zero initial guess.
    pub fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        if self.levels.is_empty() {
            z.copy_from_slice(r);
            self.coarse.solve_in_place(z);
            return;
        }
        let sweeps = self.sweeps;
        // the finest level reads `r` and writes `z` directly (no copies)
        let lev = &self.levels[0];
        let a = lev.a.as_ref();
        let (x, t) = (&mut self.xs[0], &mut self.tmp[0]);
        scale(&lev.w_dinv, r, x);
        for _ in 1..sweeps {
            a.jacobi(&lev.w_dinv, r, x, t);
            std::mem::swap(x, t);
        }
        a.residual(r, x, t);
        lev.r.as_ref().matvec(t, &mut self.bs[1]);
        self.vcycle_from(1);
        let lev = &self.levels[0];
        let a = lev.a.as_ref();
        let (x_lo, x_hi) = self.xs.split_at_mut(1);
        let (x, t) = (&mut x_lo[0], &mut self.tmp[0]);
        lev.p.as_ref().matvec_add(&x_hi[0], x);
        for s in 0..sweeps {
            if s + 1 == sweeps {
                a.jacobi(&lev.w_dinv, r, x, z);
            } else {
                a.jacobi(&lev.w_dinv, r, x, t);
                std::mem::swap(x, t);
            }
        }
    }
}

/// Work vectors of [`Amg::apply_on_current`]: two of the current size, one
/// of the size the hierarchy was built for.
#[derive(Debug, Default)]
pub(crate) struct CurrentFineWork {
    x: Vec<f64>,
    t: Vec<f64>,
    old: Vec<f64>,
}

impl Amg {
    /// ω of the finest level's damped-Jacobi smoother (`None` when the
    /// hierarchy is the coarse direct solve alone).
    pub fn fine_omega(&self) -> Option<f64> {
        self.levels.first().map(|l| l.omega)
    }

    /// `z ← V(r)` for a *current* matrix `a` of `n` unknowns that the
    /// hierarchy was not built from: the finest level smooths and forms its
    /// residual with `a` and `w_dinv` (`= ω/a_ii`, ω of the stored finest
    /// level), and its prolongation is `P̃ = S P₀`, where row `i` of `S`
    /// picks the stored unknown `map[i]` (none when `u32::MAX`: that unknown
    /// is left to the smoother). Restriction is `P̃ᵀ = P₀ᵀ Sᵀ`, the coarser
    /// levels are the stored ones. With the same sweeps before and after,
    /// `M⁻¹ = (I − WA) P̃ C P̃ᵀ (I − AW) + 2W − WAW` (`W = diag(w_dinv)`, `C`
    /// the stored V-cycle below the finest level, symmetric positive
    /// definite), which is symmetric, and positive definite while
    /// `ρ(WA) < 2`, i.e. while `ρ(D⁻¹A)` of the current matrix stays below
    /// 1.5 times that of the stored one (ω = 4/(3ρ)); SPH Laplacians drift
    /// by far less between rebuilds. Only the stored finest matrix is
    /// replaced, so the cost is that of [`Amg::apply`].
    ///
    /// Needs a level above the coarse solve ([`Amg::fine_omega`] is `Some`).
    pub fn apply_on_current(
        &mut self,
        a: Csr32Ref<'_>,
        w_dinv: &[f64],
        map: &[u32],
        work: &mut CurrentFineWork,
        r: &[f64],
        z: &mut [f64],
    ) {
        let n = a.nrows;
        assert_eq!(map.len(), n);
        assert_eq!(w_dinv.len(), n);
        assert!(
            !self.levels.is_empty(),
            "apply_on_current needs a level above the coarse solve"
        );
        let n_old = self.levels[0].a.as_ref().nrows;
        work.x.resize(n, 0.0);
        work.t.resize(n, 0.0);
        work.old.resize(n_old, 0.0);
        let gather = |v: &[f64], old: &mut [f64]| {
            old.iter_mut().for_each(|o| *o = 0.0);
            // (a fixed, sequential order: the sums into shared rows are deterministic)
            for (i, &o) in map.iter().enumerate() {
                if o != u32::MAX {
                    old[o as usize] += v[i];
                }
            }
        };
        let sweeps = self.sweeps;
        let CurrentFineWork { x, t, old } = work;
        // pre-smoothing from zero, residual, restriction P₀ᵀ Sᵀ
        scale(w_dinv, r, x);
        for _ in 1..sweeps {
            a.jacobi(w_dinv, r, x, t);
            std::mem::swap(x, t);
        }
        a.residual(r, x, t);
        gather(t, old);
        self.levels[0].r.as_ref().matvec(old, &mut self.bs[1]);
        self.vcycle_from(1);
        // prolongation S P₀ and correction, post-smoothing into `z`
        self.levels[0].p.as_ref().matvec(&self.xs[1], old);
        for (xi, &o) in x.iter_mut().zip(map) {
            if o != u32::MAX {
                *xi += old[o as usize];
            }
        }
        for s in 0..sweeps {
            if s + 1 == sweeps {
                a.jacobi(w_dinv, r, x, z);
            } else {
                a.jacobi(w_dinv, r, x, t);
                std::mem::swap(x, t);
            }
        }
    }

    /// The V-cycle of levels `l0..` (the coarse solve when `l0` is the
    /// number of levels): right-hand side in `bs[l0]`, result in `xs[l0]`.
    fn vcycle_from(&mut self, l0: usize) {
        let nl = self.levels.len();
        let sweeps = self.sweeps;
        for l in l0..nl {
            let lev = &self.levels[l];
            let a = lev.a.as_ref();
            let (b_lo, b_hi) = self.bs.split_at_mut(l + 1);
            let b: &[f64] = &b_lo[l];
            let (x, t) = (&mut self.xs[l], &mut self.tmp[l]);
            scale(&lev.w_dinv, b, x);
            for _ in 1..sweeps {
                a.jacobi(&lev.w_dinv, b, x, t);
                std::mem::swap(x, t);
            }
            a.residual(b, x, t);
            lev.r.as_ref().matvec(t, &mut b_hi[0]);
        }
        {
            let (x, b) = (&mut self.xs[nl], &self.bs[nl]);
            x.copy_from_slice(b);
            self.coarse.solve_in_place(x);
        }
        for l in (l0..nl).rev() {
            let lev = &self.levels[l];
            let a = lev.a.as_ref();
            let (x_lo, x_hi) = self.xs.split_at_mut(l + 1);
            let x = &mut x_lo[l];
            let t = &mut self.tmp[l];
            lev.p.as_ref().matvec_add(&x_hi[0], x);
            let b: &[f64] = &self.bs[l];
            for _ in 0..sweeps {
                a.jacobi(&lev.w_dinv, b, x, t);
                std::mem::swap(x, t);
            }
        }
    }
}

/// `x ← d ∘ b` (elementwise).
fn scale(d: &[f64], b: &[f64], x: &mut [f64]) {
    let f = |(o, xc): (usize, &mut [f64])| {
        for (k, xi) in xc.iter_mut().enumerate() {
            *xi = d[o + k] * b[o + k];
        }
    };
    if x.len() * 8 < PAR_NNZ {
        f((0, x));
    } else {
        x.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, xc)| f((c * CHUNK, xc)));
    }
}

/// Exactly symmetric Galerkin product `R (A P)` with sorted rows: the
/// unsorted product is transposed twice (counting sorts), and the two
/// sorted copies of `M` and `Mᵀ` (same pattern, because `M` is structurally
/// symmetric) are averaged.
fn galerkin(r: &Csr, ap: &Csr) -> Csr {
    let m = spgemm_unsorted(r.as_ref(), ap.as_ref());
    let mt = m.as_ref().transpose();
    drop(m);
    let mut mm = mt.as_ref().transpose();
    debug_assert_eq!(mm.ptr, mt.ptr);
    debug_assert_eq!(mm.idx, mt.idx);
    // (a + b) and (b + a) are bitwise equal in IEEE arithmetic.
    mm.val
        .par_chunks_mut(CHUNK)
        .zip(mt.val.par_chunks(CHUNK))
        .for_each(|(a, b)| {
            for (x, y) in a.iter_mut().zip(b) {
                *x = 0.5 * (*x + y);
            }
        });
    mm
}

fn inverse_diagonal(a: CsrRef<'_>) -> Result<Vec<f64>, PpeError> {
    (0..a.nrows)
        .into_par_iter()
        .map(|r| {
            let row = &a.idx[a.ptr[r]..a.ptr[r + 1]];
            let d = row
                .binary_search(&r)
                .map(|p| a.val[a.ptr[r] + p])
                .unwrap_or(0.0);
            if d > 0.0 && d.is_finite() {
                Ok(1.0 / d)
            } else {
                Err(PpeError::Factorisation(format!(
                    "AMG: non-positive diagonal {d} in row {r}"
                )))
            }
        })
        .collect()
}

/// Estimate of ρ(D⁻¹A) by `POWER_ITERS` power iterations (deterministic start vector),
/// inflated by 5 % and capped by the Gershgorin bound max_i Σ_j |a_ij| / a_ii.
fn spectral_radius(a: CsrRef<'_>, a32: &Csr32<f32>, inv_diag: &[f64]) -> f64 {
    let n = a.nrows;
    let gersh = (0..n)
        .into_par_iter()
        .map(|r| {
            let s: f64 = a.val[a.ptr[r]..a.ptr[r + 1]].iter().map(|v| v.abs()).sum();
            s * inv_diag[r]
        })
        .reduce(|| 0.0, f64::max); // max is order independent
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            // SplitMix64-style hash → deterministic value in [-1, 1).
            let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect();
    let mut w = vec![0.0; n];
    let mut est = 0.0;
    for _ in 0..POWER_ITERS {
        let nv = kernels::norm2(&v);
        if nv == 0.0 {
            break;
        }
        v.iter_mut().for_each(|x| *x /= nv);
        a32.as_ref().matvec(&v, &mut w);
        w.iter_mut().zip(inv_diag).for_each(|(x, d)| *x *= d);
        est = kernels::norm2(&w);
        std::mem::swap(&mut v, &mut w);
    }
    let est = 1.05 * est;
    if est > 0.0 && est < gersh {
        est
    } else if gersh > 0.0 {
        gersh
    } else {
        1.0
    }
}

/// Strong neighbours of row `r`.
fn strong<'a>(a: CsrRef<'a>, diag: &'a [f64], r: usize) -> impl Iterator<Item = (usize, f64)> + 'a {
    (a.ptr[r]..a.ptr[r + 1]).filter_map(move |k| {
        let j = a.idx[k];
        let v = a.val[k];
        (j != r && v * v >= THETA * THETA * diag[r] * diag[j]).then_some((j, v.abs()))
    })
}

/// Greedy three-pass aggregation; returns the aggregate of every node
/// (`NONE` if unaggregated) and the number of aggregates.
fn aggregate(a: CsrRef<'_>) -> (Vec<usize>, usize) {
    let n = a.nrows;
    let diag: Vec<f64> = (0..n)
        .map(|r| {
            let row = &a.idx[a.ptr[r]..a.ptr[r + 1]];
            row.binary_search(&r)
                .map(|p| a.val[a.ptr[r] + p].abs())
                .unwrap_or(0.0)
        })
        .collect();
    let mut agg = vec![NONE; n];
    let mut nc = 0;
    // Pass 1: root nodes with entirely free strong neighbourhoods.
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let mut any = false;
        let mut free = true;
        for (j, _) in strong(a, &diag, i) {
            any = true;
            if agg[j] != NONE {
                free = false;
                break;
            }
        }
        if any && free {
            agg[i] = nc;
            for (j, _) in strong(a, &diag, i) {
                agg[j] = nc;
            }
            nc += 1;
        }
    }
    // Pass 2: attach to the strongest neighbouring pass-1 aggregate.
    let pass1 = agg.clone();
    for i in 0..n {
        if pass1[i] != NONE {
            continue;
        }
        let mut best = (NONE, -1.0);
        for (j, s) in strong(a, &diag, i) {
            if pass1[j] != NONE && s > best.1 {
                best = (pass1[j], s);
            }
        }
        agg[i] = best.0;
    }
    // Pass 3: leftovers aggregate with their free strong neighbours.
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let mut any = false;
        for (j, _) in strong(a, &diag, i) {
            if agg[j] == NONE {
                agg[j] = nc;
                any = true;
            }
        }
        if any {
            agg[i] = nc;
            nc += 1;
        }
    }
    (agg, nc)
}

/// `P = (I − ω D⁻¹ A) P_tent`.
fn smoothed_prolongator(
    a: CsrRef<'_>,
    inv_diag: &[f64],
    omega: f64,
    agg: &[usize],
    nc: usize,
) -> Csr {
    let n = a.nrows;
    let mut size = vec![0usize; nc];
    for &g in agg {
        if g != NONE {
            size[g] += 1;
        }
    }
    let mut t_ptr = Vec::with_capacity(n + 1);
    t_ptr.push(0);
    let mut t_idx = Vec::with_capacity(n);
    let mut t_val = Vec::with_capacity(n);
    for &g in agg {
        if g != NONE {
            t_idx.push(g);
            t_val.push(1.0 / (size[g] as f64).sqrt());
        }
        t_ptr.push(t_idx.len());
    }
    let tent = Csr {
        nrows: n,
        ncols: nc,
        ptr: t_ptr,
        idx: t_idx,
        val: t_val,
    };
    // S = I − ω D_F⁻¹ A_F with the filtered matrix A_F: off-diagonal
    // entries with a_ij² < θ_F² a_ii a_jj are dropped and lumped into the
    // diagonal (row sums, hence the constant null space, are preserved).
    let blocks: Vec<(Vec<usize>, Vec<usize>, Vec<f64>)> = (0..n.div_ceil(ROW_CHUNK))
        .into_par_iter()
        .map(|blk| {
            let (r0, r1) = (blk * ROW_CHUNK, ((blk + 1) * ROW_CHUNK).min(n));
            let mut lens = Vec::with_capacity(r1 - r0);
            let mut idx = Vec::with_capacity(a.ptr[r1] - a.ptr[r0]);
            let mut val = Vec::with_capacity(a.ptr[r1] - a.ptr[r0]);
            let th2 = FILTER_THETA * FILTER_THETA;
            for r in r0..r1 {
                let start = idx.len();
                let mut dpos = usize::MAX;
                let mut lump = 0.0;
                let d_r = 1.0 / inv_diag[r];
                for k in a.ptr[r]..a.ptr[r + 1] {
                    let (j, v) = (a.idx[k], a.val[k]);
                    if j == r {
                        dpos = idx.len();
                        idx.push(j);
                        val.push(v);
                    } else if v * v >= th2 * d_r / inv_diag[j] {
                        idx.push(j);
                        val.push(v);
                    } else {
                        lump += v;
                    }
                }
                // Invariant: the diagonal is stored (checked by inverse_diagonal).
                let dr = val[dpos] + lump;
                for (k, v) in val.iter_mut().enumerate().skip(start) {
                    *v = if k == dpos {
                        1.0 - omega
                    } else {
                        -omega / dr * *v
                    };
                }
                lens.push(idx.len() - start);
            }
            (lens, idx, val)
        })
        .collect();
    let s = kernels::concat_rows(n, n, blocks);
    spgemm_unsorted(s.as_ref(), tent.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{assemble, Couplings};

    /// 5-point Neumann Laplacian on an m × m grid.
    fn grid(m: usize) -> crate::PpeMatrix {
        grid_with(m, |_, _| 1.0)
    }

    /// The same with coupling `c(i, j)` (symmetric in `i`, `j`) between
    /// neighbours `i` and `j`.
    fn grid_with(m: usize, c: impl Fn(usize, usize) -> f64) -> crate::PpeMatrix {
        let mut off = vec![0];
        let mut cols: Vec<u32> = Vec::new();
        for j in 0..m {
            for i in 0..m {
                if i > 0 {
                    cols.push((j * m + i - 1) as u32);
                }
                if i + 1 < m {
                    cols.push((j * m + i + 1) as u32);
                }
                if j > 0 {
                    cols.push(((j - 1) * m + i) as u32);
                }
                if j + 1 < m {
                    cols.push(((j + 1) * m + i) as u32);
                }
                off.push(cols.len());
            }
        }
        let coeffs: Vec<f64> = (0..m * m)
            .flat_map(|i| {
                cols[off[i]..off[i + 1]]
                    .iter()
                    .map(move |&j| (i, j as usize))
            })
            .map(|(i, j)| c(i, j))
            .collect();
        assemble(&Couplings {
            n: m * m,
            offsets: &off,
            cols: &cols,
            coeffs: &coeffs,
            dirichlet_diag: None,
        })
        .unwrap()
    }

    #[test]
    fn hierarchy_coarsens_and_preserves_constants() {
        let a = grid(80);
        let amg = Amg::new(a.csr(), true).unwrap();
        let sizes = amg.level_sizes();
        assert!(sizes.len() >= 3, "{sizes:?}");
        assert!(sizes.windows(2).all(|w| w[1] * 2 < w[0]), "{sizes:?}");
        // Smoothed aggregation on a 5-point stencil: complexity ~1.3–1.6.
        assert!(amg.operator_complexity() < 2.0);
        // Galerkin coarse operators are exactly (bitwise) symmetric.
        for l in &amg.levels[1..] {
            let a = l.a.as_ref();
            for i in 0..a.nrows {
                let row = &a.idx[a.ptr[i]..a.ptr[i + 1]];
                assert!(row.windows(2).all(|w| w[0] < w[1]), "rows sorted");
                for (k, &j) in row.iter().enumerate() {
                    let j = j as usize;
                    let rj = &a.idx[a.ptr[j]..a.ptr[j + 1]];
                    let p = rj.binary_search(&(i as u32)).expect("symmetric pattern");
                    assert_eq!(a.val[a.ptr[i] + k].to_bits(), a.val[a.ptr[j] + p].to_bits());
                }
            }
        }
    }

    #[test]
    fn v_cycle_is_symmetric() {
        // <V(u), v> == <u, V(v)> up to rounding: required for CG.
        let a = grid(40);
        let mut amg = Amg::new(a.csr(), true).unwrap();
        let n = a.n();
        assert_symmetric_positive(n, |r| {
            let mut z = vec![0.0; n];
            amg.apply(r, &mut z);
            z
        });
    }

    /// `<M u, v> == <u, M v>` up to rounding and `<M u, u> > 0` for two
    /// fixed pseudo-random vectors; `M` must give the same bits twice.
    fn assert_symmetric_positive(n: usize, mut m: impl FnMut(&[f64]) -> Vec<f64>) {
        let u: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.5)
            .collect();
        let v: Vec<f64> = (0..n)
            .map(|i| ((i * 104729) % 97) as f64 / 97.0 - 0.5)
            .collect();
        let (mu, mv) = (m(&u), m(&v));
        let (a1, a2) = (kernels::dot(&mu, &v), kernels::dot(&u, &mv));
        // Rounding in ~n-term dot products and the V-cycle: 1e-10 relative.
        assert!(
            (a1 - a2).abs() <= 1e-10 * a1.abs().max(a2.abs()),
            "{a1} vs {a2}"
        );
        assert!(kernels::dot(&mu, &u) > 0.0 && kernels::dot(&mv, &v) > 0.0);
        // no state leaks from one application into the next
        assert_eq!(m(&u), mu);
    }

    #[test]
    fn v_cycle_on_a_current_matrix_is_symmetric_positive_definite() {
        // built for one matrix, applied to another (coefficients changed by
        // up to ±30 %) through a renumbering that reverses the order, lets
        // three unknowns share a stored one (proxies) and leaves three
        // without any (unknowns that entered with no proxy)
        let m = 40;
        let stored = grid(m);
        let current = grid_with(m, |i, j| 1.0 + 0.3 * ((i + j) as f64).sin());
        let mut amg = Amg::new(stored.csr(), true).unwrap();
        let n = current.n();
        let mut map: Vec<u32> = (0..n as u32).rev().collect();
        for k in [3, 500, 1200] {
            map[k] = map[k + 1];
        }
        for k in [10, 800, 1500] {
            map[k] = u32::MAX;
        }
        let omega = amg.fine_omega().unwrap();
        let w_dinv: Vec<f64> = current.diag().iter().map(|d| omega / d).collect();
        let mut work = CurrentFineWork::default();
        assert_symmetric_positive(n, |r| {
            let mut z = vec![0.0; n];
            amg.apply_on_current(current.csr32(), &w_dinv, &map, &mut work, r, &mut z);
            z
        });
    }
}
