//! Safety checks: divergence detection and particles inside bodies.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// Safety checks. `max_speed_factor` is required in a `checks` block;
/// without one the defaults below apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChecksConfig {
    /// Stop as diverged if any speed exceeds this multiple of U (default 20).
    pub max_speed_factor: f64,
    /// Stop as diverged if the kinetic energy exceeds this multiple of
    /// `½ M U²` (M the fluid mass), i.e. an RMS speed above √factor·U
    /// (default 25: RMS speed 5U).
    #[serde(default = "default_energy_factor")]
    pub max_energy_factor: f64,
    /// A fluid particle found inside a body: stop the run (default), or put
    /// it back out and count it (`body_reflections` in the metrics).
    #[serde(default)]
    pub body_penetration: BodyPenetration,
    /// Smallest distance a body's outline may keep from a wall, a domain
    /// edge, an inlet or outlet line and another body, in units of L
    /// (default None: one kernel support). A smaller gap is for bodies
    /// placed close on purpose; it must hold at least two particle
    /// spacings (`2 Δx`), the least in which the fluid between two
    /// boundaries keeps two lattice layers.
    #[serde(default)]
    pub body_gap: Option<f64>,
}

/// What a fluid particle inside a body does to the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum BodyPenetration {
    /// Stop as diverged, naming the particle and the body.
    #[default]
    Stop,
    /// Mirror it back across the closest segment, remove its inward normal
    /// velocity, and count it (`SegmentedBoundary::reflect_penetrations`).
    Reflect,
}

fn default_energy_factor() -> f64 {
    // RMS speed 5U: above any legitimate transient (the RDF start-up overshoot reaches
    // ≈ 2U RMS), below what an unstable time step produces within a few steps
    25.0
}

impl Default for ChecksConfig {
    fn default() -> Self {
        Self {
            max_speed_factor: 20.0,
            max_energy_factor: default_energy_factor(),
            body_penetration: BodyPenetration::Stop,
            body_gap: None,
        }
    }
}

impl ChecksConfig {
    /// Positive, finite limits.
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        ctx.positive("checks.max_speed_factor", self.max_speed_factor)?;
        ctx.positive("checks.max_energy_factor", self.max_energy_factor)
    }
}
