//! Terms of the pressure Poisson equation `L p = s`, `L = −∇·(1/ρ ∇)`
//! (Shao & Lo 2003):
//!
//! `(L p)_a = Σ_b c_ab (p_a − p_b)`, `c_ab = −2 m_b F_ab / (ρ_a ρ_b)` with
//! the Morris factor `F_ab = (r_ab·∇_aW_ab) / (r_ab² + η² h_ab²)`
//! ([`ppe_couplings`], [`ppe_couplings_into`]); the known-pressure
//! contributions `Σ_b c_ab q_b` to the right-hand side ([`ppe_known_terms`]);
//! and the kernel sum `Σ_b V_b W_ab + V_a W(0, h_a)` of the optional
//! density-invariance source term ([`kernel_sum`]).

use crate::context::{pair_terms, PairH, SphContext, TARGET_BLOCK};
use isph_kernels::{h_ab, Kernel};
use rayon::prelude::*;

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
