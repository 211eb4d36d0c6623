//! Solid bodies by the Segmented Boundary Algorithm
//! ([`SegmentedBoundary`]): each fluid particle near a body belongs to one
//! segment's zone and sees the mirror images of its zone only; the pair
//! filter hides the fluid behind a thin body. The forces on the bodies are
//! the surface integral of the traction and, for comparison, the reaction
//! of the fluid–image pairs.
//!
//! **Moving bodies.** A body with a [`PrescribedMotion`] is posed at the
//! time of each configuration it serves: `tⁿ` for the start of the step,
//! `tⁿ + Δt/2` and `tⁿ + Δt` for the predicted midpoint and end of the
//! end-of-step projection, and the end of the step for the penetration
//! check and reflection. The images of a configuration belong to the pose
//! of that configuration (the block keeps it), their β-rule velocities
//! follow the rigid-body velocity `v + ω × (x − x_c)` of that pose. Fluid
//! ahead of the body is pushed by the image pressure; a particle that the
//! body overtakes within a step is put back out across the nearest segment
//! with its inward velocity relative to the body removed (counted in
//! `reflections`); the space the body uncovers is filled by the fluid
//! following it (the images keep the no-slip and no-penetration condition
//! on the moving surface, shifting keeps the particle distribution
//! regular). Fixed bodies take none of these paths.

use super::{
    At, Columns, ForceInput, GeometryRef, GhostBlock, GhostSource, Known, PairFilter, Prefix,
    SolidForces,
};
use crate::sim::SimError;
use glam::DVec2;
use isph_boundary::{
    BodyForce, BodyState, FluidState, ImagePair, PrescribedMotion, SegmentedBoundary,
    SegmentedImages, SurfaceFluid, SurfaceOptions,
};
use isph_core::Domain;
use isph_kernels::{Kernel, KernelChoice};
use std::any::Any;

/// Segmented-body images as a ghost source.
pub struct BodyGhosts {
    /// The bodies posed at the time of the simulation's state.
    pub bodies: SegmentedBoundary,
    /// Each body's prescribed motion and its pose as placed at `t = 0`
    /// (`None`: the body is fixed).
    pub motions: Vec<Option<(PrescribedMotion, BodyState)>>,
    pub kernel: KernelChoice,
}

/// The state of one build: the bodies' pose of that configuration (`None`:
/// no body moves, the model's own serve) and their images.
struct BodyBlock {
    posed: Option<SegmentedBoundary>,
    images: SegmentedImages,
}

fn block_of(block: &GhostBlock) -> &BodyBlock {
    // Invariant: a set hands each model only the blocks its own `build` made,
    // so the state is of this model's type and the downcast cannot fail.
    block
        .state
        .downcast_ref()
        .expect("a body block holds its images")
}

fn images(block: &GhostBlock) -> &SegmentedImages {
    &block_of(block).images
}

impl BodyGhosts {
    /// Whether any body moves.
    pub fn moving(&self) -> bool {
        self.motions.iter().any(Option::is_some)
    }

    /// The bodies posed at time `t` (`None` when no body moves), centres
    /// wrapped into the domain along its periodic axes.
    pub fn posed_at(
        &self,
        t: f64,
        domain: &Domain,
    ) -> Result<Option<SegmentedBoundary>, isph_boundary::BoundaryError> {
        if !self.moving() {
            return Ok(None);
        }
        let states: Vec<(usize, BodyState)> = self
            .motions
            .iter()
            .enumerate()
            .filter_map(|(i, m)| {
                m.map(|(motion, placed)| {
                    let mut st = motion.state(&placed, t);
                    st.centre = domain.wrap(st.centre);
                    (i, st)
                })
            })
            .collect();
        let mut sb = self.bodies.clone();
        sb.set_states(&states)?;
        Ok(Some(sb))
    }

    /// The bodies of a build.
    fn of<'a>(&'a self, block: &'a GhostBlock) -> &'a SegmentedBoundary {
        block_of(block).posed.as_ref().unwrap_or(&self.bodies)
    }

    /// The bodies at the time `t` of a check or reflection: those of the
    /// model's state when nothing moves or the pose cannot be formed (a
    /// non-finite pose, which the next build reports).
    fn at_time(&self, t: f64, domain: &Domain) -> std::borrow::Cow<'_, SegmentedBoundary> {
        match self.posed_at(t, domain) {
            Ok(Some(sb)) => std::borrow::Cow::Owned(sb),
            _ => std::borrow::Cow::Borrowed(&self.bodies),
        }
    }
}

/// The fluid–image pairs of block `me` of `g`, in pair order.
fn image_pairs(g: &GeometryRef<'_>, me: usize) -> Vec<ImagePair> {
    let range = g.set.blocks[me].range.clone();
    let n = g.set.n_fluid;
    let mut v = Vec::new();
    for a in 0..n {
        for k in g.nl.range(a) {
            let b = g.nl.index[k] as usize;
            if range.contains(&b) {
                v.push(ImagePair {
                    target: a as u32,
                    image: (b - range.start) as u32,
                    grad_w: g.terms.grad[k],
                    morris: g.terms.morris[k],
                });
            }
        }
    }
    v
}

impl GhostSource for BodyGhosts {
    fn name(&self) -> &'static str {
        "bodies"
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn build(&self, at: &At<'_>, prefix: &Prefix<'_>) -> Result<GhostBlock, SimError> {
        let n = prefix.n_fluid;
        let reach: Vec<f64> = prefix.h[..n]
            .iter()
            .map(|&h| self.kernel.support(h))
            .collect();
        let body_err = |source| SimError::Body {
            step: at.step,
            source,
        };
        let posed = self
            .posed_at(at.t + at.ahead, at.domain)
            .map_err(body_err)?;
        let si = posed
            .as_ref()
            .unwrap_or(&self.bodies)
            .build(at.fluid, &reach, at.domain)
            .map_err(body_err)?;
        Ok(GhostBlock {
            pos: si.pos.clone(),
            columns: Columns::Parent(si.parent.clone()),
            state: Box::new(BodyBlock { posed, images: si }),
        })
    }
    fn refresh(&self, block: &mut GhostBlock, at: &At<'_>, _prefix: &[DVec2]) {
        // the block is this model's (see `block_of`)
        let bb: &mut BodyBlock = block
            .state
            .downcast_mut()
            .expect("a body block holds its images");
        // a moving body: the images follow it to the pose of `at` (the
        // build's image set kept, the mirror lines moved)
        if let Ok(Some(sb)) = self.posed_at(at.t + at.ahead, at.domain) {
            if sb.repose(&mut bb.images).is_ok() {
                bb.posed = Some(sb);
            }
        }
        let sb = bb.posed.as_ref().unwrap_or(&self.bodies);
        sb.update_positions(&mut bb.images, at.fluid);
        block.pos.copy_from_slice(&bb.images.pos);
    }
    fn velocities(&self, block: &GhostBlock, n: usize, pos: &[DVec2], out: &mut Vec<DVec2>) {
        let v = self
            .of(block)
            .velocities(images(block), &pos[..n], &out[..n]);
        out.extend(v);
    }
    fn pressures(
        &self,
        block: &GhostBlock,
        _n: usize,
        _known: Known,
        offsets: Option<&[f64]>,
        out: &mut Vec<f64>,
    ) {
        for (k, &b) in images(block).parent.iter().enumerate() {
            let pb = out[b as usize];
            out.push(pb + offsets.map_or(0.0, |o| o[k]));
        }
    }
    /// An accelerating body's wall condition `∂p/∂n = −ρ a_w·n`
    /// ([`SegmentedBoundary::acceleration_offsets`]); `None` for bodies at
    /// rest or in steady translation (the body force `force` is not
    /// applied at bodies).
    fn pressure_offsets(
        &self,
        block: &GhostBlock,
        prefix: &Prefix<'_>,
        _force: DVec2,
        _domain: &Domain,
    ) -> Option<Vec<f64>> {
        self.of(block)
            .acceleration_offsets(images(block), prefix.pos, prefix.rho)
    }
    fn pair_filter<'b>(&'b self, block: &'b GhostBlock, n: usize) -> Option<PairFilter<'b>> {
        let si = images(block);
        Some(Box::new(move |a, local, r_ab| {
            si.keep(a, local.map_or(0, |k| n + k), r_ab)
        }))
    }
    fn occupies(&self, p: DVec2, dx: f64) -> bool {
        // inside, or so close to the outline that a lattice row lies on a
        // face (the lattice is not fitted to the body)
        self.bodies.bodies().iter().any(|b| b.contains(p))
            || self
                .bodies
                .segments()
                .iter()
                .any(|s| s.distance(p) < 0.25 * dx)
    }
    fn reflect(&self, t: f64, pos: &mut [DVec2], vel: &mut [DVec2], domain: &Domain) -> usize {
        self.at_time(t, domain)
            .reflect_penetrations(pos, vel, domain)
            .len()
    }
    fn check(
        &self,
        t: f64,
        step: u64,
        pos: &[DVec2],
        ids: &[u64],
        domain: &Domain,
    ) -> Result<(), SimError> {
        if let Err(isph_boundary::BoundaryError::BodyPenetration { index, pos, body }) =
            self.at_time(t, domain).check_penetration(pos, domain)
        {
            return Err(SimError::BodyPenetration {
                step,
                id: ids[index],
                body,
                pos,
            });
        }
        Ok(())
    }
    fn solids(&self) -> usize {
        self.bodies.bodies().len()
    }
    fn advance(&mut self, t: f64, domain: &Domain) {
        if let Ok(Some(sb)) = self.posed_at(t, domain) {
            self.bodies = sb;
        }
    }
    /// The traction is integrated at `rⁿ` with `pⁿ⁺¹` and `uⁿ⁺¹`; with the
    /// end-of-step projection the pressure part is taken at the midpoint,
    /// where the gradient acted, and the viscous part at `rⁿ`, where the
    /// viscous step acted (both at the midpoint after a midpoint viscous
    /// step): each part where the fluid felt it.
    fn forces(
        &self,
        input: &ForceInput<'_>,
        me: usize,
        step: u64,
    ) -> Result<Option<SolidForces>, SimError> {
        let g0 = &input.start;
        let sb = self.of(&g0.set.blocks[me].ghosts);
        let si = images(&g0.set.blocks[me].ghosts);
        let r0 = g0.set.blocks[me].range.clone();
        let n = g0.set.n_fluid;
        let body_err = |source| SimError::Body { step, source };
        let fluid = FluidState {
            vel: input.vel0,
            p: input.p,
            m: input.m,
            rho: input.rho,
            nu: input.nu,
        };
        let image_vel = sb.velocities(si, g0.pos, input.vel1);
        let surface = SurfaceFluid {
            pos: g0.pos,
            vel: input.vel1,
            p: input.p,
            m: input.m,
            rho: input.rho,
            h: input.h,
            nu: input.nu,
        };
        let opts = SurfaceOptions::new(0.5 * input.dx);
        let Some(gm) = &input.mid else {
            let pairs = sb.body_forces(si, &fluid, &input.u_src0[r0.clone()], image_pairs(g0, me));
            let surface = sb
                .surface_forces(si, &surface, &image_vel, &self.kernel, opts.spacing)
                .map_err(body_err)?;
            return Ok(Some(SolidForces { surface, pairs }));
        };
        let si_mid = images(&gm.set.blocks[me].ghosts);
        let sb_mid = self.of(&gm.set.blocks[me].ghosts);
        let rm = gm.set.blocks[me].range.clone();
        let pairs = if let Some((u_mid, us_mid)) = input.mid_viscous {
            // the midpoint viscous step: both parts at the midpoint
            sb_mid.body_forces(
                si_mid,
                &FluidState {
                    vel: u_mid,
                    ..fluid
                },
                &us_mid[rm],
                image_pairs(gm, me),
            )
        } else {
            let (zero_u, zero_p) = (vec![DVec2::ZERO; n], vec![0.0; n]);
            let zero_img = vec![DVec2::ZERO; si_mid.len()];
            let pressure_part = sb_mid.body_forces(
                si_mid,
                &FluidState {
                    vel: &zero_u,
                    ..fluid
                },
                &zero_img,
                image_pairs(gm, me),
            );
            let viscous_part = sb.body_forces(
                si,
                &FluidState {
                    p: &zero_p,
                    ..fluid
                },
                &input.u_src0[r0],
                image_pairs(g0, me),
            );
            pressure_part
                .iter()
                .zip(&viscous_part)
                .map(|(a, b)| BodyForce {
                    pressure: a.pressure,
                    viscous: b.viscous,
                    torque: a.torque + b.torque,
                })
                .collect()
        };
        let at_mid = sb_mid
            .surface_tractions(
                si_mid,
                &SurfaceFluid {
                    pos: gm.pos,
                    ..surface
                },
                &sb_mid.velocities(si_mid, gm.pos, input.vel1),
                &self.kernel,
                opts,
            )
            .map_err(body_err)?;
        let mut samples = sb
            .surface_tractions(si, &surface, &image_vel, &self.kernel, opts)
            .map_err(body_err)?;
        // the sample points depend on the segments only: sample i is the same
        // material point of the body at both poses (a moving body: its
        // pressure traction at the midpoint pose, its viscous one at rⁿ)
        for (sm, pm) in samples.iter_mut().zip(&at_mid) {
            sm.p = pm.p;
            sm.traction_p = pm.traction_p;
        }
        Ok(Some(SolidForces {
            surface: sb.integrate_tractions(&samples),
            pairs,
        }))
    }
}
