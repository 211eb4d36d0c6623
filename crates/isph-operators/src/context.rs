//! The data every operator reads: [`SphContext`] (the neighbour list and the
//! per-particle `h`, `m`, `ρ`), and the per-pair kernel terms shared by all
//! operators of one step, [`PairTerms`]:
//!
//! `∇_aW_ab = W′(|r_ab|, h_ab) r_ab/|r_ab|` and the Morris factor
//! `F_ab = (r_ab·∇_aW_ab) / (r_ab² + η² h_ab²)`, with `h_ab = (h_a + h_b)/2`.

use glam::DVec2;
use isph_kernels::{h_ab, Kernel};
use isph_neighbours::NeighbourList;
use rayon::prelude::*;

/// Per-particle data an operator needs besides the field itself.
#[derive(Clone, Copy)]
pub struct SphContext<'a, K: Kernel> {
    pub kernel: K,
    pub nl: &'a NeighbourList,
    /// Smoothing length of the targets.
    pub h_t: &'a [f64],
    /// Density of the targets.
    pub rho_t: &'a [f64],
    /// Smoothing length of the sources.
    pub h_s: &'a [f64],
    /// Mass of the sources.
    pub m_s: &'a [f64],
    /// Density of the sources.
    pub rho_s: &'a [f64],
    /// `η²/h²` of the second-derivative operators (see [`ETA2_DEFAULT`]).
    pub eta2: f64,
    /// Kernel terms of every pair evaluated once at the list's current
    /// geometry ([`PairTerms`]); `None` evaluates them on the fly. Both give
    /// bit-identical results.
    pub pairs: Option<&'a PairTerms>,
}

/// Per-pair kernel terms in the layout of the neighbour list: `∇_aW_ab` and
/// the Morris factor `F_ab = (r_ab·∇_aW_ab) / (r_ab² + η² h_ab²)`.
///
/// Every operator of one step evaluated at the same geometry reads these
/// instead of evaluating the kernel again (the gradient operators read
/// `grad`, the Laplacians and PPE couplings read `morris`). Must be
/// recomputed ([`PairTerms::update`]) whenever the list's geometry changes
/// (rebuild or `refresh_geometry`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairTerms {
    /// `∇_aW_ab` of pair `k`.
    pub grad: Vec<DVec2>,
    /// `F_ab` of pair `k`.
    pub morris: Vec<f64>,
}

/// `(∇_aW_ab, F_ab)` of one pair (the single definition both paths use),
/// given `h = h_ab` and `ih = 1/h` (see [`PairH`]). `g` equals
/// `kernel.grad(rab, r, h)` bitwise.
#[inline(always)]
pub(crate) fn pair_terms<K: Kernel>(
    kernel: &K,
    rab: DVec2,
    r: f64,
    (h, ih): (f64, f64),
    eta2: f64,
) -> (DVec2, f64) {
    let g = if r > 0.0 {
        rab * kernel.grad_factor_inv(r, h, ih)
    } else {
        DVec2::ZERO
    };
    (g, rab.dot(g) / (r * r + eta2 * h * h))
}

/// `h_ab` and `1/h_ab` for the pairs of one target: with equal smoothing
/// lengths `h_ab = h_a` exactly, so the reciprocal is taken once per target.
#[derive(Clone, Copy)]
pub(crate) struct PairH {
    h: f64,
    ih: f64,
}

impl PairH {
    #[inline(always)]
    pub(crate) fn new(h_a: f64) -> Self {
        Self {
            h: h_a,
            ih: 1.0 / h_a,
        }
    }
    #[inline(always)]
    pub(crate) fn of(self, h_b: f64) -> (f64, f64) {
        if h_b == self.h {
            (self.h, self.ih)
        } else {
            let h = h_ab(self.h, h_b);
            (h, 1.0 / h)
        }
    }
}

/// Targets per parallel task of the per-pair fills.
pub(crate) const TARGET_BLOCK: usize = 256;

impl PairTerms {
    /// Evaluates the terms of every pair of `ctx.nl` (`ctx.pairs` is ignored).
    pub fn compute<K: Kernel>(ctx: &SphContext<'_, K>) -> Self {
        let mut t = Self::default();
        t.update(ctx);
        t
    }

    /// Re-evaluates the terms in place, reusing the buffers.
    pub fn update<K: Kernel>(&mut self, ctx: &SphContext<'_, K>) {
        let nl = ctx.nl;
        let (n, nnz) = (ctx.n(), nl.n_pairs());
        self.grad.resize(nnz, DVec2::ZERO);
        self.morris.resize(nnz, 0.0);
        let blocks: Vec<usize> = (0..n).step_by(TARGET_BLOCK).collect();
        let lens = || {
            blocks
                .iter()
                .map(|&a0| nl.offsets[(a0 + TARGET_BLOCK).min(n)] - nl.offsets[a0])
        };
        isph_core::split_lengths_mut(&mut self.grad, lens())
            .into_par_iter()
            .zip(isph_core::split_lengths_mut(&mut self.morris, lens()))
            .zip(&blocks)
            .for_each(|((g, m), &a0)| {
                let base = nl.offsets[a0];
                for a in a0..(a0 + TARGET_BLOCK).min(n) {
                    let ph = PairH::new(ctx.h_t[a]);
                    for k in nl.range(a) {
                        let b = nl.index[k] as usize;
                        let h = ph.of(ctx.h_s[b]);
                        let (gk, mk) = pair_terms(&ctx.kernel, nl.r_ab[k], nl.dist[k], h, ctx.eta2);
                        g[k - base] = gk;
                        m[k - base] = mk;
                    }
                }
            });
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.grad.len()
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.grad.is_empty()
    }
}

/// Default regularisation of `1/r²` in second-derivative operators,
/// `η² = ETA2_DEFAULT · h²`.
///
/// Deviation from the baseline scheme (0.01, Morris et al.'s η = 0.1h): on a
/// square lattice 0.01 biases the Laplacian of the Taylor–Green mode by
/// −1.25 % at every resolution (Wendland C2, h/dx = 1.5: −1.64 % vs −0.39 %
/// at 100², table in `docs/kernels-and-operators.md#accuracy-on-a-lattice-and-on-disordered-particles`),
/// which alone exceeds the TG
/// decay-rate target. η only guards r → 0, which shifting keeps away from,
/// so 1e-4 is the default; cases may set it.
pub const ETA2_DEFAULT: f64 = 1e-4;

impl<K: Kernel> SphContext<'_, K> {
    /// Number of targets.
    #[inline]
    pub fn n(&self) -> usize {
        self.nl.n_targets()
    }

    /// Source volumes `V_b = m_b / ρ_b` (one division per source instead of
    /// one per pair; the values are the same).
    pub(crate) fn volumes(&self) -> Vec<f64> {
        self.m_s
            .par_iter()
            .zip(self.rho_s)
            .map(|(m, r)| m / r)
            .collect()
    }

    /// Sum `f(k, b, ∇_aW_ab)` over the pairs of target `a`.
    #[inline]
    pub(crate) fn grad_pairs<T: Default + std::ops::AddAssign>(
        &self,
        a: usize,
        f: impl FnMut(usize, usize, DVec2) -> T,
    ) -> T {
        self.term_pairs(a, self.pairs.map(|pt| &pt.grad[..]), |(g, _)| g, f)
    }

    /// Sum `f(k, b, F_ab)` over the pairs of target `a` (Morris factor, see
    /// [`PairTerms`]).
    #[inline]
    pub(crate) fn morris_pairs<T: Default + std::ops::AddAssign>(
        &self,
        a: usize,
        f: impl FnMut(usize, usize, f64) -> T,
    ) -> T {
        self.term_pairs(a, self.pairs.map(|pt| &pt.morris[..]), |(_, m)| m, f)
    }

    /// Sum `f(k, b, v_k)` over the pairs of target `a`, with `v_k` read from
    /// the cached per-pair column or, without a cache, picked from
    /// [`pair_terms`] evaluated on the spot.
    #[inline]
    fn term_pairs<V: Copy, T: Default + std::ops::AddAssign>(
        &self,
        a: usize,
        cached: Option<&[V]>,
        pick: impl Fn((DVec2, f64)) -> V,
        mut f: impl FnMut(usize, usize, V) -> T,
    ) -> T {
        let mut acc = T::default();
        let nl = self.nl;
        let range = nl.range(a);
        let idx = &nl.index[range.clone()];
        match cached {
            Some(col) => {
                for (i, (&b, &v)) in idx.iter().zip(&col[range.clone()]).enumerate() {
                    acc += f(range.start + i, b as usize, v);
                }
            }
            None => {
                let ph = PairH::new(self.h_t[a]);
                let (rab, dist) = (&nl.r_ab[range.clone()], &nl.dist[range.clone()]);
                for (i, ((&b, &rab), &r)) in idx.iter().zip(rab).zip(dist).enumerate() {
                    let b = b as usize;
                    let h = ph.of(self.h_s[b]);
                    let v = pick(pair_terms(&self.kernel, rab, r, h, self.eta2));
                    acc += f(range.start + i, b, v);
                }
            }
        }
        acc
    }
}
