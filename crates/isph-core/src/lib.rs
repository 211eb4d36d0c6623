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
//! * [`solve_dense`]: small dense systems (least-squares fits);
//! * [`CoreError`]: typed errors.
//!
//! All arithmetic is `f64`; vectors are [`glam::DVec2`].
//!
//! # Example
//!
//! A box periodic along x: positions wrap, displacements take the nearest
//! image; particles keep their ids through removal and reordering.
//!
//! ```rust
//! use isph_core::{DVec2, Domain, ParticleInit, ParticleKind, Particles};
//!
//! let domain = Domain::new(DVec2::ZERO, DVec2::new(2.0, 1.0), [true, false]).unwrap();
//! // a particle that left through x = 2 comes back at x = 0.25; y is not wrapped
//! assert_eq!(domain.wrap(DVec2::new(2.25, 1.5)), DVec2::new(0.25, 1.5));
//! // r_a − r_b for r_a = (0.1, 0.5), r_b = (1.9, 0.5): the image through x = 0
//! let d = domain.min_image(DVec2::new(0.1, 0.5) - DVec2::new(1.9, 0.5));
//! // 0.1 − 1.9 + 2 rounds in the last bits
//! assert!((d - DVec2::new(0.2, 0.0)).length() < 1e-15, "{d}");
//!
//! let mut ps = Particles::new();
//! for i in 0..3 {
//!     ps.push(ParticleInit {
//!         kind: ParticleKind::Fluid,
//!         pos: DVec2::new(0.5 * i as f64, 0.5),
//!         vel: DVec2::ZERO,
//!         p: 0.0,
//!         m: 0.01,
//!         h: 0.15,
//!         rho: 1.0,
//!     });
//! }
//! assert_eq!((ps.len(), ps.id.clone()), (3, vec![0, 1, 2]));
//! // the digest does not depend on the storage order …
//! let digest = ps.digest();
//! ps.permute(&[2, 0, 1]).unwrap();
//! assert_eq!(ps.id, [2, 0, 1]);
//! assert_eq!(ps.digest(), digest);
//! // … but on every value
//! ps.vel[0].x = 1e-300;
//! assert_ne!(ps.digest(), digest);
//! // removal keeps the order of the rest; ids are never reused
//! ps.retain_mask(&[true, false, true]).unwrap();
//! assert_eq!(ps.id, [2, 1]);
//! assert_eq!(ps.next_id(), 3);
//! ps.validate().unwrap();
//! ```

pub use glam::DVec2;

pub mod dense;
pub mod digest;
mod domain;
mod particles;

pub use dense::solve_dense;
pub use digest::Fnv1a;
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

/// Split `data` into consecutive mutable chunks of the given lengths (e.g.
/// the rows of a CSR array, so that rows can be filled in parallel).
/// Lengths beyond the end of `data` yield shorter (possibly empty) chunks.
pub fn split_lengths_mut<T>(
    mut data: &mut [T],
    lens: impl IntoIterator<Item = usize>,
) -> Vec<&mut [T]> {
    let lens = lens.into_iter();
    let mut out = Vec::with_capacity(lens.size_hint().0);
    for len in lens {
        let len = len.min(data.len());
        let (head, tail) = std::mem::take(&mut data).split_at_mut(len);
        out.push(head);
        data = tail;
    }
    out
}

#[cfg(test)]
mod split_tests {
    #[test]
    fn splits_by_lengths() {
        let mut v = [1, 2, 3, 4, 5, 6];
        let parts = super::split_lengths_mut(&mut v, [2, 0, 3, 5]);
        let lens: Vec<usize> = parts.iter().map(|p| p.len()).collect();
        assert_eq!(lens, vec![2, 0, 3, 1]);
        parts
            .into_iter()
            .for_each(|p| p.iter_mut().for_each(|x| *x *= 10));
        assert_eq!(v, [10, 20, 30, 40, 50, 60]);
    }
}
