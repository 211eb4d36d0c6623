//! Straight no-slip walls by image particles.
//!
//! Every fluid particle closer to a wall than its reach (the kernel support)
//! gets a mirror image `r' = r − 2 d n` (d: distance to the wall, n: unit
//! normal pointing into the fluid). A particle within reach of two
//! non-parallel walls (a concave corner) also gets the double mirror, the
//! point reflection through the corner.
//!
//! **Pressure.** An image carries its parent's pressure (zero normal
//! gradient) plus the hydrostatic offset `ρ f·(r' − r)` for a body force
//! `f`; in the PPE the image's unknown *is* the parent's unknown, so the
//! matrix stays `N_fluid × N_fluid` and symmetric. (The projection's
//! inhomogeneous Neumann condition `∂p/∂n = (ρ/Δt)(u* − u_wall)·n` as image
//! offsets, with and without an evenly continued normal velocity in the
//! divergence, was tried for the cavity and was less stable: not kept.)
//!
//! **Velocity** (slides "Velocity treatment", after Morris et al. 1997
//! doi:10.1006/jcph.1997.5776): `u_f − u_BC = β (u_f − u_wall)`, so
//! `u_BC = u_f − β (u_f − u_wall)`, with
//! * [`BetaRule::SlidesMax`]: `β = max(β_max, 1 + d_BC/d_f)` (Khorasanizade & Sousa slides);
//! * [`BetaRule::MorrisMin`]: `β = min(β_max, 1 + d_BC/d_f)` (Morris et al., β_max = 1.5).
//!
//! For a true mirror `d_BC = d_f`, so `1 + d_BC/d_f = 2`: the slides' rule
//! with β_max ≤ 2 gives `u_BC = 2u_wall − u_f` exactly (the default, used in
//! validation); Morris's rule with β_max = 1.5 gives β = 1.5. The double
//! image at a corner applies the rule for each wall in turn.
//!
//! Validation status: exercised by the Poiseuille start-up and RDF channel
//! cases (`cargo xtask validate`), unit-tested for geometry and the β rule.

use crate::BoundaryError;
use glam::DVec2;
use isph_core::Domain;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// An infinite straight wall: the line through `point` with unit `normal`
/// pointing into the fluid, moving tangentially with `velocity`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WallStraight {
    pub point: DVec2,
    pub normal: DVec2,
    pub velocity: DVec2,
}

impl WallStraight {
    /// Signed distance (positive on the fluid side).
    #[inline]
    pub fn distance(&self, p: DVec2) -> f64 {
        (p - self.point).dot(self.normal)
    }
    /// Mirror image of `p`.
    #[inline]
    pub fn mirror(&self, p: DVec2) -> DVec2 {
        p - 2.0 * self.distance(p) * self.normal
    }
}

/// β rule of the image velocity (see module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum BetaRule {
    SlidesMax { beta_max: f64 },
    MorrisMin { beta_max: f64 },
}

impl Default for BetaRule {
    fn default() -> Self {
        BetaRule::SlidesMax { beta_max: 1.5 }
    }
}

impl BetaRule {
    /// β for a boundary point at `d_bc` from the wall and a fluid particle at `d_f`.
    #[inline]
    pub fn beta(&self, d_bc: f64, d_f: f64) -> f64 {
        let ratio = if d_f > 0.0 { 1.0 + d_bc / d_f } else { 2.0 };
        match *self {
            BetaRule::SlidesMax { beta_max } => beta_max.max(ratio),
            BetaRule::MorrisMin { beta_max } => beta_max.min(ratio),
        }
    }
}

/// Image particles of the current step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Images {
    /// Index of the parent fluid particle.
    pub parent: Vec<u32>,
    /// Image positions (wrapped along periodic axes).
    pub pos: Vec<DVec2>,
    /// Wall(s) the image is reflected in; `second == u16::MAX` for a single mirror.
    pub walls: Vec<[u16; 2]>,
}

impl Images {
    /// Number of images.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
}

/// Straight walls by image particles.
#[derive(Debug, Clone, PartialEq)]
pub struct WallImage {
    walls: Vec<WallStraight>,
    beta: BetaRule,
}

const NONE: u16 = u16::MAX;

impl WallImage {
    /// Validated set of walls (normals are normalised here).
    pub fn new(walls: Vec<WallStraight>, beta: BetaRule) -> Result<Self, BoundaryError> {
        let mut out = Vec::with_capacity(walls.len());
        for (i, w) in walls.into_iter().enumerate() {
            if !(w.point.is_finite() && w.velocity.is_finite()) {
                return Err(BoundaryError::NonFinite { index: i });
            }
            let len = w.normal.length();
            if !(len.is_finite() && len > 0.0) {
                return Err(BoundaryError::BadNormal {
                    index: i,
                    normal: w.normal,
                });
            }
            out.push(WallStraight {
                normal: w.normal / len,
                ..w
            });
        }
        let bm = match beta {
            BetaRule::SlidesMax { beta_max } | BetaRule::MorrisMin { beta_max } => beta_max,
        };
        if !(1.0..=10.0).contains(&bm) {
            return Err(BoundaryError::BadBeta(bm));
        }
        Ok(Self { walls: out, beta })
    }

    /// The walls.
    pub fn walls(&self) -> &[WallStraight] {
        &self.walls
    }

    /// Whether two walls form a corner that needs double images.
    fn corner(&self, i: usize, j: usize) -> bool {
        self.walls[i].normal.perp_dot(self.walls[j].normal).abs() > 1e-6
    }

    /// Build the images of `pos` for particles within `reach[a]` of a wall.
    /// Deterministic order: by parent, then wall index.
    pub fn build(&self, pos: &[DVec2], reach: &[f64], domain: &Domain) -> Images {
        let per: Vec<Vec<(DVec2, [u16; 2])>> = pos
            .par_iter()
            .zip(reach)
            .map(|(&p, &r)| {
                let mut v = Vec::new();
                let near: Vec<usize> = (0..self.walls.len())
                    .filter(|&w| self.walls[w].distance(p) < r)
                    .collect();
                for &w in &near {
                    v.push((domain.wrap(self.walls[w].mirror(p)), [w as u16, NONE]));
                }
                for (x, &i) in near.iter().enumerate() {
                    for &j in &near[x + 1..] {
                        if self.corner(i, j) {
                            let q = self.walls[i].mirror(self.walls[j].mirror(p));
                            v.push((domain.wrap(q), [i as u16, j as u16]));
                        }
                    }
                }
                v
            })
            .collect();
        let mut im = Images::default();
        for (a, v) in per.into_iter().enumerate() {
            for (q, w) in v {
                im.parent.push(a as u32);
                im.pos.push(q);
                im.walls.push(w);
            }
        }
        im
    }

    /// Recompute image positions after the parents moved (same image set).
    pub fn update_positions(&self, im: &mut Images, pos: &[DVec2], domain: &Domain) {
        im.pos
            .par_iter_mut()
            .zip(&im.parent)
            .zip(&im.walls)
            .for_each(|((q, &a), w)| {
                let p = pos[a as usize];
                *q = domain.wrap(match w[1] {
                    NONE => self.walls[w[0] as usize].mirror(p),
                    j => self.walls[w[0] as usize].mirror(self.walls[j as usize].mirror(p)),
                });
            });
    }

    /// Image velocity by the β rule for one wall.
    #[inline]
    fn rule(&self, w: &WallStraight, u: DVec2, d_f: f64) -> DVec2 {
        let beta = self.beta.beta(d_f, d_f);
        u - beta * (u - w.velocity)
    }

    /// Image velocities from the parents' velocities `vel` at positions `pos`.
    pub fn velocities(&self, im: &Images, pos: &[DVec2], vel: &[DVec2]) -> Vec<DVec2> {
        im.parent
            .par_iter()
            .zip(&im.walls)
            .map(|(&a, w)| {
                let (p, u) = (pos[a as usize], vel[a as usize]);
                let wi = &self.walls[w[0] as usize];
                match w[1] {
                    NONE => self.rule(wi, u, wi.distance(p)),
                    j => {
                        // both reflection orders, averaged: the two differ by
                        // 2β(u_wi − u_wj) when the walls move differently (lid corner)
                        let wj = &self.walls[j as usize];
                        let ji = self.rule(
                            wi,
                            self.rule(wj, u, wj.distance(p)),
                            wi.distance(wj.mirror(p)),
                        );
                        let ij = self.rule(
                            wj,
                            self.rule(wi, u, wi.distance(p)),
                            wj.distance(wi.mirror(p)),
                        );
                        0.5 * (ji + ij)
                    }
                }
            })
            .collect()
    }

    /// Pressure offsets `p_image − p_parent = ρ f·(r' − r)` for a body
    /// acceleration `f` (zero without body force).
    pub fn pressure_offsets(
        &self,
        im: &Images,
        pos: &[DVec2],
        rho: &[f64],
        f: DVec2,
        domain: &Domain,
    ) -> Vec<f64> {
        if f == DVec2::ZERO {
            return vec![0.0; im.len()];
        }
        im.parent
            .iter()
            .zip(&im.pos)
            .map(|(&a, &q)| rho[a as usize] * f.dot(-domain.min_image(pos[a as usize] - q)))
            .collect()
    }

    /// First particle found on the solid side of a wall, if any.
    pub fn check_penetration(&self, pos: &[DVec2]) -> Result<(), BoundaryError> {
        for (i, &p) in pos.iter().enumerate() {
            for (w, wall) in self.walls.iter().enumerate() {
                let d = wall.distance(p);
                if d < 0.0 {
                    return Err(BoundaryError::Penetration {
                        index: i,
                        pos: p,
                        wall: w,
                        depth: -d,
                    });
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel() -> (WallImage, Domain) {
        let walls = vec![
            WallStraight {
                point: DVec2::ZERO,
                normal: DVec2::Y,
                velocity: DVec2::ZERO,
            },
            WallStraight {
                point: DVec2::new(0.0, 1.0),
                normal: -2.0 * DVec2::Y,
                velocity: DVec2::new(1.0, 0.0),
            },
        ];
        (
            WallImage::new(walls, BetaRule::default()).unwrap(),
            Domain::new(DVec2::ZERO, DVec2::new(1.0, 1.0), [true, false]).unwrap(),
        )
    }

    #[test]
    fn mirrors_within_reach_only() {
        let (w, d) = channel();
        let pos = vec![
            DVec2::new(0.5, 0.05),
            DVec2::new(0.5, 0.5),
            DVec2::new(0.99, 0.97),
        ];
        let im = w.build(&pos, &[0.1; 3], &d);
        assert_eq!(im.parent, vec![0, 2]);
        assert!((im.pos[0] - DVec2::new(0.5, -0.05)).length() < 1e-15);
        assert!((im.pos[1] - DVec2::new(0.99, 1.03)).length() < 1e-15);
        // image of a moving-lid neighbour: u_BC = 2 u_wall − u_f (β = 2)
        let u = w.velocities(&im, &pos, &[DVec2::new(0.3, 0.1); 3]);
        assert!((u[0] - DVec2::new(-0.3, -0.1)).length() < 1e-15);
        assert!((u[1] - DVec2::new(1.7, -0.1)).length() < 1e-15);
    }

    #[test]
    fn wall_velocity_is_the_pair_average() {
        // the interpolated velocity halfway between particle and image equals u_wall (β = 2)
        let (w, d) = channel();
        let pos = vec![DVec2::new(0.2, 0.96)];
        let vel = vec![DVec2::new(0.4, -0.2)];
        let im = w.build(&pos, &[0.1], &d);
        let u = w.velocities(&im, &pos, &vel);
        assert!(((vel[0] + u[0]) * 0.5 - DVec2::new(1.0, 0.0)).length() < 1e-15);
    }

    #[test]
    fn beta_rules() {
        assert_eq!(BetaRule::SlidesMax { beta_max: 1.5 }.beta(0.1, 0.1), 2.0);
        assert_eq!(BetaRule::MorrisMin { beta_max: 1.5 }.beta(0.1, 0.1), 1.5);
        assert_eq!(BetaRule::SlidesMax { beta_max: 1.5 }.beta(0.0, 0.1), 1.5);
        assert!(WallImage::new(vec![], BetaRule::MorrisMin { beta_max: 0.5 }).is_err());
    }

    #[test]
    fn corner_double_images_and_update() {
        let walls = vec![
            WallStraight {
                point: DVec2::ZERO,
                normal: DVec2::Y,
                velocity: DVec2::ZERO,
            },
            WallStraight {
                point: DVec2::ZERO,
                normal: DVec2::X,
                velocity: DVec2::ZERO,
            },
        ];
        let w = WallImage::new(walls, BetaRule::default()).unwrap();
        let d = Domain::new(DVec2::ZERO, DVec2::ONE, [false, false]).unwrap();
        let mut pos = vec![DVec2::new(0.03, 0.04)];
        let mut im = w.build(&pos, &[0.1], &d);
        assert_eq!(im.len(), 3);
        assert!(
            (im.pos[2] - DVec2::new(-0.03, -0.04)).length() < 1e-15,
            "point reflection"
        );
        let u = w.velocities(&im, &pos, &[DVec2::new(0.5, 0.25)]);
        // stationary corner: the double image carries the parent's velocity
        assert!((u[2] - DVec2::new(0.5, 0.25)).length() < 1e-15);
        pos[0] = DVec2::new(0.05, 0.02);
        w.update_positions(&mut im, &pos, &d);
        assert!((im.pos[0] - DVec2::new(0.05, -0.02)).length() < 1e-15);
        assert!((im.pos[2] - DVec2::new(-0.05, -0.02)).length() < 1e-15);
    }

    #[test]
    fn penetration_and_bad_input() {
        let (w, _) = channel();
        assert!(w.check_penetration(&[DVec2::new(0.5, 0.5)]).is_ok());
        assert!(matches!(
            w.check_penetration(&[DVec2::new(0.5, 0.5), DVec2::new(0.1, -1e-3)]),
            Err(BoundaryError::Penetration {
                index: 1,
                wall: 0,
                ..
            })
        ));
        let bad = vec![WallStraight {
            point: DVec2::ZERO,
            normal: DVec2::ZERO,
            velocity: DVec2::ZERO,
        }];
        assert!(WallImage::new(bad, BetaRule::default()).is_err());
    }

    #[test]
    fn hydrostatic_offset() {
        let (w, d) = channel();
        let pos = vec![DVec2::new(0.5, 0.05)];
        let im = w.build(&pos, &[0.1], &d);
        let off = w.pressure_offsets(&im, &pos, &[1000.0], DVec2::new(0.0, -9.81), &d);
        // image sits 0.1 below its parent: p' − p = ρ g·(r' − r) = 1000·(−9.81)(−0.1)
        assert!((off[0] - 981.0).abs() < 1e-9);
    }
}
