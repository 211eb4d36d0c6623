//! Penetration of fluid particles into a body: the check that stops a run
//! and the reflection that puts the particles back.

use super::zones::Near;
use super::{Reflection, SegmentedBoundary};
use crate::BoundaryError;
use glam::DVec2;
use isph_core::Domain;
use rayon::prelude::*;

impl SegmentedBoundary {
    /// Fluid particle inside a body → [`BoundaryError::BodyPenetration`]
    /// (the lowest such index, first body).
    pub fn check_penetration(&self, pos: &[DVec2], domain: &Domain) -> Result<(), BoundaryError> {
        for bi in 0..self.bodies.len() {
            let near = self.near(bi, pos, domain, 0.0);
            self.penetration_in(bi, &near)?;
        }
        Ok(())
    }

    /// Puts fluid particles found inside a body back into the fluid: the
    /// position is mirrored across the closest segment of that body (to the
    /// foot point plus a quarter of the depth, if the mirror is still
    /// inside, as it can be near a concave corner), and an inward normal
    /// velocity relative to the body's surface is removed (an inelastic
    /// contact: no energy is added). A safety net for the rare particle that
    /// the image repulsion lets through, not a boundary condition: the
    /// returned list (index, body, depth) is what a run reports, and
    /// `check_penetration` is what stops one instead. Positions are
    /// world coordinates, wrapped by `domain` on return.
    pub fn reflect_penetrations(
        &self,
        pos: &mut [DVec2],
        vel: &mut [DVec2],
        domain: &Domain,
    ) -> Vec<Reflection> {
        let mut out = Vec::new();
        for bi in 0..self.bodies.len() {
            let b = &self.bodies[bi];
            let near = self.near(bi, pos, domain, 0.0);
            let Some(range) = self.segment_range(bi) else {
                continue;
            };
            for (&i, &q) in near.idx.iter().zip(&near.local) {
                if !b.contains(q) {
                    continue;
                }
                let i = i as usize;
                let Some(sg) = self.segs[range.start as usize..range.end as usize]
                    .iter()
                    .min_by(|a, c| a.distance(q).total_cmp(&c.distance(q)))
                else {
                    continue;
                };
                let depth = -sg.signed_distance(q);
                let mut back = sg.mirror(q);
                if b.contains(back) {
                    back = sg.foot(q) + 0.25 * depth.abs() * sg.n;
                }
                let shift = back - q;
                pos[i] = domain.wrap(pos[i] + shift);
                let wall = b.state.velocity_at(sg.foot(q));
                let un = (vel[i] - wall).dot(sg.n);
                if un < 0.0 {
                    vel[i] -= un * sg.n;
                }
                out.push(Reflection {
                    index: i,
                    body: bi,
                    depth,
                });
            }
        }
        out
    }

    pub(super) fn penetration_in(&self, bi: usize, near: &Near) -> Result<(), BoundaryError> {
        let b = &self.bodies[bi];
        let hit = near.local.par_iter().position_first(|&q| b.contains(q));
        match hit {
            Some(j) => Err(BoundaryError::BodyPenetration {
                index: near.idx[j] as usize,
                pos: near.local[j],
                body: bi,
            }),
            None => Ok(()),
        }
    }
}
