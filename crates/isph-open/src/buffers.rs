//! Inlet and outlet buffers of a channel along x (Khorasanizade & Sousa
//! 2015a, Int. J. Numer. Meth. Fluids, doi:10.1002/fld.4074; slides "Open BC
//! Developments").
//!
//! The computational channel is split along x into
//! `inlet buffer | fluid | outlet buffer`; the fluid occupies
//! `x_in ≤ x < x_out`, each buffer is `layers · Δx` wide (at least one kernel
//! support, so a fluid particle next to a boundary line has a complete
//! support).
//!
//! * **Inlet buffer.** Rows of lattice particles (the rows of the initial
//!   lattice, spacing Δx) move with the prescribed inflow
//!   `u_in(y, t) = r(t) U(y)` — uniform or parabolic `U(y)`, optionally ramped
//!   by `r(t) = ½(1 − cos πt/T)` for `t < T`. A buffer particle that crosses
//!   `x = x_in` becomes fluid (keeping id, mass, velocity and pressure) and a
//!   new buffer particle is created `layers · Δx` upstream on the same row.
//!   Every particle of a row moves with the same velocity, so the row stays
//!   a lattice of spacing Δx: no gaps, no pile-up, no duplicates, and the
//!   created mass flux is exactly the prescribed one up to the row
//!   discreteness (measured by `cases/open_channel`).
//! * **Outlet buffer.** A fluid particle crossing `x = x_out` becomes an
//!   outlet buffer particle; one leaving the buffer at `x_out + layers · Δx`
//!   is deleted. Its velocity is either frozen on entry
//!   ([`OutletVelocity::Frozen`]) or follows the Orlanski (1976,
//!   doi:10.1016/0021-9991(76)90023-1) travelling-wave condition
//!   `∂φ/∂t + c ∂φ/∂x = 0`, discretised as in the slides,
//!   `φ_B^{n+1} = φ_B^n − (U₀Δt/Δx¹)(φ_B^n − φ_F^n)`, with `φ_F` the
//!   velocity of the buffer particle's closest fluid particle and `Δx¹` their
//!   distance along x (the factor is clamped to `[0, 1]`, the upwind
//!   scheme's stability range). An outlet buffer particle that moves back
//!   upstream of `x_out` (reverse flow) becomes fluid again.
//! * **Pressure** ("P from closest layer"): every buffer particle is linked
//!   to the fluid particle closest to its foot point on the boundary line
//!   ([`OpenChannel::links`]); the driver gives the buffer particle that
//!   particle's PPE unknown, i.e. zero normal pressure gradient at both
//!   boundaries. The traction form of the slides — a body force
//!   `F = −(1/ρ)∇p_F` carrying the fully developed pressure gradient, with
//!   `p_total = p_solver + p_F` — is the driver's constant driving force.
//!
//! Only channels along +x are supported (inlet on the left, outlet on the
//! right), which is the geometry of every open-boundary case of the papers.
//!
//! Validation status: unit-tested here (lattice preservation, exact
//! creation flux, mass bookkeeping, Orlanski and frozen outlets, links);
//! validated on `cases/open_channel` (`cargo xtask validate --case
//! open_channel`).

use glam::DVec2;
use isph_core::{ParticleInit, ParticleKind, Particles};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Errors of the open-boundary model.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum OpenError {
    #[error("open boundary: {field} = {value} {why}")]
    Invalid {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("open boundary: no fluid particle within {width:.3e} of the {side} line x = {x:.6} (a void at the boundary)")]
    NoFluidNearBoundary {
        side: &'static str,
        x: f64,
        width: f64,
    },
}

/// Prescribed inflow profile `U(y)` (before the ramp).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum InflowProfile {
    /// `U(y) = u`.
    Uniform { u: f64 },
    /// `U(y) = 4 u_max (y − y_lo)(y_hi − y) / (y_hi − y_lo)²` between the walls.
    Parabolic { u_max: f64, y_lo: f64, y_hi: f64 },
}

impl InflowProfile {
    /// `U(y)`.
    pub fn at(&self, y: f64) -> f64 {
        match *self {
            InflowProfile::Uniform { u } => u,
            InflowProfile::Parabolic { u_max, y_lo, y_hi } => {
                let hgt = y_hi - y_lo;
                (4.0 * u_max * (y - y_lo) * (y_hi - y) / (hgt * hgt)).max(0.0)
            }
        }
    }
}

/// Outlet-buffer velocity model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum OutletVelocity {
    /// Orlanski travelling wave with convective speed `speed` (U₀).
    Orlanski { speed: f64 },
    /// Velocity frozen when the particle enters the buffer.
    Frozen,
}

/// Geometry and models of a channel's open ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpenChannelParams {
    /// Inlet line `x = x_in` (fluid on its right).
    pub x_in: f64,
    /// Outlet line `x = x_out > x_in`.
    pub x_out: f64,
    /// Buffer width in lattice layers.
    pub layers: usize,
    /// Lattice spacing Δx of the buffer rows.
    pub dx: f64,
    pub inflow: InflowProfile,
    /// Ramp time T of the inflow (0: none).
    pub ramp_time: f64,
    pub outlet: OutletVelocity,
    /// Scale the outlet buffer's streamwise velocities so that its particle
    /// flux equals the inlet buffer's (see [`OpenChannel::update_outlet_velocities`]).
    #[serde(default)]
    pub flux_correction: bool,
}

/// Counts and masses moved across the boundaries (cumulative, checkpointed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TransferTotals {
    /// Inlet buffer → fluid.
    pub entered: u64,
    pub mass_in: f64,
    /// Fluid → outlet buffer.
    pub left: u64,
    pub mass_out: f64,
    /// Outlet buffer → fluid (reverse flow at the outlet).
    pub returned: u64,
    pub mass_returned: f64,
    /// Inlet buffer particles created upstream.
    pub created: u64,
    /// Outlet buffer particles deleted downstream.
    pub deleted: u64,
}

/// The inlet/outlet model of a channel along x.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenChannel {
    p: OpenChannelParams,
}

/// Particles `idx` of `set` as (id, values) with their kind set to `kind`
/// (to move them into another set under their own ids).
fn relabelled(set: &Particles, idx: &[usize], kind: ParticleKind) -> Vec<(u64, ParticleInit)> {
    idx.iter()
        .map(|&i| (set.id[i], ParticleInit { kind, ..set.get(i) }))
        .collect()
}

/// Unique new id across the fluid and buffer sets.
fn new_id(fluid: &Particles, buffers: &Particles) -> u64 {
    fluid.next_id().max(buffers.next_id())
}

impl OpenChannel {
    /// Validated model.
    pub fn new(p: OpenChannelParams) -> Result<Self, OpenError> {
        let bad = |field, value, why| Err(OpenError::Invalid { field, value, why });
        if !(p.dx.is_finite() && p.dx > 0.0) {
            return bad("dx", p.dx, "must be positive");
        }
        if !(p.x_in.is_finite() && p.x_out.is_finite() && p.x_out > p.x_in) {
            return bad("x_out", p.x_out, "must be finite and beyond x_in");
        }
        if p.layers == 0 {
            return bad("layers", 0.0, "must be at least 1");
        }
        if !(p.ramp_time.is_finite() && p.ramp_time >= 0.0) {
            return bad("ramp_time", p.ramp_time, "must be finite and ≥ 0");
        }
        match p.inflow {
            InflowProfile::Uniform { u } if !(u.is_finite() && u > 0.0) => {
                return bad("inflow", u, "must be positive (flow along +x)")
            }
            InflowProfile::Parabolic { u_max, y_lo, y_hi } => {
                if !(u_max.is_finite() && u_max > 0.0) {
                    return bad("inflow", u_max, "must be positive (flow along +x)");
                }
                if y_hi.partial_cmp(&y_lo) != Some(std::cmp::Ordering::Greater) {
                    return bad("inflow.y_hi", y_hi, "must exceed y_lo");
                }
            }
            _ => {}
        }
        if let OutletVelocity::Orlanski { speed } = p.outlet {
            if !(speed.is_finite() && speed > 0.0) {
                return bad("outlet.speed", speed, "must be positive");
            }
        }
        Ok(Self { p })
    }

    /// Parameters.
    pub fn params(&self) -> &OpenChannelParams {
        &self.p
    }

    /// Buffer width `layers · Δx`.
    pub fn width(&self) -> f64 {
        self.p.layers as f64 * self.p.dx
    }

    /// Ramp factor r(t).
    pub fn ramp(&self, t: f64) -> f64 {
        let tr = self.p.ramp_time;
        if tr > 0.0 && t < tr {
            0.5 * (1.0 - (PI * t.max(0.0) / tr).cos())
        } else {
            1.0
        }
    }

    /// Prescribed inflow velocity at height `y`, time `t`.
    pub fn inflow_velocity(&self, y: f64, t: f64) -> DVec2 {
        DVec2::new(self.ramp(t) * self.p.inflow.at(y), 0.0)
    }

    /// The buffer particles of the initial state: on each row `y ∈ rows`,
    /// `layers` inlet particles at `x_in − (k + ½)Δx` moving with the inflow
    /// and `layers` outlet particles at `x_out + (k + ½)Δx` with the velocity
    /// `outlet_velocity(r)`. `template` gives mass, h and ρ; ids continue
    /// from `first_id`.
    pub fn initial_buffers(
        &self,
        rows: &[f64],
        template: ParticleInit,
        t: f64,
        outlet_velocity: impl Fn(DVec2) -> DVec2,
        first_id: u64,
    ) -> Particles {
        let mut b = Particles::new();
        let mut id = first_id;
        for &y in rows {
            for k in 0..self.p.layers {
                let pos = DVec2::new(self.p.x_in - (k as f64 + 0.5) * self.p.dx, y);
                let q = ParticleInit {
                    kind: ParticleKind::InletBuffer,
                    pos,
                    vel: self.inflow_velocity(y, t),
                    p: 0.0,
                    ..template
                };
                b.push_with_id(id, q);
                id += 1;
            }
            for k in 0..self.p.layers {
                let pos = DVec2::new(self.p.x_out + (k as f64 + 0.5) * self.p.dx, y);
                let q = ParticleInit {
                    kind: ParticleKind::OutletBuffer,
                    pos,
                    vel: outlet_velocity(pos),
                    p: 0.0,
                    ..template
                };
                b.push_with_id(id, q);
                id += 1;
            }
        }
        b
    }

    /// For every buffer particle, the index of the fluid particle closest to
    /// its foot point `(x_line, y)` on its boundary line, searched among the
    /// fluid within one buffer width of that line. O((N_strip + N_buffer)
    /// log N_strip).
    ///
    /// # Errors
    /// [`OpenError::NoFluidNearBoundary`] when a boundary's strip is empty.
    pub fn links(&self, fluid: &[DVec2], buffers: &Particles) -> Result<Vec<u32>, OpenError> {
        let w = self.width();
        let strip = |lo: f64, hi: f64| -> Vec<(f64, f64, u32)> {
            let mut s: Vec<(f64, f64, u32)> = fluid
                .iter()
                .enumerate()
                .filter(|(_, r)| r.x >= lo && r.x <= hi)
                .map(|(i, r)| (r.y, r.x, i as u32))
                .collect();
            s.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
            s
        };
        let inlet = strip(f64::NEG_INFINITY, self.p.x_in + w);
        let outlet = strip(self.p.x_out - w, f64::INFINITY);
        let closest = |s: &[(f64, f64, u32)], q: DVec2| -> u32 {
            let start = s.partition_point(|e| e.0 < q.y);
            let d2 = |e: &(f64, f64, u32)| (e.0 - q.y).powi(2) + (e.1 - q.x).powi(2);
            let mut best = (f64::INFINITY, u32::MAX);
            let consider = |best: &mut (f64, u32), e: &(f64, f64, u32)| {
                let d = d2(e);
                if d < best.0 || (d == best.0 && e.2 < best.1) {
                    *best = (d, e.2);
                }
            };
            for e in s[start..].iter() {
                if (e.0 - q.y).powi(2) > best.0 {
                    break;
                }
                consider(&mut best, e);
            }
            for e in s[..start].iter().rev() {
                if (e.0 - q.y).powi(2) > best.0 {
                    break;
                }
                consider(&mut best, e);
            }
            best.1
        };
        let mut out = Vec::with_capacity(buffers.len());
        for (k, q) in buffers.pos.iter().enumerate() {
            let (s, x, side) = match buffers.kind[k] {
                ParticleKind::OutletBuffer => (&outlet, self.p.x_out, "outlet"),
                _ => (&inlet, self.p.x_in, "inlet"),
            };
            if s.is_empty() {
                return Err(OpenError::NoFluidNearBoundary { side, x, width: w });
            }
            out.push(closest(s, DVec2::new(x, q.y)));
        }
        Ok(out)
    }

    /// Advance the buffer particles' positions over `[t, t + dt]`: inlet
    /// particles with the trapezoidal mean of the inflow at `t` and `t + dt`
    /// (exact for a steady inflow), outlet particles with their velocity.
    /// Inlet velocities are then set to the inflow at `t + dt`.
    pub fn move_buffers(&self, dt: f64, t: f64, buffers: &mut Particles) {
        for k in 0..buffers.len() {
            match buffers.kind[k] {
                ParticleKind::InletBuffer => {
                    let y = buffers.pos[k].y;
                    let (u0, u1) = (self.inflow_velocity(y, t), self.inflow_velocity(y, t + dt));
                    buffers.pos[k] += 0.5 * dt * (u0 + u1);
                    buffers.vel[k] = u1;
                }
                _ => {
                    let v = buffers.vel[k];
                    buffers.pos[k] += dt * v;
                }
            }
        }
    }

    /// Outlet velocities for the next step (Orlanski; frozen: unchanged),
    /// from the fluid velocities and the links of [`OpenChannel::links`].
    ///
    /// With `flux_correction`, the streamwise velocities of the outlet
    /// buffer are then scaled by `Q_in/Q_out`, with `Q` the mean u_x over
    /// each buffer's particles: the volume flux leaving equals the
    /// prescribed one (both buffers sample the whole section). The mean over
    /// particles, not their sum, is used on purpose: scaling to the
    /// *particle* flux `Σ V u` feeds back — a sparse outlet buffer is sped up,
    /// empties faster and is sped up more (measured: outlet mean u 0.74
    /// against 0.55 at the inlet during the start-up of the square cylinder,
    /// then a blow-up). Without a correction nothing enforces the
    /// global balance: a projection that makes ∇·u vanish per particle does
    /// not stop the particles from compressing, and an outlet that starts
    /// slower than the flow (a start from rest) stays slower — measured in
    /// a 50 × 8 channel at Re_H = 800: mean u falling from 0.64 at the inlet
    /// to 0.37 at the outlet and the particle density rising by 67 %
    /// (`docs/open-boundaries.md#starting-a-channel-from-rest-the-outlet-flux-correction`).
    /// The factor is clamped to [0.5, 2] per step.
    /// A mass-flux correction of this kind is common for convective outlets
    /// in finite-volume codes; it is not in the slides.
    pub fn update_outlet_velocities(
        &self,
        dt: f64,
        fluid_pos: &[DVec2],
        fluid_vel: &[DVec2],
        buffers: &mut Particles,
        links: &[u32],
    ) {
        let OutletVelocity::Orlanski { speed } = self.p.outlet else {
            if self.p.flux_correction {
                self.correct_outlet_flux(buffers);
            }
            return;
        };
        for (k, &f) in links.iter().enumerate().take(buffers.len()) {
            if buffers.kind[k] != ParticleKind::OutletBuffer {
                continue;
            }
            let f = f as usize;
            let dist = (buffers.pos[k].x - fluid_pos[f].x).max(0.5 * self.p.dx);
            let c = (speed * dt / dist).clamp(0.0, 1.0);
            let phi = buffers.vel[k];
            buffers.vel[k] = phi - c * (phi - fluid_vel[f]);
        }
        if self.p.flux_correction {
            self.correct_outlet_flux(buffers);
        }
    }

    /// Scale the outlet buffer's u_x to the inlet buffer's mean u_x.
    fn correct_outlet_flux(&self, buffers: &mut Particles) {
        let (mut q_in, mut q_out, mut n_in, mut n_out) = (0.0, 0.0, 0usize, 0usize);
        for k in 0..buffers.len() {
            let v = buffers.vel[k].x;
            match buffers.kind[k] {
                ParticleKind::InletBuffer => (q_in, n_in) = (q_in + v, n_in + 1),
                ParticleKind::OutletBuffer => (q_out, n_out) = (q_out + v, n_out + 1),
                ParticleKind::Fluid => {}
            }
        }
        if n_in == 0 || n_out == 0 {
            return;
        }
        let (q_in, q_out) = (q_in / n_in as f64, q_out / n_out as f64);
        if q_in <= 0.0 || q_out <= 0.0 {
            return;
        }
        let s = (q_in / q_out).clamp(0.5, 2.0);
        for k in 0..buffers.len() {
            if buffers.kind[k] == ParticleKind::OutletBuffer {
                buffers.vel[k].x *= s;
            }
        }
    }

    /// Move particles between the sets after a step (see the module docs)
    /// at the new time `t`, updating `totals`. Order within each set is
    /// preserved; moved and created particles are appended.
    pub fn transfer(
        &self,
        t: f64,
        fluid: &mut Particles,
        buffers: &mut Particles,
        totals: &mut TransferTotals,
    ) {
        let (x_in, x_out, w) = (self.p.x_in, self.p.x_out, self.width());
        // 1. inlet buffer → fluid, with a new buffer particle upstream;
        //    outlet buffer → fluid on reverse flow; deletion past the buffer end
        let mut keep_b = vec![true; buffers.len()];
        let mut to_fluid = Vec::new();
        let mut created = Vec::new();
        for (k, keep) in keep_b.iter_mut().enumerate() {
            let r = buffers.pos[k];
            match buffers.kind[k] {
                ParticleKind::InletBuffer if r.x >= x_in => {
                    *keep = false;
                    to_fluid.push(k);
                    totals.entered += 1;
                    totals.mass_in += buffers.m[k];
                    let pos = DVec2::new(r.x - w, r.y);
                    created.push(ParticleInit {
                        pos,
                        vel: self.inflow_velocity(r.y, t),
                        p: buffers.p[k],
                        ..buffers.get(k)
                    });
                }
                ParticleKind::OutletBuffer if r.x < x_out => {
                    *keep = false;
                    to_fluid.push(k);
                    totals.returned += 1;
                    totals.mass_returned += buffers.m[k];
                }
                ParticleKind::OutletBuffer if r.x >= x_out + w => {
                    *keep = false;
                    totals.deleted += 1;
                }
                _ => {}
            }
        }
        // 2. fluid → outlet buffer (velocity frozen on entry)
        let mut keep_f = vec![true; fluid.len()];
        let mut to_outlet = Vec::new();
        for (a, keep) in keep_f.iter_mut().enumerate() {
            if fluid.pos[a].x >= x_out {
                *keep = false;
                to_outlet.push(a);
                totals.left += 1;
                totals.mass_out += fluid.m[a];
            }
        }
        let moved_in = relabelled(buffers, &to_fluid, ParticleKind::Fluid);
        let moved_out = relabelled(fluid, &to_outlet, ParticleKind::OutletBuffer);
        // masks have the sets' lengths by construction
        let _ = buffers.retain_mask(&keep_b);
        let _ = fluid.retain_mask(&keep_f);
        for (id, q) in moved_in {
            fluid.push_with_id(id, q);
        }
        for (id, q) in moved_out {
            buffers.push_with_id(id, q);
        }
        for q in created {
            let id = new_id(fluid, buffers);
            buffers.push_with_id(id, q);
            totals.created += 1;
        }
    }
}

#[cfg(test)]
mod tests;
