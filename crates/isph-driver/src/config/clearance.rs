//! Scene checks: every body inside the fluid domain and clear of the domain
//! edges, the walls, the inlet and outlet lines and the other bodies; no
//! body blocking the channel.
//!
//! A body is seen only through its outline polygon
//! ([`BodyConfig::outline`](super::BodyConfig::outline)), so a new shape
//! needs no check of its own. The clearance asked for is one kernel support
//! (the reach of a boundary's influence on the fluid: closer, a particle
//! sees two boundaries at once and the lattice between them holds fewer
//! than a support's layers), or `checks.body_gap`, at least two particle
//! spacings.

use super::validate::Ctx;
use super::{Case, ConfigError};
use glam::DVec2;
use isph_boundary::segmented::polygon_distance;

/// A length for a message: at most four decimals, trailing zeros dropped.
pub(super) fn len(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// The gap a body must keep, and how a message names it.
struct Gap {
    min: f64,
    what: String,
}

impl Gap {
    /// Whether a distance `d` falls short of the gap. A body placed exactly
    /// at the gap passes: coordinates written in decimal miss it by
    /// round-off (3.8 − 0.5 − 3.0 = 0.2999…).
    fn short_of(&self, d: f64) -> bool {
        d < self.min * (1.0 - 1e-9)
    }
}

impl Case {
    /// The clearance of every body (see the module documentation); `support`
    /// is the kernel support at the initial spacing.
    pub(super) fn validate_clearance(&self, ctx: &Ctx, support: f64) -> Result<(), ConfigError> {
        let gap = self.body_gap(ctx, support)?;
        let dx = self.dx();
        let outlines = self
            .bodies
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.outline(dx)
                    .map_err(|e| ctx.bad(&format!("bodies[{i}].shape"), e.to_string()))
            })
            .collect::<Result<Vec<Vec<DVec2>>, _>>()?;
        for (i, o) in outlines.iter().enumerate() {
            self.body_in_domain(ctx, i, o, &gap)?;
        }
        for (i, a) in outlines.iter().enumerate() {
            for (j, b) in outlines.iter().enumerate().skip(i + 1) {
                self.bodies_apart(ctx, (i, a), (j, b), &gap)?;
            }
        }
        Ok(())
    }

    /// `checks.body_gap` (at least 2 Δx), or one kernel support.
    fn body_gap(&self, ctx: &Ctx, support: f64) -> Result<Gap, ConfigError> {
        let dx = self.dx();
        match self.checks.body_gap {
            None => Ok(Gap {
                min: support,
                what: format!("one kernel support ({})", len(support)),
            }),
            Some(g) if g.is_finite() && g >= 2.0 * dx * (1.0 - 1e-12) => Ok(Gap {
                min: g,
                what: format!("checks.body_gap ({})", len(g)),
            }),
            Some(g) => Err(ctx.bad(
                "checks.body_gap",
                format!(
                    "{} is below two particle spacings (2 Δx = {}), the least gap the method resolves",
                    len(g),
                    len(2.0 * dx)
                ),
            )),
        }
    }

    /// Body `i` (outline `o`) does not block the channel, keeps `gap` from
    /// the walls, lies inside the domain, and keeps `gap` from the domain
    /// edges and the inlet and outlet lines (on a periodic axis: from its
    /// own copy).
    fn body_in_domain(
        &self,
        ctx: &Ctx,
        i: usize,
        o: &[DVec2],
        gap: &Gap,
    ) -> Result<(), ConfigError> {
        let field = format!("bodies[{i}]");
        let lo = o.iter().copied().fold(DVec2::INFINITY, DVec2::min);
        let hi = o.iter().copied().fold(DVec2::NEG_INFINITY, DVec2::max);
        let (dlo, dhi) = (DVec2::from(self.domain.lo), DVec2::from(self.domain.hi));
        if let Some(height) = self.channel_height() {
            let across = hi.y - lo.y;
            if across >= height {
                return Err(ctx.bad(
                    &field,
                    format!(
                        "blocks the channel: {} tall across a channel {} high",
                        len(across),
                        len(height)
                    ),
                ));
            }
        }
        for (j, w) in self.walls.iter().enumerate() {
            let n = DVec2::from(w.normal).normalize();
            let p = DVec2::from(w.point);
            let d = o
                .iter()
                .map(|v| (*v - p).dot(n))
                .fold(f64::INFINITY, f64::min);
            if d < 0.0 {
                return Err(ctx.bad(
                    &field,
                    format!("cuts through walls[{j}]: reaches {} behind it", len(-d)),
                ));
            }
            if gap.short_of(d) {
                return Err(ctx.bad(
                    &field,
                    format!("is {} from walls[{j}], closer than {}", len(d), gap.what),
                ));
            }
        }
        let open = self.open.is_some();
        for ax in 0..2 {
            let name = ["x", "y"][ax];
            // across the inlet or outlet line (wholly beyond it: outside the domain)
            let straddles = |line: f64| lo.x < line && line < hi.x;
            if open && ax == 0 && (straddles(dlo.x) || straddles(dhi.x)) {
                let (d, what, side) = if straddles(dlo.x) {
                    (dlo.x - lo.x, "the inlet buffer", "<")
                } else {
                    (hi.x - dhi.x, "the outlet buffer", ">")
                };
                let at = if side == "<" { dlo.x } else { dhi.x };
                return Err(ctx.bad(
                    &field,
                    format!("reaches {} into {what} (x {side} {})", len(d), len(at)),
                ));
            }
            if lo[ax] < dlo[ax] || hi[ax] > dhi[ax] {
                return Err(ctx.bad(
                    &field,
                    format!(
                        "spans {name} ∈ [{}, {}], outside the domain's [{}, {}] by {}",
                        len(lo[ax]),
                        len(hi[ax]),
                        len(dlo[ax]),
                        len(dhi[ax]),
                        len((dlo[ax] - lo[ax]).max(hi[ax] - dhi[ax]))
                    ),
                ));
            }
        }
        let periodic = [self.domain.periodic.0, self.domain.periodic.1];
        for ax in 0..2 {
            let name = ["x", "y"][ax];
            if periodic[ax] {
                let apart = (dhi[ax] - dlo[ax]) - (hi[ax] - lo[ax]);
                if gap.short_of(apart) {
                    return Err(ctx.bad(
                        &field,
                        format!(
                            "is {} from its periodic copy along {name}, closer than {}",
                            len(apart),
                            gap.what
                        ),
                    ));
                }
                continue;
            }
            let (before, after) = if open && ax == 0 {
                ("the inlet buffer", "the outlet buffer")
            } else {
                ("the domain edge", "the domain edge")
            };
            for (d, at, what) in [
                (lo[ax] - dlo[ax], dlo[ax], before),
                (dhi[ax] - hi[ax], dhi[ax], after),
            ] {
                if gap.short_of(d) {
                    return Err(ctx.bad(
                        &field,
                        format!(
                            "is {} from {what} at {name} = {}, closer than {}",
                            len(d),
                            len(at),
                            gap.what
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Bodies `i` and `j` (outlines `a`, `b`) keep `gap` apart, also across
    /// the periodic boundaries.
    fn bodies_apart(
        &self,
        ctx: &Ctx,
        (i, a): (usize, &[DVec2]),
        (j, b): (usize, &[DVec2]),
        gap: &Gap,
    ) -> Result<(), ConfigError> {
        let size = DVec2::from(self.domain.hi) - DVec2::from(self.domain.lo);
        let shifts = |periodic: bool, l: f64| {
            if periodic {
                vec![-l, 0.0, l]
            } else {
                vec![0.0]
            }
        };
        let mut d = f64::INFINITY;
        for sx in shifts(self.domain.periodic.0, size.x) {
            for sy in shifts(self.domain.periodic.1, size.y) {
                let shifted: Vec<DVec2> = b.iter().map(|v| *v + DVec2::new(sx, sy)).collect();
                d = d.min(polygon_distance(a, &shifted));
            }
        }
        let field = format!("bodies[{i}]");
        if d <= 0.0 {
            return Err(ctx.bad(&field, format!("overlaps bodies[{j}]")));
        }
        if gap.short_of(d) {
            return Err(ctx.bad(
                &field,
                format!("is {} from bodies[{j}], closer than {}", len(d), gap.what),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{BodyConfig, Case, DomainConfig, ShapeConfig, WallConfig};

    fn channel() -> Case {
        let domain = DomainConfig {
            lo: [0.0, 0.0],
            hi: [10.0, 4.0],
            periodic: (false, false),
        };
        let mut c = Case::new("c", domain, 100.0, 10, 1.0);
        let wall = |y: f64, ny: f64| WallConfig {
            point: [0.0, y],
            normal: [0.0, ny],
            velocity: [0.0, 0.0],
        };
        c.walls = vec![wall(0.0, 1.0), wall(4.0, -1.0)];
        c
    }

    fn body(shape: ShapeConfig, x: f64, y: f64, angle: f64) -> BodyConfig {
        BodyConfig {
            shape,
            centre: [x, y],
            angle,
            motion: None,
        }
    }

    #[test]
    fn outline_is_the_rotated_shape_about_its_centre() {
        let b = body(
            ShapeConfig::Rectangle(2.0, 1.0),
            3.0,
            1.0,
            std::f64::consts::FRAC_PI_2,
        );
        let o = b.outline(0.1).unwrap();
        // a quarter turn: the 2 × 1 rectangle stands 1 wide and 2 tall
        let lo = o
            .iter()
            .copied()
            .fold(glam::DVec2::INFINITY, glam::DVec2::min);
        let hi = o
            .iter()
            .copied()
            .fold(glam::DVec2::NEG_INFINITY, glam::DVec2::max);
        // round-off of cos(π/2) ≈ 6e-17 on unit lengths
        assert!((lo - glam::DVec2::new(2.5, 0.0)).length() < 1e-12, "{lo}");
        assert!((hi - glam::DVec2::new(3.5, 2.0)).length() < 1e-12, "{hi}");
    }

    #[test]
    fn a_rotated_square_is_measured_by_its_corner() {
        // support 3 Δx = 0.3 (Wendland C2, h = 1.5 Δx); a square of side 1
        // turned by 45° reaches √2/2 ≈ 0.7071 from its centre
        let mut c = channel();
        c.bodies = vec![body(
            ShapeConfig::Square(1.0),
            5.0,
            0.9,
            std::f64::consts::FRAC_PI_4,
        )];
        let e = c.validate("c").unwrap_err().to_string();
        assert!(
            e.contains("`bodies[0]`") && e.contains("is 0.1929 from walls[0]"),
            "{e}"
        );
        // axis-aligned at the same place: 0.4 from the wall, clear
        c.bodies[0].angle = 0.0;
        c.validate("c").unwrap();
    }

    #[test]
    fn bodies_near_each_other_across_a_periodic_boundary() {
        let mut c = channel();
        c.domain.periodic = (true, false);
        c.bodies = vec![
            body(ShapeConfig::Square(1.0), 0.6, 2.0, 0.0),
            body(ShapeConfig::Square(1.0), 9.5, 2.0, 0.0),
        ];
        // 0.1 apart through the seam x = 0 ≡ 10, 7.9 apart inside the domain
        let e = c.validate("c").unwrap_err().to_string();
        assert!(e.contains("is 0.1 from bodies[1]"), "{e}");
        c.bodies[1].centre = [8.0, 2.0];
        c.validate("c").unwrap();
    }

    #[test]
    fn the_least_gap_holds_two_lattice_layers_of_fluid() {
        // Δx = 0.1: two unit squares 2 Δx apart, faces at x = 3.5 and 3.7
        let mut c = channel();
        c.bodies = vec![
            body(ShapeConfig::Square(1.0), 3.0, 2.0, 0.0),
            body(ShapeConfig::Square(1.0), 4.2, 2.0, 0.0),
        ];
        c.checks.body_gap = Some(0.2);
        c.validate("c").unwrap();
        let sim = crate::Simulation::new(c).unwrap();
        let between = sim
            .particles()
            .pos
            .iter()
            .filter(|p| p.x > 3.5 && p.x < 3.7 && p.y > 1.5 && p.y < 2.5)
            .count();
        // two columns of the lattice along the unit-long faces: 2 × 10
        assert_eq!(between, 20);
    }

    #[test]
    fn a_smaller_gap_is_accepted_down_to_two_spacings() {
        let mut c = channel();
        c.bodies = vec![
            body(ShapeConfig::Square(1.0), 3.0, 2.0, 0.0),
            body(ShapeConfig::Square(1.0), 4.25, 2.0, 0.0),
        ];
        // 0.25 apart, under one support (0.3)
        assert!(c.validate("c").is_err());
        c.checks.body_gap = Some(0.2);
        c.validate("c").unwrap();
        // exactly one support apart (3.8 − 3.5 = 0.29999… in binary): accepted
        c.checks.body_gap = None;
        c.bodies[1].centre = [4.3, 2.0];
        c.validate("c").unwrap();
        c.checks.body_gap = Some(0.15);
        let e = c.validate("c").unwrap_err().to_string();
        assert!(
            e.contains("`checks.body_gap`") && e.contains("2 Δx = 0.2"),
            "{e}"
        );
    }
}
