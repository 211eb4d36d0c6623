//! # isph-core
//!
//! Shared foundations of the isph workspace:
//!
//! * [`Particles`]: structure-of-arrays particle storage with per-particle
//!   mass, smoothing length, density, a [`ParticleKind`] and a stable id, so
//!   that later modules can add (inlet), remove (outlet) and split
//!   (adaptivity) particles cheaply;
//! * [`Domain`]: the axis-aligned computational box with optional periodicity
//!   per axis (minimum-image displacements, wrapping);
//! * [`CoreError`]: typed errors.
//!
//! All arithmetic is `f64`; vectors are [`glam::DVec2`].

pub use glam::DVec2;

mod domain;
mod particles;

pub use domain::Domain;
pub use particles::{ParticleInit, ParticleKind, Particles};

/// Errors raised by the core data structures.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CoreError {
    /// The domain box is empty or not finite.
    #[error("invalid domain: lower corner {lo:?} must be strictly below upper corner {hi:?} (both finite)")]
    InvalidDomain { lo: DVec2, hi: DVec2 },
    /// Column lengths of a particle set disagree.
    #[error("particle arrays have inconsistent lengths ({0})")]
    InconsistentLengths(String),
    /// A permutation is not a permutation of 0..n.
    #[error("invalid permutation: {0}")]
    InvalidPermutation(String),
}
