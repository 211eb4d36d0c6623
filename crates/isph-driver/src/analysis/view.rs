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

    /// Velocity of the first body's frame origin (zero for a fixed body).
    pub(super) fn first_body_velocity(&self) -> Option<DVec2> {
        Some(self.sim.bodies()?.bodies().first()?.state().velocity)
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

    /// Pressure at the front and back points of the first body, where the
    /// horizontal line through its centre meets the outline (upstream and
    /// downstream crossings): `(p_front, p_back)`. Each is the constant
    /// term of a weighted linear least-squares fit `p ≈ α + β·(x − x_s)`
    /// over the fluid within a kernel support of the point (weights
    /// `V_b W`, exact for linear fields, the rule of the surface-integral
    /// forces); `None` without a body or when a fit is singular.
    pub(super) fn front_back_pressure(&self) -> Option<(f64, f64)> {
        let sb = self.sim.bodies()?;
        let range = sb.segment_range(0)?;
        let centre = sb.bodies().first()?.state().centre;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &sb.segments()[range.start as usize..range.end as usize] {
            let (a, b) = (s.a, s.b);
            if (a.y - centre.y) * (b.y - centre.y) <= 0.0 && a.y != b.y {
                let x = a.x + (centre.y - a.y) * (b.x - a.x) / (b.y - a.y);
                (lo, hi) = (lo.min(x), hi.max(x));
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        let front = linear_fit_pressure(self, DVec2::new(lo, centre.y))?;
        let back = linear_fit_pressure(self, DVec2::new(hi, centre.y))?;
        Some((front, back))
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

/// The constant term of the weighted linear least-squares fit of the fluid
/// pressure about `x` (see [`SimView::front_back_pressure`]); `None` when
/// the fit is singular (fewer than three fluid particles in reach, or all
/// on a line).
fn linear_fit_pressure(sim: &SimView, x: DVec2) -> Option<f64> {
    use isph_kernels::Kernel;
    use rayon::prelude::*;
    let ps = sim.particles();
    let kernel = sim.kernel();
    let dom = sim.domain();
    // the particles in reach (in index order: the sum below is sequential,
    // so the fit does not depend on the thread count)
    let near: Vec<(usize, DVec2)> = (0..ps.len())
        .into_par_iter()
        .filter_map(|b| {
            let d = dom.min_image(ps.pos[b] - x);
            (d.length() < kernel.support(ps.h[b])).then_some((b, d))
        })
        .collect();
    // normal equations of p ≈ α + β·(x_b − x): [Σw e eᵀ] c = Σw e p_b, e = (1, ξ, η)
    let (mut a, mut r) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
    for (b, d) in near {
        let h = ps.h[b];
        let w = ps.m[b] / ps.rho[b] * kernel.w(d.length(), h);
        let e = [1.0, d.x / h, d.y / h];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += w * e[i] * e[j];
            }
            r[i] += w * e[i] * ps.p[b];
        }
    }
    let m = glam::DMat3::from_cols_array_2d(&a);
    let det = m.determinant().abs();
    if det.is_nan() || det <= 1e-12 * a[0][0].powi(3) {
        return None;
    }
    Some((m.inverse() * glam::DVec3::from_array(r)).x)
}
