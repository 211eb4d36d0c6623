//! Phase "checks": before a step is committed, particles that entered a
//! solid are put back out (when the case asks for it), then the new state
//! must be finite, below the speed and energy limits, outside every solid
//! and inside the domain; the first violation stops the run with its
//! particle ids.

use super::ghosts::Models;
use super::{SimError, StepPlan};
use glam::DVec2;
use isph_core::{Domain, Particles};
use rayon::prelude::*;

/// Put particles that entered a solid (as it is at time `t`) back out;
/// returns how many.
pub fn constrain(
    plan: &StepPlan,
    models: &Models<'_>,
    t: f64,
    pos: &mut [DVec2],
    vel: &mut [DVec2],
    domain: &Domain,
) -> usize {
    if !plan.reflect_penetrations {
        return 0;
    }
    models.iter().map(|m| m.reflect(t, pos, vel, domain)).sum()
}

/// The checks on the new state at time `t`; returns its largest speed and
/// kinetic energy (no second pass over the particles).
#[allow(clippy::too_many_arguments)]
pub fn check(
    plan: &StepPlan,
    models: &Models<'_>,
    t: f64,
    fluid: &Particles,
    domain: &Domain,
    step: u64,
    pos: &[DVec2],
    vel: &[DVec2],
    p: &[f64],
) -> Result<(f64, f64), SimError> {
    let ids = |bad: &(dyn Fn(usize) -> bool + Sync)| -> Vec<u64> {
        (0..pos.len())
            .filter(|&a| bad(a))
            .take(10)
            .map(|a| fluid.id[a])
            .collect()
    };
    for (field, bad) in [
        (
            "position",
            &(|a: usize| !pos[a].is_finite()) as &(dyn Fn(usize) -> bool + Sync),
        ),
        ("velocity", &|a: usize| !vel[a].is_finite()),
        ("pressure", &|a: usize| !p[a].is_finite()),
    ] {
        if (0..pos.len()).into_par_iter().any(bad) {
            return Err(SimError::NonFinite {
                step,
                field,
                ids: ids(bad),
            });
        }
    }
    let limit = plan.checks.max_speed;
    let speed = vel.par_iter().map(|v| v.length()).reduce(|| 0.0, f64::max);
    if speed > limit {
        return Err(SimError::SpeedLimit {
            step,
            speed,
            limit,
            ids: ids(&|a| vel[a].length() > limit),
        });
    }
    for m in models {
        m.check(t, step, pos, &fluid.id, domain)?;
    }
    let energy: f64 = vel
        .iter()
        .zip(&fluid.m)
        .map(|(v, m)| 0.5 * m * v.length_squared())
        .sum();
    let mass: f64 = fluid.m.iter().sum();
    let u = plan.checks.u_ref;
    let limit = plan.checks.max_energy_factor * 0.5 * mass * u * u;
    // written so that a NaN energy also trips the check
    if energy.is_nan() || energy > limit {
        return Err(SimError::EnergyGrowth {
            step,
            energy,
            limit,
        });
    }
    if (0..pos.len())
        .into_par_iter()
        .any(|a| !domain.contains(pos[a]))
    {
        let ids = ids(&|a| !domain.contains(pos[a]));
        let first = pos
            .iter()
            .find(|p| !domain.contains(**p))
            .copied()
            .unwrap_or_default();
        return Err(SimError::Escape {
            step,
            ids,
            pos: first,
        });
    }
    Ok((speed, energy))
}
