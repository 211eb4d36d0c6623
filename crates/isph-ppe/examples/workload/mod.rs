//! The PPE workload the examples share: a random geometric graph of
//! `side²` jittered lattice points with kernel-like couplings, the same
//! problem as the crate's tests build, stand-alone (public API only).
#![allow(dead_code)] // each example uses part of it

use isph_ppe::Couplings;

/// SplitMix64 pseudo-random generator (deterministic, dependency free).
pub struct Rng(u64);

impl Rng {
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// An SPH-like PPE coupling graph: points near the nodes of a `side × side`
/// lattice of spacing `dx = 1/side` in the unit square, coupled to every
/// point within `radius · dx` with `(1 − r/R)² / r²`; with `free_surface`,
/// the points within `dx` of the top get the Dirichlet diagonal `1/dx²`.
pub struct Problem {
    pub n: usize,
    pub offsets: Vec<usize>,
    pub cols: Vec<u32>,
    pub coeffs: Vec<f64>,
    pub dirichlet: Option<Vec<f64>>,
    pub pts: Vec<[f64; 2]>,
}

impl Problem {
    pub fn couplings(&self) -> Couplings<'_> {
        Couplings {
            n: self.n,
            offsets: &self.offsets,
            cols: &self.cols,
            coeffs: &self.coeffs,
            dirichlet_diag: self.dirichlet.as_deref(),
        }
    }
}

/// The lattice jittered by ±`jitter`·dx (seeded), as a [`Problem`].
pub fn rgg(side: usize, radius: f64, jitter: f64, free_surface: bool, seed: u64) -> Problem {
    let dx = 1.0 / side as f64;
    let mut rng = Rng(seed);
    let mut pts = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            let x = (i as f64 + 0.5 + jitter * (2.0 * rng.f64() - 1.0)) * dx;
            let y = (j as f64 + 0.5 + jitter * (2.0 * rng.f64() - 1.0)) * dx;
            pts.push([x, y]);
        }
    }
    rgg_from_points(side, pts, radius, free_surface)
}

/// The [`rgg`] problem for given points; point `k` must lie within `dx/2`
/// of its lattice node `(k % side, k / side)` (the candidates of a point are
/// the points of the nodes within `radius + 1` spacings).
pub fn rgg_from_points(
    side: usize,
    pts: Vec<[f64; 2]>,
    radius: f64,
    free_surface: bool,
) -> Problem {
    let n = pts.len();
    assert_eq!(n, side * side);
    let dx = 1.0 / side as f64;
    let rr = radius * dx;
    let reach = (radius + 1.0).ceil() as usize;
    let mut offsets = vec![0];
    let (mut cols, mut coeffs) = (Vec::new(), Vec::new());
    for (a, p) in pts.iter().enumerate() {
        let (i, j) = (a % side, a / side);
        for jj in j.saturating_sub(reach)..(j + reach + 1).min(side) {
            for ii in i.saturating_sub(reach)..(i + reach + 1).min(side) {
                let b = jj * side + ii;
                let q = pts[b];
                let r2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                if r2 > 0.0 && r2 < rr * rr {
                    cols.push(b as u32);
                    coeffs.push((1.0 - r2.sqrt() / rr).powi(2) / r2);
                }
            }
        }
        offsets.push(cols.len());
    }
    let dirichlet = free_surface.then(|| {
        pts.iter()
            .map(|p| {
                if p[1] > 1.0 - dx {
                    1.0 / (dx * dx)
                } else {
                    0.0
                }
            })
            .collect()
    });
    Problem {
        n,
        offsets,
        cols,
        coeffs,
        dirichlet,
        pts,
    }
}

/// Smooth right-hand side, mean not zero.
pub fn smooth_rhs(pts: &[[f64; 2]]) -> Vec<f64> {
    pts.iter()
        .map(|p| (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.3)
        .collect()
}

/// Points moved by `step` in a random direction each (one "time step"),
/// clamped to the unit square.
pub fn moved_points(pts: &[[f64; 2]], step: f64, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = Rng(seed);
    pts.iter()
        .map(|q| {
            let t = 2.0 * std::f64::consts::PI * rng.f64();
            [
                (q[0] + step * t.cos()).clamp(0.0, 1.0),
                (q[1] + step * t.sin()).clamp(0.0, 1.0),
            ]
        })
        .collect()
}
