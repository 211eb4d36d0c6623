//! Modified particle shifting of Xu et al. (2009) (Khorasanizade & Sousa
//! 2014; slides "Particle shifting"):
//!
//! `δr_a = C′ R_a`, `R_a = Σ_j r̄_a² r_aj / |r_aj|³`,
//! `C′ = min(u_max Δt C, max(u_a^local Δt C, r̄_a C_FVPM))`, `|δr_a| ≤ max_shift·r̄_a`
//!
//! ([`shifting`]), and the same shift fused with the velocity and pressure
//! gradients of its Taylor correction `f_a ← f_a + δr_a·(∇f)_a`
//! ([`shifting_with_gradients`]).

use crate::context::{pair_terms, PairH, SphContext};
use crate::gradient::{correction_from_sum, correction_moment};
use glam::DVec2;
use isph_kernels::{h_ab, Kernel};
use rayon::prelude::*;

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
    /// The caller's `u_max` for both bounds (`b = a = u_max Δt C`): with a
    /// fixed reference speed passed as `u_max` (the driver passes the case's
    /// U) the shift is the same in every frame of reference. `Own` and
    /// `NeighbourMax` read particle speeds and are not Galilean invariant,
    /// which matters when a body moves through fluid at rest.
    Reference,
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
                LocalSpeed::Reference => u_max,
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

/// Shift of one target and the gradients of its Taylor correction, see
/// [`shifting_with_gradients`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ShiftUpdate {
    /// Shifting distance `δr_a` (as [`shifting`]).
    pub dr: DVec2,
    /// `[∇u_x, ∇u_y]` (as [`velocity_gradient`](crate::velocity_gradient)).
    pub grad_u: [DVec2; 2],
    /// `∇p` (as [`gradient`](fn@crate::gradient)).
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

/// [`shifting`], [`velocity_gradient`](crate::velocity_gradient) and the
/// pressure [`gradient`](fn@crate::gradient) in one pass over the pairs,
/// evaluating `∇_aW_ab` once per pair (or reading it from `ctx.pairs`). With
/// `correct`, both gradients are multiplied by the
/// [`gradient_correction`](crate::gradient_correction) matrix accumulated in
/// the same pass. The result is bit-identical to the separate operators.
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
                LocalSpeed::Reference => u_max,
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
