//! Prescribed rigid-body motion: the pose and velocity of a body as closed
//! functions of time.
//!
//! A motion moves a **pivot** `p` (a point fixed in the body, given in the
//! body frame) and turns the body about it:
//!
//! ```text
//! x_p(t) = x_p(0⁻) + V R(t) + e_x r(t) X(t) + e_y r(t) Y(t)
//! θ(t)   = θ₀ + Ω R(t) + r(t) Θ(t)
//! ```
//!
//! with `x_p(0⁻) = x_c⁰ + R(θ₀) p` the pivot of the body as placed, `V` a
//! constant translation velocity, `Ω` a constant rotation rate, `X`, `Y`,
//! `Θ` harmonic surge, plunge and pitch `A sin(2πft + φ)` and the start
//! factor `r(t)`: `1` for an impulsive start (`ramp = 0`), otherwise
//! `r = (1 − cos(πt/T))/2` for `t < T` and `1` after, with `R(t) = ∫₀ᵗ r`
//! (`= t` impulsively). The body-frame origin follows as
//! `x_c = x_p − R(θ) p`, its velocity `v_c = ẋ_p − θ̇ (R(θ) p)^⊥` and the
//! velocity of any material point `x` as `v_c + θ̇ (x − x_c)^⊥`
//! ([`BodyState::velocity_at`]): the rigid-body velocity the β rule gives
//! the images. Every quantity is evaluated in closed form at the time
//! asked, so poses at the predicted midpoint and end of a step, and after a
//! restart, are those of an uninterrupted run bit for bit.
//!
//! For the plunging aerofoil of Khorasanizade & Sousa (2016),
//! doi:10.1016/j.cpc.2015.10.025: `Y = h c sin(2πft)`, reduced frequency
//! `k = 2πfc/U`. Validation status: the closed forms are tested against
//! finite differences (below); the flows are validated by the cases that
//! use them (`cases/towed_cylinder`).

use super::BodyState;
use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// `A sin(2πft + φ)`: amplitude `A`, frequency `f` (cycles per unit time),
/// phase `φ` (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    pub amplitude: f64,
    pub frequency: f64,
    #[serde(default)]
    pub phase: f64,
}

impl Harmonic {
    /// Value, rate and second rate at `t`.
    fn at(&self, t: f64) -> (f64, f64, f64) {
        let w = 2.0 * PI * self.frequency;
        let (s, c) = (w * t + self.phase).sin_cos();
        let a = self.amplitude;
        (a * s, a * w * c, -a * w * w * s)
    }
    fn is_finite(&self) -> bool {
        self.amplitude.is_finite() && self.frequency.is_finite() && self.phase.is_finite()
    }
}

/// A prescribed rigid motion (see the module docs). The default is at rest.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PrescribedMotion {
    /// Constant translation velocity `V` of the pivot (after the ramp).
    pub velocity: DVec2,
    /// Constant rotation rate `Ω` (rad per unit time, counter-clockwise).
    pub rotation_rate: f64,
    /// Harmonic displacement of the pivot along x.
    pub surge: Option<Harmonic>,
    /// Harmonic displacement of the pivot along y.
    pub plunge: Option<Harmonic>,
    /// Harmonic angle about the pivot (rad).
    pub pitch: Option<Harmonic>,
    /// The pivot in the body frame.
    pub pivot: DVec2,
    /// Duration `T` of the smooth start (0: impulsive).
    pub ramp: f64,
}

/// Why a [`PrescribedMotion`] cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    #[error("`{field}` must be finite")]
    NonFinite { field: &'static str },
    #[error("`ramp` must be ≥ 0, got {0}")]
    NegativeRamp(f64),
    #[error("`{field}.frequency` must be > 0, got {value}")]
    Frequency { field: &'static str, value: f64 },
}

impl PrescribedMotion {
    /// Finite entries, a non-negative ramp and positive frequencies.
    pub fn validate(&self) -> Result<(), MotionError> {
        let finite = [
            ("velocity", self.velocity.is_finite()),
            ("rotation_rate", self.rotation_rate.is_finite()),
            ("pivot", self.pivot.is_finite()),
            ("ramp", self.ramp.is_finite()),
        ];
        for (field, ok) in finite {
            if !ok {
                return Err(MotionError::NonFinite { field });
            }
        }
        if self.ramp < 0.0 {
            return Err(MotionError::NegativeRamp(self.ramp));
        }
        for (field, h) in [
            ("surge", self.surge),
            ("plunge", self.plunge),
            ("pitch", self.pitch),
        ] {
            let Some(h) = h else { continue };
            if !h.is_finite() {
                return Err(MotionError::NonFinite { field });
            }
            if h.frequency <= 0.0 {
                return Err(MotionError::Frequency {
                    field,
                    value: h.frequency,
                });
            }
        }
        Ok(())
    }

    /// Whether the body never moves.
    pub fn is_rest(&self) -> bool {
        self.velocity == DVec2::ZERO
            && self.rotation_rate == 0.0
            && [self.surge, self.plunge, self.pitch]
                .iter()
                .all(|h| h.is_none_or(|h| h.amplitude == 0.0))
    }

    /// Start factor `r`, its rates `ṙ`, `r̈` and its integral `R` at `t ≥ 0`.
    fn start(&self, t: f64) -> (f64, f64, f64, f64) {
        let tr = self.ramp;
        if t >= tr {
            (1.0, 0.0, 0.0, t - 0.5 * tr)
        } else {
            let a = PI * t / tr;
            let (s, c) = a.sin_cos();
            let k = PI / tr;
            (
                0.5 * (1.0 - c),
                0.5 * k * s,
                0.5 * k * k * c,
                0.5 * t - 0.5 * tr / PI * s,
            )
        }
    }

    /// The pose and velocity at time `t ≥ 0` of a body placed at `placed`
    /// (its pose at `t = 0` with the harmonic terms left out; velocities
    /// in `placed` are ignored).
    pub fn state(&self, placed: &BodyState, t: f64) -> BodyState {
        let t = t.max(0.0);
        let (r, dr, ddr, int_r) = self.start(t);
        // r·h and its first two rates
        let harmonic = |h: Option<Harmonic>| -> (f64, f64, f64) {
            h.map_or((0.0, 0.0, 0.0), |h| {
                let (v, dv, ddv) = h.at(t);
                (r * v, dr * v + r * dv, ddr * v + 2.0 * dr * dv + r * ddv)
            })
        };
        let (sx, dsx, ddsx) = harmonic(self.surge);
        let (sy, dsy, ddsy) = harmonic(self.plunge);
        let (th, dth, ddth) = harmonic(self.pitch);
        let rot0 = DVec2::from_angle(placed.angle);
        let pivot0 = placed.centre + rot0.rotate(self.pivot);
        let pivot = pivot0 + self.velocity * int_r + DVec2::new(sx, sy);
        let pivot_vel = self.velocity * r + DVec2::new(dsx, dsy);
        let pivot_acc = self.velocity * dr + DVec2::new(ddsx, ddsy);
        let angle = placed.angle + self.rotation_rate * int_r + th;
        let omega = self.rotation_rate * r + dth;
        let alpha = self.rotation_rate * dr + ddth;
        let arm = DVec2::from_angle(angle).rotate(self.pivot);
        BodyState {
            centre: pivot - arm,
            angle,
            velocity: pivot_vel - omega * arm.perp(),
            omega,
            // d/dt (ω arm⊥) = α arm⊥ − ω² arm
            acceleration: pivot_acc - alpha * arm.perp() + omega * omega * arm,
            alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plunge_pitch() -> PrescribedMotion {
        PrescribedMotion {
            velocity: DVec2::new(-1.0, 0.25),
            rotation_rate: 0.3,
            surge: Some(Harmonic {
                amplitude: 0.05,
                frequency: 0.7,
                phase: 0.4,
            }),
            plunge: Some(Harmonic {
                amplitude: 0.12,
                frequency: 1.9,
                phase: 0.0,
            }),
            pitch: Some(Harmonic {
                amplitude: 0.2,
                frequency: 1.9,
                phase: 1.1,
            }),
            pivot: DVec2::new(0.25, -0.1),
            ramp: 0.5,
        }
    }

    /// The velocities are the time derivatives of the pose: central
    /// differences of step 1e-5 agree to their truncation error O(δ²·|x'''|)
    /// plus round-off 1e-16/δ: 1e-8 bounds both with margin. The same for
    /// the accelerations as rates of the velocities (1e-6: velocities carry
    /// the round-off of rates of O(10)).
    #[test]
    fn velocities_are_the_derivatives_of_the_pose() {
        let m = plunge_pitch();
        let placed = BodyState {
            centre: DVec2::new(2.0, 1.0),
            angle: 0.3,
            ..BodyState::default()
        };
        let d = 1e-5;
        for &t in &[0.1, 0.3, 0.49, 0.8, 2.7] {
            let (a, b, s) = (
                m.state(&placed, t - d),
                m.state(&placed, t + d),
                m.state(&placed, t),
            );
            let v = (b.centre - a.centre) / (2.0 * d);
            let w = (b.angle - a.angle) / (2.0 * d);
            assert!(
                (v - s.velocity).length() < 1e-8,
                "t {t}: {v} vs {}",
                s.velocity
            );
            assert!((w - s.omega).abs() < 1e-8, "t {t}: {w} vs {}", s.omega);
            let acc = (b.velocity - a.velocity) / (2.0 * d);
            let al = (b.omega - a.omega) / (2.0 * d);
            assert!(
                (acc - s.acceleration).length() < 1e-6,
                "t {t}: {acc} vs {}",
                s.acceleration
            );
            assert!((al - s.alpha).abs() < 1e-6, "t {t}: {al} vs {}", s.alpha);
            // a material point moves with velocity_at
            let xi = DVec2::new(-0.3, 0.45);
            let at = |st: &BodyState| st.centre + DVec2::from_angle(st.angle).rotate(xi);
            let vx = (at(&b) - at(&a)) / (2.0 * d);
            assert!((vx - s.velocity_at(at(&s))).length() < 1e-8);
            let ax = (b.velocity_at(at(&b)) - a.velocity_at(at(&a))) / (2.0 * d);
            assert!((ax - s.acceleration_at(at(&s))).length() < 1e-6);
        }
    }

    /// The pivot moves only by the translation and the harmonics: the
    /// rotation about it leaves it in place (exact to round-off).
    #[test]
    fn the_pivot_is_fixed_by_the_rotation() {
        let m = PrescribedMotion {
            pitch: Some(Harmonic {
                amplitude: 0.5,
                frequency: 1.0,
                phase: 0.0,
            }),
            pivot: DVec2::new(0.25, 0.0),
            ..PrescribedMotion::default()
        };
        let placed = BodyState::at(DVec2::new(1.0, 2.0));
        for &t in &[0.0, 0.13, 0.6] {
            let s = m.state(&placed, t);
            let p = s.centre + DVec2::from_angle(s.angle).rotate(m.pivot);
            assert!((p - DVec2::new(1.25, 2.0)).length() < 1e-15);
            assert!(s.velocity_at(p).length() < 1e-15);
        }
    }

    /// Impulsive start: the velocity is V from t = 0 on and the
    /// displacement V t exactly; the smooth start ends at the ramp time with
    /// displacement V(t − T/2) and continuous velocity.
    #[test]
    fn starts() {
        let placed = BodyState::at(DVec2::ZERO);
        let v = DVec2::new(1.5, 0.0);
        let imp = PrescribedMotion {
            velocity: v,
            ..PrescribedMotion::default()
        };
        let s = imp.state(&placed, 0.0);
        assert_eq!((s.centre, s.velocity), (DVec2::ZERO, v));
        assert_eq!(imp.state(&placed, 2.0).centre, DVec2::new(3.0, 0.0));
        let ramp = PrescribedMotion { ramp: 1.0, ..imp };
        assert_eq!(ramp.state(&placed, 0.0).velocity, DVec2::ZERO);
        // at t = T: r = 1 from both sides, R = T/2 (round-off of cos π)
        let below = ramp.state(&placed, 1.0 - 1e-12);
        assert!((below.velocity - v).length() < 1e-9);
        assert!((ramp.state(&placed, 3.0).centre - DVec2::new(3.75, 0.0)).length() < 1e-15);
    }

    #[test]
    fn bad_motions_are_named() {
        let bad = |m: PrescribedMotion| m.validate().unwrap_err().to_string();
        let base = PrescribedMotion::default();
        assert!(base.validate().is_ok() && base.is_rest());
        assert_eq!(
            bad(PrescribedMotion { ramp: -1.0, ..base }),
            "`ramp` must be ≥ 0, got -1"
        );
        assert_eq!(
            bad(PrescribedMotion {
                plunge: Some(Harmonic {
                    amplitude: 0.1,
                    frequency: 0.0,
                    phase: 0.0
                }),
                ..base
            }),
            "`plunge.frequency` must be > 0, got 0"
        );
        assert_eq!(
            bad(PrescribedMotion {
                velocity: DVec2::new(f64::NAN, 0.0),
                ..base
            }),
            "`velocity` must be finite"
        );
        assert!(!plunge_pitch().is_rest());
    }
}
