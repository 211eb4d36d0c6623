//! Same input → bit-identical results, run to run and with 1 or 2 threads.
use isph_driver::{config::Case, Simulation};

fn run(text: &str, overrides: &[&str], steps: usize, threads: usize) -> Vec<u64> {
    let mut c = Case::from_ron(text, "case").unwrap();
    for o in overrides {
        c = c.with_override(o).unwrap();
    }
    c.validate("case").unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(c).unwrap();
        for _ in 0..steps {
            let dt = sim.next_dt();
            sim.step(dt).unwrap();
        }
        let ps = &sim.particles();
        // fingerprint every bit of the state, in id order
        let mut order: Vec<usize> = (0..ps.len()).collect();
        order.sort_by_key(|&a| ps.id[a]);
        let mut bits = vec![sim.time().to_bits()];
        for a in order {
            bits.extend(
                [ps.pos[a].x, ps.pos[a].y, ps.vel[a].x, ps.vel[a].y, ps.p[a]].map(f64::to_bits),
            );
        }
        bits
    })
}

#[test]
fn taylor_green_thread_count_independent() {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let o = ["resolution=24"];
    let a = run(text, &o, 200, 1);
    assert_eq!(a, run(text, &o, 200, 2), "1 vs 2 threads");
    assert_eq!(a, run(text, &o, 200, 2), "run to run");
}

#[test]
fn poiseuille_thread_count_independent() {
    let text = include_str!("../../../cases/poiseuille/case.ron");
    let o = ["resolution=20", "output.sort_every=7"];
    let a = run(text, &o, 200, 1);
    assert_eq!(a, run(text, &o, 200, 2), "1 vs 2 threads");
}

/// A whole run through the public API on a `threads`-thread pool: its
/// summary, series.csv and final checkpoint (every particle, buffers
/// included).
fn run_to_files(
    case: &isph_driver::Case,
    out: &std::path::Path,
    threads: usize,
) -> (serde_json::Value, String, isph_io::Checkpoint) {
    let _ = std::fs::remove_dir_all(out);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let summary = pool
        .install(|| {
            isph_driver::run(
                case.clone(),
                &isph_driver::RunOptions {
                    out: out.to_path_buf(),
                    ..Default::default()
                },
            )
        })
        .unwrap()
        .expect("the run finished");
    assert_eq!(summary.threads, threads);
    assert_eq!(
        summary.status,
        isph_driver::Status::Ok,
        "{:?}",
        summary.reason
    );
    let mut summary = serde_json::to_value(&summary).unwrap();
    // the only fields that may differ: timings and the pool size
    for k in [
        "wall_seconds",
        "wall_seconds_total",
        "phase_seconds",
        "threads",
    ] {
        summary[k] = serde_json::Value::Null;
    }
    let (_, ck) = isph_io::latest_checkpoint_loaded(out).expect("final checkpoint");
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    (summary, series, ck)
}

#[test]
fn square_cylinder_with_open_ends_thread_count_independent() {
    // the square cylinder in a short channel (6 × 3, D/Δx = 10, ≈ 1 700
    // particles, 40 steps) started on the inflow profile: body images, wall images,
    // inlet and outlet buffers with particles crossing both lines, flux
    // correction, traction force, bluff-body forces from the first step
    let text = include_str!("../../../cases/square_cylinder/case.ron");
    let mut case = Case::from_ron(text, "case").unwrap();
    for o in [
        "resolution=10",
        "domain.hi=(6.0, 3.0)",
        "walls.1.point=(0.0, 3.0)",
        "bodies.0.centre=(2.0, 1.5)",
        "initial=Inflow",
        "open.ramp_time=0.0",
        "analysis.start=0.0",
        "time.max_steps=Some(40)",
        "output.sort_every=7",
    ] {
        case = case.with_override(o).unwrap();
    }
    case.validate("case").unwrap();
    let dir = std::env::temp_dir().join(format!("isph-determinism-{}", std::process::id()));
    let a = run_to_files(&case, &dir.join("t1"), 1);
    let b = run_to_files(&case, &dir.join("t2"), 2);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(a.2.step, 40);
    // the run moved particles across both open lines
    let state: serde_json::Value = serde_json::from_str(&a.2.controller_state).unwrap();
    let totals = &state["open_totals"];
    assert!(
        totals["entered"].as_u64() > Some(0) && totals["left"].as_u64() > Some(0),
        "{totals}"
    );
    assert_eq!(a.1, b.1, "series.csv, 1 vs 2 threads");
    assert_eq!(a.0, b.0, "summary (state digest, metrics), 1 vs 2 threads");
    // every bit of every particle, in id order
    let bits = |ck: &isph_io::Checkpoint| {
        let ps = &ck.particles;
        let mut order: Vec<usize> = (0..ps.len()).collect();
        order.sort_by_key(|&i| ps.id[i]);
        let mut v = vec![ck.time.to_bits(), ps.next_id()];
        for i in order {
            v.push(ps.id[i]);
            v.push(ps.kind[i] as u64);
            v.extend(
                [
                    ps.pos[i].x,
                    ps.pos[i].y,
                    ps.vel[i].x,
                    ps.vel[i].y,
                    ps.p[i],
                    ps.m[i],
                    ps.rho[i],
                ]
                .map(f64::to_bits),
            );
        }
        v
    };
    assert_eq!(bits(&a.2), bits(&b.2), "final state, 1 vs 2 threads");
}
