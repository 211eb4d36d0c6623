//! PPE benchmark on a random-geometric-graph Laplacian approximating an SPH
//! pressure Poisson matrix: jittered 2-D lattice, neighbours within 2.6
//! spacings (~21 non-zeros per row), free-surface Dirichlet rows on top.
//!
//! Run e.g. `cargo bench -p isph-ppe -- 40000` to select N = 4·10⁴.
//! Iteration counts and setup/solve splits are printed once per case.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{moved_points, rgg, rgg_from_points, smooth_rhs};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use isph_ppe::{assemble, PpeSolver, Preconditioner, SolveParams, SolverKind};
use std::hint::black_box;
use std::time::Duration;

fn solvers() -> Vec<(&'static str, SolverKind)> {
    vec![
        ("cholesky", SolverKind::Cholesky),
        (
            "pcg_jacobi",
            SolverKind::Pcg {
                preconditioner: Preconditioner::Jacobi,
            },
        ),
        (
            "pcg_ic0",
            SolverKind::Pcg {
                preconditioner: Preconditioner::IncompleteCholesky0,
            },
        ),
        (
            "pcg_amg",
            SolverKind::Pcg {
                preconditioner: Preconditioner::Amg,
            },
        ),
    ]
}

fn bench(c: &mut Criterion) {
    for side in [100usize, 200, 400] {
        let n = side * side;
        let filter_hit = std::env::args()
            .skip(1)
            .filter(|a| !a.starts_with('-'))
            .all(|a| {
                // Only build the (expensive) problem if some benchmark of this
                // size can match the command-line filter.
                format!("/{n}").contains(a.as_str()) || a.contains(&n.to_string())
            });
        if !filter_hit {
            continue;
        }
        let p = rgg(side, 2.6, 0.35, true, 42);
        let b = smooth_rhs(&p.pts);
        let a = assemble(&p.couplings()).expect("valid synthetic problem");
        eprintln!(
            "\nN = {n}: nnz = {} ({:.1} per row)",
            a.nnz(),
            a.nnz() as f64 / n as f64
        );

        let mut g = c.benchmark_group("ppe");
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3));
        g.bench_function(BenchmarkId::new("assembly", n), |bch| {
            bch.iter(|| assemble(black_box(&p.couplings())).expect("valid"))
        });

        // Reference solution for the warm starts.
        let mut exact = vec![0.0; n];
        let cold = SolveParams {
            rtol: 1e-10,
            ..SolveParams::default()
        };
        PpeSolver::new()
            .solve(
                &a,
                &b,
                &mut exact,
                &SolveParams {
                    solver: SolverKind::Cholesky,
                    ..cold
                },
            )
            .expect("reference solve");
        let xmax = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // Smooth 1 % perturbation, like the previous time step's pressure.
        let perturbed: Vec<f64> = exact
            .iter()
            .zip(&p.pts)
            .map(|(v, q)| v + 1e-2 * xmax * (3.0 * q[0] + 1.0).sin() * (2.0 * q[1]).cos())
            .collect();

        for (name, solver) in solvers() {
            let cold = SolveParams {
                solver,
                rtol: 1e-8,
                max_iter: 20_000,
                ..SolveParams::default()
            };
            let warm = SolveParams {
                rtol: 1e-6,
                reuse_preconditioner: usize::MAX,
                ..cold
            };
            // One instrumented run of each for the printed summary.
            let mut x = vec![0.0; n];
            let ic = PpeSolver::new()
                .solve(&a, &b, &mut x, &cold)
                .expect("cold solve");
            let mut s = PpeSolver::new();
            let mut x = perturbed.clone();
            let iw = s.solve(&a, &b, &mut x, &warm).expect("warm solve (build)");
            let mut x = perturbed.clone();
            let iw2 = s.solve(&a, &b, &mut x, &warm).expect("warm solve (reuse)");
            if let Some(d) = s.preconditioner_summary() {
                eprintln!("  {name:<11} preconditioner: {d}");
            }
            eprintln!(
                "  {name:<11} cold: {:5} it, setup {:8.2} ms, solve {:8.2} ms | \
                 warm: {:4} it (init res {:.1e}), setup {:8.2} ms, solve {:8.2} ms; \
                 reused: solve {:8.2} ms",
                ic.iterations,
                ic.setup_seconds * 1e3,
                ic.solve_seconds * 1e3,
                iw.iterations,
                iw.initial_residual,
                iw.setup_seconds * 1e3,
                iw.solve_seconds * 1e3,
                iw2.solve_seconds * 1e3,
            );
            g.bench_function(BenchmarkId::new(format!("{name}_cold"), n), |bch| {
                bch.iter(|| {
                    let mut x = vec![0.0; n];
                    PpeSolver::new()
                        .solve(&a, &b, &mut x, &cold)
                        .expect("solve")
                })
            });
            g.bench_function(BenchmarkId::new(format!("{name}_warm_reused"), n), |bch| {
                bch.iter(|| {
                    let mut x = perturbed.clone();
                    s.solve(&a, &b, &mut x, &warm).expect("solve")
                })
            });
        }
        g.finish();
    }
}

/// One "time step": A₀ from a jittered lattice, A₁ from the same points moved
/// by 1 % of the spacing in random directions. Solve A₀ x₀ = b₀ (building the
/// preconditioner), then time A₁ x = b₁ warm-started from x₀ with the
/// preconditioner reused, to rtol 1e-8 and 1e-6.
/// Run e.g. `cargo bench -p isph-ppe -- sequence/40000`.
fn bench_sequence(c: &mut Criterion) {
    for side in [200usize, 400] {
        let n = side * side;
        let filter_hit = std::env::args()
            .skip(1)
            .filter(|a| !a.starts_with('-'))
            .all(|a| format!("sequence/{n}").contains(a.as_str()) || a.contains(&n.to_string()));
        if !filter_hit {
            continue;
        }
        let p0 = rgg(side, 2.6, 0.35, true, 42);
        let dx = 1.0 / side as f64;
        let pts1 = moved_points(&p0.pts, 0.01 * dx, 7);
        let p1 = rgg_from_points(side, pts1, 2.6, true);
        let a0 = assemble(&p0.couplings()).expect("valid");
        let a1 = assemble(&p1.couplings()).expect("valid");
        let (b0, b1) = (smooth_rhs(&p0.pts), smooth_rhs(&p1.pts));
        eprintln!("\nsequence N = {n}: A0 -> A1 (points moved by 1 % of dx)");
        let mut g = c.benchmark_group("sequence");
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_secs(2));
        for (name, solver) in solvers() {
            let base = SolveParams {
                solver,
                max_iter: 20_000,
                reuse_preconditioner: usize::MAX,
                ..SolveParams::default()
            };
            let mut s = PpeSolver::new();
            let mut x0 = vec![0.0; n];
            let i0 = s
                .solve(&a0, &b0, &mut x0, &SolveParams { rtol: 1e-8, ..base })
                .expect("step 0");
            let mut line = format!(
                "  {name:<11} step 0: {:4} it, setup {:7.2} ms, solve {:8.2} ms",
                i0.iterations,
                i0.setup_seconds * 1e3,
                i0.solve_seconds * 1e3
            );
            for rtol in [1e-8, 1e-6] {
                let prm = SolveParams { rtol, ..base };
                let mut x = x0.clone();
                let i = s.solve(&a1, &b1, &mut x, &prm).expect("step 1");
                assert!(!i.rebuilt_preconditioner);
                line += &format!(
                    " | step 1 rtol {rtol:.0e}: {:3} it (init res {:.1e}) {:7.2} ms",
                    i.iterations,
                    i.initial_residual,
                    i.solve_seconds * 1e3
                );
                g.bench_function(
                    BenchmarkId::new(format!("{name}_warm_{rtol:.0e}"), n),
                    |bch| {
                        bch.iter(|| {
                            let mut x = x0.clone();
                            s.solve(&a1, &b1, &mut x, &prm).expect("solve")
                        })
                    },
                );
            }
            eprintln!("{line}");
        }
        g.finish();
    }
}

criterion_group!(benches, bench, bench_sequence);
criterion_main!(benches);
