//! Modified particle shifting.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// Modified particle shifting (slides): on by default. `enabled`, `c` and
/// `c_fvpm` are required in a `shifting` block; without one the defaults
/// below apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShiftingConfig {
    /// Shift the particles after each step (default true).
    pub enabled: bool,
    /// Xu et al.'s constant C of the shifting distance, positive (default
    /// 0.04).
    pub c: f64,
    /// Lower-bound factor C_FVPM of the shifting coefficient, non-negative
    /// (default 1e-4): its floor `r̄ C_FVPM` (r̄ the mean neighbour distance)
    /// is a length per step whatever Δt; see
    /// `isph_operators::ShiftingParams::c_fvpm`.
    pub c_fvpm: f64,
    /// Speed of the local bound: `Own` (|u_a|, default) or `NeighbourMax`
    /// (largest speed in the neighbourhood, wall images included); see
    /// `isph_operators::shifting` for the measured trade.
    #[serde(default)]
    pub local_speed: isph_operators::LocalSpeed,
    /// Cap `|δr| ≤ max_shift·r̄` (r̄ the mean neighbour distance), positive
    /// (default 0.2, which ordinary shifts never reach: it guards against a
    /// neighbour or image very close); see
    /// `isph_operators::ShiftingParams::max_shift`.
    #[serde(default = "default_max_shift")]
    pub max_shift: f64,
}

fn default_max_shift() -> f64 {
    0.2
}

impl Default for ShiftingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            c: 0.04,
            c_fvpm: 1e-4,
            local_speed: isph_operators::LocalSpeed::Own,
            max_shift: default_max_shift(),
        }
    }
}

impl ShiftingConfig {
    /// When enabled: positive `c` and `max_shift`, non-negative `c_fvpm`.
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if self.enabled {
            ctx.positive("shifting.c", self.c)?;
            if !(self.c_fvpm.is_finite() && self.c_fvpm >= 0.0) {
                return Err(ctx.bad("shifting.c_fvpm", "must be non-negative".into()));
            }
            ctx.positive("shifting.max_shift", self.max_shift)?;
        }
        Ok(())
    }
}
