//! Building the images of one step (zones, then the per-zone mirrors),
//! updating their positions after the parents moved, and their velocities
//! by the β rule.

use super::zones::{better, Near};
use super::{Segment, SegmentedBoundary, SegmentedImages, NO_SEGMENT};
use crate::BoundaryError;
use glam::DVec2;
use isph_core::Domain;
use rayon::prelude::*;
use std::collections::HashMap;

fn cell_of(p: DVec2, inv: f64) -> (i64, i64) {
    ((p.x * inv).floor() as i64, (p.y * inv).floor() as i64)
}

/// One image found for a zone: parent, position (unwrapped), mirror line(s).
type ZoneImage = (u32, DVec2, [u32; 2]);

/// Reaches must be one per particle, finite and non-negative.
fn check_reach(n: usize, reach: &[f64]) -> Result<(), BoundaryError> {
    if reach.len() != n {
        return Err(BoundaryError::BadReach {
            index: reach.len().min(n),
            reach: f64::NAN,
        });
    }
    if let Some(i) = reach.iter().position(|r| !(r.is_finite() && *r >= 0.0)) {
        return Err(BoundaryError::BadReach {
            index: i,
            reach: reach[i],
        });
    }
    Ok(())
}

/// Zones of one build: zone and unwrapped position of every fluid particle,
/// and the candidates of every body.
struct Zoning {
    zone: Vec<u32>,
    local: Vec<DVec2>,
    nears: Vec<Near>,
}

/// What the per-zone image searches of one build share.
struct ZoneInput<'a> {
    /// Unwrapped positions of the fluid particles.
    local: &'a [DVec2],
    reach: &'a [f64],
    /// Candidates of every body.
    nears: &'a [Near],
    /// Candidates of every segment (in front of its line, within `margin`).
    seg_cands: &'a [Vec<(u32, DVec2)>],
    /// Twice the largest reach.
    margin: f64,
    /// Inverse cell size of the target grids.
    inv: f64,
}

/// Hash grid of the targets of one zone: whether a point is within reach of
/// one of them.
struct TargetGrid<'a> {
    grid: HashMap<(i64, i64), Vec<u32>>,
    local: &'a [DVec2],
    reach: &'a [f64],
    inv: f64,
}

impl<'a> TargetGrid<'a> {
    fn new(tg: &[u32], input: &ZoneInput<'a>) -> Self {
        let (local, inv) = (input.local, input.inv);
        let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for &a in tg {
            grid.entry(cell_of(local[a as usize], inv))
                .or_default()
                .push(a);
        }
        Self {
            grid,
            local,
            reach: input.reach,
            inv,
        }
    }

    /// Whether `q` lies within `max(r_a, rb)` of a target `a`.
    fn seen(&self, q: DVec2, rb: f64) -> bool {
        let (grid, local, reach) = (&self.grid, self.local, self.reach);
        let (cx, cy) = cell_of(q, self.inv);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(v) = grid.get(&(cx + dx, cy + dy)) {
                    for &a in v {
                        let r = reach[a as usize].max(rb);
                        if (local[a as usize] - q).length_squared() < r * r {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

impl SegmentedBoundary {
    /// Zones and images of the fluid particles `pos` with reaches `reach`
    /// (kernel support per particle). Errors: non-finite or negative reach,
    /// a body too long for a periodic length, a particle inside a body.
    /// Deterministic order: by zone (segment id), then image kind (own
    /// mirrors, then the concave-corner images), then parent index.
    pub fn build(
        &self,
        pos: &[DVec2],
        reach: &[f64],
        domain: &Domain,
    ) -> Result<SegmentedImages, BoundaryError> {
        let n = pos.len();
        check_reach(n, reach)?;
        let r_max = reach.iter().copied().fold(0.0, f64::max);
        let margin = 2.0 * r_max;
        self.check_domain(domain, margin)?;
        let nb = self.bodies.len();
        let nseg = self.segs.len();
        let Zoning { zone, local, nears } = self.zone_particles(pos, reach, domain, margin)?;
        // targets of every zone, by index
        let mut targets: Vec<Vec<u32>> = vec![Vec::new(); nseg];
        for (i, &z) in zone.iter().enumerate() {
            if z != NO_SEGMENT {
                targets[z as usize].push(i as u32);
            }
        }
        let seg_cands = self.segment_candidates(&nears, margin);
        let cell = r_max.max(f64::MIN_POSITIVE);
        let inv = 1.0 / cell;
        let input = ZoneInput {
            local: &local,
            reach,
            nears: &nears,
            seg_cands: &seg_cands,
            margin,
            inv,
        };
        let per_zone: Vec<Vec<ZoneImage>> = (0..nseg)
            .into_par_iter()
            .map(|s| self.zone_images(s, &targets[s], &input))
            .collect();
        let total: usize = per_zone.iter().map(Vec::len).sum();
        let mut im = SegmentedImages {
            parent: Vec::with_capacity(total),
            pos: Vec::with_capacity(total),
            seg: Vec::with_capacity(total),
            reflect: Vec::with_capacity(total),
            zone,
            local,
            segs: self.segs.clone(),
            concave: self.concave.clone(),
            origin: (0..nb).map(|b| self.unwrap_origin(b)).collect(),
            domain: *domain,
        };
        for (s, v) in per_zone.into_iter().enumerate() {
            for (b, q, r) in v {
                im.parent.push(b);
                im.pos.push(domain.wrap(q));
                im.seg.push(s as u32);
                im.reflect.push(r);
            }
        }
        Ok(im)
    }

    /// Zone of every fluid particle (the best over all bodies) and its
    /// position unwrapped next to that body, and the candidates of every
    /// body; a particle inside a body is an error.
    fn zone_particles(
        &self,
        pos: &[DVec2],
        reach: &[f64],
        domain: &Domain,
        margin: f64,
    ) -> Result<Zoning, BoundaryError> {
        let n = pos.len();
        let nb = self.bodies.len();
        let mut zone = vec![NO_SEGMENT; n];
        let mut key = vec![(f64::INFINITY, 0.0); n];
        let mut local = pos.to_vec();
        let mut nears = Vec::with_capacity(nb);
        for bi in 0..nb {
            let near = self.near(bi, pos, domain, margin);
            self.penetration_in(bi, &near)?;
            let z: Vec<(f64, f64, u32)> = near
                .idx
                .par_iter()
                .zip(&near.local)
                .map(|(&i, &q)| self.assign_in(bi, q, reach[i as usize]))
                .collect();
            for ((&i, &q), z) in near.idx.iter().zip(&near.local).zip(z) {
                let i = i as usize;
                if z.2 != NO_SEGMENT && better(z, (key[i].0, key[i].1, zone[i])) {
                    zone[i] = z.2;
                    key[i] = (z.0, z.1);
                    local[i] = q;
                }
            }
            nears.push(near);
        }
        Ok(Zoning { zone, local, nears })
    }

    /// Candidates of every segment: in front of its line, within 2 r_max.
    fn segment_candidates(&self, nears: &[Near], margin: f64) -> Vec<Vec<(u32, DVec2)>> {
        (0..self.segs.len())
            .into_par_iter()
            .map(|s| {
                let sg = &self.segs[s];
                let near = &nears[sg.body as usize];
                near.idx
                    .iter()
                    .zip(&near.local)
                    .filter(|(_, &q)| {
                        let d = sg.signed_distance(q);
                        d > 0.0 && d < margin && sg.distance(q) < margin
                    })
                    .map(|(&i, &q)| (i, q))
                    .collect()
            })
            .collect()
    }

    /// The images of zone `s` with targets `tg` (module docs, "Images"): own
    /// mirrors, then the mirrors across the concave neighbours, then the
    /// double mirrors of the concave wedges.
    fn zone_images(&self, s: usize, tg: &[u32], input: &ZoneInput<'_>) -> Vec<ZoneImage> {
        if tg.is_empty() {
            return Vec::new();
        }
        let (reach, nears, seg_cands, margin) =
            (input.reach, input.nears, input.seg_cands, input.margin);
        let grid = TargetGrid::new(tg, input);
        let sg = &self.segs[s];
        let body = &self.bodies[sg.body as usize];
        let mut out = Vec::new();
        for &(b, q) in &seg_cands[s] {
            let m = sg.mirror(q);
            let region = sg.foot_on(q) || body.contains(m);
            if region && grid.seen(m, reach[b as usize]) {
                out.push((b, m, [s as u32, NO_SEGMENT]));
            }
        }
        for &c in self.concave[s].iter().filter(|&&c| c != NO_SEGMENT) {
            let sc = &self.segs[c as usize];
            for &(b, q) in &seg_cands[c as usize] {
                let m = sc.mirror(q);
                let region = sg.signed_distance(m) >= 0.0 && (sc.foot_on(q) || body.contains(m));
                if region && grid.seen(m, reach[b as usize]) {
                    out.push((b, m, [c, NO_SEGMENT]));
                }
            }
        }
        for &c in self.concave[s].iter().filter(|&&c| c != NO_SEGMENT) {
            let sc = &self.segs[c as usize];
            let near = &nears[sg.body as usize];
            for (&b, &q) in near.idx.iter().zip(&near.local) {
                let (d1, d2) = (sg.signed_distance(q), sc.signed_distance(q));
                if !(d1 > 0.0 && d2 > 0.0 && d1 < margin && d2 < margin) {
                    continue;
                }
                let m = sg.mirror(sc.mirror(q));
                // behind both lines, outside both shadows, and not
                // already covered by a mirror across `s` (whose parent
                // would be in the body)
                let region = sg.signed_distance(m) < 0.0
                    && sc.signed_distance(m) < 0.0
                    && !sg.foot_on(m)
                    && !sc.foot_on(m)
                    && body.contains(sg.mirror(m));
                if region && grid.seen(m, reach[b as usize]) {
                    out.push((b, m, [s as u32, c]));
                }
            }
        }
        out
    }

    /// Carry the images of a build over to these bodies, the same bodies at
    /// another pose (a moving body over a step): the build's image set,
    /// zones and kinds kept, the mirror lines and unwrap origins replaced by
    /// this pose's. Follow with [`update_positions`](Self::update_positions).
    /// Errors: the build was made for other bodies (segment counts differ).
    pub fn repose(&self, im: &mut SegmentedImages) -> Result<(), BoundaryError> {
        if im.segs.len() != self.segs.len() || im.origin.len() != self.bodies.len() {
            return Err(BoundaryError::ImagesOfOtherBodies);
        }
        im.segs.clone_from(&self.segs);
        for (b, o) in im.origin.iter_mut().enumerate() {
            *o = self.unwrap_origin(b);
        }
        Ok(())
    }

    /// Pressure offsets of the images of accelerating bodies, `None` when no
    /// body accelerates: `p_k = p_b − ρ_b a_w·(x_k − x_b)`, with `a_w` the
    /// rigid-body acceleration at the parent's foot point on the segment of
    /// its first reflection. This is the image of the linear field whose
    /// normal gradient is the wall condition `∂p/∂n = −ρ a_w·n` of an
    /// accelerating wall (the inviscid part of the momentum balance at a
    /// no-slip wall); for a single mirror `x_k − x_b = −2 d n`, i.e. `2dρ a_w·n`.
    pub fn acceleration_offsets(
        &self,
        im: &SegmentedImages,
        pos: &[DVec2],
        rho: &[f64],
    ) -> Option<Vec<f64>> {
        if !self.bodies.iter().any(|b| b.state.accelerates()) {
            return None;
        }
        let dom = im.domain;
        Some(
            im.parent
                .iter()
                .zip(&im.pos)
                .zip(&im.reflect)
                .map(|((&b, &q), r)| {
                    let s0 = &im.segs[r[0] as usize];
                    let o = im.origin[s0.body as usize];
                    let xb = o + dom.min_image(pos[b as usize] - o);
                    let xk = o + dom.min_image(q - o);
                    let aw = self.bodies[s0.body as usize]
                        .state
                        .acceleration_at(s0.foot(xb));
                    -rho[b as usize] * aw.dot(xk - xb)
                })
                .collect(),
        )
    }

    /// Recompute image positions after the parents moved (same image set and
    /// reflections, geometry of the build).
    pub fn update_positions(&self, im: &mut SegmentedImages, pos: &[DVec2]) {
        let (segs, dom) = (&im.segs, im.domain);
        let origin = &im.origin;
        im.pos
            .par_iter_mut()
            .zip(&im.parent)
            .zip(&im.reflect)
            .for_each(|((q, &b), r)| {
                let s0 = &segs[r[0] as usize];
                let o = origin[s0.body as usize];
                let p = o + dom.min_image(pos[b as usize] - o);
                let m = match r[1] {
                    NO_SEGMENT => s0.mirror(p),
                    c => s0.mirror(segs[c as usize].mirror(p)),
                };
                *q = dom.wrap(m);
            });
    }

    /// β rule across segment `sg` (of the build) for a point `p` with velocity `u`.
    #[inline]
    fn rule(&self, sg: &Segment, p: DVec2, u: DVec2) -> DVec2 {
        let d = sg.signed_distance(p);
        let uw = self.bodies[sg.body as usize].state.velocity_at(sg.foot(p));
        let beta = self.beta.beta(d, d);
        u - beta * (u - uw)
    }

    /// Image velocities from the parents' positions `pos` and velocities
    /// `vel` (β rule, wall velocity of the body's current motion at the foot
    /// point; call with the pose the images were built for).
    pub fn velocities(&self, im: &SegmentedImages, pos: &[DVec2], vel: &[DVec2]) -> Vec<DVec2> {
        im.parent
            .par_iter()
            .zip(&im.reflect)
            .map(|(&b, r)| {
                let s0 = &im.segs[r[0] as usize];
                let p = im.unwrap(s0.body, pos[b as usize]);
                let u = vel[b as usize];
                match r[1] {
                    NO_SEGMENT => self.rule(s0, p, u),
                    c => {
                        let s1 = &im.segs[c as usize];
                        let a = self.rule(s0, s1.mirror(p), self.rule(s1, p, u));
                        let z = self.rule(s1, s0.mirror(p), self.rule(s0, p, u));
                        0.5 * (a + z)
                    }
                }
            })
            .collect()
    }
}
