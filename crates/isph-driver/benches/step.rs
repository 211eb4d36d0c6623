//! Whole-step benchmark: Taylor–Green vortex (periodic, shifting on, AMG-PCG
//! warm-started, rtol 1e-6, preconditioner reused 10 steps) with the default
//! kernel (Wendland C2, h/Δx = 1.5) at N = 10⁴, 4·10⁴, 1.6·10⁵ particles,
//! with the baseline step (projection at the start of the step, `StepStart`,
//! `docs/scheme.md#the-baseline-step`; lattice start); and the Taylor–Green
//! case's own projection at the end of the step at N = 4·10⁴.
use criterion::{criterion_group, criterion_main, Criterion};
use isph_driver::config::{Case, ProjectionAt};
use isph_driver::Simulation;

fn case(resolution: usize, projection: ProjectionAt) -> Case {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "taylor_green").expect("bundled case parses");
    c.resolution = resolution;
    c.kernel = isph_driver::config::KernelConfig::default();
    c.initial_jitter = 0.0;
    c.time.projection = projection;
    c
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    g.sample_size(10);
    let runs = [
        (100usize, ProjectionAt::StepStart, "taylor_green"),
        (200, ProjectionAt::StepStart, "taylor_green"),
        (400, ProjectionAt::StepStart, "taylor_green"),
        (200, ProjectionAt::StepEnd, "taylor_green_step_end"),
    ];
    for (res, projection, name) in runs {
        let mut sim = Simulation::new(case(res, projection)).expect("bundled case builds");
        let dt = sim.next_dt();
        for _ in 0..3 {
            sim.step(dt).expect("warm-up steps succeed");
        }
        g.bench_function(format!("{name}/{}", res * res), |b| {
            b.iter(|| sim.step(dt).expect("step succeeds"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
