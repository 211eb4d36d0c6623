//! Scene configuration: the RON case file, `--set` overrides and validation.
//!
//! A case file is one `Case(...)` record. Unknown fields are rejected
//! (`deny_unknown_fields` everywhere), every optional block has documented
//! defaults, and [`Case::validate`] rejects unphysical values by name.
//! Parse errors carry `file:line:column`.
//!
//! Scaling: `length` L and `velocity` U are the reference scales; the
//! kinematic viscosity is `ν = U L / reynolds` and the initial particle
//! spacing `Δx = L / resolution`, so `--set reynolds=…` and
//! `--set resolution=…` sweep a case without editing it.
//!
//! The sections of a case live in their own modules (all re-exported here):
//! the scene (domain, walls, bodies, initial state) in `scene`, the driving
//! force in `driving`, open boundaries in `open`, the scheme options in
//! `kernel`, `time`, `ppe` and `shifting`, outputs in `output`, safety checks
//! in `checks` and the reference comparison in `analysis`; `clearance`
//! checks that the bodies sit clear of everything else in the scene. `overrides` holds
//! the `--set path=value` machinery and `validate` the order in which the
//! sections are checked.

use serde::{Deserialize, Serialize};
use std::path::Path;

mod analysis;
mod checks;
mod clearance;
mod driving;
mod kernel;
mod open;
mod output;
mod overrides;
mod ppe;
mod scene;
mod shifting;
mod time;
mod validate;

pub use analysis::Analysis;
pub use checks::{BodyPenetration, ChecksConfig};
pub use driving::{Driving, RelaxedConfig};
pub use kernel::KernelConfig;
pub use open::{BufferPressure, InflowConfig, OpenConfig, OutletConfig};
pub use output::{OutputConfig, AUTO_SNAPSHOT_MIN_STEPS, SNAPSHOT_FIELDS};
pub use ppe::{PpeConfig, PpeSolverConfig, ReusedFineLevelConfig};
pub use scene::{
    BetaConfig, BodyConfig, DomainConfig, Initial, OutlineError, ShapeConfig, WallConfig,
};
pub use shifting::ShiftingConfig;
pub use time::{ProjectionAt, SteadyConfig, TimeConfig, ViscousStep};

/// A 2-vector written `(x, y)` in RON.
pub type V2 = [f64; 2];

fn one() -> f64 {
    1.0
}

/// Top-level scene description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Case name (written to `summary.json`).
    pub name: String,
    /// Reynolds number `U L / ν`.
    pub reynolds: f64,
    /// Particles per reference length L (`Δx = L / resolution`).
    pub resolution: usize,
    /// End time (simulated, in the case's units).
    pub t_end: f64,
    /// Reference length L (default 1).
    #[serde(default = "one")]
    pub length: f64,
    /// Reference velocity U (default 1).
    #[serde(default = "one")]
    pub velocity: f64,
    /// Fluid density ρ₀ (default 1).
    #[serde(default = "one")]
    pub density: f64,
    /// Computational box and periodicity.
    pub domain: DomainConfig,
    /// Straight no-slip walls (image particles). Empty: no wall model is built.
    #[serde(default)]
    pub walls: Vec<WallConfig>,
    /// β rule of the image velocity (default `SlidesMax(1.5)`).
    #[serde(default)]
    pub wall_beta: BetaConfig,
    /// Solid bodies (segmented boundary algorithm, `isph_boundary::segmented`).
    /// Empty: no body model is built.
    #[serde(default)]
    pub bodies: Vec<BodyConfig>,
    /// Initial velocity field (default `Rest`).
    #[serde(default)]
    pub initial: Initial,
    /// Random displacement of the initial lattice, as a fraction of Δx
    /// (uniform in ±jitter·Δx per axis, deterministic; default 0: perfect
    /// lattice; at most 0.45).
    #[serde(default)]
    pub initial_jitter: f64,
    /// Start from another run of the same scene instead of `initial`: the
    /// newest readable checkpoint of that run's directory (or the named
    /// checkpoint file). Its velocity and pressure are interpolated onto this
    /// case's lattice (moving least squares, exact for quadratic fields) and
    /// its clock is taken over, as is its driving-force state where forcing
    /// and Reynolds number are the same. The other run may have another
    /// resolution, kernel or time step, but must have the same domain,
    /// walls, bodies and open ends: a fine run started from a developed
    /// coarse one skips the start-up transient (grid sequencing). A relative
    /// path is taken from the working directory; `case.resolved.ron` records
    /// it absolute. Default None: start from `initial`.
    #[serde(default)]
    pub initial_from: Option<String>,
    /// Inlet and outlet buffers (a channel along x between the case's two
    /// walls; `domain` is then the fluid region between the inlet and
    /// outlet lines). Default None: closed or periodic in x.
    #[serde(default)]
    pub open: Option<OpenConfig>,
    /// Body force driving the flow (default `None`; with `open`: the traction
    /// form's `F = −(1/ρ)∇p_F`, e.g. `PoiseuillePeak`).
    #[serde(default)]
    pub driving: Driving,
    /// Smoothing kernel.
    #[serde(default)]
    pub kernel: KernelConfig,
    /// Time-step control.
    #[serde(default)]
    pub time: TimeConfig,
    /// Pressure Poisson solver.
    #[serde(default)]
    pub ppe: PpeConfig,
    /// Modified particle shifting.
    #[serde(default)]
    pub shifting: ShiftingConfig,
    /// Output control.
    #[serde(default)]
    pub output: OutputConfig,
    /// Comparison with a reference solution, written to `summary.json`
    /// metrics (default `None`).
    #[serde(default)]
    pub analysis: Analysis,
    /// Safety checks (divergence detection).
    #[serde(default)]
    pub checks: ChecksConfig,
}

/// Error of loading or validating a case.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read case file {file}: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}:{line}:{col}: {msg}")]
    Syntax {
        file: String,
        line: usize,
        col: usize,
        msg: String,
    },
    #[error("--set {path}: {msg}")]
    Override { path: String, msg: String },
    #[error("{file}: invalid value of `{field}`: {msg}")]
    Invalid {
        file: String,
        field: String,
        msg: String,
    },
}

impl Case {
    /// A scene built in code: the fields a RON file must give, everything
    /// else at its default (as a RON file that names only these five):
    /// no walls, bodies or open ends, fluid at rest, Wendland C2 with
    /// h/Δx = 1.5, AMG-PCG, shifting on. Set further fields directly, then
    /// [`Case::validate`] before building the [`Simulation`](crate::Simulation).
    ///
    /// ```
    /// use isph_driver::config::{Case, DomainConfig, Initial};
    /// let unit = DomainConfig { lo: [0.0, 0.0], hi: [1.0, 1.0], periodic: (true, true) };
    /// let mut case = Case::new("vortex", unit, 100.0, 16, 0.01);
    /// case.initial = Initial::TaylorGreen;
    /// case.validate("vortex").unwrap();
    /// let mut sim = isph_driver::Simulation::new(case).unwrap();
    /// assert_eq!(sim.particles().len(), 16 * 16);
    /// let dt = sim.next_dt();
    /// sim.step(dt).unwrap();
    /// assert_eq!(sim.steps(), 1);
    /// ```
    pub fn new(
        name: &str,
        domain: DomainConfig,
        reynolds: f64,
        resolution: usize,
        t_end: f64,
    ) -> Case {
        Case {
            name: name.to_string(),
            reynolds,
            resolution,
            t_end,
            length: 1.0,
            velocity: 1.0,
            density: 1.0,
            domain,
            walls: Vec::new(),
            wall_beta: Default::default(),
            bodies: Vec::new(),
            initial: Default::default(),
            initial_jitter: 0.0,
            initial_from: None,
            open: None,
            driving: Default::default(),
            kernel: Default::default(),
            time: Default::default(),
            ppe: Default::default(),
            shifting: Default::default(),
            output: Default::default(),
            analysis: Default::default(),
            checks: Default::default(),
        }
    }

    /// Parse a case from RON text; `file` names the source in errors.
    pub fn from_ron(text: &str, file: &str) -> Result<Case, ConfigError> {
        ron::Options::default().from_str::<Case>(text).map_err(|e| {
            // quote the offending line and name its field, so type errors say where
            let src = text
                .lines()
                .nth(e.position.line.saturating_sub(1))
                .unwrap_or("")
                .trim();
            let field = src.split_once(':').map(|(f, _)| f.trim()).filter(|f| {
                !f.is_empty() && f.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            });
            let mut msg = e.code.to_string();
            if let Some(f) = field {
                msg.push_str(&format!(" in field `{f}`"));
            }
            if !src.is_empty() {
                msg.push_str(&format!(" (`{src}`)"));
            }
            ConfigError::Syntax {
                file: file.to_string(),
                line: e.position.line,
                col: e.position.col,
                msg,
            }
        })
    }

    /// Read, override and validate a case file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Case, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        let mut case = Case::from_ron(&text, &file)?;
        for o in overrides {
            case = case.with_override(o)?;
        }
        // outline files are named relative to the case file
        let dir = path.parent().unwrap_or(Path::new(""));
        for b in &mut case.bodies {
            b.shape.resolve_path(dir);
        }
        case.validate(&file)?;
        Ok(case)
    }

    /// Kinematic viscosity ν = U L / Re.
    pub fn nu(&self) -> f64 {
        self.velocity * self.length / self.reynolds
    }

    /// Initial particle spacing Δx = L / resolution.
    pub fn dx(&self) -> f64 {
        self.length / self.resolution as f64
    }

    /// Estimated steps from t = 0 to `t_end` (at the fixed Δt or the
    /// stability limit; at most `time.max_steps`).
    pub fn estimated_steps(&self) -> f64 {
        let n = self.t_end / self.time.fixed_dt.unwrap_or(self.dt_limit());
        self.time.max_steps.map_or(n, |m| n.min(m as f64))
    }

    /// Every how many steps [`OutputConfig::snapshot_frames`] writes a
    /// snapshot (None: no automatic snapshots for this case).
    pub fn auto_snapshot_every(&self) -> Option<u64> {
        let o = &self.output;
        if o.snapshot_interval.is_some() || o.snapshot_every_steps.is_some() {
            return None;
        }
        let n = self.estimated_steps();
        let frames = o.snapshot_frames?;
        (n >= AUTO_SNAPSHOT_MIN_STEPS).then(|| (n / frames as f64).ceil().max(1.0) as u64)
    }

    /// Stability limit of Δt: min(cfl h/U, viscous h²/ν).
    pub fn dt_limit(&self) -> f64 {
        let h = self.kernel.h_over_dx * self.dx();
        (self.time.cfl * h / self.velocity).min(self.time.viscous * h * h / self.nu())
    }

    /// Gap between the two walls if the case has exactly two parallel walls
    /// with normals along y (a plane channel).
    pub fn channel_height(&self) -> Option<f64> {
        if self.walls.len() != 2 {
            return None;
        }
        let (a, b) = (&self.walls[0], &self.walls[1]);
        let na = glam::DVec2::from(a.normal).normalize_or_zero();
        let nb = glam::DVec2::from(b.normal).normalize_or_zero();
        if na.perp_dot(glam::DVec2::Y).abs() > 1e-12 || (na + nb).length() > 1e-12 {
            return None;
        }
        let h = (glam::DVec2::from(b.point) - glam::DVec2::from(a.point)).dot(na);
        (h > 0.0).then_some(h)
    }
}

#[cfg(test)]
mod tests;
