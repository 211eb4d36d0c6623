//! Instruction-count workload for `assemble` alone (callgrind):
//! `RAYON_NUM_THREADS=1 valgrind --tool=callgrind '--toggle-collect=isph_ppe::assemble::assemble' target/release/examples/assemble_count 200 [walls]`
//! Without `walls`: the symmetric, duplicate-free rgg input; with `walls`:
//! rows near x = 0 get a self coupling and a duplicate (image) coupling with
//! coefficients symmetric only up to rounding.

use isph_ppe::{assemble, Couplings};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let side: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let walls = args.next().is_some_and(|a| a == "walls");
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    // With RAYON_NUM_THREADS=1, run rayon work on the main thread so that
    // callgrind's `--toggle-collect=*assemble*` sees all of it.
    let _pool = (std::env::var("RAYON_NUM_THREADS").as_deref() == Ok("1")).then(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .use_current_thread()
            .build()
            .unwrap()
    });
    let p = rgg(side, 2.6, 0.35, true, 42);
    let (mut off, mut cols, mut coeffs) = (vec![0usize], Vec::new(), Vec::new());
    for a in 0..p.n {
        let (s, e) = (p.offsets[a], p.offsets[a + 1]);
        for q in s..e {
            cols.push(p.cols[q]);
            coeffs.push(p.coeffs[q]);
        }
        if walls && p.pts[a][0] < 2.0 / side as f64 {
            // own image and the image of the first neighbour
            cols.push(a as u32);
            coeffs.push(0.7);
            if e > s {
                cols.push(p.cols[s]);
                coeffs.push(p.coeffs[s] * (1.0 + 1e-15));
            }
        }
        off.push(cols.len());
    }
    let c = Couplings {
        n: p.n,
        offsets: &off,
        cols: &cols,
        coeffs: &coeffs,
        dirichlet_diag: p.dirichlet.as_deref(),
    };
    let mut best = f64::INFINITY;
    let mut nnz = 0;
    for _ in 0..reps {
        let t = Instant::now();
        let a = black_box(assemble(&c).unwrap());
        best = best.min(t.elapsed().as_secs_f64());
        nnz = a.nnz();
    }
    println!(
        "N = {}, couplings/row {:.1}, nnz {nnz}: assemble best of {reps}: {:.2} ms",
        p.n,
        cols.len() as f64 / p.n as f64,
        best * 1e3
    );
}

// ---- workload (stand-alone; the same problem as the crate's tests build) ----

/// SplitMix64 pseudo-random generator (deterministic, dependency free).
struct Rng(u64);

impl Rng {
    /// Uniform in [0, 1).
    fn f64(&mut self) -> f64 {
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
struct Problem {
    n: usize,
    offsets: Vec<usize>,
    cols: Vec<u32>,
    coeffs: Vec<f64>,
    dirichlet: Option<Vec<f64>>,
    pts: Vec<[f64; 2]>,
}

/// The lattice jittered by ±`jitter`·dx (seeded), as a [`Problem`].
fn rgg(side: usize, radius: f64, jitter: f64, free_surface: bool, seed: u64) -> Problem {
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
fn rgg_from_points(side: usize, pts: Vec<[f64; 2]>, radius: f64, free_surface: bool) -> Problem {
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
