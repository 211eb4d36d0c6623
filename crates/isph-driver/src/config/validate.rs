//! [`Case::validate`]: the sections' checks in a fixed order (the first
//! failing check names the field), and the checks of the case's top-level
//! scalars and initial state.

use super::{Case, ConfigError, Initial};

/// What a section's check needs to report an error: the case file's name.
pub(super) struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    /// The error "invalid value of `field`: msg".
    pub(super) fn bad(&self, field: &str, msg: String) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.into(),
            field: field.into(),
            msg,
        }
    }

    /// `v` must be positive and finite.
    pub(super) fn positive(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.bad(field, format!("{v} must be positive and finite")))
        }
    }
}

impl Case {
    /// Reject unphysical or inconsistent values, naming the field.
    ///
    /// The checks run in a fixed order and the first failure is returned:
    /// scales, domain, kernel, walls, bodies, the bodies' clearance
    /// (`clearance`), initial state, open boundaries,
    /// time step, PPE, shifting, output, safety checks, driving, analysis.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let ctx = Ctx { file };
        self.validate_scales(&ctx)?;
        let size = self.domain.validate(&ctx)?;
        self.validate_particle_count(&ctx, size)?;
        self.kernel.validate(&ctx)?;
        let support = self.kernel.support(self.dx());
        self.domain.validate_extent(&ctx, size, support)?;
        for (i, w) in self.walls.iter().enumerate() {
            w.validate(&ctx, i)?;
        }
        for (i, b) in self.bodies.iter().enumerate() {
            b.validate(&ctx, i, self.dx())?;
        }
        self.validate_clearance(&ctx, support)?;
        self.wall_beta.validate(&ctx)?;
        self.validate_initial(&ctx)?;
        if let Some(o) = &self.open {
            o.validate(&ctx, self)?;
        }
        self.time.validate(&ctx, self.dt_limit())?;
        self.ppe.validate_solver(&ctx)?;
        // (between the PPE's solver and preconditioner checks, where it has
        // always been: a case with errors in both reports the same one)
        self.time.validate_viscous_step(&ctx)?;
        self.ppe.validate_preconditioner(&ctx)?;
        self.shifting.validate(&ctx)?;
        self.output.validate(&ctx)?;
        self.checks.validate(&ctx)?;
        self.driving.validate(&ctx, self)?;
        self.analysis.validate(&ctx, self)
    }

    /// Reynolds number, end time, reference scales, resolution.
    fn validate_scales(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        ctx.positive("reynolds", self.reynolds)?;
        ctx.positive("t_end", self.t_end)?;
        ctx.positive("length", self.length)?;
        ctx.positive("velocity", self.velocity)?;
        ctx.positive("density", self.density)?;
        if let Some(st) = &self.time.steady {
            if st.min_time >= self.t_end {
                return Err(ctx.bad(
                    "time.steady.min_time",
                    format!(
                        "{} is not before t_end = {}: the steady-state test would never run",
                        st.min_time, self.t_end
                    ),
                ));
            }
        }
        if self.resolution < 4 {
            return Err(ctx.bad(
                "resolution",
                format!(
                    "{} particles per length is too coarse (minimum 4)",
                    self.resolution
                ),
            ));
        }
        Ok(())
    }

    /// The lattice of a domain of `size` at this resolution must fit the build.
    fn validate_particle_count(&self, ctx: &Ctx, size: [f64; 2]) -> Result<(), ConfigError> {
        let dx = self.dx();
        let cells = size[0] / dx * size[1] / dx;
        if cells > 2.0e7 {
            return Err(ctx.bad(
                "resolution",
                format!(
                    "{} gives ~{cells:.2e} particles, above the 2e7 this build supports",
                    self.resolution
                ),
            ));
        }
        Ok(())
    }

    /// `initial_jitter`, `initial` and `initial_from`.
    fn validate_initial(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if !(self.initial_jitter.is_finite() && (0.0..=0.45).contains(&self.initial_jitter)) {
            return Err(ctx.bad(
                "initial_jitter",
                format!(
                    "{} outside [0, 0.45] (a fraction of Δx; larger would put particles into the walls)",
                    self.initial_jitter
                ),
            ));
        }
        if self.initial == Initial::Inflow && self.open.is_none() {
            return Err(ctx.bad("initial", "Inflow needs `open` buffers".into()));
        }
        if let Some(from) = &self.initial_from {
            if from.trim().is_empty() {
                return Err(ctx.bad(
                    "initial_from",
                    "an empty path: name a run directory or a checkpoint file".into(),
                ));
            }
        }
        Ok(())
    }
}
