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
