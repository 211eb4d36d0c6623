//! Interpolation of source fields at arbitrary targets (probe points):
//!
//! * Shepard (1968), [`shepard`]: `f_a = Σ_b V_b f_b W_ab / Σ_b V_b W_ab`;
//! * moving least squares (Lancaster & Šalkauskas 1981), [`interpolate_mls`]:
//!   `f_a = P(0)·c`, `c` minimising `Σ_b V_b W_ab (f_b − P(x_b − x_a)·c)²`
//!   for a linear or quadratic basis `P` ([`MlsBasis`]).

use crate::context::SphContext;
use glam::DVec2;
use isph_kernels::{h_ab, Kernel};
use rayon::prelude::*;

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
