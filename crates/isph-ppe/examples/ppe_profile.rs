//! Quick timing of the PPE pipeline (assembly, preconditioner setup, cold and
//! warm-started solves over one "time step"). Not a criterion benchmark:
//! `cargo run --release -p isph-ppe --example ppe_profile -- 200 [400]`.

use isph_ppe::{
    assemble, Couplings, NullSpace, PpeSolver, Preconditioner, SolveParams, SolverKind,
};
use std::time::Instant;

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut t = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps {
        let t0 = Instant::now();
        let o = f();
        t = t.min(t0.elapsed().as_secs_f64());
        out = Some(o);
    }
    (t * 1e3, out.unwrap())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sides: Vec<usize> = if args.is_empty() {
        vec![200]
    } else {
        args.iter().filter_map(|a| a.parse().ok()).collect()
    };
    let only: Option<String> = std::env::var("ONLY").ok();
    for side in sides {
        let n = side * side;
        let p0 = rgg(side, 2.6, 0.35, true, 42);
        let (ta, a0) = best(7, || assemble(&p0.couplings()).unwrap());
        let mut y = vec![0.0; n];
        let xx: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let (tm, _) = best(20, || a0.matvec(&xx, &mut y).unwrap());
        println!(
            "N = {n}: nnz/row {:.1}, assemble {ta:.2} ms, matvec {tm:.3} ms",
            a0.nnz() as f64 / n as f64
        );
        // One time step: move points by ~1 % of the spacing.
        let dx = 1.0 / side as f64;
        let pts1 = moved_points(&p0.pts, 0.01 * dx, 7);
        let p1 = rgg_from_points(side, pts1, 2.6, true);
        let a1 = assemble(&p1.couplings()).unwrap();
        let b0 = smooth_rhs(&p0.pts);
        let b1 = smooth_rhs(&p1.pts);
        let kinds = [
            (
                "amg",
                SolverKind::Pcg {
                    preconditioner: Preconditioner::Amg,
                },
            ),
            (
                "ic0",
                SolverKind::Pcg {
                    preconditioner: Preconditioner::IncompleteCholesky0,
                },
            ),
            (
                "jacobi",
                SolverKind::Pcg {
                    preconditioner: Preconditioner::Jacobi,
                },
            ),
            ("cholesky", SolverKind::Cholesky),
        ];
        for (name, kind) in kinds {
            if only
                .as_deref()
                .is_some_and(|o| !o.split(',').any(|x| x == name))
            {
                continue;
            }
            let prm = SolveParams {
                solver: kind,
                rtol: 1e-8,
                max_iter: 20000,
                null_space: NullSpace::None,
                reuse_preconditioner: usize::MAX,
                ..SolveParams::default()
            };
            // Cold solve of step 0 (setup included), best of 3.
            let mut x0 = vec![0.0; n];
            let mut setup = f64::INFINITY;
            let mut cold = f64::INFINITY;
            let mut cold_it = 0;
            for _ in 0..3 {
                let mut s = PpeSolver::new();
                x0.iter_mut().for_each(|v| *v = 0.0);
                let i = s.solve(&a0, &b0, &mut x0, &prm).unwrap();
                setup = setup.min(i.setup_seconds * 1e3);
                cold = cold.min(i.solve_seconds * 1e3);
                cold_it = i.iterations;
            }
            let mut line = format!("  {name:<8} setup {setup:7.2} ms | cold {cold_it:4} it {cold:8.2} ms ({:.3} ms/it)", cold / cold_it.max(1) as f64);
            for rtol in [1e-8, 1e-6] {
                let prm = SolveParams { rtol, ..prm };
                let mut s = PpeSolver::new();
                let mut xs = vec![0.0; n];
                s.solve(&a0, &b0, &mut xs, &SolveParams { rtol: 1e-8, ..prm })
                    .unwrap();
                let mut t = f64::INFINITY;
                let mut it = 0;
                for _ in 0..3 {
                    let mut x = xs.clone();
                    let i = s.solve(&a1, &b1, &mut x, &prm).unwrap();
                    assert!(!i.rebuilt_preconditioner);
                    t = t.min(i.solve_seconds * 1e3);
                    it = i.iterations;
                }
                line += &format!(" | warm {rtol:.0e}: {it:3} it {t:7.2} ms");
            }
            println!("{line}");
        }
    }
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

impl Problem {
    fn couplings(&self) -> Couplings<'_> {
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

/// Smooth right-hand side, mean not zero.
fn smooth_rhs(pts: &[[f64; 2]]) -> Vec<f64> {
    pts.iter()
        .map(|p| (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.3)
        .collect()
}

/// Points moved by `step` in a random direction each (one "time step"),
/// clamped to the unit square.
fn moved_points(pts: &[[f64; 2]], step: f64, seed: u64) -> Vec<[f64; 2]> {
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
