//! The pressure Poisson equation: solver, source terms, projections per step.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// PPE solver selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PpeSolverConfig {
    /// Sparse direct factorisation (small cases, reference solutions).
    Cholesky,
    /// Conjugate gradients, Jacobi preconditioner.
    PcgJacobi,
    /// Conjugate gradients, incomplete Cholesky IC(0) preconditioner.
    PcgIc0,
    /// Conjugate gradients, algebraic multigrid preconditioner (default).
    PcgAmg,
}

/// What a reused AMG hierarchy smooths its finest level with
/// (`isph_ppe::ReusedFineLevel`; see `docs/performance.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ReusedFineLevelConfig {
    /// The matrix the hierarchy was built from (default).
    #[default]
    Stored,
    /// The matrix being solved: only the coarse correction then ages.
    Current,
}

/// PPE parameters. `solver`, `rtol`, `max_iter` and
/// `reuse_preconditioner` are required in a `ppe` block; without one the
/// defaults below apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpeConfig {
    /// Linear solver (default `PcgAmg`).
    pub solver: PpeSolverConfig,
    /// Relative residual tolerance of the iterative solvers, in (0, 1)
    /// (default 1e-8).
    pub rtol: f64,
    /// Iteration limit of the iterative solvers, at least 1 (default 500).
    pub max_iter: usize,
    /// Rebuild the preconditioner at most every k steps, at least 1
    /// (default 1: every step).
    pub reuse_preconditioner: usize,
    /// The finest level of a reused AMG hierarchy (`PcgAmg` with
    /// `reuse_preconditioner` > 1; default `Stored`).
    #[serde(default)]
    pub reused_fine_level: ReusedFineLevelConfig,
    /// Relaxation γ of a density-invariance term added to the PPE source,
    /// `−γ (1 − Σ_b V_b W_ab / S₀)/Δt²` with `S₀` the kernel sum of the
    /// initial lattice (Asai et al. 2012, doi:10.1155/2012/139583): a void
    /// becomes a pressure sink. In [0, 1]; default 0: the divergence-free
    /// source alone.
    #[serde(default)]
    pub density_relaxation: f64,
    /// The same term given as a relaxation time τ (in the case's units of
    /// length/velocity) instead of a per-step fraction: each step uses
    /// `γ = min(Δt/τ, 1)`, so the density relaxes at the rate 1/τ whatever
    /// the time step (a fixed γ relaxes at γ/Δt, which a time-step study
    /// changes with the step). Default None: γ is `density_relaxation`; the
    /// two are exclusive.
    #[serde(default)]
    pub density_relaxation_time: Option<f64>,
    /// Projections per step, 1..=16 (default 1). Each further pass projects
    /// `uⁿ⁺¹` again at the same geometry with the same matrix and adds its
    /// pressure increment: the projection is approximate, and `k` passes at
    /// Δt act about as one pass at Δt/k, for less than the cost of k times
    /// the steps (and with the same instability when the passes per unit
    /// time are too many). The step's PPE iteration count is the sum over
    /// the passes. See
    /// `docs/projection-and-ppe.md#more-projections-per-step-ppepasses`.
    #[serde(default = "one_pass")]
    pub passes: u32,
}

fn one_pass() -> u32 {
    1
}

impl PpeConfig {
    /// The per-step relaxation γ for a step of length `dt`.
    pub fn relaxation_for_step(&self, dt: f64) -> f64 {
        match self.density_relaxation_time {
            Some(tau) => (dt / tau).min(1.0),
            None => self.density_relaxation,
        }
    }

    /// Iteration limit, tolerance, density relaxation, passes.
    pub(super) fn validate_solver(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if self.max_iter == 0 {
            return Err(ctx.bad("ppe.max_iter", "must be at least 1".into()));
        }
        if !(self.rtol.is_finite() && self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(ctx.bad("ppe.rtol", format!("{} outside (0, 1)", self.rtol)));
        }
        if !(self.density_relaxation.is_finite() && (0.0..=1.0).contains(&self.density_relaxation))
        {
            return Err(ctx.bad(
                "ppe.density_relaxation",
                format!("{} outside [0, 1]", self.density_relaxation),
            ));
        }
        if let Some(tau) = self.density_relaxation_time {
            if !(tau.is_finite() && tau > 0.0) {
                return Err(ctx.bad(
                    "ppe.density_relaxation_time",
                    format!("{tau} must be a positive time"),
                ));
            }
            if self.density_relaxation > 0.0 {
                return Err(ctx.bad(
                    "ppe.density_relaxation_time",
                    "give either density_relaxation (per step) or density_relaxation_time, not both"
                        .into(),
                ));
            }
        }
        if !(1..=16).contains(&self.passes) {
            return Err(ctx.bad(
                "ppe.passes",
                format!("{} outside 1..=16 (projections per step)", self.passes),
            ));
        }
        Ok(())
    }

    /// `reuse_preconditioner` at least 1.
    pub(super) fn validate_preconditioner(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if self.reuse_preconditioner == 0 {
            return Err(ctx.bad("ppe.reuse_preconditioner", "must be at least 1".into()));
        }
        Ok(())
    }
}

impl Default for PpeConfig {
    fn default() -> Self {
        Self {
            solver: PpeSolverConfig::PcgAmg,
            rtol: 1e-8,
            max_iter: 500,
            reuse_preconditioner: 1,
            reused_fine_level: ReusedFineLevelConfig::Stored,
            density_relaxation: 0.0,
            density_relaxation_time: None,
            passes: 1,
        }
    }
}
