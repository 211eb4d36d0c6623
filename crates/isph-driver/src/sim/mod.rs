//! The projection-ISPH time step as a pipeline of phases, and the
//! composition of the models a scene asks for.
//!
//! One step of length Δt, for fluid particles `a` and their sources (the
//! fluid, then each boundary model's ghosts, [`ghosts`]):
//!
//! 1. **sources, neighbours and pair terms** at `rⁿ` ([`geometry`]);
//! 2. **predict** `u* = uⁿ + Δt (ν∇²uⁿ + f)`; with the end-of-step
//!    projection also the predicted end and midpoint configurations
//!    ([`phases::predict`]);
//! 3. **project**: the PPE `L pⁿ⁺¹ = −(∇·u*)/Δt` and the correction
//!    `uⁿ⁺¹ = u* − (Δt/ρ)∇pⁿ⁺¹`, all passes ([`phases::project`]);
//! 4. **correct and move** `rⁿ⁺¹ = rⁿ + Δt (uⁿ + uⁿ⁺¹)/2`, the forces on
//!    the solids ([`phases::advect_and_forces`]);
//! 5. **shift** the particles, Taylor-correcting u and p ([`shift`]);
//! 6. **checks** before the step is committed ([`checks`]);
//! 7. **open-boundary transfer** across the inlet and outlet ([`open`]);
//! 8. per-step operators: the relaxed driving force's feedback, then the
//!    **adaptivity hook** where the particle set may be reordered
//!    (the Morton re-sort today).
//!
//! Every scheme option is resolved once into a [`StepPlan`]; the phases
//! read the plan, never the raw [`Case`]. Only the models a scene names
//! exist; a phase loops over the registered [`GhostSource`]s and knows
//! none of them by type.

pub mod checks;
pub mod geometry;
pub mod ghosts;
pub mod open;
pub mod phases;
mod plan;
mod scene;
pub mod shift;
mod start;

mod error;
pub use error::{PhaseTimes, PpeRecovery, SimError, StartFromReport, StepStats};
pub use ghosts::{GhostSource, SourceSet};
pub use plan::{Limits, Relaxation, StepPlan, TimeControl};

use crate::config::Case;
use ghosts::{buffers::BufferState, OpenBoundary};
use glam::DVec2;
use isph_boundary::{BodyForce, SegmentedBoundary, WallImage};
use isph_core::{Domain, Particles};
use isph_kernels::{Kernel, KernelChoice};
use isph_neighbours::spatial_order;
use isph_open::{DrivingForce, OpenChannel, TransferTotals};
use isph_operators as ops;
use isph_ppe::{PpeSolver, SolveParams};
use phases::{PpeState, StepCtx, Storage};
use rayon::prelude::*;
use std::time::Instant;

/// A running simulation: particles, the models the scene asked for and the
/// clock. Read through its accessors; advanced by [`Simulation::step`].
pub struct Simulation {
    case: Case,
    plan: StepPlan,
    particles: Particles,
    domain: Domain,
    /// Inlet/outlet buffers; `particles` holds only the fluid.
    open: Option<OpenBoundary>,
    /// The other boundary models, in their order in every source set
    /// (after the buffers).
    ghosts: Vec<Box<dyn GhostSource>>,
    /// Force and torque on each solid in the last step: surface integral
    /// of the traction (`pⁿ⁺¹` and `uⁿ⁺¹` at `rⁿ`, samples every Δx/2).
    body_forces: Vec<BodyForce>,
    /// The same from the fluid–ghost pair interactions, for comparison.
    body_forces_pairs: Vec<BodyForce>,
    driving: Option<DrivingForce>,
    shifting: Option<ops::ShiftingParams>,
    t: f64,
    step: u64,
    times: PhaseTimes,
    last: StepStats,
    ppe: PpeSolver,
    ppe_params: SolveParams,
    work: Storage,
}

impl Simulation {
    /// Advance one step of length `dt`.
    pub fn step(&mut self, dt: f64) -> Result<StepStats, SimError> {
        let t_start = Instant::now();
        let step = self.step + 1;
        self.check_clearance(step, self.t + dt)?;
        let force = self.driving.map(|d| d.acceleration()).unwrap_or_default();
        let models = models(&self.open, &self.ghosts);
        let cx = StepCtx {
            plan: &self.plan,
            models: &models,
            fluid: &self.particles,
            domain: &self.domain,
            t: self.t,
            step,
            dt,
            force,
        };
        let (work, times) = (&mut self.work, &mut self.times);

        let t0 = Instant::now();
        let start = std::mem::take(&mut work.start);
        let pos0 = cx.fluid.pos.clone();
        let mut g0 = phases::configuration(&cx, &mut work.search, start, 0.0, pos0)?;
        times.neighbours += t0.elapsed().as_secs_f64();
        let pred = phases::predict(&cx, &g0, work, times)?;
        let ppe = PpeState {
            solver: &mut self.ppe,
            params: &self.ppe_params,
        };
        let proj = phases::project(&cx, &g0, &pred, work, ppe, times)?;
        let (mut pos1, forces) = phases::advect_and_forces(&cx, &g0, &pred, &proj, times)?;
        if let Some(f) = forces {
            self.body_forces = f.surface;
            self.body_forces_pairs = f.pairs;
        }
        let (iterations, residual, recovery) = (proj.iterations, proj.residual, proj.recovery);
        let (mut vel1, mut p1) = (proj.vel1, proj.p);
        if let Some(sp) = self.shifting {
            shift::shift(&cx, sp, &mut g0, &mut pos1, &mut vel1, &mut p1, times);
        }
        let t_end = self.t + dt;
        let reflections = checks::constrain(
            &self.plan,
            &models,
            t_end,
            &mut pos1,
            &mut vel1,
            &self.domain,
        );
        let (max_speed, kinetic_energy) = checks::check(
            &self.plan,
            &models,
            t_end,
            &self.particles,
            &self.domain,
            step,
            &pos1,
            &vel1,
            &p1,
        )?;
        let n_images = g0.set.count(&models, "walls");
        drop(models);
        if let Some(ends) = pred.ends {
            work.end = ends.end.into_storage();
            work.mid = ends.mid.into_storage();
        }

        // commit
        let t_old = self.t;
        self.particles.pos = pos1;
        self.particles.vel = vel1;
        self.particles.p = p1;
        self.t += dt;
        self.step = step;
        self.advance_models();
        if let Some(ob) = &mut self.open {
            // invariant: `models` puts the open boundary first whenever it exists
            let links = g0
                .set
                .state::<BufferState>(0)
                .expect("the buffers are the first block");
            open::transfer(
                ob,
                links,
                dt,
                t_old,
                self.t,
                &mut self.particles,
                &mut self.ppe,
            );
        }
        self.work.start = g0.into_storage();

        // per-step operators: driving-force feedback, adaptivity hook
        let flow_rate = self.flow_rate();
        if let Some(d) = &mut self.driving {
            d.update(flow_rate);
        }
        self.adapt(step);
        self.last = StepStats {
            dt,
            ppe_iterations: iterations,
            ppe_residual: residual,
            max_speed,
            kinetic_energy,
            flow_rate,
            force,
            n_images,
            ppe_recovery: recovery,
            reflections,
        };
        self.times.total += t_start.elapsed().as_secs_f64();
        Ok(self.last)
    }

    /// A moving body must keep one particle spacing from the walls, the
    /// closed domain edges and the other bodies at the end of the step
    /// (`t`): checked at its outline's vertices and, for straight walls and
    /// edges, exactly (a polygon's distance to a line is a vertex's).
    fn check_clearance(&self, step: u64, t: f64) -> Result<(), SimError> {
        let Some(bg) = self.ghost_source::<ghosts::BodyGhosts>() else {
            return Ok(());
        };
        let Ok(Some(sb)) = bg.posed_at(t, &self.domain) else {
            return Ok(()); // nothing moves, or the pose is reported by the build
        };
        let dx = self.case.dx();
        let too_close = |body: usize, what: String, gap: f64| SimError::BodyClearance {
            step,
            t,
            body,
            what,
            gap,
            dx,
        };
        let (lo, hi) = (self.domain.lo, self.domain.hi);
        for (bi, b) in sb.bodies().iter().enumerate() {
            if bg.motions[bi].is_none() {
                continue;
            }
            let v = b.vertices();
            if let Some(walls) = self.walls() {
                for (wi, w) in walls.walls().iter().enumerate() {
                    let gap = v
                        .iter()
                        .map(|&p| w.distance(p))
                        .fold(f64::INFINITY, f64::min);
                    if gap < dx {
                        return Err(too_close(bi, format!("walls[{wi}]"), gap));
                    }
                }
            }
            for ax in 0..2 {
                if self.domain.periodic[ax] {
                    continue;
                }
                let gap = v
                    .iter()
                    .map(|p| (p[ax] - lo[ax]).min(hi[ax] - p[ax]))
                    .fold(f64::INFINITY, f64::min);
                if gap < dx {
                    let name = ["x", "y"][ax];
                    return Err(too_close(bi, format!("the domain edge along {name}"), gap));
                }
            }
            for (oj, o) in sb.bodies().iter().enumerate() {
                if oj == bi {
                    continue;
                }
                let gap = isph_boundary::segmented::polygon_distance(v, o.vertices());
                if gap < dx {
                    return Err(too_close(bi, format!("body {oj}"), gap));
                }
            }
        }
        Ok(())
    }

    /// Bring the models' own states (moving solids) to the clock.
    fn advance_models(&mut self) {
        for g in &mut self.ghosts {
            g.advance(self.t, &self.domain);
        }
    }

    /// The adaptivity hook, where the particle set may change between
    /// steps: the periodic Morton re-sort.
    fn adapt(&mut self, step: u64) {
        if self.plan.sort_every > 0 && step.is_multiple_of(self.plan.sort_every) {
            self.sort();
        }
    }

    /// Drop the cached PPE preconditioner/factorisation so the next solve
    /// rebuilds it. Called at checkpoints (in the original and in the
    /// resumed run alike), which makes restarts bit-identical.
    pub fn reset_solver_cache(&mut self) {
        self.ppe.clear();
    }

    /// Whether the next step builds its PPE preconditioner afresh anyway,
    /// so that [`Self::reset_solver_cache`] now leaves the run bit-identical
    /// (the moment for a checkpoint that must not change the results).
    pub fn solver_cache_spent(&self) -> bool {
        self.ppe.rebuilds_next(&self.ppe_params)
    }

    /// Record in the case where the run's initial state came from (the
    /// resolved checkpoint path of `initial_from`); the step does not read it.
    pub fn record_initial_from(&mut self, from: Option<String>) {
        self.case.initial_from = from;
    }

    /// Counters a checkpoint carries besides the particles (resumed runs).
    pub fn restore_counters(&mut self, open_totals: TransferTotals, times: PhaseTimes) {
        if let Some(ob) = &mut self.open {
            ob.totals = open_totals;
        }
        self.times = times;
    }

    /// Set the clock to `t_stop` when it lies within round-off of it
    /// (`|t − t_stop| ≤ 10⁻¹² max(t_stop, 1)`): runs land exactly on
    /// sample and end times.
    pub fn land_on(&mut self, t_stop: f64) {
        if (self.t - t_stop).abs() <= 1e-12 * t_stop.max(1.0) {
            self.t = t_stop;
            self.advance_models();
        }
    }

    /// Reorder particles along a Morton curve (cache locality).
    pub fn sort(&mut self) {
        let h = self.particles.h.iter().cloned().fold(0.0, f64::max);
        let perm = spatial_order(&self.particles.pos, self.plan.kernel.support(h));
        if perm.iter().enumerate().all(|(i, &k)| i == k as usize) {
            return;
        }
        // perm is a permutation of 0..n by construction
        let _ = self.particles.permute(&perm);
        // a cached preconditioner belongs to the old numbering: carry it over
        self.ppe.renumber(&perm);
    }

    /// Time step for the next step: fixed, or CFL and viscous limits.
    pub fn next_dt(&self) -> f64 {
        let tc = self.plan.time;
        if let Some(dt) = tc.fixed_dt {
            return dt;
        }
        let h = self
            .particles
            .h
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        let u = self.max_speed().max(tc.u_ref);
        (tc.cfl * h / u).min(tc.viscous * h * h / self.plan.nu)
    }

    /// Largest particle speed (fluid and buffers).
    pub fn max_speed(&self) -> f64 {
        let buf: &[DVec2] = self.open.as_ref().map_or(&[], |o| &o.buffers.vel);
        self.particles
            .vel
            .par_iter()
            .chain(buf.par_iter())
            .map(|v| v.length())
            .reduce(|| 0.0, f64::max)
    }

    /// Kinetic energy Σ ½ m |u|² (sequential: deterministic summation order).
    pub fn kinetic_energy(&self) -> f64 {
        self.particles
            .vel
            .iter()
            .zip(&self.particles.m)
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    }

    /// Flow rate per unit depth along x, `Σ V_a u_a / L_x`.
    pub fn flow_rate(&self) -> f64 {
        let ps = &self.particles;
        let s: f64 = (0..ps.len())
            .map(|a| ps.m[a] / ps.rho[a] * ps.vel[a].x)
            .sum();
        s / self.domain.size().x
    }

    /// SPH divergence `Σ_b V_b (u_b − u_a)·∇W_ab` of the fluid velocity at
    /// the current positions, with the sources a step would build there:
    /// the divergence the next step's PPE starts from.
    pub fn velocity_divergence(&mut self) -> Result<Vec<f64>, SimError> {
        let models = models(&self.open, &self.ghosts);
        let cx = StepCtx {
            plan: &self.plan,
            models: &models,
            fluid: &self.particles,
            domain: &self.domain,
            t: self.t,
            step: self.step,
            dt: 0.0,
            force: DVec2::ZERO,
        };
        let pos = cx.fluid.pos.clone();
        let g = phases::configuration(&cx, &mut self.work.search, Default::default(), 0.0, pos)?;
        let ctx = g.context(cx.fluid, cx.plan, false);
        let u_src = g.set.velocities(&models, &cx.fluid.vel);
        Ok(ops::divergence(&ctx, &cx.fluid.vel, &u_src))
    }

    // ---- read-only view -------------------------------------------------

    /// The case the scene was built from.
    pub fn case(&self) -> &Case {
        &self.case
    }
    /// The step plan resolved from the case.
    pub fn plan(&self) -> &StepPlan {
        &self.plan
    }
    /// The fluid particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }
    /// The fluid particles, to impose a state in code (an initial field, a
    /// perturbation). Adding, removing or reordering particles between
    /// steps is the adaptivity hook's business, not the caller's.
    pub fn particles_mut(&mut self) -> &mut Particles {
        &mut self.particles
    }
    /// The open-boundary buffer particles (none without open boundaries).
    pub fn buffers(&self) -> Option<&Particles> {
        self.open.as_ref().map(|o| &o.buffers)
    }
    /// Simulated time.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }
    /// The neighbour-search domain (grown by the buffers with open boundaries).
    pub fn domain(&self) -> &Domain {
        &self.domain
    }
    pub fn kernel(&self) -> KernelChoice {
        self.plan.kernel
    }
    /// Kinematic viscosity.
    pub fn nu(&self) -> f64 {
        self.plan.nu
    }
    pub fn driving(&self) -> Option<&DrivingForce> {
        self.driving.as_ref()
    }
    /// The open channel's model, if the scene has open boundaries.
    pub fn open_channel(&self) -> Option<&OpenChannel> {
        self.open.as_ref().map(|o| &o.channel)
    }
    /// Particles that entered, left or returned through the open ends.
    pub fn open_totals(&self) -> TransferTotals {
        self.open.as_ref().map(|o| o.totals).unwrap_or_default()
    }
    /// The registered boundary models, in their order in the source sets.
    pub fn ghost_sources(&self) -> Vec<&dyn GhostSource> {
        models(&self.open, &self.ghosts)
    }
    /// The first boundary model of type `T`.
    pub fn ghost_source<T: 'static>(&self) -> Option<&T> {
        self.ghosts.iter().find_map(|g| g.as_any().downcast_ref())
    }
    /// The straight walls, if any.
    pub fn walls(&self) -> Option<&WallImage> {
        self.ghost_source::<ghosts::WallGhosts>().map(|w| &w.walls)
    }
    /// The segmented bodies, if any.
    pub fn bodies(&self) -> Option<&SegmentedBoundary> {
        self.ghost_source::<ghosts::BodyGhosts>().map(|b| &b.bodies)
    }
    /// Force and torque on each solid in the last step (surface traction).
    pub fn body_forces(&self) -> &[BodyForce] {
        &self.body_forces
    }
    /// The same from the fluid–ghost pair sums.
    pub fn body_forces_pairs(&self) -> &[BodyForce] {
        &self.body_forces_pairs
    }
    /// Statistics of the last step.
    pub fn last(&self) -> &StepStats {
        &self.last
    }
    /// Wall time per phase so far.
    pub fn times(&self) -> &PhaseTimes {
        &self.times
    }
}

/// The models of a scene in their order in every source set: the buffers
/// first (walls mirror them too), then the others.
fn models<'a>(
    open: &'a Option<OpenBoundary>,
    ghosts: &'a [Box<dyn GhostSource>],
) -> Vec<&'a dyn GhostSource> {
    let mut v: Vec<&dyn GhostSource> = Vec::with_capacity(ghosts.len() + 1);
    if let Some(o) = open {
        v.push(o);
    }
    v.extend(ghosts.iter().map(|g| g.as_ref()));
    v
}
