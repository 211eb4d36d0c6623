//! Body-force driving of periodic channels.
//!
//! * [`DrivingForce::Constant`]: a fixed acceleration `F` (per unit mass).
//! * [`DrivingForce::Relaxed`]: the relaxed driving force of the slides
//!   (equation 2), `F^{k+1} = F^k [(M₀/M_k − 1) γ + 1]`, with `M_k` the
//!   flow rate per unit depth measured after update `k`, `M₀` the target
//!   and `γ` the relaxation coefficient.
//!
//! Deviation, documented: the multiplicative update is undefined for
//! `M_k ≤ 0` (a channel starting from rest has `M_0 = 0`), so the factor
//! `(M₀/M_k − 1)γ + 1` is clamped to `[1/max_factor, max_factor]`
//! (default 1.1 per update). With the clamp, start-up grows F
//! geometrically until the flow responds; close to the target the clamp is
//! inactive and the update is exactly the slides' formula.
//!
//! Validation status: `cases/channel_rdf` — converged force against the
//! analytic `F = 12 ν M₀ / H³` and flow rate against `M₀`
//! (`cargo xtask validate --case channel_rdf`).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Errors of the driving-force models.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum DrivingError {
    #[error("relaxed driving force: {field} = {value} must be positive and finite")]
    NotPositive { field: &'static str, value: f64 },
    #[error("driving direction must be a finite non-zero vector")]
    BadDirection,
}

/// Relaxed driving force state (checkpointable).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RelaxedDrivingForce {
    /// Unit direction of the flow.
    pub direction: DVec2,
    /// Target flow rate M₀ (per unit depth).
    pub target: f64,
    /// Relaxation coefficient γ.
    pub gamma: f64,
    /// Current force magnitude F^k (acceleration).
    pub force: f64,
    /// Largest factor applied in one update (start-up guard, see module docs).
    pub max_factor: f64,
}

impl RelaxedDrivingForce {
    /// Validated controller.
    pub fn new(
        direction: DVec2,
        target: f64,
        gamma: f64,
        initial_force: f64,
    ) -> Result<Self, DrivingError> {
        let len = direction.length();
        if !(len.is_finite() && len > 0.0) {
            return Err(DrivingError::BadDirection);
        }
        for (field, value) in [
            ("flow_rate", target),
            ("gamma", gamma),
            ("initial_force", initial_force),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DrivingError::NotPositive { field, value });
            }
        }
        Ok(Self {
            direction: direction / len,
            target,
            gamma,
            force: initial_force,
            max_factor: 1.1,
        })
    }

    /// Apply one relaxation with the measured flow rate `m_k`; returns the new force.
    pub fn update(&mut self, m_k: f64) -> f64 {
        let factor = if m_k > 0.0 {
            (self.target / m_k - 1.0) * self.gamma + 1.0
        } else {
            self.max_factor
        };
        let factor = factor.clamp(1.0 / self.max_factor, self.max_factor);
        self.force *= factor;
        self.force
    }
}

/// A body force driving the flow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum DrivingForce {
    Constant(DVec2),
    Relaxed(RelaxedDrivingForce),
}

impl DrivingForce {
    /// Current acceleration.
    pub fn acceleration(&self) -> DVec2 {
        match self {
            DrivingForce::Constant(f) => *f,
            DrivingForce::Relaxed(r) => r.direction * r.force,
        }
    }

    /// Feed back the flow rate measured at the end of a step (no-op for a constant force).
    pub fn update(&mut self, flow_rate: f64) {
        if let DrivingForce::Relaxed(r) = self {
            r.update(flow_rate);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// First-order model of a channel: dM/dt = F·a − M/τ, steady M = a τ F.
    fn drive(gamma: f64, steps: usize) -> (f64, f64) {
        let (a, tau, dt) = (2.0, 0.1, 1e-3);
        let mut c = RelaxedDrivingForce::new(DVec2::X, 1.0, gamma, 1e-3).unwrap();
        let mut m = 0.0;
        for _ in 0..steps {
            m += dt * (a * c.force - m / tau);
            c.update(m);
        }
        (m, c.force)
    }

    #[test]
    fn relaxed_force_reaches_target_on_a_lag_model() {
        let (m, f) = drive(0.01, 20_000);
        // exact steady state of the model: M = 1, F = 1/(a τ) = 5; the controller converges
        // geometrically, 2e4 steps ≫ its time constant, so 1e-6 is far above the residual
        assert!((m - 1.0).abs() < 1e-6, "M = {m}");
        assert!((f - 5.0).abs() < 1e-5, "F = {f}");
    }

    #[test]
    fn start_from_rest_is_guarded() {
        let mut c = RelaxedDrivingForce::new(DVec2::X, 1.0, 0.5, 1.0).unwrap();
        assert_eq!(c.update(0.0), 1.1);
        assert!((c.update(1e-12) - 1.21).abs() < 1e-12);
        assert!((c.update(2.0) - 1.21 / 1.1).abs() < 1e-12);
        assert!(RelaxedDrivingForce::new(DVec2::X, -1.0, 0.5, 1.0).is_err());
        assert!(RelaxedDrivingForce::new(DVec2::ZERO, 1.0, 0.5, 1.0).is_err());
    }
}
