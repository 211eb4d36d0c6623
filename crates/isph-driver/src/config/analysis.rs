//! The comparison of a run with a reference solution (`crate::analysis`).

use super::validate::Ctx;
use super::{Case, ConfigError, Driving};
use serde::{Deserialize, Serialize};

/// Reference comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub enum Analysis {
    /// No comparison (default).
    #[default]
    None,
    /// Taylor–Green decay: fitted decay rate vs `−8π²/Re`, L2 velocity error at `t_end`.
    TaylorGreen,
    /// Start-up Poiseuille between the case's two walls: L2 error of u against the
    /// series solution at the listed times (and at `t_end`).
    Poiseuille {
        /// Sample times in (0, t_end]; the run lands on each exactly.
        times: Vec<f64>,
    },
    /// RDF channel: flow rate against the target, force against `12 ν M₀ / H³`.
    ChannelFlowRate,
    /// Open channel: Shepard-interpolated u(y) at `stations` evenly spaced
    /// stations against the Poiseuille parabola of the inflow peak, mass
    /// balance and fluid particle count (after `transient`, in flow-through
    /// times L/U_mean).
    OpenChannel {
        /// Number of profile stations, at least 1.
        stations: usize,
        /// Start-up time excluded from the statistics, in flow-through
        /// times, non-negative.
        transient: f64,
    },
    /// Bluff body in a stream: drag and lift coefficients of body 0,
    /// `C = 2F/(ρ U_ref² D)` with `U_ref = U` and `D = diameter` (units of
    /// L); mean C_D, C_L amplitude and the Strouhal number `f D/U_ref` from
    /// the lift spectrum over `t ≥ start`.
    BluffBody {
        /// Reference length D of the coefficients, in units of L.
        diameter: f64,
        /// Start of the statistics window, in [0, t_end).
        start: f64,
    },
    /// Closed box (lid-driven cavity): Shepard-interpolated velocity on the
    /// two centrelines (`u_centreline.csv`, `v_centreline.csv`, 129 points,
    /// walls included) and the primary-vortex centre from the stream function.
    Cavity,
}

impl Analysis {
    /// The scene the analysis compares (walls, driving, bodies, open ends,
    /// periodicity) and its parameters.
    pub(super) fn validate(&self, ctx: &Ctx, case: &Case) -> Result<(), ConfigError> {
        match self {
            Analysis::Poiseuille { times } => {
                if case.channel_height().is_none() {
                    return Err(ctx.bad(
                        "analysis",
                        "Poiseuille needs exactly two parallel walls".into(),
                    ));
                }
                if let Some(t) = times
                    .iter()
                    .find(|t| !(t.is_finite() && **t > 0.0 && **t <= case.t_end))
                {
                    return Err(ctx.bad("analysis.times", format!("{t} must lie in (0, t_end]")));
                }
            }
            Analysis::ChannelFlowRate => {
                if case.channel_height().is_none() {
                    return Err(ctx.bad(
                        "analysis",
                        "ChannelFlowRate needs exactly two parallel walls".into(),
                    ));
                }
                if !matches!(case.driving, Driving::Relaxed(_)) {
                    return Err(ctx.bad(
                        "analysis",
                        "ChannelFlowRate compares a Relaxed driving force".into(),
                    ));
                }
            }
            Analysis::Cavity => {
                if case.walls.is_empty() || case.domain.periodic.0 || case.domain.periodic.1 {
                    return Err(ctx.bad(
                        "analysis",
                        "Cavity needs a closed box: walls and no periodic axis".into(),
                    ));
                }
                if case.walls.iter().all(|w| w.velocity == [0.0, 0.0]) {
                    return Err(ctx.bad(
                        "analysis",
                        "Cavity needs a moving lid, but every wall is at rest (give the lid's `velocity`)"
                            .into(),
                    ));
                }
            }
            Analysis::BluffBody { diameter, start } => {
                if case.bodies.is_empty() {
                    return Err(ctx.bad("analysis", "BluffBody needs `bodies`".into()));
                }
                ctx.positive("analysis.diameter", *diameter)?;
                if !(start.is_finite() && *start >= 0.0 && *start < case.t_end) {
                    return Err(
                        ctx.bad("analysis.start", format!("{start} must lie in [0, t_end)"))
                    );
                }
            }
            Analysis::OpenChannel {
                stations,
                transient,
            } => {
                if case.open.is_none() || case.channel_height().is_none() {
                    return Err(ctx.bad(
                        "analysis",
                        "OpenChannel needs `open` buffers and two walls".into(),
                    ));
                }
                if *stations == 0 || !(transient.is_finite() && *transient >= 0.0) {
                    return Err(ctx.bad(
                        "analysis",
                        "OpenChannel needs stations ≥ 1 and a non-negative transient".into(),
                    ));
                }
                if *transient >= case.t_end {
                    return Err(ctx.bad(
                        "analysis.transient",
                        format!(
                            "{transient} is not before t_end = {}: the statistics window would be empty",
                            case.t_end
                        ),
                    ));
                }
            }
            Analysis::TaylorGreen => {
                if !(case.domain.periodic.0 && case.domain.periodic.1) {
                    return Err(ctx.bad(
                        "analysis",
                        "TaylorGreen needs a doubly periodic domain".into(),
                    ));
                }
            }
            Analysis::None => {}
        }
        Ok(())
    }
}
