//! Straight no-slip walls by image particles ([`WallImage`]): the mirror
//! images of the fluid and buffer particles within a kernel support of a
//! wall, with the β-rule velocities and, under a body force, hydrostatic
//! pressure offsets.

use super::{At, Columns, GhostBlock, GhostSource, Known, Prefix};
use crate::sim::SimError;
use glam::DVec2;
use isph_boundary::{Images, WallImage};
use isph_core::Domain;
use isph_kernels::{Kernel, KernelChoice};
use std::any::Any;

/// Wall images as a ghost source.
pub struct WallGhosts {
    pub walls: WallImage,
    pub kernel: KernelChoice,
}

fn images(block: &GhostBlock) -> &Images {
    // Invariant: a set hands each model only the blocks its own `build` made,
    // so the state is of this model's type and the downcast cannot fail.
    block
        .state
        .downcast_ref()
        .expect("a wall block holds its images")
}

impl GhostSource for WallGhosts {
    fn name(&self) -> &'static str {
        "walls"
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn build(&self, at: &At<'_>, prefix: &Prefix<'_>) -> Result<GhostBlock, SimError> {
        let reach: Vec<f64> = prefix.h.iter().map(|&h| self.kernel.support(h)).collect();
        let im = self.walls.build(prefix.pos, &reach, at.domain);
        Ok(GhostBlock {
            pos: im.pos.clone(),
            columns: Columns::Parent(im.parent.clone()),
            state: Box::new(im),
        })
    }
    fn refresh(&self, block: &mut GhostBlock, at: &At<'_>, prefix: &[DVec2]) {
        // the block is this model's (see `images`)
        let im: &mut Images = block
            .state
            .downcast_mut()
            .expect("a wall block holds its images");
        self.walls.update_positions(im, prefix, at.domain);
        block.pos.copy_from_slice(&im.pos);
    }
    fn velocities(&self, block: &GhostBlock, _n: usize, pos: &[DVec2], out: &mut Vec<DVec2>) {
        let real = out.len();
        let v = self
            .walls
            .velocities(images(block), &pos[..real], &out[..real]);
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
        for (k, &a) in images(block).parent.iter().enumerate() {
            let pa = out[a as usize];
            out.push(pa + offsets.map_or(0.0, |o| o[k]));
        }
    }
    fn pressure_offsets(
        &self,
        block: &GhostBlock,
        prefix: &Prefix<'_>,
        force: DVec2,
        domain: &Domain,
    ) -> Option<Vec<f64>> {
        (force != DVec2::ZERO).then(|| {
            self.walls
                .pressure_offsets(images(block), prefix.pos, prefix.rho, force, domain)
        })
    }
    fn occupies(&self, p: DVec2, _dx: f64) -> bool {
        self.walls.walls().iter().any(|w| w.distance(p) <= 0.0)
    }
    fn check(
        &self,
        _t: f64,
        step: u64,
        pos: &[DVec2],
        ids: &[u64],
        _domain: &Domain,
    ) -> Result<(), SimError> {
        if let Err(isph_boundary::BoundaryError::Penetration {
            index, wall, depth, ..
        }) = self.walls.check_penetration(pos)
        {
            return Err(SimError::Penetration {
                step,
                id: ids[index],
                wall,
                depth,
            });
        }
        Ok(())
    }
}
