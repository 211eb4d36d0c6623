//! A 64-bit FNV-1a hasher (Fowler–Noll–Vo, variant 1a): a fixed,
//! platform-independent digest for bit-identity checks of particle states
//! ([`Particles::digest`](crate::Particles::digest)) and for stamping a
//! run's inputs. Not cryptographic; collisions are possible but improbable
//! for the uses here (telling runs and inputs apart).

/// Streaming FNV-1a over bytes.
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// The empty digest (the FNV offset basis).
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed bytes.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Feed a `u64` as its eight little-endian bytes.
    pub fn write_u64(&mut self, x: u64) {
        self.write(&x.to_le_bytes());
    }

    /// The digest so far.
    pub fn finish(&self) -> u64 {
        self.0
    }

    /// The digest of one byte string.
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Self::new();
        h.write(bytes);
        h.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::Fnv1a;

    #[test]
    fn published_test_vectors() {
        // reference values of the FNV-1a 64-bit specification
        assert_eq!(Fnv1a::of(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(Fnv1a::of(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(Fnv1a::of(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn streaming_equals_one_shot() {
        let mut h = Fnv1a::new();
        h.write(b"foo");
        h.write(b"bar");
        assert_eq!(h.finish(), Fnv1a::of(b"foobar"));
        let mut g = Fnv1a::new();
        g.write_u64(0x0102_0304_0506_0708);
        assert_eq!(g.finish(), Fnv1a::of(&[8, 7, 6, 5, 4, 3, 2, 1]));
    }
}
