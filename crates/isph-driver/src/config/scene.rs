//! The scene: domain, walls, bodies and the initial velocity field.

use super::validate::Ctx;
use super::{ConfigError, V2};
use serde::{Deserialize, Serialize};

/// Box `[lo, hi]` with periodicity per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainConfig {
    /// Lower-left corner (absolute coordinates).
    pub lo: V2,
    /// Upper-right corner; each extent must be at least two kernel supports.
    pub hi: V2,
    /// Periodicity along (x, y) (default `(false, false)`).
    #[serde(default)]
    pub periodic: (bool, bool),
}

impl DomainConfig {
    /// Finite corners, `hi` above `lo`; returns the extent along x and y.
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<[f64; 2], ConfigError> {
        for (name, v) in [("domain.lo", self.lo), ("domain.hi", self.hi)] {
            if !(v[0].is_finite() && v[1].is_finite()) {
                return Err(ctx.bad(name, format!("{v:?} must be finite")));
            }
        }
        let size = [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1]];
        if !(size[0] > 0.0 && size[1] > 0.0) {
            return Err(ctx.bad(
                "domain",
                format!("hi {:?} must exceed lo {:?}", self.hi, self.lo),
            ));
        }
        Ok(size)
    }

    /// Each extent (`size`, from [`Self::validate`]) must hold two kernel
    /// supports.
    pub(super) fn validate_extent(
        &self,
        ctx: &Ctx,
        size: [f64; 2],
        support: f64,
    ) -> Result<(), ConfigError> {
        for ax in 0..2 {
            let periodic = if ax == 0 {
                self.periodic.0
            } else {
                self.periodic.1
            };
            if size[ax] < 2.0 * support {
                return Err(ctx.bad(
                    "domain",
                    format!(
                        "extent {} along {} is smaller than two kernel supports ({}){}",
                        size[ax],
                        ["x", "y"][ax],
                        2.0 * support,
                        if periodic {
                            " required by periodicity"
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A straight wall through `point` with `normal` pointing into the fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallConfig {
    /// A point on the wall line.
    pub point: V2,
    /// Normal into the fluid (any non-zero length).
    pub normal: V2,
    /// Velocity of the wall (default at rest; e.g. the moving lid of a
    /// cavity).
    #[serde(default)]
    pub velocity: V2,
}

impl WallConfig {
    /// Finite values, non-zero normal; `i` is the wall's index in `walls`.
    pub(super) fn validate(&self, ctx: &Ctx, i: usize) -> Result<(), ConfigError> {
        let n = (self.normal[0] * self.normal[0] + self.normal[1] * self.normal[1]).sqrt();
        if !(n.is_finite()
            && n > 0.0
            && self
                .point
                .iter()
                .chain(&self.velocity)
                .all(|v| v.is_finite()))
        {
            return Err(ctx.bad(
                &format!("walls[{i}]"),
                "point, normal and velocity must be finite, normal non-zero".into(),
            ));
        }
        let along = (self.velocity[0] * self.normal[0] + self.velocity[1] * self.normal[1]) / n;
        let speed = (self.velocity[0].powi(2) + self.velocity[1].powi(2)).sqrt();
        // round-off of a tangential velocity written with rounded components
        if along.abs() > 1e-9 * speed {
            return Err(ctx.bad(
                &format!("walls[{i}].velocity"),
                format!(
                    "{:?} moves the wall along its normal by {along}: a wall slides along itself only",
                    self.velocity
                ),
            ));
        }
        Ok(())
    }
}

/// A fixed rigid body: outline in the body frame, placed at `centre`
/// rotated by `angle` (radians). Lengths in units of L.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Outline in the body frame.
    pub shape: ShapeConfig,
    /// Position of the body frame's origin.
    pub centre: V2,
    /// Rotation of the outline about `centre`, radians (default 0).
    #[serde(default)]
    pub angle: f64,
}

impl BodyConfig {
    /// The outline in the case's frame: the shape's vertices rotated by
    /// `angle` about `centre`. The scene checks of a body
    /// (`config::clearance`) see it only through this polygon, so a new
    /// shape needs nothing beyond its [`ShapeConfig::vertices`].
    pub fn outline(&self) -> Vec<glam::DVec2> {
        let rot = glam::DVec2::from_angle(self.angle);
        let c = glam::DVec2::from(self.centre);
        self.shape
            .vertices()
            .into_iter()
            .map(|v| c + rot.rotate(v))
            .collect()
    }

    /// Positive sizes, finite values, a polygon that does not cross
    /// itself; `i` is the body's index in `bodies`.
    pub(super) fn validate(&self, ctx: &Ctx, i: usize) -> Result<(), ConfigError> {
        let ok = match &self.shape {
            ShapeConfig::Square(d) => d.is_finite() && *d > 0.0,
            ShapeConfig::Rectangle(w, h) => w.is_finite() && h.is_finite() && *w > 0.0 && *h > 0.0,
            ShapeConfig::Polygon(v) => v.len() >= 3 && v.iter().flatten().all(|x| x.is_finite()),
        };
        if !ok || !self.angle.is_finite() || !self.centre.iter().all(|x| x.is_finite()) {
            return Err(ctx.bad(
                &format!("bodies[{i}]"),
                "sizes must be positive, a polygon needs ≥ 3 vertices, all values finite".into(),
            ));
        }
        if let ShapeConfig::Polygon(_) = &self.shape {
            super::clearance::check_simple_polygon(ctx, i, &self.shape.vertices())?;
        }
        Ok(())
    }
}

/// Body outline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ShapeConfig {
    /// Square of this side, centred on the body origin.
    Square(f64),
    /// Rectangle (width along x, height along y), centred.
    Rectangle(f64, f64),
    /// Closed polygon, vertices in the body frame (either orientation).
    Polygon(Vec<V2>),
}

impl ShapeConfig {
    /// Vertices in the body frame.
    pub fn vertices(&self) -> Vec<glam::DVec2> {
        let rect = |w: f64, h: f64| {
            let (a, b) = (0.5 * w, 0.5 * h);
            vec![
                glam::DVec2::new(-a, -b),
                glam::DVec2::new(a, -b),
                glam::DVec2::new(a, b),
                glam::DVec2::new(-a, b),
            ]
        };
        match self {
            ShapeConfig::Square(d) => rect(*d, *d),
            ShapeConfig::Rectangle(w, h) => rect(*w, *h),
            ShapeConfig::Polygon(v) => v.iter().map(|p| glam::DVec2::from(*p)).collect(),
        }
    }
}

/// β rule of the wall images' velocity `u_image = u_f − β (u_f − u_wall)`
/// (see `isph_boundary::image`), with `β_max` in [1, 10].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum BetaConfig {
    /// `β = max(β_max, 1 + d_image/d_fluid)`: the exact mirror `β = 2` for
    /// β_max ≤ 2 (default, `SlidesMax(1.5)`).
    SlidesMax(f64),
    /// `β = min(β_max, 1 + d_image/d_fluid)` (Morris et al. 1997, β_max = 1.5).
    MorrisMin(f64),
}

impl Default for BetaConfig {
    fn default() -> Self {
        BetaConfig::SlidesMax(1.5)
    }
}

impl BetaConfig {
    /// β_max in [1, 10].
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        match *self {
            BetaConfig::SlidesMax(b) | BetaConfig::MorrisMin(b) if !(1.0..=10.0).contains(&b) => {
                Err(ctx.bad("wall_beta", format!("beta_max {b} outside [1, 10]")))
            }
            _ => Ok(()),
        }
    }
}

/// Initial velocity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Initial {
    /// Fluid at rest.
    #[default]
    Rest,
    /// Uniform velocity (in units of U).
    Uniform(V2),
    /// Taylor–Green vortex `u = −U cos(2πx/L) sin(2πy/L)`, `v = U sin(2πx/L) cos(2πy/L)`,
    /// with the exact initial pressure.
    TaylorGreen,
    /// The inflow profile of `open` everywhere (needs `open`).
    Inflow,
}
