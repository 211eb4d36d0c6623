//! What a step reports: the errors that stop a run, the statistics of
//! the last step and the accumulated wall time per phase.

use glam::DVec2;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("step {step}: non-finite {field} at particle ids {ids:?}")]
    NonFinite {
        step: u64,
        field: &'static str,
        ids: Vec<u64>,
    },
    #[error("step {step}: speed {speed:.3e} exceeds the limit {limit:.3e} (checks.max_speed_factor × U) at particle ids {ids:?}")]
    SpeedLimit {
        step: u64,
        speed: f64,
        limit: f64,
        ids: Vec<u64>,
    },
    #[error("step {step}: pressure Poisson solve failed: {source}")]
    Ppe {
        step: u64,
        source: isph_ppe::PpeError,
    },
    #[error("step {step}: particle id {id} crossed wall {wall} (depth {depth:.3e})")]
    Penetration {
        step: u64,
        id: u64,
        wall: usize,
        depth: f64,
    },
    #[error("step {step}: kinetic energy {energy:.3e} exceeds {limit:.3e} (checks.max_energy_factor × ½MU²): energy blow-up")]
    EnergyGrowth { step: u64, energy: f64, limit: f64 },
    #[error("step {step}: particle ids {ids:?} left the domain (first at {pos:?})")]
    Escape {
        step: u64,
        ids: Vec<u64>,
        pos: DVec2,
    },
    #[error("step {step}: particle ids {ids:?} have no fluid neighbour within the kernel support (first at {pos:?}): a void opened in the particle distribution, or h/Δx is too small")]
    Isolated {
        step: u64,
        ids: Vec<u64>,
        pos: DVec2,
    },
    #[error("step {step}: neighbour search failed: {source}")]
    Neighbours {
        step: u64,
        source: isph_neighbours::NeighbourError,
    },
    #[error("step {step}: particle id {id} entered body {body} at {pos:?}")]
    BodyPenetration {
        step: u64,
        id: u64,
        body: usize,
        pos: DVec2,
    },
    /// A moving body closer than one particle spacing to a wall, a closed
    /// domain edge or another body: no layer of fluid fits between them.
    #[error("step {step}: at t = {t:.6e} body {body} is {gap:.4e} from {what}, less than one particle spacing ({dx:.4e}): its motion drives it into a solid")]
    BodyClearance {
        step: u64,
        t: f64,
        body: usize,
        what: String,
        gap: f64,
        dx: f64,
    },
    #[error("step {step}: segmented boundary: {source}")]
    Body {
        step: u64,
        source: isph_boundary::BoundaryError,
    },
    #[error("step {step}: open boundary: {source}")]
    Open {
        step: u64,
        source: isph_open::OpenError,
    },
    #[error("setup: {0}")]
    Setup(String),
}

impl SimError {
    /// Particle ids involved, if any.
    pub fn particle_ids(&self) -> Vec<u64> {
        match self {
            SimError::NonFinite { ids, .. }
            | SimError::SpeedLimit { ids, .. }
            | SimError::Escape { ids, .. }
            | SimError::Isolated { ids, .. } => ids.clone(),
            SimError::Penetration { id, .. } | SimError::BodyPenetration { id, .. } => vec![*id],
            _ => vec![],
        }
    }
    /// Whether the failure is a physics divergence (as opposed to bad setup).
    pub fn is_divergence(&self) -> bool {
        !matches!(self, SimError::Setup(_))
    }
}

/// Accumulated wall time per phase (seconds).
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct PhaseTimes {
    pub neighbours: f64,
    pub viscous: f64,
    pub divergence: f64,
    /// PPE right-hand side and pair coefficients (`isph-operators`).
    pub ppe_couplings: f64,
    /// Matrix assembly proper (`isph-ppe::assemble`).
    pub ppe_assembly: f64,
    pub ppe_setup: f64,
    pub ppe_solve: f64,
    pub correction: f64,
    pub shifting: f64,
    pub total: f64,
}

/// Statistics of the last step.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepStats {
    pub dt: f64,
    pub ppe_iterations: usize,
    pub ppe_residual: f64,
    pub max_speed: f64,
    pub kinetic_energy: f64,
    pub flow_rate: f64,
    pub force: DVec2,
    pub n_images: usize,
    /// How the PPE solve of the step succeeded.
    pub ppe_recovery: PpeRecovery,
    /// Particles put back out of a body this step (`checks.body_penetration`).
    pub reflections: usize,
}

/// How a PPE solve succeeded (see [`Simulation::step`](super::Simulation::step)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PpeRecovery {
    /// First attempt, with the configured solver.
    #[default]
    None,
    /// Second attempt, after dropping a reused preconditioner.
    Rebuilt,
    /// Jacobi-PCG after the configured solver failed.
    JacobiFallback,
}

/// What [`Simulation::start_from`](super::Simulation::start_from) did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartFromReport {
    /// Particles of the run it started from (fluid and buffers).
    pub source_particles: usize,
    /// Particles of this scene given values (fluid and buffers).
    pub targets: usize,
    /// Of those, how many got the linear fit because their sources did not
    /// determine a quadratic one, and how many the Shepard average.
    pub linear_fallbacks: usize,
    pub shepard_fallbacks: usize,
}
