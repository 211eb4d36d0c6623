//! Synthetic PPE-like test problems shared by the integration tests and the
//! benchmark.
#![allow(dead_code)]

use isph_ppe::Couplings;

/// Owned coupling graph.
#[derive(Clone, Debug)]
pub struct Problem {
    pub n: usize,
    pub offsets: Vec<usize>,
    pub cols: Vec<u32>,
    pub coeffs: Vec<f64>,
    pub dirichlet: Option<Vec<f64>>,
    /// Position of every unknown.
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

/// SplitMix64 pseudo-random generator (deterministic, dependency free).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Stencil-based grid Laplacian on the `m × m` interior nodes of the unit
/// square, `h = 1/(m+1)`. `stencil` lists (di, dj, coefficient·h²).
/// With `dirichlet`, couplings to missing (boundary) neighbours become
/// Dirichlet diagonal terms (homogeneous Dirichlet data); otherwise they are
/// dropped (homogeneous Neumann, singular).
fn grid(m: usize, stencil: &[(i64, i64, f64)], dirichlet: bool) -> Problem {
    let n = m * m;
    let h = 1.0 / (m as f64 + 1.0);
    let ih2 = 1.0 / (h * h);
    let mut offsets = vec![0];
    let mut cols = Vec::new();
    let mut coeffs = Vec::new();
    let mut diag = vec![0.0; n];
    let mut pts = Vec::with_capacity(n);
    for j in 0..m as i64 {
        for i in 0..m as i64 {
            let a = (j * m as i64 + i) as usize;
            pts.push([(i + 1) as f64 * h, (j + 1) as f64 * h]);
            for &(di, dj, c) in stencil {
                let (ii, jj) = (i + di, j + dj);
                if ii >= 0 && jj >= 0 && ii < m as i64 && jj < m as i64 {
                    cols.push((jj * m as i64 + ii) as u32);
                    coeffs.push(c * ih2);
                } else if dirichlet {
                    diag[a] += c * ih2;
                }
            }
            offsets.push(cols.len());
        }
    }
    Problem {
        n,
        offsets,
        cols,
        coeffs,
        dirichlet: dirichlet.then_some(diag),
        pts,
    }
}

/// 5-point Laplacian (−∇² with second-order accuracy).
pub fn grid5(m: usize, dirichlet: bool) -> Problem {
    grid(
        m,
        &[(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)],
        dirichlet,
    )
}

/// Compact 9-point Laplacian, (1/6h²)[1 4 1; 4 −20 4; 1 4 1].
pub fn grid9(m: usize, dirichlet: bool) -> Problem {
    let e = 4.0 / 6.0;
    let d = 1.0 / 6.0;
    grid(
        m,
        &[
            (1, 0, e),
            (-1, 0, e),
            (0, 1, e),
            (0, -1, e),
            (1, 1, d),
            (-1, 1, d),
            (1, -1, d),
            (-1, -1, d),
        ],
        dirichlet,
    )
}

/// Random geometric graph approximating an SPH PPE: a `side × side` lattice
/// of spacing `dx = 1/side` in the unit square, jittered by ±`jitter`·dx,
/// coupled to all neighbours within `radius`·dx with coefficient
/// `(1 − r/R)² / r²` (an SPH-like `F(r)/r` weighting times `1/dx²` scale).
/// With `free_surface`, particles within one spacing of the top get a
/// Dirichlet diagonal (p = 0 there), otherwise the problem is pure Neumann.
pub fn rgg(side: usize, radius: f64, jitter: f64, free_surface: bool, seed: u64) -> Problem {
    let n = side * side;
    let dx = 1.0 / side as f64;
    let mut rng = Rng(seed);
    let mut pts = Vec::with_capacity(n);
    for j in 0..side {
        for i in 0..side {
            let x = (i as f64 + 0.5 + jitter * (2.0 * rng.f64() - 1.0)) * dx;
            let y = (j as f64 + 0.5 + jitter * (2.0 * rng.f64() - 1.0)) * dx;
            pts.push([x, y]);
        }
    }
    rgg_from_points(side, pts, radius, free_surface)
}

/// The random-geometric-graph problem of [`rgg`] for given points in the unit
/// square (lattice spacing `1/side`), e.g. points moved by one time step.
pub fn rgg_from_points(
    side: usize,
    pts: Vec<[f64; 2]>,
    radius: f64,
    free_surface: bool,
) -> Problem {
    let n = pts.len();
    let dx = 1.0 / side as f64;
    // Cell list with cell size R.
    let rr = radius * dx;
    let nc = ((1.0 / rr).floor() as usize).max(1);
    let cell_of = |p: [f64; 2]| {
        let cx = ((p[0] / rr) as usize).min(nc - 1);
        let cy = ((p[1] / rr) as usize).min(nc - 1);
        (cx, cy)
    };
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); nc * nc];
    for (a, &p) in pts.iter().enumerate() {
        let (cx, cy) = cell_of(p);
        cells[cy * nc + cx].push(a as u32);
    }
    let mut offsets = vec![0];
    let mut cols = Vec::new();
    let mut coeffs = Vec::new();
    for &p in &pts {
        let (cx, cy) = cell_of(p);
        for gy in cy.saturating_sub(1)..(cy + 2).min(nc) {
            for gx in cx.saturating_sub(1)..(cx + 2).min(nc) {
                for &b in &cells[gy * nc + gx] {
                    let q = pts[b as usize];
                    let r2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                    if r2 > 0.0 && r2 < rr * rr {
                        let r = r2.sqrt();
                        let w = (1.0 - r / rr).powi(2);
                        cols.push(b);
                        coeffs.push(w / r2);
                    }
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

/// Points moved by `step` in a random direction each (one "time step" of
/// the sequence benchmarks), clamped to the unit square.
#[allow(dead_code)] // not every test/bench/example that includes this module uses it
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
