//! Deterministic workload for instruction counting (callgrind): assembly of
//! two "time steps", AMG setup + cold solve of step 0, warm solves of step 1
//! to rtol 1e-8 and 1e-6 with the preconditioner reused.
//! `RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/ppe_count 200`

mod workload;
use workload::*;

use isph_ppe::{assemble, PpeSolver, Preconditioner, SolveParams, SolverKind};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let side: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    // Run rayon work on the main thread (one-thread pool that adopts it), so
    // that callgrind's inclusive costs of the crate's functions are complete.
    let _pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build()
        .unwrap();
    let n = side * side;
    let p0 = rgg(side, 2.6, 0.35, true, 42);
    let dx = 1.0 / side as f64;
    let pts1 = moved_points(&p0.pts, 0.01 * dx, 7);
    let p1 = rgg_from_points(side, pts1, 2.6, true);
    let (b0, b1) = (smooth_rhs(&p0.pts), smooth_rhs(&p1.pts));
    let t = Instant::now();
    let a0 = black_box(assemble(&p0.couplings()).unwrap());
    let ta = t.elapsed().as_secs_f64() * 1e3;
    let a1 = assemble(&p1.couplings()).unwrap();
    let base = SolveParams {
        solver: SolverKind::Pcg {
            preconditioner: Preconditioner::Amg,
        },
        max_iter: 20_000,
        reuse_preconditioner: usize::MAX,
        ..SolveParams::default()
    };
    let mut s = PpeSolver::new();
    let mut x0 = vec![0.0; n];
    let i0 = s
        .solve(&a0, &b0, &mut x0, &SolveParams { rtol: 1e-8, ..base })
        .unwrap();
    println!(
        "N = {n}: assemble {ta:.2} ms; step 0: {} it, setup {:.2} ms, solve {:.2} ms; {}",
        i0.iterations,
        i0.setup_seconds * 1e3,
        i0.solve_seconds * 1e3,
        s.preconditioner_summary().unwrap_or_default()
    );
    for rtol in [1e-8, 1e-6] {
        let mut x = x0.clone();
        let i = s
            .solve(&a1, &b1, &mut x, &SolveParams { rtol, ..base })
            .unwrap();
        assert!(!i.rebuilt_preconditioner);
        println!(
            "  warm rtol {rtol:.0e}: {} it (init res {:.1e}, final {:.2e}), solve {:.2} ms, x[17] = {:e}",
            i.iterations,
            i.initial_residual,
            i.residual,
            i.solve_seconds * 1e3,
            x[17]
        );
    }
}
