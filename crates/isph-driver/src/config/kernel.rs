//! The smoothing kernel and the operators built on it.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// Kernel selection. `kind`, `h_over_dx` and `eta2` are required in a
/// `kernel` block; without one the defaults below apply.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KernelConfig {
    /// Kernel function: `WendlandC2` (default), `CubicSpline` or
    /// `QuinticSpline`.
    pub kind: isph_kernels::KernelChoice,
    /// Smoothing length over the initial particle spacing, h/Δx, in
    /// [0.5, 4] (default 1.5).
    pub h_over_dx: f64,
    /// η²/h² regularisation of the second-derivative operators, in [0, 0.1]
    /// (default `isph_operators::ETA2_DEFAULT`, 10⁻⁴).
    pub eta2: f64,
    /// Kernel-gradient correction (Bonet & Lok 1999) of the pressure gradient
    /// and of the shifting Taylor correction (default false).
    #[serde(default)]
    pub gradient_correction: bool,
    /// Discretisation of the viscous term: `Morris` (default; conserves
    /// momentum pair by pair) or `MorrisCorrected` (first-order consistent on
    /// disordered particles).
    #[serde(default)]
    pub viscous: isph_operators::ViscousOperator,
}

impl Default for KernelConfig {
    fn default() -> Self {
        Self {
            kind: isph_kernels::KernelChoice::WendlandC2,
            h_over_dx: 1.5,
            eta2: isph_operators::ETA2_DEFAULT,
            gradient_correction: false,
            viscous: isph_operators::ViscousOperator::Morris,
        }
    }
}

impl KernelConfig {
    /// `h_over_dx` in [0.5, 4], `eta2` in [0, 0.1].
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if !(self.h_over_dx.is_finite() && (0.5..=4.0).contains(&self.h_over_dx)) {
            return Err(ctx.bad(
                "kernel.h_over_dx",
                format!("{} outside [0.5, 4]", self.h_over_dx),
            ));
        }
        if !(self.eta2.is_finite() && (0.0..=0.1).contains(&self.eta2)) {
            return Err(ctx.bad("kernel.eta2", format!("{} outside [0, 0.1]", self.eta2)));
        }
        Ok(())
    }

    /// Kernel support radius at the initial spacing `dx`.
    pub(super) fn support(&self, dx: f64) -> f64 {
        isph_kernels::Kernel::support(&self.kind, self.h_over_dx * dx)
    }
}
