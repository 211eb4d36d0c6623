//! # isph-operators
//!
//! Discrete SPH operators evaluated on a CSR [`NeighbourList`] whose targets
//! are the particles being updated and whose sources are every particle they
//! interact with (fluid, wall images, buffers). Notation of the baseline
//! scheme (`docs/scheme.md#notation`): pair `a`–`b`, `r_ab = r_a − r_b`, `W_ab = W(|r_ab|, h_ab)` with
//! `h_ab = (h_a + h_b)/2`, `V_b = m_b/ρ_b`, `η² = 10⁻⁴ h_ab²` by default (see [`ETA2_DEFAULT`]).
//!
//! | operator | formula | reference |
//! | --- | --- | --- |
//! | [`viscous_laplacian`] | `Σ_b m_b (ν_a+ν_b) (r_ab·∇_aW_ab) / (ρ_b (r_ab²+η²)) (u_a − u_b)` | Morris, Fox & Zhu (1997) doi:10.1006/jcph.1997.5776 |
//! | [`viscous_laplacian_corrected`] | `−2 Σ_b V_b (ν_a+ν_b) F_ab (u_a − u_b − r_ab·(∇u)_a) / Σ_b V_b F_ab r_ab²`, `F_ab = r_ab·∇_aW_ab/(r_ab²+η²)` | first-order correction of Fatehi & Manzari (2011), Comput. Math. Appl. 61:482–498, doi:10.1016/j.camwa.2010.11.028 (trace normalisation, see fn doc) |
//! | [`divergence`] | `Σ_b V_b (u_b − u_a)·∇_aW_ab` | Cummins & Rudman (1999) doi:10.1006/jcph.1999.6246 |
//! | [`gradient`] | `Σ_b V_b (f_b − f_a) ∇_aW_ab` | idem |
//! | [`ppe_couplings`] | `(L p)_a = Σ_b c_ab (p_a − p_b)`, `c_ab = −2 m_b (r_ab·∇_aW_ab) / (ρ_a ρ_b (r_ab²+η²))` i.e. `L = −∇·(1/ρ ∇)` | Shao & Lo (2003) doi:10.1016/S0309-1708(03)00030-7 |
//! | [`shifting`] | modified Xu et al. (2009) doi:10.1016/j.jcp.2009.05.032, slides "Particle shifting" (see fn doc) | Khorasanizade & Sousa (2014) doi:10.1002/fld.3949 |
//! | [`shepard`] | `Σ_b V_b f_b W_ab / Σ_b V_b W_ab` | Shepard (1968) |
//! | [`interpolate_mls`] | moving least squares, linear or quadratic basis, weights `V_b W_ab` | Lancaster & Šalkauskas (1981) doi:10.1090/S0025-5718-1981-0616367-1 |
//!
//! Every operator is parallel over targets (rayon) and deterministic: each
//! target sums its own pairs in list order.
//!
//! Validation status: unit-tested against analytic fields on square and
//! jittered lattices with observed convergence orders (`cargo test -p
//! isph-operators -- --nocapture` prints the tables; see
//! `docs/kernels-and-operators.md#accuracy-on-a-lattice-and-on-disordered-particles`).
//!
//! # Example
//!
//! The SPH gradient of the linear field `f = 3x − 2y` on a square lattice,
//! at the particles whose support lies inside the lattice:
//!
//! ```rust
//! use glam::DVec2;
//! use isph_core::Domain;
//! use isph_kernels::{Kernel, KernelChoice};
//! use isph_neighbours::{build, Cutoff};
//! use isph_operators::{apply_correction, gradient, gradient_correction, SphContext, ETA2_DEFAULT};
//!
//! let (n, dx) = (20, 0.05);
//! let kernel = KernelChoice::WendlandC2;
//! let h = 1.5 * dx;
//! let pos: Vec<DVec2> = (0..n * n)
//!     .map(|k| DVec2::new((k % n) as f64 + 0.5, (k / n) as f64 + 0.5) * dx)
//!     .collect();
//! let domain = Domain::new(DVec2::ZERO, DVec2::ONE, [false, false]).unwrap();
//! let nl = build(&pos, &pos, &domain, Cutoff::Uniform(kernel.support(h)), true).unwrap();
//! let (hs, m, rho) = (vec![h; n * n], vec![dx * dx; n * n], vec![1.0; n * n]);
//! let ctx = SphContext {
//!     kernel,
//!     nl: &nl,
//!     h_t: &hs,
//!     rho_t: &rho,
//!     h_s: &hs,
//!     m_s: &m,
//!     rho_s: &rho,
//!     eta2: ETA2_DEFAULT,
//!     pairs: None,
//! };
//! let f: Vec<f64> = pos.iter().map(|p| 3.0 * p.x - 2.0 * p.y).collect();
//! let exact = DVec2::new(3.0, -2.0);
//! let inside = |p: DVec2| (p.min_element() > h * 2.0) && (p.max_element() < 1.0 - h * 2.0);
//!
//! let mut g = gradient(&ctx, &f, &f);
//! for (g, p) in g.iter().zip(&pos).filter(|(_, p)| inside(**p)) {
//!     // the lattice moment Σ V_b r_ab ⊗ ∇W_ab of the Wendland C2 at h/Δx = 1.5
//!     // is 0.26 % off −I (docs/kernels-and-operators.md): the gradient is off by as much
//!     assert!((*g - exact).length() < 5e-3 * exact.length(), "{p}: {g}");
//! }
//! // the kernel-gradient correction makes it exact for linear fields …
//! apply_correction(&gradient_correction(&ctx), &mut g);
//! // … up to the edges; the four corner particles see less than a quarter
//! // of a support, where `gradient_correction` leaves the gradient uncorrected
//! let corner = |p: DVec2| (p - DVec2::splat(0.5)).abs().min_element() > 0.45;
//! for (g, p) in g.iter().zip(&pos).filter(|(_, p)| !corner(**p)) {
//!     // round-off of sums of O(1/Δx) terms
//!     assert!((*g - exact).length() < 1e-10, "{p}: {g}");
//! }
//! ```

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
fn pair_terms<K: Kernel>(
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
struct PairH {
    h: f64,
    ih: f64,
}

impl PairH {
    #[inline(always)]
    fn new(h_a: f64) -> Self {
        Self {
            h: h_a,
            ih: 1.0 / h_a,
        }
    }
    #[inline(always)]
    fn of(self, h_b: f64) -> (f64, f64) {
        if h_b == self.h {
            (self.h, self.ih)
        } else {
            let h = h_ab(self.h, h_b);
            (h, 1.0 / h)
        }
    }
}

/// Targets per parallel task of the per-pair fills.
const TARGET_BLOCK: usize = 256;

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
    fn volumes(&self) -> Vec<f64> {
        self.m_s
            .par_iter()
            .zip(self.rho_s)
            .map(|(m, r)| m / r)
            .collect()
    }

    /// Sum `f(k, b, ∇_aW_ab)` over the pairs of target `a`.
    #[inline]
    fn grad_pairs<T: Default + std::ops::AddAssign>(
        &self,
        a: usize,
        f: impl FnMut(usize, usize, DVec2) -> T,
    ) -> T {
        self.term_pairs(a, self.pairs.map(|pt| &pt.grad[..]), |(g, _)| g, f)
    }

    /// Sum `f(k, b, F_ab)` over the pairs of target `a` (Morris factor, see
    /// [`PairTerms`]).
    #[inline]
    fn morris_pairs<T: Default + std::ops::AddAssign>(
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

/// Morris et al. (1997) viscous term `(ν∇²u)_a`.
pub fn viscous_laplacian<K: Kernel>(
    ctx: &SphContext<'_, K>,
    nu_t: &[f64],
    nu_s: &[f64],
    u_t: &[DVec2],
    u_s: &[DVec2],
) -> Vec<DVec2> {
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.morris_pairs(a, |_, b, fm| {
                let f = vol[b] * (nu_t[a] + nu_s[b]) * fm;
                f * (u_t[a] - u_s[b])
            })
        })
        .collect()
}

/// Which discretisation of the viscous term `ν∇²u` the time step uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum ViscousOperator {
    /// [`viscous_laplacian`] (Morris et al. 1997): pairwise antisymmetric,
    /// conserves momentum exactly, zeroth-order consistent only.
    #[default]
    Morris,
    /// [`viscous_laplacian_corrected`]: first-order consistent on
    /// disordered particles, momentum not conserved pair by pair.
    MorrisCorrected,
}

/// First-order-consistent viscous term `(ν∇²u)_a`:
///
/// `L_a = −2 Σ_b V_b (ν_a+ν_b) F_ab (u_a − u_b − r_ab·(∇u)_a) / Σ_b V_b F_ab |r_ab|²`
///
/// with the Morris factor `F_ab` ([`PairTerms`]) and `(∇u)_a` the
/// kernel-gradient-corrected velocity gradient (Bonet & Lok 1999, exact for
/// linear fields). Subtracting `r_ab·(∇u)_a` removes the first-order Taylor
/// term that [`viscous_laplacian`] keeps on disordered particles (its
/// weight `Σ_b V_b F_ab r_ab` vanishes only on symmetric neighbourhoods),
/// which is the correction of Fatehi & Manzari (2011, Comput. Math. Appl.
/// 61:482–498, doi:10.1016/j.camwa.2010.11.028); the second moment is
/// normalised by its trace, `Σ_b V_b F_ab |r_ab|²` (−2 on a full lattice,
/// where `L_a` then equals the Morris term), instead of their
/// renormalisation tensor. What remains
/// on disordered particles is the anisotropy of the second moment times
/// the deviatoric Hessian and the disorder weight `Σ_b V_b F_ab r_ab` times
/// the `O(h)` error of the corrected gradient, both `O(disorder)`, where
/// Morris keeps the `O(disorder / h)` term `Σ_b V_b F_ab r_ab · (∇u)_a`.
///
/// Measured: on the disordered particles of a Taylor–Green vortex at 50²
/// (quintic spline, h/Δx 1.3, t ≈ 0.4) the pointwise relative L2 error of
/// `∇²u` of the exact field is 63 % for Morris and 6 % for this operator;
/// start-up Poiseuille flow between image walls, 40 across: worst L2 error
/// 0.39 % (Morris) against 0.09 %
/// (`docs/kernels-and-operators.md#first-order-consistent-viscous-term-kernelviscous-morriscorrected`).
/// Costs one more pass over the pairs (the corrected gradient). Not
/// pairwise antisymmetric, so the total momentum is not conserved to
/// round-off. A target whose trace sum is not clearly negative (fewer
/// than a handful of neighbours) falls back to the lattice value −2.
///
/// Validation status: unit-tested against analytic fields on jittered
/// lattices (`corrected_laplacian_is_bounded_on_disorder` prints the
/// table); compared with Morris in the `corr_*` rows of the Taylor–Green,
/// Poiseuille and RDF-channel validations
/// (`docs/kernels-and-operators.md#first-order-consistent-viscous-term-kernelviscous-morriscorrected`).
/// Not the default anywhere.
pub fn viscous_laplacian_corrected<K: Kernel>(
    ctx: &SphContext<'_, K>,
    nu_t: &[f64],
    nu_s: &[f64],
    u_t: &[DVec2],
    u_s: &[DVec2],
) -> Vec<DVec2> {
    struct Sums {
        g: glam::DMat2,
        du: [DVec2; 2],
    }
    // not derived: glam's DMat2::default() is the identity
    impl Default for Sums {
        fn default() -> Self {
            Sums {
                g: glam::DMat2::ZERO,
                du: [DVec2::ZERO; 2],
            }
        }
    }
    impl std::ops::AddAssign for Sums {
        fn add_assign(&mut self, o: Sums) {
            self.g += o.g;
            self.du[0] += o.du[0];
            self.du[1] += o.du[1];
        }
    }
    #[derive(Default)]
    struct Lap {
        acc: DVec2,
        m2: f64,
    }
    impl std::ops::AddAssign for Lap {
        fn add_assign(&mut self, o: Lap) {
            self.acc += o.acc;
            self.m2 += o.m2;
        }
    }
    let vol = ctx.volumes();
    let nl = ctx.nl;
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            // corrected velocity gradient (one pass: G_a and the raw sums)
            let s = ctx.grad_pairs(a, |k, b, gw| {
                let rab = nl.r_ab[k];
                let v = vol[b];
                let du = v * (u_s[b] - u_t[a]);
                Sums {
                    g: correction_moment(gw, rab, v),
                    du: [du.x * gw, du.y * gw],
                }
            });
            let c = correction_from_sum(s.g);
            let grad = [c * s.du[0], c * s.du[1]];
            let l = ctx.morris_pairs(a, |k, b, fm| {
                let rab = nl.r_ab[k];
                let d = u_t[a] - u_s[b] - DVec2::new(rab.dot(grad[0]), rab.dot(grad[1]));
                Lap {
                    acc: (vol[b] * (nu_t[a] + nu_s[b]) * fm) * d,
                    m2: vol[b] * fm * rab.length_squared(),
                }
            });
            let m2 = if l.m2 < -0.25 { l.m2 } else { -2.0 };
            l.acc * (-2.0 / m2)
        })
        .collect()
}

/// Velocity divergence `(∇·u)_a = Σ_b V_b (u_b − u_a)·∇_aW_ab`.
pub fn divergence<K: Kernel>(ctx: &SphContext<'_, K>, u_t: &[DVec2], u_s: &[DVec2]) -> Vec<f64> {
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| ctx.grad_pairs(a, |_, b, g| vol[b] * (u_s[b] - u_t[a]).dot(g)))
        .collect()
}

/// Scalar gradient `(∇f)_a = Σ_b V_b (f_b − f_a) ∇_aW_ab`.
pub fn gradient<K: Kernel>(ctx: &SphContext<'_, K>, f_t: &[f64], f_s: &[f64]) -> Vec<DVec2> {
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| ctx.grad_pairs(a, |_, b, g| (vol[b] * (f_s[b] - f_t[a])) * g))
        .collect()
}

/// Kernel-gradient correction matrices `G_a⁻¹` with
/// `G_a = Σ_b V_b ∇_aW_ab ⊗ (r_b − r_a)` (Bonet & Lok 1999,
/// doi:10.1016/S0045-7825(99)00051-1; Randles & Libersky 1996): the
/// corrected gradient `G_a⁻¹ Σ_b V_b (f_b − f_a) ∇_aW_ab` is exact for
/// linear fields on any particle distribution. Where `G_a` is close to
/// singular (|det| < 0.25, e.g. a particle with too few neighbours) the
/// identity is returned, i.e. no correction.
pub fn gradient_correction<K: Kernel>(ctx: &SphContext<'_, K>) -> Vec<glam::DMat2> {
    // not derived: glam's DMat2::default() is the identity
    struct M(glam::DMat2);
    impl Default for M {
        fn default() -> Self {
            M(glam::DMat2::ZERO)
        }
    }
    impl std::ops::AddAssign for M {
        fn add_assign(&mut self, o: M) {
            self.0 += o.0;
        }
    }
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let g = ctx
                .grad_pairs(a, |k, b, gw| {
                    let rab = ctx.nl.r_ab[k];
                    let v = vol[b];
                    M(correction_moment(gw, rab, v))
                })
                .0;
            correction_from_sum(g)
        })
        .collect()
}

/// Apply correction matrices from [`gradient_correction`] to gradients in place.
pub fn apply_correction(corr: &[glam::DMat2], g: &mut [DVec2]) {
    g.par_iter_mut().zip(corr).for_each(|(g, c)| *g = *c * *g);
}

/// Velocity gradient: `[∇u_x, ∇u_y]` per target, same difference form as [`gradient`].
pub fn velocity_gradient<K: Kernel>(
    ctx: &SphContext<'_, K>,
    u_t: &[DVec2],
    u_s: &[DVec2],
) -> Vec<[DVec2; 2]> {
    #[derive(Default)]
    struct G([DVec2; 2]);
    impl std::ops::AddAssign for G {
        fn add_assign(&mut self, o: G) {
            self.0[0] += o.0[0];
            self.0[1] += o.0[1];
        }
    }
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.grad_pairs(a, |_, b, g| {
                let du = vol[b] * (u_s[b] - u_t[a]);
                G([du.x * g, du.y * g])
            })
            .0
        })
        .collect()
}

/// PPE couplings in CSR form: for target `a`, entries `offsets[a]..offsets[a+1]`
/// give the unknown `unknown_of_source[b]` and `c_ab ≥ 0` such that
/// `(L p)_a = Σ c_ab (p_a − p_b) = −(∇·(1/ρ ∇p))_a`.
///
/// Sources whose `unknown_of_source` is `u32::MAX` carry a known pressure
/// (Dirichlet): they are skipped here; see [`ppe_known_terms`].
pub struct PpeCouplings {
    pub offsets: Vec<usize>,
    pub cols: Vec<u32>,
    pub coeffs: Vec<f64>,
}

/// Pair coefficient `c_ab = −2 V_b F_ab / ρ_a` (`V_b = m_b/ρ_b`) of the PPE
/// Laplacian, given `1/ρ_a`.
#[inline]
fn ppe_coeff(v_b: f64, inv_rho_a: f64, morris: f64) -> f64 {
    (-2.0 * v_b * morris) * inv_rho_a
}

/// Build the PPE couplings (see [`PpeCouplings`]); the neighbour-list pattern
/// is reused, so assembly is a single O(nnz) pass.
pub fn ppe_couplings<K: Kernel>(
    ctx: &SphContext<'_, K>,
    unknown_of_source: &[u32],
) -> PpeCouplings {
    let mut out = PpeCouplings {
        offsets: Vec::new(),
        cols: Vec::new(),
        coeffs: Vec::new(),
    };
    ppe_couplings_into(ctx, unknown_of_source, &mut out);
    out
}

/// [`ppe_couplings`] into the buffers of `out` (reused between steps).
pub fn ppe_couplings_into<K: Kernel>(
    ctx: &SphContext<'_, K>,
    unknown_of_source: &[u32],
    out: &mut PpeCouplings,
) {
    let nl = ctx.nl;
    let n = ctx.n();
    let vol = ctx.volumes();
    let coeff = |a: usize, k: usize, inv_rho_a: f64| {
        let b = nl.index[k] as usize;
        let morris = match ctx.pairs {
            Some(pt) => pt.morris[k],
            None => {
                let h = PairH::new(ctx.h_t[a]).of(ctx.h_s[b]);
                pair_terms(&ctx.kernel, nl.r_ab[k], nl.dist[k], h, ctx.eta2).1
            }
        };
        ppe_coeff(vol[b], inv_rho_a, morris)
    };
    if !unknown_of_source.contains(&u32::MAX) {
        // every source is an unknown: reuse the neighbour-list pattern as is
        let nnz = nl.n_pairs();
        out.cols.resize(nnz, 0);
        out.coeffs.resize(nnz, 0.0);
        let blocks: Vec<usize> = (0..n).step_by(TARGET_BLOCK).collect();
        let lens = || {
            blocks
                .iter()
                .map(|&a0| nl.offsets[(a0 + TARGET_BLOCK).min(n)] - nl.offsets[a0])
        };
        isph_core::split_lengths_mut(&mut out.cols, lens())
            .into_par_iter()
            .zip(isph_core::split_lengths_mut(&mut out.coeffs, lens()))
            .zip(&blocks)
            .for_each(|((c, v), &a0)| {
                let base = nl.offsets[a0];
                for a in a0..(a0 + TARGET_BLOCK).min(n) {
                    let inv_rho = 1.0 / ctx.rho_t[a];
                    for k in nl.range(a) {
                        c[k - base] = unknown_of_source[nl.index[k] as usize];
                        v[k - base] = coeff(a, k, inv_rho);
                    }
                }
            });
        out.offsets.clone_from(&nl.offsets);
        return;
    }
    let rows: Vec<(Vec<u32>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map(|a| {
            let range = nl.range(a);
            let mut cols = Vec::with_capacity(range.len());
            let mut coeffs = Vec::with_capacity(range.len());
            let inv_rho = 1.0 / ctx.rho_t[a];
            for k in range {
                let col = unknown_of_source[nl.index[k] as usize];
                if col != u32::MAX {
                    cols.push(col);
                    coeffs.push(coeff(a, k, inv_rho));
                }
            }
            (cols, coeffs)
        })
        .collect();
    out.offsets.clear();
    out.offsets.push(0);
    out.cols.clear();
    out.coeffs.clear();
    for (c, v) in rows {
        out.cols.extend_from_slice(&c);
        out.coeffs.extend_from_slice(&v);
        out.offsets.push(out.cols.len());
    }
}

/// Right-hand-side contributions of sources with a known pressure offset:
/// `Σ_b c_ab q_b` where `q_b` is either the full known pressure (Dirichlet
/// source, `unknown == u32::MAX`) or the offset `p_b − p_parent` of an image
/// (e.g. hydrostatic `ρ g·(r_image − r_parent)`). Moving these to the right
/// of `L p = s` gives `s + Σ_b c_ab q_b`.
pub fn ppe_known_terms<K: Kernel>(ctx: &SphContext<'_, K>, q_s: &[f64]) -> Vec<f64> {
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let inv_rho = 1.0 / ctx.rho_t[a];
            ctx.morris_pairs(a, |_, b, fm| {
                if q_s[b] == 0.0 {
                    0.0
                } else {
                    ppe_coeff(vol[b], inv_rho, fm) * q_s[b]
                }
            })
        })
        .collect()
}

/// Parameters of the modified particle shifting (slides "Particle shifting").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftingParams {
    /// Xu et al.'s constant C (0.04).
    pub c: f64,
    /// Lower bound factor C_FVPM (1e-4): the floor `d = r̄ C_FVPM` of `C′`
    /// is a length per step, whatever Δt. Where it binds (`u_local` below
    /// `(r̄/h) C_FVPM u_max / (C · Courant)`: with [`LocalSpeed::Own`] the
    /// first layers at a wall and the recirculation behind a body) the shift
    /// per unit time grows as 1/Δt. Measured on the steady square array at
    /// Re 40 (`docs/shifting-and-density-relaxation.md#the-floor-is-a-length-per-step`):
    /// with `Own` the mean wake length moves by +3.1 % and +2.4 % per halving
    /// of Δt, by +0.2 % and +0.4 % with the floor scaled with Δt, and by
    /// −0.3 % and +0.7 % with [`LocalSpeed::NeighbourMax`], where the floor
    /// does not bind (the square-cylinder cases' setting).
    pub c_fvpm: f64,
    /// Which speed sets the local bound `b` (see [`shifting`]).
    pub local_speed: LocalSpeed,
    /// Largest shift as a fraction of the mean neighbour distance `r̄`
    /// (`|δr| ≤ max_shift·r̄`, direction kept). Not in the slides: the
    /// `1/r²` weight of `R` is unbounded as a neighbour (or the particle's
    /// own wall image) comes close, and one particle at 3·10⁻⁴ Δx from its
    /// image next to a body corner was shifted by ≈ 10 units and blew the
    /// run up (square cylinder, t = 204.5, measured). Ordinary shifts are
    /// ≈ 0.01–0.05 Δx, so the default 0.2 r̄ (≈ 0.3 Δx) never binds them.
    pub max_shift: f64,
}

/// The speed `u_a^local` in the shifting bound `b = u_a^local Δt C`. The
/// slides write "u_max,local" without defining the neighbourhood; both
/// readings are offered because they measure differently (see [`shifting`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum LocalSpeed {
    /// The particle's own speed `|u_a|`.
    #[default]
    Own,
    /// The largest speed among `a` and its neighbours (wall images included).
    NeighbourMax,
}

impl Default for ShiftingParams {
    fn default() -> Self {
        Self {
            c: 0.04,
            c_fvpm: 1e-4,
            local_speed: LocalSpeed::Own,
            max_shift: 0.2,
        }
    }
}

/// Modified Xu et al. (2009) shifting distance per target:
///
/// `δr_a = C′ R_a`, `R_a = Σ_j r̄_a² r_aj / |r_aj|³` (neighbours within the
/// kernel support), `r̄_a` the mean neighbour distance, and
/// `C′ = min(a, max(b, d))` with `a = u_max Δt C`, `b = u_a^local Δt C`,
/// `d = r̄_a C_FVPM`, where `u_a^local` is [`LocalSpeed::Own`] `|u_a|` or
/// [`LocalSpeed::NeighbourMax`], the largest speed among `a` and its
/// neighbours `u_s` (sources, wall images included).
///
/// Measured trade: with `Own`, particles at rest next to a moving lid are
/// hardly shifted, their disorder grows unchecked, and a Couette start-up at
/// Re = 1000 on a jittered lattice blew up within 100 steps (stable with
/// `NeighbourMax`, and with `Own` in a frame moving with the walls: `Own` is
/// not Galilean invariant); the lid-driven cavity at Re = 400, L/60 needs
/// `NeighbourMax`. In the Taylor–Green vortex `NeighbourMax` shifts more
/// near the stagnation points and the decay-rate error at 50² grows from
/// 0.9 % to 3.8 %.
///
/// The caller applies `r_a += δr_a` and Taylor-corrects every field,
/// `f_a ← f_a + δr_a·(∇f)_a`.
pub fn shifting<K: Kernel>(
    ctx: &SphContext<'_, K>,
    u_t: &[DVec2],
    u_s: &[DVec2],
    u_max: f64,
    dt: f64,
    p: ShiftingParams,
) -> Vec<DVec2> {
    let nl = ctx.nl;
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let mut sum_r = 0.0;
            let mut count = 0usize;
            let mut acc = DVec2::ZERO;
            let mut u_local = u_t[a].length_squared();
            for k in nl.range(a) {
                let b = nl.index[k] as usize;
                let r = nl.dist[k];
                if r <= 0.0 || r >= ctx.kernel.support(h_ab(ctx.h_t[a], ctx.h_s[b])) {
                    continue;
                }
                u_local = u_local.max(u_s[b].length_squared());
                sum_r += r;
                count += 1;
                acc += nl.r_ab[k] * (1.0 / (r * r * r));
            }
            let u_loc = match p.local_speed {
                LocalSpeed::Own => u_t[a].length(),
                LocalSpeed::NeighbourMax => u_local.sqrt(),
            };
            shift_from_sums(sum_r, count, acc, u_loc, u_max, dt, p)
        })
        .collect()
}

/// `δr_a` from the sums of [`shifting`]: `Σ r`, the pair count and `Σ r_aj/|r_aj|³`.
#[inline]
fn shift_from_sums(
    sum_r: f64,
    count: usize,
    acc: DVec2,
    u_loc: f64,
    u_max: f64,
    dt: f64,
    p: ShiftingParams,
) -> DVec2 {
    if count == 0 {
        return DVec2::ZERO;
    }
    let rbar = sum_r / count as f64;
    let big_r = rbar * rbar * acc;
    let ca = u_max * dt * p.c;
    let cb = u_loc * dt * p.c;
    let cd = rbar * p.c_fvpm;
    let dr = ca.min(cb.max(cd)) * big_r;
    let cap = p.max_shift * rbar;
    // (squared lengths: no square root for the shifts the cap leaves alone)
    let len2 = dr.length_squared();
    if len2 > cap * cap {
        dr * (cap / len2.sqrt())
    } else {
        dr
    }
}

/// One pair's term `V_b ∇_aW_ab ⊗ (r_b − r_a)` of the correction sum `G_a`
/// (see [`gradient_correction`]); `r_b − r_a = −r_ab`.
#[inline]
fn correction_moment(grad_w: DVec2, r_ab: DVec2, v_b: f64) -> glam::DMat2 {
    glam::DMat2::from_cols(grad_w * (-r_ab.x * v_b), grad_w * (-r_ab.y * v_b))
}

/// `G_a⁻¹` from the sum `G_a` (see [`gradient_correction`]).
#[inline]
fn correction_from_sum(g: glam::DMat2) -> glam::DMat2 {
    let det = g.determinant();
    if det.abs() < 0.25 || !det.is_finite() {
        glam::DMat2::IDENTITY
    } else {
        g.inverse()
    }
}

/// Shift of one target and the gradients of its Taylor correction, see
/// [`shifting_with_gradients`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ShiftUpdate {
    /// Shifting distance `δr_a` (as [`shifting`]).
    pub dr: DVec2,
    /// `[∇u_x, ∇u_y]` (as [`velocity_gradient`]).
    pub grad_u: [DVec2; 2],
    /// `∇p` (as [`gradient`]).
    pub grad_p: DVec2,
}

/// Fields whose gradients [`shifting_with_gradients`] takes.
#[derive(Clone, Copy)]
pub struct ShiftFields<'a> {
    /// Velocity of the targets.
    pub u_t: &'a [DVec2],
    /// Velocity of the sources.
    pub u_s: &'a [DVec2],
    /// Pressure of the targets.
    pub p_t: &'a [f64],
    /// Pressure of the sources.
    pub p_s: &'a [f64],
}

/// [`shifting`], [`velocity_gradient`] and the pressure [`gradient`] in one
/// pass over the pairs, evaluating `∇_aW_ab` once per pair (or reading it
/// from `ctx.pairs`). With `correct`, both gradients are multiplied by the
/// [`gradient_correction`] matrix accumulated in the same pass. The result
/// is bit-identical to the separate operators.
pub fn shifting_with_gradients<K: Kernel>(
    ctx: &SphContext<'_, K>,
    f: ShiftFields<'_>,
    u_max: f64,
    dt: f64,
    p: ShiftingParams,
    correct: bool,
) -> Vec<ShiftUpdate> {
    let nl = ctx.nl;
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let (mut sum_r, mut count, mut acc) = (0.0, 0usize, DVec2::ZERO);
            let mut u_local = f.u_t[a].length_squared();
            let mut gu = [DVec2::ZERO; 2];
            let mut gp = DVec2::ZERO;
            let mut gm = glam::DMat2::ZERO;
            let (ph, ua, pa) = (PairH::new(ctx.h_t[a]), f.u_t[a], f.p_t[a]);
            for k in nl.range(a) {
                let b = nl.index[k] as usize;
                let (rab, r) = (nl.r_ab[k], nl.dist[k]);
                let h = ph.of(ctx.h_s[b]);
                if !(r <= 0.0 || r >= ctx.kernel.support(h.0)) {
                    u_local = u_local.max(f.u_s[b].length_squared());
                    sum_r += r;
                    count += 1;
                    acc += rab * (1.0 / (r * r * r));
                }
                let g = match ctx.pairs {
                    Some(pt) => pt.grad[k],
                    None => pair_terms(&ctx.kernel, rab, r, h, ctx.eta2).0,
                };
                let v = vol[b];
                let du = v * (f.u_s[b] - ua);
                gu[0] += du.x * g;
                gu[1] += du.y * g;
                gp += (v * (f.p_s[b] - pa)) * g;
                if correct {
                    gm += correction_moment(g, rab, v);
                }
            }
            let u_loc = match p.local_speed {
                LocalSpeed::Own => ua.length(),
                LocalSpeed::NeighbourMax => u_local.sqrt(),
            };
            let dr = shift_from_sums(sum_r, count, acc, u_loc, u_max, dt, p);
            if correct {
                let c = correction_from_sum(gm);
                gu = [c * gu[0], c * gu[1]];
                gp = c * gp;
            }
            ShiftUpdate {
                dr,
                grad_u: gu,
                grad_p: gp,
            }
        })
        .collect()
}

/// Shepard-normalised interpolation `Σ_b V_b f_b W_ab / Σ_b V_b W_ab` at the
/// targets (probe points). Returns NaN where no source is within reach.
pub fn shepard<K: Kernel>(ctx: &SphContext<'_, K>, f_s: &[f64]) -> Vec<f64> {
    let nl = ctx.nl;
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let (mut num, mut den) = (0.0, 0.0);
            for k in nl.range(a) {
                let b = nl.index[k] as usize;
                let w = ctx.kernel.w(nl.dist[k], h_ab(ctx.h_t[a], ctx.h_s[b])) * ctx.m_s[b]
                    / ctx.rho_s[b];
                num += w * f_s[b];
                den += w;
            }
            if den > 0.0 {
                num / den
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// Polynomial basis of [`interpolate_mls`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MlsBasis {
    /// `1, x, y`: exact for linear fields, smoothing error O(h²).
    Linear,
    /// `1, x, y, x², xy, y²`: exact for quadratic fields, error O(h³).
    Quadratic,
}

/// What [`interpolate_mls`] returns: the fields at the targets, and where
/// the fit was not the one asked for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Interpolated {
    /// `values[f][a]`: field `f` at target `a` (NaN where no source is within reach).
    pub values: Vec<Vec<f64>>,
    /// Targets whose sources do not determine the requested fit but a
    /// linear one (quadratic requested).
    pub linear_fallbacks: usize,
    /// Targets whose sources do not determine a linear fit (fewer than three
    /// that are not collinear): these got the Shepard average.
    pub shepard_fallbacks: usize,
    /// Targets with no source within reach.
    pub unreached: Vec<usize>,
}

/// The weights `ω_b` of one target's pairs such that `Σ_b ω_b f_b` is the
/// value at the target of the weighted least-squares fit in the basis `P`
/// (`N` monomials of `d = (x_b − x_a)/h`); `None` if not determined.
#[allow(clippy::needless_range_loop)]
fn mls_weights<const N: usize>(
    w: &[f64],
    d: &[DVec2],
    basis: impl Fn(DVec2) -> [f64; N],
) -> Option<Vec<f64>> {
    let mut m = [[0.0; N]; N];
    for (wb, db) in w.iter().zip(d) {
        let p = basis(*db);
        for i in 0..N {
            for j in i..N {
                m[i][j] += wb * p[i] * p[j];
            }
        }
    }
    for i in 0..N {
        for j in 0..i {
            m[i][j] = m[j][i];
        }
    }
    // the first row of m⁻¹ (m is symmetric): m e = (1, 0, …); not
    // determined when a pivot falls below 10⁻¹⁰ of the largest entry
    let mut e1 = [[0.0]; N];
    e1[0][0] = 1.0;
    let e = isph_core::solve_dense(m, e1, 1e-10)?.map(|r| r[0]);
    Some(
        w.iter()
            .zip(d)
            .map(|(wb, db)| {
                let p = basis(*db);
                wb * (0..N).map(|i| e[i] * p[i]).sum::<f64>()
            })
            .collect(),
    )
}

/// Moving-least-squares interpolation of the source fields at the targets:
/// at each target `a` the polynomial `P(x − x_a)·c` of the given basis that
/// minimises `Σ_b V_b W_ab (f_b − P(x_b − x_a)·c)²`, evaluated at `x_a`.
/// Unlike [`shepard`] (exact for constants only) the linear basis has no
/// first-order error where the support is one-sided (next to a wall, a body
/// or the end of the source cloud), and the quadratic basis removes the
/// O(h²) smoothing error as well (an SPH kernel average of a sinusoid of
/// wavenumber k loses a fraction ≈ μ₂k²/2 of its amplitude). Weights
/// `W_ab = W(|r_ab|, h_ab)`; pass the sources' `h` as `h_t` to interpolate
/// with the sources' own support. Where the sources do not determine the
/// fit (moment-matrix pivot below 10⁻¹⁰ relative) the target falls back to
/// the linear fit, then to the Shepard average; where no source is within
/// reach, NaN (all counted in the result).
///
/// Reference: Lancaster & Šalkauskas (1981), Math. Comp. 37:141–158,
/// doi:10.1090/S0025-5718-1981-0616367-1. Validation: exact for linear /
/// quadratic fields on jittered, one-sided supports; observed orders 2 / 3
/// for smooth fields (unit tests print them).
pub fn interpolate_mls<K: Kernel>(
    ctx: &SphContext<'_, K>,
    fields: &[&[f64]],
    basis: MlsBasis,
) -> Interpolated {
    let nl = ctx.nl;
    // per target: the weights ω_b of its pairs and its status
    // (0 as asked, 1 linear, 2 Shepard, 3 unreached)
    let per: Vec<(Vec<f64>, u8)> = (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let h = ctx.h_t[a];
            let range = nl.range(a);
            let w: Vec<f64> = range
                .clone()
                .map(|k| {
                    let b = nl.index[k] as usize;
                    ctx.kernel.w(nl.dist[k], h_ab(h, ctx.h_s[b])) * ctx.m_s[b] / ctx.rho_s[b]
                })
                .collect();
            let sum: f64 = w.iter().sum();
            if sum <= 0.0 {
                return (w, 3);
            }
            // x_b − x_a in units of h (keeps the moment matrix O(1))
            let d: Vec<DVec2> = range.map(|k| -nl.r_ab[k] / h).collect();
            let lin = |d: DVec2| [1.0, d.x, d.y];
            let quad = |d: DVec2| [1.0, d.x, d.y, d.x * d.x, d.x * d.y, d.y * d.y];
            if basis == MlsBasis::Quadratic {
                if let Some(o) = mls_weights(&w, &d, quad) {
                    return (o, 0);
                }
            }
            if let Some(o) = mls_weights(&w, &d, lin) {
                return (o, u8::from(basis == MlsBasis::Quadratic));
            }
            (w.iter().map(|wb| wb / sum).collect(), 2)
        })
        .collect();
    let mut out = Interpolated {
        values: Vec::with_capacity(fields.len()),
        ..Default::default()
    };
    for (a, (_, status)) in per.iter().enumerate() {
        match status {
            1 => out.linear_fallbacks += 1,
            2 => out.shepard_fallbacks += 1,
            3 => out.unreached.push(a),
            _ => {}
        }
    }
    for f in fields {
        out.values.push(
            per.par_iter()
                .enumerate()
                .map(|(a, (w, status))| {
                    if *status == 3 {
                        return f64::NAN;
                    }
                    nl.range(a)
                        .zip(w)
                        .map(|(k, wb)| wb * f[nl.index[k] as usize])
                        .sum()
                })
                .collect(),
        );
    }
    out
}

/// Kernel sum `Σ_b V_b W_ab + V_a W(0, h_a)` (the self term with the
/// target volume `self_volume[a]`, since neighbour lists exclude the
/// particle itself): the number-density ratio of the particle
/// distribution, ≈ 1 in the interior of a uniform lattice (up to the
/// kernel's lattice bias) and below 1 where particles are missing (a void,
/// a free surface). Used by the driver's optional density-invariance term
/// of the PPE source (`ppe.density_relaxation`).
pub fn kernel_sum<K: Kernel>(ctx: &SphContext<'_, K>, self_volume: &[f64]) -> Vec<f64> {
    let nl = ctx.nl;
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let mut s = self_volume[a] * ctx.kernel.w(0.0, ctx.h_t[a]);
            for k in nl.range(a) {
                let b = nl.index[k] as usize;
                s += ctx.kernel.w(nl.dist[k], h_ab(ctx.h_t[a], ctx.h_s[b])) * ctx.m_s[b]
                    / ctx.rho_s[b];
            }
            s
        })
        .collect()
}

#[cfg(test)]
mod tests;
