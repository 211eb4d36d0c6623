//! # isph-open
//!
//! Open and periodic channels (Khorasanizade & Sousa 2015a, IJNMF,
//! doi:10.1002/fld.4074).
//!
//! * [`driving`] — the constant driving force and the relaxed driving force
//!   (RDF) that steers a periodic channel to a target flow rate; the
//!   constant force is also the traction form's `F = −(1/ρ)∇p_F`.
//! * [`buffers`] — inlet and outlet buffers of a channel along x: particle
//!   creation and deletion, prescribed (ramped) inflow, Orlanski and frozen
//!   outlet velocities, links to the closest fluid layer for the pressure.
//!
//! The crate works on particle sets and positions only; the driver owns
//! the neighbour search and the PPE.
//!
//! # Example
//!
//! A channel `0 ≤ y ≤ 1` with a ramped parabolic inflow: the prescribed
//! velocity, and one step of the inlet buffer in which the fast rows near
//! the centreline hand a particle to the fluid and get a new one upstream.
//!
//! ```rust
//! use glam::DVec2;
//! use isph_core::{ParticleInit, ParticleKind, Particles};
//! use isph_open::{
//!     InflowProfile, OpenChannel, OpenChannelParams, OutletVelocity, TransferTotals,
//! };
//!
//! let dx = 0.1;
//! let channel = OpenChannel::new(OpenChannelParams {
//!     x_in: 0.0,
//!     x_out: 4.0,
//!     layers: 2,
//!     dx,
//!     inflow: InflowProfile::Parabolic { u_max: 1.5, y_lo: 0.0, y_hi: 1.0 },
//!     ramp_time: 2.0,
//!     outlet: OutletVelocity::Frozen,
//!     flux_correction: false,
//! })
//! .unwrap();
//! // U(y) = 4 u_max y (1 − y) after the ramp, half of it halfway through
//! assert_eq!(channel.inflow_velocity(0.5, 3.0), DVec2::new(1.5, 0.0));
//! assert_eq!(channel.inflow_velocity(0.0, 3.0), DVec2::ZERO);
//! // r(T/2) = (1 − cos π/2)/2: cos π/2 rounds to 6e-17
//! assert!((channel.inflow_velocity(0.5, 1.0).x - 0.75).abs() < 1e-15);
//!
//! // ten lattice rows, two buffer layers at each end
//! let rows: Vec<f64> = (0..10).map(|j| (j as f64 + 0.5) * dx).collect();
//! let template = ParticleInit {
//!     kind: ParticleKind::Fluid,
//!     pos: DVec2::ZERO,
//!     vel: DVec2::ZERO,
//!     p: 0.0,
//!     m: dx * dx,
//!     h: 1.5 * dx,
//!     rho: 1.0,
//! };
//! let mut buffers = channel.initial_buffers(&rows, template, 2.0, |_| DVec2::new(0.5, 0.0), 0);
//! assert_eq!(buffers.len(), 40);
//! assert_eq!(buffers.count(ParticleKind::InletBuffer), 20);
//!
//! // one step of 0.05: the first inlet particle of a row (at x = −Δx/2)
//! // crosses x = 0 where U(y) Δt ≥ Δx/2, i.e. y (1 − y) ≥ 1/6: the six rows
//! // y = 0.25 … 0.75
//! let mut fluid = Particles::new();
//! let mut totals = TransferTotals::default();
//! channel.move_buffers(0.05, 2.0, &mut buffers);
//! channel.transfer(2.05, &mut fluid, &mut buffers, &mut totals);
//! assert_eq!((totals.entered, totals.created), (6, 6));
//! assert_eq!(fluid.len(), 6);
//! assert!(fluid.kind.iter().all(|&k| k == ParticleKind::Fluid));
//! assert_eq!(buffers.len(), 40); // every row keeps its two inlet particles
//! assert_eq!(buffers.next_id(), 46); // the new particles got fresh ids
//! ```
//!
//! The relaxed driving force of a periodic channel raises the force while
//! the flow rate is below the target, by at most 10 % per update:
//!
//! ```rust
//! use glam::DVec2;
//! use isph_open::RelaxedDrivingForce;
//!
//! let mut rdf = RelaxedDrivingForce::new(DVec2::X, 1.0, 0.5, 2.0).unwrap();
//! // (M₀/M − 1) γ + 1 = 1.125 at M = 0.8, clamped to 1.1
//! assert_eq!(rdf.update(0.8), 2.0 * 1.1);
//! // (1/0.95 − 1) · 0.5 + 1 = 1.0263…: the slides' update, unclamped
//! let f = rdf.update(0.95);
//! // one rounding per operation of the update
//! assert!((f - 2.2 * (0.5 / 0.95 + 0.5)).abs() < 1e-14, "{f}");
//! // at the target the force stays
//! assert_eq!(rdf.update(1.0), f);
//! ```

pub mod buffers;
pub mod driving;

pub use buffers::{
    InflowProfile, OpenChannel, OpenChannelParams, OpenError, OutletVelocity, TransferTotals,
};

pub use driving::{DrivingError, DrivingForce, RelaxedDrivingForce};
