//! # isph-boundary
//!
//! Solid boundary models. Implemented: [`image`] — straight no-slip walls
//! by mirror (image) particles with the β velocity treatment
//! ([`WallImage`]). The segmented boundary algorithm and tessellation for
//! curved and moving bodies (Khorasanizade & Sousa 2015b) are later work
//! and live in their own modules when they land.

pub mod image;

pub use image::{BetaRule, Images, WallImage, WallStraight};

/// Errors of the boundary models.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum BoundaryError {
    /// A wall's normal is zero or not finite.
    #[error("wall {index}: normal {normal:?} must be finite and non-zero")]
    BadNormal { index: usize, normal: glam::DVec2 },
    /// A wall point or velocity is not finite.
    #[error("wall {index}: point and velocity must be finite")]
    NonFinite { index: usize },
    /// β_max outside the meaningful range.
    #[error("beta_max = {0} must lie in [1, 10]")]
    BadBeta(f64),
    /// A fluid particle is on the solid side of a wall.
    #[error("particle {index} at {pos:?} is {depth:.3e} behind wall {wall} (crossed the wall)")]
    Penetration {
        index: usize,
        pos: glam::DVec2,
        wall: usize,
        depth: f64,
    },
}
