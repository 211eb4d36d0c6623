//! # isph-operators
//!
//! Discrete SPH operators evaluated on a CSR [`NeighbourList`] whose targets
//! are the particles being updated and whose sources are every particle they
//! interact with (fluid, wall images, buffers). Notation of the DESIGN
//! baseline: pair `a`–`b`, `r_ab = r_a − r_b`, `W_ab = W(|r_ab|, h_ab)` with
//! `h_ab = (h_a + h_b)/2`, `V_b = m_b/ρ_b`, `η² = 10⁻⁴ h_ab²` by default (see [`ETA2_DEFAULT`]).
//!
//! | operator | formula | reference |
//! | --- | --- | --- |
//! | [`viscous_laplacian`] | `Σ_b m_b (ν_a+ν_b) (r_ab·∇_aW_ab) / (ρ_b (r_ab²+η²)) (u_a − u_b)` | Morris, Fox & Zhu (1997) doi:10.1006/jcph.1997.5776 |
//! | [`divergence`] | `Σ_b V_b (u_b − u_a)·∇_aW_ab` | Cummins & Rudman (1999) doi:10.1006/jcph.1999.6246 |
//! | [`gradient`] | `Σ_b V_b (f_b − f_a) ∇_aW_ab` | idem |
//! | [`ppe_couplings`] | `(L p)_a = Σ_b c_ab (p_a − p_b)`, `c_ab = −2 m_b (r_ab·∇_aW_ab) / (ρ_a ρ_b (r_ab²+η²))` i.e. `L = −∇·(1/ρ ∇)` | Shao & Lo (2003) doi:10.1016/S0309-1708(03)00030-7 |
//! | [`shifting`] | modified Xu et al. (2009) doi:10.1016/j.jcp.2009.05.032, slides "Particle shifting" (see fn doc) | Khorasanizade & Sousa (2014) doi:10.1002/fld.3947 |
//! | [`shepard`] | `Σ_b V_b f_b W_ab / Σ_b V_b W_ab` | Shepard (1968) |
//!
//! Every operator is parallel over targets (rayon) and deterministic: each
//! target sums its own pairs in list order.
//!
//! Validation status: unit-tested against analytic fields on square and
//! jittered lattices with observed convergence orders (`cargo test -p
//! isph-operators -- --nocapture` prints the tables; see docs/numerics.md).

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
}

/// Default regularisation of `1/r²` in second-derivative operators,
/// `η² = ETA2_DEFAULT · h²`.
///
/// Deviation from the DESIGN baseline (0.01, Morris et al.'s η = 0.1h): on a
/// square lattice 0.01 biases the Laplacian of the Taylor–Green mode by
/// −1.25 % at every resolution (Wendland C2, h/dx = 1.5: −1.64 % vs −0.39 %
/// at 100², table in docs/numerics.md), which alone exceeds the TG
/// decay-rate target. η only guards r → 0, which shifting keeps away from,
/// so 1e-4 is the default; cases may set it.
pub const ETA2_DEFAULT: f64 = 1e-4;

impl<K: Kernel> SphContext<'_, K> {
    /// Number of targets.
    #[inline]
    pub fn n(&self) -> usize {
        self.nl.n_targets()
    }

    /// Sum `f(k, b, r_ab, r, h_ab, ∇_aW_ab)` over the pairs of target `a`.
    #[inline]
    fn pairs<T: Default + std::ops::AddAssign>(
        &self,
        a: usize,
        mut f: impl FnMut(usize, usize, DVec2, f64, f64, DVec2) -> T,
    ) -> T {
        let mut acc = T::default();
        let nl = self.nl;
        for k in nl.range(a) {
            let b = nl.index[k] as usize;
            let r = nl.dist[k];
            let h = h_ab(self.h_t[a], self.h_s[b]);
            let g = self.kernel.grad(nl.r_ab[k], r, h);
            acc += f(k, b, nl.r_ab[k], r, h, g);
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
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.pairs(a, |_, b, rab, r, h, g| {
                let f = ctx.m_s[b] * (nu_t[a] + nu_s[b]) * rab.dot(g)
                    / (ctx.rho_s[b] * (r * r + ctx.eta2 * h * h));
                f * (u_t[a] - u_s[b])
            })
        })
        .collect()
}

/// Velocity divergence `(∇·u)_a = Σ_b V_b (u_b − u_a)·∇_aW_ab`.
pub fn divergence<K: Kernel>(ctx: &SphContext<'_, K>, u_t: &[DVec2], u_s: &[DVec2]) -> Vec<f64> {
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.pairs(a, |_, b, _, _, _, g| {
                ctx.m_s[b] / ctx.rho_s[b] * (u_s[b] - u_t[a]).dot(g)
            })
        })
        .collect()
}

/// Scalar gradient `(∇f)_a = Σ_b V_b (f_b − f_a) ∇_aW_ab`.
pub fn gradient<K: Kernel>(ctx: &SphContext<'_, K>, f_t: &[f64], f_s: &[f64]) -> Vec<DVec2> {
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.pairs(a, |_, b, _, _, _, g| {
                (ctx.m_s[b] / ctx.rho_s[b] * (f_s[b] - f_t[a])) * g
            })
        })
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
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            let g = ctx
                .pairs(a, |_, b, rab, _, _, gw| {
                    let v = ctx.m_s[b] / ctx.rho_s[b];
                    // r_b − r_a = −r_ab
                    M(glam::DMat2::from_cols(gw * (-rab.x * v), gw * (-rab.y * v)))
                })
                .0;
            let det = g.determinant();
            if det.abs() < 0.25 || !det.is_finite() {
                glam::DMat2::IDENTITY
            } else {
                g.inverse()
            }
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
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.pairs(a, |_, b, _, _, _, g| {
                let du = (ctx.m_s[b] / ctx.rho_s[b]) * (u_s[b] - u_t[a]);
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

/// Pair coefficient `c_ab` of the PPE Laplacian.
#[inline]
#[allow(clippy::too_many_arguments)]
fn ppe_coeff(
    m_b: f64,
    rho_a: f64,
    rho_b: f64,
    rab: DVec2,
    r: f64,
    h: f64,
    g: DVec2,
    eta2: f64,
) -> f64 {
    -2.0 * m_b * rab.dot(g) / (rho_a * rho_b * (r * r + eta2 * h * h))
}

/// Build the PPE couplings (see [`PpeCouplings`]); the neighbour-list pattern
/// is reused, so assembly is a single O(nnz) pass.
pub fn ppe_couplings<K: Kernel>(
    ctx: &SphContext<'_, K>,
    unknown_of_source: &[u32],
) -> PpeCouplings {
    let nl = ctx.nl;
    let n = ctx.n();
    let coeff = |a: usize, k: usize| {
        let b = nl.index[k] as usize;
        let r = nl.dist[k];
        let h = h_ab(ctx.h_t[a], ctx.h_s[b]);
        let g = ctx.kernel.grad(nl.r_ab[k], r, h);
        ppe_coeff(
            ctx.m_s[b],
            ctx.rho_t[a],
            ctx.rho_s[b],
            nl.r_ab[k],
            r,
            h,
            g,
            ctx.eta2,
        )
    };
    if !unknown_of_source.contains(&u32::MAX) {
        // every source is an unknown: reuse the neighbour-list pattern as is
        let nnz = nl.n_pairs();
        let mut cols = vec![0u32; nnz];
        let mut coeffs = vec![0.0; nnz];
        split_rows(&nl.offsets, &mut cols, &mut coeffs)
            .into_par_iter()
            .for_each(|(a, c, v)| {
                let base = nl.offsets[a];
                for (i, (c, v)) in c.iter_mut().zip(v.iter_mut()).enumerate() {
                    *c = unknown_of_source[nl.index[base + i] as usize];
                    *v = coeff(a, base + i);
                }
            });
        return PpeCouplings {
            offsets: nl.offsets.clone(),
            cols,
            coeffs,
        };
    }
    let rows: Vec<(Vec<u32>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map(|a| {
            let range = nl.range(a);
            let mut cols = Vec::with_capacity(range.len());
            let mut coeffs = Vec::with_capacity(range.len());
            for k in range {
                let col = unknown_of_source[nl.index[k] as usize];
                if col != u32::MAX {
                    cols.push(col);
                    coeffs.push(coeff(a, k));
                }
            }
            (cols, coeffs)
        })
        .collect();
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    let nnz: usize = rows.iter().map(|r| r.0.len()).sum();
    let mut cols = Vec::with_capacity(nnz);
    let mut coeffs = Vec::with_capacity(nnz);
    for (c, v) in rows {
        cols.extend_from_slice(&c);
        coeffs.extend_from_slice(&v);
        offsets.push(cols.len());
    }
    PpeCouplings {
        offsets,
        cols,
        coeffs,
    }
}

/// Split two pair arrays into per-row mutable slices `(row, cols, coeffs)`.
fn split_rows<'a>(
    offsets: &[usize],
    c: &'a mut [u32],
    v: &'a mut [f64],
) -> Vec<(usize, &'a mut [u32], &'a mut [f64])> {
    let lens = || offsets.windows(2).map(|w| w[1] - w[0]);
    isph_core::split_lengths_mut(c, lens())
        .into_iter()
        .zip(isph_core::split_lengths_mut(v, lens()))
        .enumerate()
        .map(|(a, (c, v))| (a, c, v))
        .collect()
}

/// Right-hand-side contributions of sources with a known pressure offset:
/// `Σ_b c_ab q_b` where `q_b` is either the full known pressure (Dirichlet
/// source, `unknown == u32::MAX`) or the offset `p_b − p_parent` of an image
/// (e.g. hydrostatic `ρ g·(r_image − r_parent)`). Moving these to the right
/// of `L p = s` gives `s + Σ_b c_ab q_b`.
pub fn ppe_known_terms<K: Kernel>(ctx: &SphContext<'_, K>, q_s: &[f64]) -> Vec<f64> {
    (0..ctx.n())
        .into_par_iter()
        .map(|a| {
            ctx.pairs(a, |_, b, rab, r, h, g| {
                if q_s[b] == 0.0 {
                    0.0
                } else {
                    ppe_coeff(
                        ctx.m_s[b],
                        ctx.rho_t[a],
                        ctx.rho_s[b],
                        rab,
                        r,
                        h,
                        g,
                        ctx.eta2,
                    ) * q_s[b]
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
    /// Lower bound factor C_FVPM (1e-4).
    pub c_fvpm: f64,
    /// Which speed sets the local bound `b` (see [`shifting`]).
    pub local_speed: LocalSpeed,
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
                acc += nl.r_ab[k] / (r * r * r);
            }
            if count == 0 {
                return DVec2::ZERO;
            }
            let rbar = sum_r / count as f64;
            let big_r = rbar * rbar * acc;
            let ca = u_max * dt * p.c;
            let u_loc = match p.local_speed {
                LocalSpeed::Own => u_t[a].length(),
                LocalSpeed::NeighbourMax => u_local.sqrt(),
            };
            let cb = u_loc * dt * p.c;
            let cd = rbar * p.c_fvpm;
            ca.min(cb.max(cd)) * big_r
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

#[cfg(test)]
mod tests;
