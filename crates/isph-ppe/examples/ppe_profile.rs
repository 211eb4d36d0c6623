//! Quick timing of the PPE pipeline (assembly, preconditioner setup, cold and
//! warm-started solves over one "time step"). Not a criterion benchmark:
//! `cargo run --release -p isph-ppe --example ppe_profile -- 200 [400]`.

mod workload;
use workload::*;

use isph_ppe::{assemble, NullSpace, PpeSolver, Preconditioner, SolveParams, SolverKind};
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
