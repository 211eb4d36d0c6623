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

/// A rigid body: outline in the body frame, placed at `centre` rotated by
/// `angle` (radians), fixed or moved by a prescribed motion. Lengths in
/// units of L.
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
    /// Prescribed rigid motion (default: the body is fixed).
    #[serde(default)]
    pub motion: Option<MotionConfig>,
}

/// A prescribed rigid motion ([`isph_boundary::PrescribedMotion`]; times
/// and lengths in the case's units): the pivot (body frame) translates at
/// `velocity` plus harmonic `surge` (x) and `plunge` (y) displacements
/// `A sin(2πft + φ)`, the body turns about it at `rotation_rate` plus a
/// harmonic `pitch` (rad); `ramp` > 0 starts everything smoothly over that
/// time (0: impulsive start). Every field defaults to zero / none.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionConfig {
    #[serde(default)]
    pub velocity: V2,
    #[serde(default)]
    pub rotation_rate: f64,
    #[serde(default)]
    pub surge: Option<isph_boundary::Harmonic>,
    #[serde(default)]
    pub plunge: Option<isph_boundary::Harmonic>,
    #[serde(default)]
    pub pitch: Option<isph_boundary::Harmonic>,
    #[serde(default)]
    pub pivot: V2,
    #[serde(default)]
    pub ramp: f64,
}

impl MotionConfig {
    /// The motion it describes.
    pub fn motion(&self) -> isph_boundary::PrescribedMotion {
        isph_boundary::PrescribedMotion {
            velocity: self.velocity.into(),
            rotation_rate: self.rotation_rate,
            surge: self.surge,
            plunge: self.plunge,
            pitch: self.pitch,
            pivot: self.pivot.into(),
            ramp: self.ramp,
        }
    }
}

impl BodyConfig {
    /// The outline in the case's frame at particle spacing `dx`: the
    /// shape's vertices rotated by `angle` about `centre`. The scene checks
    /// of a body (`config::clearance`) see it only through this polygon, so a
    /// new shape needs nothing beyond its [`ShapeConfig::vertices`].
    ///
    /// # Errors
    /// The shape's [`OutlineError`] (bad sizes, a missing outline file, a
    /// polygon that crosses itself).
    pub fn outline(&self, dx: f64) -> Result<Vec<glam::DVec2>, OutlineError> {
        let rot = glam::DVec2::from_angle(self.angle);
        let c = glam::DVec2::from(self.centre);
        Ok(self
            .shape
            .vertices(dx)?
            .into_iter()
            .map(|v| c + rot.rotate(v))
            .collect())
    }

    /// Finite pose, a buildable simple outline at spacing `dx`; `i` is the
    /// body's index in `bodies`.
    pub(super) fn validate(&self, ctx: &Ctx, i: usize, dx: f64) -> Result<(), ConfigError> {
        if !self.centre.iter().all(|x| x.is_finite()) {
            return Err(ctx.bad(
                &format!("bodies[{i}].centre"),
                format!("{:?} must be finite", self.centre),
            ));
        }
        if !self.angle.is_finite() {
            return Err(ctx.bad(
                &format!("bodies[{i}].angle"),
                format!("{} must be finite", self.angle),
            ));
        }
        if let Some(m) = &self.motion {
            m.motion()
                .validate()
                .map_err(|e| ctx.bad(&format!("bodies[{i}].motion"), e.to_string()))?;
        }
        self.shape
            .vertices(dx)
            .map(|_| ())
            .map_err(|e| ctx.bad(&format!("bodies[{i}].shape"), e.to_string()))
    }
}

/// Body outline in the body frame (lengths in units of L). Curved outlines
/// are tessellated into segments of about the particle spacing Δx
/// ([`isph_boundary::segmented::shapes`]: `n = ⌈perimeter/Δx⌉` vertices on
/// the curve at equal arc length).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ShapeConfig {
    /// Square of this side, centred on the body origin.
    Square(f64),
    /// Rectangle (width along x, height along y), centred; a thin plate
    /// down to a thickness of 1–2 Δx (the zones keep the fluid on its two
    /// sides apart).
    Rectangle(f64, f64),
    /// Circle of this radius, centred.
    Circle(f64),
    /// Ellipse of semi-axes (a along x, b along y), centred.
    Ellipse(f64, f64),
    /// NACA four-digit aerofoil ("MPTT", chord), closed trailing edge; chord
    /// along +x with the quarter-chord point on the body origin.
    Naca4(String, f64),
    /// Closed polygon, vertices in the body frame (either orientation).
    Polygon(Vec<V2>),
    /// Closed polygon read from a CSV file of `x,y` lines (body frame,
    /// either orientation; blank lines and lines starting with `#` are
    /// skipped; a last point equal to the first is dropped). A relative
    /// path is taken from the case file's directory (from the working
    /// directory for a case built in code); `case.resolved.ron` records it
    /// absolute. The points are the vertices as given (not re-tessellated).
    Outline(String),
}

/// A body outline that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutlineError {
    /// Bad sizes, a bad NACA code, not a simple polygon.
    #[error(transparent)]
    Shape(#[from] isph_boundary::ShapeError),
    /// The outline file is missing or malformed.
    #[error("outline file {file}: {msg}")]
    File { file: String, msg: String },
}

impl ShapeConfig {
    /// The outline in the body frame, counter-clockwise, validated as a
    /// simple polygon, curved shapes tessellated at the particle spacing
    /// `dx`: the single source of a body's outline (the scene's bodies and
    /// every check of the scene use it). Reads the file of an `Outline`.
    pub fn vertices(&self, dx: f64) -> Result<Vec<glam::DVec2>, OutlineError> {
        use isph_boundary::segmented::shapes;
        let v = match self {
            ShapeConfig::Square(d) => shapes::rectangle(*d, *d)?,
            ShapeConfig::Rectangle(w, h) => shapes::rectangle(*w, *h)?,
            ShapeConfig::Circle(r) => shapes::circle(*r, dx)?,
            ShapeConfig::Ellipse(a, b) => shapes::ellipse(*a, *b, dx)?,
            ShapeConfig::Naca4(code, chord) => shapes::naca4(code, *chord, dx)?,
            ShapeConfig::Polygon(v) => v.iter().map(|p| glam::DVec2::from(*p)).collect(),
            ShapeConfig::Outline(file) => read_outline(file)?,
        };
        Ok(isph_boundary::validate_outline(&v)?)
    }

    /// Make a relative `Outline` path absolute from `dir`.
    pub(super) fn resolve_path(&mut self, dir: &std::path::Path) {
        if let ShapeConfig::Outline(file) = self {
            let p = std::path::Path::new(file.as_str());
            if p.is_relative() {
                *file = dir.join(p).display().to_string();
            }
        }
    }
}

/// The points of an outline file (see [`ShapeConfig::Outline`]).
fn read_outline(file: &str) -> Result<Vec<glam::DVec2>, OutlineError> {
    let err = |msg: String| OutlineError::File {
        file: file.to_string(),
        msg,
    };
    let text = std::fs::read_to_string(file).map_err(|e| err(format!("cannot read: {e}")))?;
    let mut v = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let parts: Vec<&str> = l.split(',').map(str::trim).collect();
        let num = |s: &str| s.parse::<f64>().ok().filter(|x| x.is_finite());
        match parts.as_slice() {
            [x, y] => match (num(x), num(y)) {
                (Some(x), Some(y)) => v.push(glam::DVec2::new(x, y)),
                _ => {
                    return Err(err(format!(
                        "line {}: `{l}` is not two finite numbers `x,y`",
                        k + 1
                    )))
                }
            },
            _ => {
                return Err(err(format!(
                    "line {}: `{l}` is not two comma-separated values `x,y`",
                    k + 1
                )))
            }
        }
    }
    if v.len() > 1 && v.first() == v.last() {
        v.pop();
    }
    if v.len() < 3 {
        return Err(err(format!("{} points, need at least 3", v.len())));
    }
    Ok(v)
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
