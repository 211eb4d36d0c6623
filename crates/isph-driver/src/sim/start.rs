//! Restarting a scene: from a checkpoint of the same case, or from
//! another run of the same scene at any resolution (grid sequencing).

use super::{SimError, Simulation, StartFromReport};
use glam::DVec2;
use isph_core::{ParticleKind, Particles};
use isph_kernels::{Kernel, KernelChoice};
use isph_neighbours::Cutoff;
use isph_open::DrivingForce;
use isph_operators as ops;

impl Simulation {
    /// Restore the dynamic state from a checkpoint of the same case.
    pub fn restore(
        &mut self,
        particles: Particles,
        t: f64,
        step: u64,
        driving: Option<DrivingForce>,
    ) {
        if let Some(ob) = &mut self.open {
            // the checkpoint holds fluid and buffer particles together
            let next = particles.next_id();
            let (mut fluid, mut buffers) = (Particles::new(), Particles::new());
            for i in 0..particles.len() {
                let set = if particles.kind[i] == ParticleKind::Fluid {
                    &mut fluid
                } else {
                    &mut buffers
                };
                set.push_with_id(particles.id[i], particles.get(i));
            }
            fluid.set_next_id(next);
            buffers.set_next_id(next);
            self.particles = fluid;
            ob.buffers = buffers;
        } else {
            self.particles = particles;
        }
        self.t = t;
        self.advance_models();
        self.step = step;
        self.driving = driving;
        self.ppe.clear();
        self.last.kinetic_energy = self.kinetic_energy();
        self.last.flow_rate = self.flow_rate();
        self.last.max_speed = self.max_speed();
    }

    /// Start from another run's particles instead of the initial field
    /// (`case.initial_from`, grid sequencing): the velocity and pressure of
    /// `src` (fluid and buffers of a run of the same scene, any resolution)
    /// interpolated at this scene's fluid and buffer particles by moving
    /// least squares in a quadratic basis with `src`'s kernel and smoothing
    /// length ([`ops::interpolate_mls`]); the clock and the given driving-force
    /// state taken over, the step count restarting at 0. A particle that no
    /// particle of `src` reaches is an error (the runs do not cover the same
    /// region).
    pub fn start_from(
        &mut self,
        src: &Particles,
        src_kernel: KernelChoice,
        t: f64,
        driving: Option<DrivingForce>,
    ) -> Result<StartFromReport, SimError> {
        let bad = |msg: String| SimError::Setup(format!("initial_from: {msg}"));
        if src.is_empty() {
            return Err(bad("the run it starts from has no particles".into()));
        }
        let h = src.h.iter().cloned().fold(0.0, f64::max);
        let targets: Vec<DVec2> = self
            .particles
            .pos
            .iter()
            .chain(self.open.as_ref().map_or(&[][..], |o| &o.buffers.pos))
            .copied()
            .collect();
        let nl = isph_neighbours::build(
            &targets,
            &src.pos,
            &self.domain,
            Cutoff::Uniform(src_kernel.support(h)),
            false,
        )
        .map_err(|e| bad(e.to_string()))?;
        let h_t = vec![h; targets.len()];
        let rho_t = vec![self.case.density; targets.len()];
        let ctx = ops::SphContext {
            kernel: src_kernel,
            nl: &nl,
            h_t: &h_t,
            rho_t: &rho_t,
            h_s: &src.h,
            m_s: &src.m,
            rho_s: &src.rho,
            eta2: ops::ETA2_DEFAULT,
            pairs: None,
        };
        let vx: Vec<f64> = src.vel.iter().map(|v| v.x).collect();
        let vy: Vec<f64> = src.vel.iter().map(|v| v.y).collect();
        let out = ops::interpolate_mls(&ctx, &[&vx, &vy, &src.p], ops::MlsBasis::Quadratic);
        if let Some(&a) = out.unreached.first() {
            return Err(bad(format!(
                "{} particles of this case lie beyond the reach ({:.4}) of every particle of the run it \
                 starts from, the first at ({:.4}, {:.4}): the two runs do not cover the same region",
                out.unreached.len(),
                src_kernel.support(h),
                targets[a].x,
                targets[a].y
            )));
        }
        let n = self.particles.len();
        for (i, v) in
            (0..targets.len()).map(|i| (i, DVec2::new(out.values[0][i], out.values[1][i])))
        {
            if i < n {
                self.particles.vel[i] = v;
                self.particles.p[i] = out.values[2][i];
            } else {
                // invariant: `targets` is the fluid followed by the buffers,
                // so an index past the fluid exists only with open boundaries
                let ob = self
                    .open
                    .as_mut()
                    .expect("targets beyond the fluid are buffers");
                ob.buffers.vel[i - n] = v;
                ob.buffers.p[i - n] = out.values[2][i];
            }
        }
        self.t = t;
        self.advance_models();
        self.step = 0;
        self.driving = driving;
        self.ppe.clear();
        self.last.kinetic_energy = self.kinetic_energy();
        self.last.flow_rate = self.flow_rate();
        self.last.max_speed = self.max_speed();
        Ok(StartFromReport {
            source_particles: src.len(),
            targets: targets.len(),
            linear_fallbacks: out.linear_fallbacks,
            shepard_fallbacks: out.shepard_fallbacks,
        })
    }

    /// Fluid and buffer particles in one set (snapshots and checkpoints);
    /// the id counter covers both.
    pub fn all_particles(&self) -> std::borrow::Cow<'_, Particles> {
        let Some(buffers) = self.buffers().filter(|b| !b.is_empty()) else {
            return std::borrow::Cow::Borrowed(&self.particles);
        };
        let mut all = self.particles.clone();
        for i in 0..buffers.len() {
            all.push_with_id(buffers.id[i], buffers.get(i));
        }
        all.set_next_id(self.particles.next_id().max(buffers.next_id()));
        std::borrow::Cow::Owned(all)
    }

    /// The zone (segment id) of every fluid and buffer particle, in the
    /// order of [`all_particles`](Self::all_particles), −1 where there is
    /// none (far from every body, buffers), by the rule the step uses at the
    /// current positions; `None` without bodies.
    pub fn body_zones(&self) -> Result<Option<Vec<i32>>, SimError> {
        let Some(sb) = self.bodies() else {
            return Ok(None);
        };
        let kernel = self.kernel();
        let reach: Vec<f64> = self
            .particles
            .h
            .iter()
            .map(|&h| kernel.support(h))
            .collect();
        let si = sb
            .build(&self.particles.pos, &reach, self.domain())
            .map_err(|source| SimError::Body {
                step: self.steps(),
                source,
            })?;
        let n_buf = self.buffers().map_or(0, |b| b.len());
        let zone = si
            .zone
            .iter()
            .map(|&z| {
                if z == isph_boundary::NO_SEGMENT {
                    -1
                } else {
                    i32::try_from(z).unwrap_or(-1)
                }
            })
            .chain(std::iter::repeat_n(-1, n_buf))
            .collect();
        Ok(Some(zone))
    }

    /// The outline of every body in world coordinates (empty without
    /// bodies).
    pub fn body_outlines(&self) -> Vec<Vec<DVec2>> {
        self.bodies()
            .map(|sb| sb.bodies().iter().map(|b| b.vertices().to_vec()).collect())
            .unwrap_or_default()
    }
}
