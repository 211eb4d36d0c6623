//! Open boundaries: inlet and outlet buffers of a channel along x.

use super::validate::Ctx;
use super::{Case, ConfigError};
use serde::{Deserialize, Serialize};

/// Inlet/outlet buffers (`isph_open::buffers`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenConfig {
    /// Prescribed inflow profile.
    pub inflow: InflowConfig,
    /// Ramp time of the inflow, `½(1 − cos πt/T)` (default 0: none).
    #[serde(default)]
    pub ramp_time: f64,
    /// Outlet-buffer velocity.
    pub outlet: OutletConfig,
    /// Buffer width in lattice layers (default: one kernel support, rounded up).
    #[serde(default)]
    pub layers: Option<usize>,
    /// How a buffer particle takes the pressure of its closest fluid particle
    /// (default `Implicit`).
    #[serde(default)]
    pub pressure: BufferPressure,
    /// Scale the outlet buffer's streamwise velocities so that their mean
    /// equals the inlet buffer's (`isph_open::OpenChannel::update_outlet_velocities`;
    /// default true). Without it nothing ties the particle outflow to the
    /// inflow: a small bias of the outlet velocities drains or fills the
    /// channel, and the thinned fluid near the outlet carries a larger
    /// volume flux (measured on `cases/open_channel`, 10 flow-through times:
    /// the flux at the last station 8 % high at 20 across, see
    /// `docs/open-boundaries.md`).
    #[serde(default = "flux_correction_default")]
    pub flux_correction: bool,
}

fn flux_correction_default() -> bool {
    true
}

impl OpenConfig {
    /// A domain not periodic in x, positive speeds (a parabola between two
    /// walls), a non-negative ramp, at least one layer.
    pub(super) fn validate(&self, ctx: &Ctx, case: &Case) -> Result<(), ConfigError> {
        if case.domain.periodic.0 {
            return Err(ctx.bad(
                "open",
                "inlet/outlet buffers need a domain that is not periodic in x".into(),
            ));
        }
        match self.inflow {
            InflowConfig::Uniform(u) => ctx.positive("open.inflow", u)?,
            InflowConfig::Parabolic(u) => {
                ctx.positive("open.inflow", u)?;
                if case.channel_height().is_none() {
                    return Err(ctx.bad(
                        "open.inflow",
                        "Parabolic needs two parallel walls y = const (the case's `walls`)".into(),
                    ));
                }
            }
        }
        if let OutletConfig::Orlanski(c) = self.outlet {
            ctx.positive("open.outlet", c)?;
        }
        if !(self.ramp_time.is_finite() && self.ramp_time >= 0.0) {
            return Err(ctx.bad(
                "open.ramp_time",
                format!("{} must be non-negative and finite", self.ramp_time),
            ));
        }
        if self.layers == Some(0) {
            return Err(ctx.bad("open.layers", "must be at least 1".into()));
        }
        Ok(())
    }
}

/// Buffer pressure "from the closest fluid layer".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum BufferPressure {
    /// In the PPE: the buffer particle's unknown is its link's (implicit
    /// zero normal gradient; the one-sided coupling is symmetrised).
    #[default]
    Implicit,
    /// Known in the PPE: the link's pressure of the previous step
    /// (Dirichlet values lagged by one step; the matrix is non-singular).
    Lagged,
}

/// Inflow profile, in units of U.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum InflowConfig {
    /// Uniform speed.
    Uniform(f64),
    /// Parabola with this peak between the case's two walls.
    Parabolic(f64),
}

/// Outlet-buffer velocity model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum OutletConfig {
    /// Orlanski travelling wave with this convective speed (units of U).
    Orlanski(f64),
    /// Velocity frozen on entry.
    Frozen,
}
