//! Phase "shift": modified particle shifting at the new configuration with
//! the pairs of the step's start (their geometry refreshed, no new search),
//! the velocity and pressure Taylor-corrected to the shifted positions.

use super::geometry::Geometry;
use super::ghosts::Known;
use super::phases::StepCtx;
use super::PhaseTimes;
use glam::DVec2;
use isph_neighbours::refresh_geometry;
use isph_operators as ops;
use rayon::prelude::*;
use std::time::Instant;

/// Shift `pos1` and correct `vel1`, `p1` (the start configuration `g0` is
/// moved to the new positions on the way).
pub fn shift(
    cx: &StepCtx<'_>,
    sp: ops::ShiftingParams,
    g0: &mut Geometry,
    pos1: &mut [DVec2],
    vel1: &mut [DVec2],
    p1: &mut [f64],
    times: &mut PhaseTimes,
) {
    let t0 = Instant::now();
    let domain = *cx.domain;
    let at = super::ghosts::At {
        step: cx.step,
        t: cx.t,
        ahead: cx.dt,
        fluid: pos1,
        domain: &domain,
    };
    g0.set.refresh(cx.models, &at);
    refresh_geometry(&mut g0.nl, pos1, &g0.set.pos, &domain);
    // one kernel evaluation per pair, shared by the three sums
    let ctx = g0.context(cx.fluid, cx.plan, false);
    // the reference bound: the case's speed scale, the same in every frame
    let umax = match sp.local_speed {
        ops::LocalSpeed::Reference => cx.plan.time.u_ref,
        _ => vel1.par_iter().map(|v| v.length()).reduce(|| 0.0, f64::max),
    };
    let u_src = g0.set.velocities(cx.models, vel1);
    let p_src = g0.set.pressures(cx.models, p1, Known::Stored, None);
    let fields = ops::ShiftFields {
        u_t: vel1,
        u_s: &u_src,
        p_t: p1,
        p_s: &p_src,
    };
    let upd =
        ops::shifting_with_gradients(&ctx, fields, umax, cx.dt, sp, cx.plan.gradient_correction);
    pos1.par_iter_mut()
        .zip(vel1)
        .zip(p1)
        .zip(&upd)
        .for_each(|(((r, u), p), s)| {
            let d = s.dr;
            *r = domain.wrap(*r + d);
            *u += DVec2::new(d.dot(s.grad_u[0]), d.dot(s.grad_u[1]));
            *p += d.dot(s.grad_p);
        });
    times.shifting += t0.elapsed().as_secs_f64();
}
