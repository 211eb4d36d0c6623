//! First-derivative operators in difference form (Cummins & Rudman 1999):
//!
//! `(∇f)_a = Σ_b V_b (f_b − f_a) ∇_aW_ab` (scalar [`gradient`], and per
//! component in [`velocity_gradient`]), and the kernel-gradient correction
//! `G_a⁻¹`, `G_a = Σ_b V_b ∇_aW_ab ⊗ (r_b − r_a)` (Bonet & Lok 1999), that
//! makes them exact for linear fields ([`gradient_correction`],
//! [`apply_correction`]).

use crate::context::SphContext;
use glam::DVec2;
use isph_kernels::Kernel;
use rayon::prelude::*;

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

/// One pair's term `V_b ∇_aW_ab ⊗ (r_b − r_a)` of the correction sum `G_a`
/// (see [`gradient_correction`]); `r_b − r_a = −r_ab`.
#[inline]
pub(crate) fn correction_moment(grad_w: DVec2, r_ab: DVec2, v_b: f64) -> glam::DMat2 {
    glam::DMat2::from_cols(grad_w * (-r_ab.x * v_b), grad_w * (-r_ab.y * v_b))
}

/// `G_a⁻¹` from the sum `G_a` (see [`gradient_correction`]).
#[inline]
pub(crate) fn correction_from_sum(g: glam::DMat2) -> glam::DMat2 {
    let det = g.determinant();
    if det.abs() < 0.25 || !det.is_finite() {
        glam::DMat2::IDENTITY
    } else {
        g.inverse()
    }
}
