use crate::{CoreError, DVec2};
use serde::{Deserialize, Serialize};

/// Role of a particle in the scene.
///
/// Only `Fluid` particles carry PPE unknowns and are advanced by the
/// projection step; buffer kinds are reserved for open boundaries (their
/// velocity is imposed by `isph-open`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum ParticleKind {
    #[default]
    Fluid = 0,
    InletBuffer = 1,
    OutletBuffer = 2,
}

/// Structure-of-arrays particle set.
///
/// Every column has the same length. Particles carry their own mass `m`,
/// smoothing length `h` and density `rho` so that split daughters and
/// inflow particles need no special storage. `id`s are unique and never
/// reused within a run (see [`Particles::next_id`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub id: Vec<u64>,
    pub kind: Vec<ParticleKind>,
    pub pos: Vec<DVec2>,
    pub vel: Vec<DVec2>,
    pub p: Vec<f64>,
    pub m: Vec<f64>,
    pub h: Vec<f64>,
    pub rho: Vec<f64>,
    next_id: u64,
}

/// One particle's values, used to add particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleInit {
    pub kind: ParticleKind,
    pub pos: DVec2,
    pub vel: DVec2,
    pub p: f64,
    pub m: f64,
    pub h: f64,
    pub rho: f64,
}

impl Particles {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A 64-bit FNV-1a digest of the dynamic state, independent of the
    /// storage order: every particle's id, kind, position, velocity,
    /// pressure, mass, h and density bit patterns, visited in id order.
    /// Two runs agree bit for bit exactly when their digests agree (up to
    /// hash collisions); the run summary records it (`state_digest`).
    pub fn digest(&self) -> u64 {
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_unstable_by_key(|&i| self.id[i]);
        let mut h = crate::Fnv1a::new();
        for i in order {
            h.write_u64(self.id[i]);
            h.write_u64(self.kind[i] as u64);
            for v in [self.pos[i], self.vel[i]] {
                h.write_u64(v.x.to_bits());
                h.write_u64(v.y.to_bits());
            }
            for x in [self.p[i], self.m[i], self.h[i], self.rho[i]] {
                h.write_u64(x.to_bits());
            }
        }
        h.finish()
    }

    /// Number of particles.
    #[inline]
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the set is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// The id the next added particle receives.
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Restore the id counter (checkpoint restart).
    pub fn set_next_id(&mut self, next: u64) {
        self.next_id = next.max(self.id.iter().map(|&i| i + 1).max().unwrap_or(0));
    }

    /// Append one particle, returning its id.
    pub fn push(&mut self, q: ParticleInit) -> u64 {
        let id = self.next_id;
        self.push_with_id(id, q);
        id
    }

    /// Append one particle under a given id (a particle moving between sets,
    /// e.g. an inflow buffer particle becoming fluid, keeps its id). The id
    /// counter becomes at least `id + 1`; uniqueness across sets is the
    /// caller's contract (draw new ids from the largest counter of the sets).
    pub fn push_with_id(&mut self, id: u64, q: ParticleInit) {
        self.next_id = self.next_id.max(id + 1);
        self.id.push(id);
        self.kind.push(q.kind);
        self.pos.push(q.pos);
        self.vel.push(q.vel);
        self.p.push(q.p);
        self.m.push(q.m);
        self.h.push(q.h);
        self.rho.push(q.rho);
    }

    /// Values of particle `i` (for moving it to another set).
    pub fn get(&self, i: usize) -> ParticleInit {
        ParticleInit {
            kind: self.kind[i],
            pos: self.pos[i],
            vel: self.vel[i],
            p: self.p[i],
            m: self.m[i],
            h: self.h[i],
            rho: self.rho[i],
        }
    }

    /// Number of particles of a kind.
    pub fn count(&self, kind: ParticleKind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Check that every column has the same length.
    pub fn validate(&self) -> Result<(), CoreError> {
        let n = self.pos.len();
        let lens = [
            self.id.len(),
            self.kind.len(),
            self.vel.len(),
            self.p.len(),
            self.m.len(),
            self.h.len(),
            self.rho.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(CoreError::InconsistentLengths(format!(
                "pos has {n}, others {lens:?}"
            )));
        }
        Ok(())
    }

    /// Keep the particles for which `keep[i]` is true, preserving order.
    /// O(n), no reallocation. Errors (and changes nothing) when the mask
    /// length differs from the particle count.
    pub fn retain_mask(&mut self, keep: &[bool]) -> Result<(), CoreError> {
        fn apply<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut j = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[j] = v[i];
                    j += 1;
                }
            }
            v.truncate(j);
        }
        if keep.len() != self.len() {
            return Err(CoreError::InconsistentLengths(format!(
                "retain_mask: mask has {} entries for {} particles",
                keep.len(),
                self.len()
            )));
        }
        apply(&mut self.id, keep);
        apply(&mut self.kind, keep);
        apply(&mut self.pos, keep);
        apply(&mut self.vel, keep);
        apply(&mut self.p, keep);
        apply(&mut self.m, keep);
        apply(&mut self.h, keep);
        apply(&mut self.rho, keep);
        Ok(())
    }

    /// Reorder: new particle `i` is old particle `perm[i]`.
    pub fn permute(&mut self, perm: &[u32]) -> Result<(), CoreError> {
        let n = self.len();
        if perm.len() != n {
            return Err(CoreError::InvalidPermutation(format!(
                "length {} != {n}",
                perm.len()
            )));
        }
        let mut seen = vec![false; n];
        for &k in perm {
            let k = k as usize;
            if k >= n || seen[k] {
                return Err(CoreError::InvalidPermutation(format!(
                    "index {k} repeated or out of range"
                )));
            }
            seen[k] = true;
        }
        fn gather<T: Copy>(v: &mut Vec<T>, perm: &[u32]) {
            let out: Vec<T> = perm.iter().map(|&k| v[k as usize]).collect();
            *v = out;
        }
        gather(&mut self.id, perm);
        gather(&mut self.kind, perm);
        gather(&mut self.pos, perm);
        gather(&mut self.vel, perm);
        gather(&mut self.p, perm);
        gather(&mut self.m, perm);
        gather(&mut self.h, perm);
        gather(&mut self.rho, perm);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fluid(x: f64) -> ParticleInit {
        ParticleInit {
            kind: ParticleKind::Fluid,
            pos: DVec2::new(x, 0.0),
            vel: DVec2::ZERO,
            p: x,
            m: 1.0,
            h: 0.1,
            rho: 1.0,
        }
    }

    #[test]
    fn digest_ignores_storage_order_and_sees_one_bit() {
        let mut ps = Particles::new();
        for i in 0..4 {
            ps.push(fluid(i as f64));
        }
        let d = ps.digest();
        let mut q = ps.clone();
        q.permute(&[3, 1, 0, 2]).unwrap();
        assert_eq!(q.digest(), d);
        // the smallest change of one value changes the digest
        q.vel[2].y = f64::from_bits(q.vel[2].y.to_bits() + 1);
        assert_ne!(q.digest(), d);
    }

    #[test]
    fn push_retain_permute_keep_columns_consistent() {
        let mut ps = Particles::new();
        for i in 0..5 {
            ps.push(fluid(i as f64));
        }
        ps.retain_mask(&[true, false, true, false, true]).unwrap();
        assert!(ps.retain_mask(&[true]).is_err());
        assert_eq!(ps.id, vec![0, 2, 4]);
        assert_eq!(ps.p, vec![0.0, 2.0, 4.0]);
        ps.permute(&[2, 0, 1]).unwrap();
        assert_eq!(ps.id, vec![4, 0, 2]);
        assert_eq!(ps.pos[0].x, 4.0);
        ps.validate().unwrap();
        // ids are never reused after removal
        assert_eq!(ps.push(fluid(9.0)), 5);
        assert!(ps.permute(&[0, 0, 1, 2]).is_err());
        assert!(ps.permute(&[0, 1]).is_err());
        // a particle moved in under its own id raises the counter past it
        ps.push_with_id(41, ps.get(0));
        assert_eq!(ps.id.last(), Some(&41));
        assert_eq!(ps.pos.last(), Some(&ps.pos[0]));
        assert_eq!(ps.push(fluid(1.0)), 42);
        ps.validate().unwrap();
    }
}
