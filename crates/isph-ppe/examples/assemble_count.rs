//! Instruction-count workload for `assemble` alone (callgrind):
//! `RAYON_NUM_THREADS=1 valgrind --tool=callgrind '--toggle-collect=isph_ppe::assemble::assemble' target/release/examples/assemble_count 200 [walls]`
//! Without `walls`: the symmetric, duplicate-free rgg input; with `walls`:
//! rows near x = 0 get a self coupling and a duplicate (image) coupling with
//! coefficients symmetric only up to rounding.

mod workload;
use workload::*;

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
