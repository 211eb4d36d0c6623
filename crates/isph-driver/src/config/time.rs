//! Time-step control and the time integration scheme.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// Time-step control: `Δt = min(cfl h / u_max, viscous h² / ν)` or fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// Courant number on `u_max`, in (0, 2] (default 0.2). Smaller is not
    /// always better: the projection is approximate, so results move with
    /// the number of projections per unit time, and too many are unstable
    /// (see `docs/projection-and-ppe.md#more-projections-per-step-ppepasses`
    /// and `docs/time-stepping.md#time-step-sensitivity-of-bluff-body-flows`).
    pub cfl: f64,
    /// Viscous number of the limit `viscous h²/ν`, in (0, 1] (default 0.125).
    pub viscous: f64,
    /// Fixed Δt (default None: the CFL/viscous limit every step). Must not
    /// exceed the stability limits unless `allow_unstable`.
    #[serde(default)]
    pub fixed_dt: Option<f64>,
    /// Accept a fixed Δt above the CFL/viscous limits (default false; for
    /// stability studies).
    #[serde(default)]
    pub allow_unstable: bool,
    /// Hard cap on the number of steps (default None: run to `t_end`).
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// Stop early once the flow is steady (kinetic-energy history; default
    /// None: never).
    #[serde(default)]
    pub steady: Option<SteadyConfig>,
    /// Where the projection's divergence and gradient are evaluated
    /// (default `StepStart`; see [`ProjectionAt`]).
    #[serde(default)]
    pub projection: ProjectionAt,
    /// Time integration of the viscous term (default `Euler`; see
    /// [`ViscousStep`]).
    #[serde(default)]
    pub viscous_step: ViscousStep,
}

/// Time integration of the viscous acceleration `ν∇²u` in the prediction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ViscousStep {
    /// `u* = uⁿ + Δt ν∇²uⁿ(rⁿ)`, first order in Δt along a trajectory
    /// (default).
    #[default]
    Euler,
    /// The explicit midpoint rule `u* = uⁿ + Δt ν∇²ū(r̃^{n+1/2})` with
    /// `ū = (uⁿ + ũ)/2` at the predicted midpoint positions and their images,
    /// `ũ` and `r̃^{n+1/2}` being the `StepEnd` predictions (see
    /// [`ProjectionAt`]): second order in Δt for the viscous term, at one
    /// more viscous pass per step. The body's viscous force is then also
    /// taken at the midpoint. Needs `projection: StepEnd`. See
    /// `docs/time-stepping.md#the-viscous-terms-time-integration-timeviscous_step`.
    Midpoint,
}

/// Positions at which the projection (PPE and pressure gradient) works.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProjectionAt {
    /// `D(rⁿ) u^{n+1} = 0`, `u^{n+1} = u* − Δt ∇p(rⁿ)/ρ` (default). The move
    /// then creates a divergent velocity component of size `Δt ∇p/ρ` that
    /// the next projection removes, with its energy: a dissipation of
    /// `Δt² |∇p|²/(2ρ²)` per unit mass and step, first order in Δt.
    #[default]
    StepStart,
    /// The constraint at the predicted end positions,
    /// `D(r̃^{n+1}) u^{n+1} = 0`, and the gradient at the predicted midpoint
    /// `r̃^{n+1/2}`, with `r̃^{n+1} = rⁿ + Δt (uⁿ + ũ)/2`,
    /// `ũ = u* − Δt ∇pⁿ⁻¹(rⁿ)/ρ` (the previous step's pressure): the work of
    /// the pressure over the step vanishes to second order. Walls, bodies and
    /// open boundaries take part at the predicted positions too. Costs two
    /// more image builds, neighbour builds and pair-term passes per step.
    /// See `docs/time-stepping.md#where-the-projection-is-imposed-timeprojection`.
    StepEnd,
}

/// Steady-state detection: the run stops at the first time `t ≥ min_time`
/// at which the kinetic energy over the last `window` (simulated time)
/// varied by at most `tol` relative to its current value,
/// `(max E − min E) / E(t) ≤ tol` over `[t − window, t]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteadyConfig {
    /// Length of the history compared, in simulated time.
    pub window: f64,
    /// Largest relative variation of the kinetic energy over the window.
    pub tol: f64,
    /// Earliest time at which the run may stop (default: `window`).
    #[serde(default)]
    pub min_time: f64,
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self {
            cfl: 0.2,
            viscous: 0.125,
            fixed_dt: None,
            allow_unstable: false,
            max_steps: None,
            steady: None,
            projection: ProjectionAt::StepStart,
            viscous_step: ViscousStep::Euler,
        }
    }
}

impl TimeConfig {
    /// Positive numbers, stable limits, a fixed Δt within `dt_limit` (the
    /// case's [`super::Case::dt_limit`]) unless `allow_unstable`.
    pub(super) fn validate(&self, ctx: &Ctx, dt_limit: f64) -> Result<(), ConfigError> {
        ctx.positive("time.cfl", self.cfl)?;
        if let Some(st) = &self.steady {
            ctx.positive("time.steady.window", st.window)?;
            ctx.positive("time.steady.tol", st.tol)?;
            if !(st.min_time.is_finite() && st.min_time >= 0.0) {
                return Err(ctx.bad(
                    "time.steady.min_time",
                    format!("{} must be non-negative and finite", st.min_time),
                ));
            }
        }
        ctx.positive("time.viscous", self.viscous)?;
        if self.cfl > 2.0 {
            return Err(ctx.bad("time.cfl", format!("{} above 2 cannot be stable", self.cfl)));
        }
        if self.viscous > 1.0 {
            return Err(ctx.bad(
                "time.viscous",
                format!("{} above 1 cannot be stable", self.viscous),
            ));
        }
        if let Some(dt) = self.fixed_dt {
            ctx.positive("time.fixed_dt", dt)?;
            let limit = dt_limit;
            if dt > limit && !self.allow_unstable {
                return Err(ctx.bad(
                    "time.fixed_dt",
                    format!(
                        "{dt:e} exceeds the stability limit {limit:e} (min of CFL {} h/U and viscous {} h²/ν); \
                         set time.allow_unstable = true to run it anyway",
                        self.cfl, self.viscous
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `Midpoint` needs the `StepEnd` predictions.
    pub(super) fn validate_viscous_step(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if self.viscous_step == ViscousStep::Midpoint && self.projection != ProjectionAt::StepEnd {
            return Err(ctx.bad(
                "time.viscous_step",
                "Midpoint evaluates the viscous term at the StepEnd midpoint prediction: \
                 set time.projection = StepEnd"
                    .into(),
            ));
        }
        Ok(())
    }
}
