//! Velocity divergence in difference form (Cummins & Rudman 1999):
//!
//! `(∇·u)_a = Σ_b V_b (u_b − u_a)·∇_aW_ab`.

use crate::context::SphContext;
use glam::DVec2;
use isph_kernels::Kernel;
use rayon::prelude::*;

/// Velocity divergence `(∇·u)_a = Σ_b V_b (u_b − u_a)·∇_aW_ab`.
pub fn divergence<K: Kernel>(ctx: &SphContext<'_, K>, u_t: &[DVec2], u_s: &[DVec2]) -> Vec<f64> {
    let vol = ctx.volumes();
    (0..ctx.n())
        .into_par_iter()
        .map(|a| ctx.grad_pairs(a, |_, b, g| vol[b] * (u_s[b] - u_t[a]).dot(g)))
        .collect()
}
