//! Whole-step benchmark: Taylor–Green vortex (periodic, shifting on, AMG-PCG
//! warm-started, rtol 1e-6, preconditioner reused 10 steps) with the default
//! kernel (Wendland C2, h/Δx = 1.5) at N = 10⁴, 4·10⁴, 1.6·10⁵ particles.
use criterion::{criterion_group, criterion_main, Criterion};
use isph_driver::{config::Case, Simulation};

fn case(resolution: usize) -> Case {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "taylor_green").expect("bundled case parses");
    c.resolution = resolution;
    c.kernel = isph_driver::config::KernelConfig::default();
    c
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    g.sample_size(10);
    for res in [100usize, 200, 400] {
        let mut sim = Simulation::new(case(res)).expect("bundled case builds");
        let dt = sim.next_dt();
        for _ in 0..3 {
            sim.step(dt).expect("warm-up steps succeed");
        }
        g.bench_function(format!("taylor_green/{}", res * res), |b| {
            b.iter(|| sim.step(dt).expect("step succeeds"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
