//! The step plan: every scheme option a phase needs, resolved once from the
//! [`Case`] when the simulation is built. No phase reads the raw
//! configuration.

use crate::config::{BodyPenetration, Case, ProjectionAt, ViscousStep};
use isph_kernels::{Kernel, KernelChoice};
use isph_operators::ViscousOperator;

/// How each step is taken.
#[derive(Debug, Clone, Copy)]
pub struct StepPlan {
    pub kernel: KernelChoice,
    /// Regularisation `η²` of the pair terms (times h²).
    pub eta2: f64,
    /// Kinematic viscosity.
    pub nu: f64,
    /// Where the divergence constraint and the gradient are taken: at `rⁿ`
    /// or at the predicted end and midpoint of the step.
    pub projection: ProjectionAt,
    /// The viscous step: explicit at `rⁿ`, or again at the predicted
    /// midpoint (only with [`ProjectionAt::StepEnd`]).
    pub viscous_step: ViscousStep,
    /// Morris's Laplacian or its corrected form.
    pub viscous: ViscousOperator,
    /// Renormalised pressure gradient.
    pub gradient_correction: bool,
    /// Projections per step (≥ 1).
    pub passes: u32,
    /// Density relaxation: per-step γ, or a relaxation time τ (γ = min(Δt/τ, 1)).
    pub relaxation: Relaxation,
    /// Kernel sum `Σ Δx² W` of an interior particle of the initial lattice
    /// (the reference of the density-invariance term).
    pub lattice_kernel_sum: f64,
    /// Put particles that entered a solid back out before the checks.
    pub reflect_penetrations: bool,
    /// Lattice spacing Δx.
    pub dx: f64,
    /// Morton re-sort every this many steps (0: never).
    pub sort_every: u64,
    pub time: TimeControl,
    pub checks: Limits,
}

/// Density-relaxation strength.
#[derive(Debug, Clone, Copy)]
pub enum Relaxation {
    PerStep(f64),
    Time(f64),
}

impl Relaxation {
    /// The per-step relaxation γ for a step of length `dt`.
    pub fn gamma(self, dt: f64) -> f64 {
        match self {
            Relaxation::Time(tau) => (dt / tau).min(1.0),
            Relaxation::PerStep(g) => g,
        }
    }
}

/// The time-step rule: fixed, or the CFL and viscous limits.
#[derive(Debug, Clone, Copy)]
pub struct TimeControl {
    pub fixed_dt: Option<f64>,
    pub cfl: f64,
    pub viscous: f64,
    /// Reference speed U.
    pub u_ref: f64,
}

/// The physics checks' limits.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Largest admissible particle speed.
    pub max_speed: f64,
    /// Kinetic energy limit as a multiple of `½ M U²`.
    pub max_energy_factor: f64,
    pub u_ref: f64,
}

impl StepPlan {
    /// Resolve the plan of `case`.
    pub fn new(case: &Case) -> Self {
        let kernel = case.kernel.kind;
        let dx = case.dx();
        StepPlan {
            kernel,
            eta2: case.kernel.eta2,
            nu: case.nu(),
            projection: case.time.projection,
            viscous_step: case.time.viscous_step,
            viscous: case.kernel.viscous,
            gradient_correction: case.kernel.gradient_correction,
            passes: case.ppe.passes,
            relaxation: match case.ppe.density_relaxation_time {
                Some(tau) => Relaxation::Time(tau),
                None => Relaxation::PerStep(case.ppe.density_relaxation),
            },
            lattice_kernel_sum: lattice_kernel_sum(kernel, dx, case.kernel.h_over_dx * dx),
            reflect_penetrations: case.checks.body_penetration == BodyPenetration::Reflect,
            dx,
            sort_every: case.output.sort_every,
            time: TimeControl {
                fixed_dt: case.time.fixed_dt,
                cfl: case.time.cfl,
                viscous: case.time.viscous,
                u_ref: case.velocity,
            },
            checks: Limits {
                max_speed: case.checks.max_speed_factor * case.velocity,
                max_energy_factor: case.checks.max_energy_factor,
                u_ref: case.velocity,
            },
        }
    }

    /// Whether the step projects at its predicted end.
    pub fn at_end(&self) -> bool {
        self.projection == ProjectionAt::StepEnd
    }
}

/// Kernel sum `Σ Δx² W(r, h)` over a square lattice of spacing `dx` around
/// a particle.
fn lattice_kernel_sum(kernel: KernelChoice, dx: f64, h: f64) -> f64 {
    let k = (kernel.support(h) / dx).ceil() as i64;
    let mut s = 0.0;
    for j in -k..=k {
        for i in -k..=k {
            let r = dx * ((i * i + j * j) as f64).sqrt();
            s += dx * dx * kernel.w(r, h);
        }
    }
    s
}
