//! The body force driving the flow.

use super::validate::Ctx;
use super::{Case, ConfigError, V2};
use serde::{Deserialize, Serialize};

/// Driving body force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Driving {
    /// No body force (default).
    #[default]
    None,
    /// Constant acceleration (absolute units).
    Constant(V2),
    /// Constant force along x giving the steady Poiseuille peak velocity
    /// `u_max` (in units of U) between the case's two walls: `F = 8 ν u_max / H²`.
    PoiseuillePeak(f64),
    /// Relaxed driving force to reach the flow rate per unit depth
    /// `flow_rate` (in units of U·L) along x.
    Relaxed(RelaxedConfig),
}

/// Relaxed driving force parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelaxedConfig {
    /// Target flow rate M₀ per unit depth, in units of U L.
    pub flow_rate: f64,
    /// Relaxation coefficient γ.
    pub gamma: f64,
    /// Initial force F⁰ in units of U²/L.
    pub initial_force: f64,
    /// Largest change factor per update (start-up guard; default 1.1).
    #[serde(default = "default_max_factor")]
    pub max_factor: f64,
}

fn default_max_factor() -> f64 {
    1.1
}

impl Driving {
    /// Finite forces, positive parameters, two walls for `PoiseuillePeak`.
    pub(super) fn validate(&self, ctx: &Ctx, case: &Case) -> Result<(), ConfigError> {
        match self {
            Driving::None => {}
            Driving::Constant(f) => {
                if !f.iter().all(|v| v.is_finite()) {
                    return Err(ctx.bad("driving", "force must be finite".into()));
                }
            }
            Driving::PoiseuillePeak(u) => {
                ctx.positive("driving.PoiseuillePeak", *u)?;
                if case.channel_height().is_none() {
                    return Err(ctx.bad(
                        "driving",
                        "PoiseuillePeak needs exactly two parallel walls".into(),
                    ));
                }
            }
            Driving::Relaxed(r) => {
                ctx.positive("driving.flow_rate", r.flow_rate)?;
                ctx.positive("driving.gamma", r.gamma)?;
                ctx.positive("driving.initial_force", r.initial_force)?;
                if !(r.max_factor.is_finite() && r.max_factor > 1.0) {
                    return Err(ctx.bad(
                        "driving.max_factor",
                        format!("{} must exceed 1", r.max_factor),
                    ));
                }
            }
        }
        Ok(())
    }
}
