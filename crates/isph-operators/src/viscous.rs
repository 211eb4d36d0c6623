//! The viscous term `ν∇²u`, selected by [`ViscousOperator`]:
//!
//! * Morris, Fox & Zhu (1997), [`viscous_laplacian`]:
//!   `(ν∇²u)_a = Σ_b V_b (ν_a+ν_b) F_ab (u_a − u_b)`;
//! * first-order consistent, [`viscous_laplacian_corrected`]:
//!   `−2 Σ_b V_b (ν_a+ν_b) F_ab (u_a − u_b − r_ab·(∇u)_a) / Σ_b V_b F_ab r_ab²`,
//!
//! with the Morris factor `F_ab = (r_ab·∇_aW_ab) / (r_ab² + η² h_ab²)`
//! ([`PairTerms`](crate::PairTerms)) and `V_b = m_b/ρ_b`.

use crate::context::SphContext;
use crate::gradient::{correction_from_sum, correction_moment};
use glam::DVec2;
use isph_kernels::Kernel;
use rayon::prelude::*;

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
/// with the Morris factor `F_ab` ([`PairTerms`](crate::PairTerms)) and `(∇u)_a` the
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
