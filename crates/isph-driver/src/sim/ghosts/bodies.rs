//! Solid bodies by the Segmented Boundary Algorithm
//! ([`SegmentedBoundary`]): each fluid particle near a body belongs to one
//! segment's zone and sees the mirror images of its zone only; the pair
//! filter hides the fluid behind a thin body. The forces on the bodies are
//! the surface integral of the traction and, for comparison, the reaction
//! of the fluid–image pairs.

use super::{
    At, Columns, ForceInput, GeometryRef, GhostBlock, GhostSource, Known, PairFilter, Prefix,
    SolidForces,
};
use crate::sim::SimError;
use glam::DVec2;
use isph_boundary::{
    BodyForce, FluidState, ImagePair, SegmentedBoundary, SegmentedImages, SurfaceFluid,
    SurfaceOptions,
};
use isph_core::Domain;
use isph_kernels::{Kernel, KernelChoice};
use std::any::Any;

/// Segmented-body images as a ghost source.
pub struct BodyGhosts {
    pub bodies: SegmentedBoundary,
    pub kernel: KernelChoice,
}

fn images(block: &GhostBlock) -> &SegmentedImages {
    // Invariant: a set hands each model only the blocks its own `build` made,
    // so the state is of this model's type and the downcast cannot fail.
    block
        .state
        .downcast_ref()
        .expect("a body block holds its images")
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
        let si = self
            .bodies
            .build(at.fluid, &reach, at.domain)
            .map_err(|source| SimError::Body {
                step: at.step,
                source,
            })?;
        Ok(GhostBlock {
            pos: si.pos.clone(),
            columns: Columns::Parent(si.parent.clone()),
            state: Box::new(si),
        })
    }
    fn refresh(&self, block: &mut GhostBlock, at: &At<'_>, _prefix: &[DVec2]) {
        // the block is this model's (see `images`)
        let si: &mut SegmentedImages = block
            .state
            .downcast_mut()
            .expect("a body block holds its images");
        self.bodies.update_positions(si, at.fluid);
        block.pos.copy_from_slice(&si.pos);
    }
    fn velocities(&self, block: &GhostBlock, n: usize, pos: &[DVec2], out: &mut Vec<DVec2>) {
        let v = self.bodies.velocities(images(block), &pos[..n], &out[..n]);
        out.extend(v);
    }
    fn pressures(
        &self,
        block: &GhostBlock,
        _n: usize,
        _known: Known,
        _offsets: Option<&[f64]>,
        out: &mut Vec<f64>,
    ) {
        for &b in &images(block).parent {
            let pb = out[b as usize];
            out.push(pb);
        }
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
    fn reflect(&self, pos: &mut [DVec2], vel: &mut [DVec2], domain: &Domain) -> usize {
        self.bodies.reflect_penetrations(pos, vel, domain).len()
    }
    fn check(
        &self,
        step: u64,
        pos: &[DVec2],
        ids: &[u64],
        domain: &Domain,
    ) -> Result<(), SimError> {
        if let Err(isph_boundary::BoundaryError::BodyPenetration { index, pos, body }) =
            self.bodies.check_penetration(pos, domain)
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
        let sb = &self.bodies;
        let g0 = &input.start;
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
        let rm = gm.set.blocks[me].range.clone();
        let pairs = if let Some((u_mid, us_mid)) = input.mid_viscous {
            // the midpoint viscous step: both parts at the midpoint
            sb.body_forces(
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
            let pressure_part = sb.body_forces(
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
        let at_mid = sb
            .surface_tractions(
                si_mid,
                &SurfaceFluid {
                    pos: gm.pos,
                    ..surface
                },
                &sb.velocities(si_mid, gm.pos, input.vel1),
                &self.kernel,
                opts,
            )
            .map_err(body_err)?;
        let mut samples = sb
            .surface_tractions(si, &surface, &image_vel, &self.kernel, opts)
            .map_err(body_err)?;
        // the sample points depend on the segments only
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
