//! Zones: which segment a fluid particle belongs to (the bisector partition
//! of the module docs), the candidate particles near each body, and the
//! visibility rule behind the pair filter [`SegmentedImages::keep`].

use super::{Segment, SegmentedBoundary, SegmentedImages, NO_SEGMENT};
use crate::BoundaryError;
use glam::DVec2;
use isph_core::Domain;
use rayon::prelude::*;

/// Per-body prepared data of one build.
pub(super) struct Near {
    /// Candidate particle indices (within twice the largest reach of the box).
    pub(super) idx: Vec<u32>,
    /// Their positions unwrapped next to the body.
    pub(super) local: Vec<DVec2>,
}

impl SegmentedImages {
    /// Whether fluid target `a` interacts with source `src` (fluid
    /// `0..n_fluid`, then image `src − n_fluid`); `r_ab = r_a − r_src`
    /// (minimum image) as stored in the neighbour list. An image is seen only
    /// by targets of its zone; a real particle is hidden when it lies in the
    /// image region of the target's zone (fluid behind a thin body).
    #[inline]
    pub fn keep(&self, a: usize, src: usize, r_ab: DVec2) -> bool {
        self.visible(self.zone[a], src, self.local[a] - r_ab)
    }

    /// The visibility rule of [`keep`](Self::keep) for any point of zone `s`
    /// (a fluid particle, or a sample point on segment `s`): source `src`
    /// (fluid `0..n_fluid`, then images) at `x_src`, its position unwrapped
    /// next to the body (`x − r` with `r` the minimum-image displacement from
    /// the source to the point `x`). An image is visible only to its zone; a
    /// real particle is hidden when it lies in the image region of `s`.
    #[inline]
    pub fn visible(&self, s: u32, src: usize, x_src: DVec2) -> bool {
        let n = self.zone.len();
        if src >= n {
            return s != NO_SEGMENT && s == self.seg[src - n];
        }
        s == NO_SEGMENT || !self.in_image_region(s, x_src)
    }

    /// [`keep`](Self::keep) for every pair of a CSR neighbour list
    /// (`offsets`, `index`, `r_ab` as in `isph_neighbours::NeighbourList`).
    pub fn pair_mask(&self, offsets: &[usize], index: &[u32], r_ab: &[DVec2]) -> Vec<bool> {
        let n = offsets.len().saturating_sub(1);
        (0..n)
            .into_par_iter()
            .flat_map_iter(|a| {
                (offsets[a]..offsets[a + 1]).map(move |k| self.keep(a, index[k] as usize, r_ab[k]))
            })
            .collect()
    }

    /// Whether `x` (unwrapped next to the body) is in the image region of zone `s`.
    fn in_image_region(&self, s: u32, x: DVec2) -> bool {
        image_region(&self.segs, &self.concave, s, x)
    }

    pub(super) fn unwrap(&self, body: u32, p: DVec2) -> DVec2 {
        let o = self.origin[body as usize];
        o + self.domain.min_image(p - o)
    }
}

fn image_region(segs: &[Segment], concave: &[[u32; 2]], s: u32, x: DVec2) -> bool {
    let sg = &segs[s as usize];
    if sg.in_shadow(x) {
        return true;
    }
    let ds = sg.signed_distance(x);
    concave[s as usize]
        .iter()
        .filter(|&&c| c != NO_SEGMENT)
        .any(|&c| {
            let sc = &segs[c as usize];
            (ds >= 0.0 && sc.in_shadow(x))
                || (ds < 0.0 && sc.signed_distance(x) < 0.0 && !sc.foot_on(x) && !sg.foot_on(x))
        })
}

impl SegmentedBoundary {
    /// Zone of a point `p` (world, unwrapped) with reach `reach`, or
    /// [`NO_SEGMENT`] when every body is at least `reach` away (see module
    /// docs for the rule).
    pub fn assign(&self, p: DVec2, reach: f64) -> u32 {
        let mut best = (f64::INFINITY, 0.0, NO_SEGMENT);
        for (bi, b) in self.bodies.iter().enumerate() {
            let lo = b.lo - DVec2::splat(reach);
            let hi = b.hi + DVec2::splat(reach);
            if p.x < lo.x || p.x > hi.x || p.y < lo.y || p.y > hi.y {
                continue;
            }
            let z = self.assign_in(bi, p, reach);
            if z.2 != NO_SEGMENT && better(z, best) {
                best = z;
            }
        }
        best.2
    }

    /// `(distance, signed distance, segment)` of the zone of `p` in body `bi`.
    pub(super) fn assign_in(&self, bi: usize, p: DVec2, reach: f64) -> (f64, f64, u32) {
        let mut best = (f64::INFINITY, 0.0, NO_SEGMENT);
        for s in self.first[bi]..self.first[bi + 1] {
            let sg = &self.segs[s as usize];
            let dist = sg.distance(p);
            if dist < reach {
                let z = (dist, sg.signed_distance(p), s);
                if better(z, best) {
                    best = z;
                }
            }
        }
        best
    }

    pub(super) fn unwrap_origin(&self, bi: usize) -> DVec2 {
        let b = &self.bodies[bi];
        0.5 * (b.lo + b.hi)
    }

    pub(super) fn check_domain(&self, domain: &Domain, margin: f64) -> Result<(), BoundaryError> {
        let size = domain.size();
        for (bi, b) in self.bodies.iter().enumerate() {
            for ax in 0..2 {
                if !domain.periodic[ax] {
                    continue;
                }
                if b.hi[ax] - b.lo[ax] + 2.0 * margin >= size[ax] {
                    return Err(BoundaryError::BodyWiderThanPeriod { body: bi, axis: ax });
                }
            }
        }
        Ok(())
    }

    /// Candidates of body `bi`: particles within `margin` of its box.
    pub(super) fn near(&self, bi: usize, pos: &[DVec2], domain: &Domain, margin: f64) -> Near {
        let b = &self.bodies[bi];
        let o = self.unwrap_origin(bi);
        let lo = b.lo - DVec2::splat(margin);
        let hi = b.hi + DVec2::splat(margin);
        let hits: Vec<(u32, DVec2)> = pos
            .par_iter()
            .enumerate()
            .filter_map(|(i, &p)| {
                let q = o + domain.min_image(p - o);
                (q.x >= lo.x && q.x <= hi.x && q.y >= lo.y && q.y <= hi.y).then_some((i as u32, q))
            })
            .collect();
        let (idx, local) = hits.into_iter().unzip();
        Near { idx, local }
    }
}

/// Zone order: nearer first, then larger signed distance (the bisector at
/// convex vertices), then lower segment id. Values within 1e-12 (relative)
/// count as equal, so a point on a bisector goes to the lower id whatever
/// the rounding of the two distances (mirror-symmetric inputs stay symmetric
/// up to the id rule).
#[inline]
pub(super) fn better(z: (f64, f64, u32), best: (f64, f64, u32)) -> bool {
    if best.2 == NO_SEGMENT {
        return true;
    }
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (x.abs() + y.abs());
    if !close(z.0, best.0) {
        return z.0 < best.0;
    }
    if !close(z.1, best.1) {
        return z.1 > best.1;
    }
    z.2 < best.2
}
