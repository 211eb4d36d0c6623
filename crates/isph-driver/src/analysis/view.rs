//! What the analyses read of a simulation. Every access of this module to
//! [`Simulation`]'s fields goes through [`SimView`], so that a change of
//! `Simulation`'s interface touches this file only.

use crate::config::Case;
use crate::sim::Simulation;
use glam::DVec2;
use isph_core::Particles;

/// A read-only view of a simulation for the analyses.
#[derive(Clone, Copy)]
pub(super) struct SimView<'a> {
    sim: &'a Simulation,
}

impl<'a> SimView<'a> {
    pub(super) fn new(sim: &'a Simulation) -> Self {
        Self { sim }
    }

    /// Simulated time.
    pub(super) fn t(&self) -> f64 {
        self.sim.time()
    }

    /// The case being run.
    pub(super) fn case(&self) -> &'a Case {
        self.sim.case()
    }

    /// Kinematic viscosity.
    pub(super) fn nu(&self) -> f64 {
        self.sim.nu()
    }

    /// The fluid particles (open-boundary buffers excluded).
    pub(super) fn particles(&self) -> &'a Particles {
        self.sim.particles()
    }

    /// Fluid and open-boundary buffer particles.
    pub(super) fn all_particles(&self) -> std::borrow::Cow<'a, Particles> {
        self.sim.all_particles()
    }

    /// The search domain (extended past the buffers of an open channel).
    pub(super) fn domain(&self) -> &'a isph_core::Domain {
        self.sim.domain()
    }

    pub(super) fn kernel(&self) -> isph_kernels::KernelChoice {
        self.sim.kernel()
    }

    /// The wall images' model, if the case has walls.
    pub(super) fn walls(&self) -> Option<&'a isph_boundary::WallImage> {
        self.sim.walls()
    }

    /// The open channel's buffers, if the case has open ends.
    pub(super) fn open(&self) -> Option<&'a isph_open::OpenChannel> {
        self.sim.open_channel()
    }

    /// Mass and particle transfers through the open ends so far.
    pub(super) fn open_totals(&self) -> isph_open::TransferTotals {
        self.sim.open_totals()
    }

    /// Bounding box of the first body, if any.
    pub(super) fn first_body_box(&self) -> Option<(DVec2, DVec2)> {
        let body = self.sim.bodies()?.bodies().first()?;
        Some(body.bounding_box())
    }

    /// Total force on the first body in the last step by the surface
    /// integral, and by the pair sum (zero when it has none).
    pub(super) fn first_body_forces(&self) -> Option<(DVec2, DVec2)> {
        let f = self.sim.body_forces().first()?;
        let g = self
            .sim
            .body_forces_pairs()
            .first()
            .map(|g| g.total())
            .unwrap_or_default();
        Some((f.total(), g))
    }

    /// x component of the driving acceleration now (0 without driving).
    pub(super) fn driving_x(&self) -> f64 {
        self.sim
            .driving()
            .map(|d| d.acceleration().x)
            .unwrap_or(0.0)
    }

    /// Particles put back out of a body in the last step.
    pub(super) fn reflections(&self) -> u64 {
        self.sim.last().reflections as u64
    }

    pub(super) fn kinetic_energy(&self) -> f64 {
        self.sim.kinetic_energy()
    }

    pub(super) fn max_speed(&self) -> f64 {
        self.sim.max_speed()
    }

    pub(super) fn flow_rate(&self) -> f64 {
        self.sim.flow_rate()
    }
}
