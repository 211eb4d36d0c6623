//! # isph-boundary
//!
//! Solid boundary models:
//! * [`image`] — straight no-slip walls by mirror (image) particles with the
//!   β velocity treatment ([`WallImage`]);
//! * [`segmented`] — the segmented boundary algorithm with tessellation for
//!   polygonal, possibly concave, thin or moving bodies (Khorasanizade &
//!   Sousa 2015b): per-zone images, β-rule velocities of rigid bodies, body
//!   forces by pair sums and by the surface integral of the traction
//!   ([`SegmentedBoundary`]). Unit-tested, not yet validated on a
//!   flow case.
//!
//! # Example
//!
//! Images of fluid particles near a straight wall `y = 0` and near the top
//! face of a unit square body: mirrors across the wall or face, for the
//! particles within their reach only, with the β-rule velocity (β = 2 with
//! the default rule, so a wall at rest sees `−u`: no slip).
//!
//! ```rust
//! use glam::DVec2;
//! use isph_boundary::{
//!     BetaRule, BodyShape, BodyState, SegmentedBoundary, WallImage, WallStraight, NO_SEGMENT,
//! };
//! use isph_core::Domain;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let domain = Domain::new(DVec2::splat(-2.0), DVec2::splat(2.0), [false, false])?;
//! let close = |a: DVec2, b: DVec2| (a - b).length() < 1e-12;
//!
//! // straight wall through the origin, fluid above (normal +y)
//! let wall = WallImage::new(
//!     vec![WallStraight { point: DVec2::ZERO, normal: DVec2::Y, velocity: DVec2::ZERO }],
//!     BetaRule::default(),
//! )?;
//! let pos = [DVec2::new(0.3, 0.1), DVec2::new(-0.2, 0.05), DVec2::new(0.0, 1.0)];
//! let vel = [DVec2::new(1.0, 0.5); 3];
//! let im = wall.build(&pos, &[0.2; 3], &domain);
//! assert_eq!(im.parent, [0, 1]); // the particle at y = 1 is out of reach
//! assert!(close(im.pos[0], DVec2::new(0.3, -0.1)));
//! assert!(close(im.pos[1], DVec2::new(-0.2, -0.05)));
//! assert!(close(wall.velocities(&im, &pos, &vel)[0], -vel[0]));
//!
//! // unit square body centred at the origin; segment 2 is its top face
//! let square = BodyShape {
//!     vertices: vec![
//!         DVec2::new(-0.5, -0.5),
//!         DVec2::new(0.5, -0.5),
//!         DVec2::new(0.5, 0.5),
//!         DVec2::new(-0.5, 0.5),
//!     ],
//! };
//! let body =
//!     SegmentedBoundary::new(vec![(square, BodyState::default())], BetaRule::default())?;
//! let pos = [DVec2::new(0.1, 0.6), DVec2::new(1.5, 1.5)];
//! let im = body.build(&pos, &[0.25; 2], &domain)?;
//! assert_eq!(im.zone[0], 2); // the first particle belongs to the top face
//! assert_eq!(im.zone[1], NO_SEGMENT); // the second is far from the body
//! assert_eq!((im.parent.clone(), im.seg.clone()), (vec![0], vec![2])); // one image, zone 2
//! assert!(close(im.pos[0], DVec2::new(0.1, 0.4))); // mirrored across y = 0.5
//! // the pair filter: the image (source n_fluid + 0 = 2) is seen by its
//! // zone's particle only
//! assert!(im.keep(0, 2, pos[0] - im.pos[0]));
//! assert!(!im.keep(1, 2, pos[1] - im.pos[0]));
//! assert!(close(body.velocities(&im, &pos, &vel)[0], -vel[0]));
//! # Ok(())
//! # }
//! ```

pub mod image;
pub mod segmented;

pub use image::{BetaRule, Images, WallImage, WallStraight};
pub use segmented::{
    image_pairs_from_csr, validate_outline, Body, BodyForce, BodyShape, BodyState, FluidState,
    Harmonic, ImagePair, MotionError, PrescribedMotion, Reflection, Segment, SegmentedBoundary,
    SegmentedImages, ShapeError, SurfaceFluid, SurfaceGradient, SurfaceOptions, SurfacePressure,
    SurfaceSample, NO_SEGMENT,
};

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
    /// A body outline is not a valid simple polygon.
    #[error("body {body}: invalid polygon: {reason}")]
    BadPolygon { body: usize, reason: String },
    /// A body's pose or velocity is not finite.
    #[error("body {body}: position, angle, velocity and angular velocity must be finite")]
    NonFinitePose { body: usize },
    /// A body index out of range.
    #[error("body {body} does not exist ({n} bodies)")]
    UnknownBody { body: usize, n: usize },
    /// A body's box inflated by twice the reach on each side is as long as
    /// the period: it would meet its own periodic copy.
    #[error("body {body} is too long for the periodic length along axis {axis} (its box plus twice the kernel reach on each side must be shorter than the domain)")]
    BodyWiderThanPeriod { body: usize, axis: usize },
    /// Images built for other bodies than those they are carried over to.
    #[error("the images were built for other bodies (segment or body counts differ)")]
    ImagesOfOtherBodies,
    /// A fluid particle is inside a body.
    #[error("particle {index} at {pos:?} is inside body {body}")]
    BodyPenetration {
        index: usize,
        pos: glam::DVec2,
        body: usize,
    },
    /// A reach (kernel support) is negative or not finite, or the array has the wrong length.
    #[error(
        "reach of particle {index} = {reach} must be finite and non-negative (one per particle)"
    )]
    BadReach { index: usize, reach: f64 },
    /// Inconsistent input to the surface-force estimator (array lengths,
    /// spacing, smoothing lengths, images of another body set).
    #[error("surface forces: {0}")]
    BadSurfaceInput(String),
    /// The neighbour search of the surface sample points failed.
    #[error("surface forces: {0}")]
    Neighbours(#[from] isph_neighbours::NeighbourError),
}
