use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec2;
use isph_core::Domain;
use isph_neighbours::{build, spatial_order, Cutoff};

fn lattice(n_side: usize) -> (Vec<DVec2>, Domain, f64) {
    let dx = 1.0 / n_side as f64;
    let mut pos = Vec::with_capacity(n_side * n_side);
    for j in 0..n_side {
        for i in 0..n_side {
            // deterministic jitter of ±10 % dx
            let jx = ((i * 7919 + j * 104729) % 1000) as f64 / 1000.0 - 0.5;
            let jy = ((i * 15485863 + j * 32452843) % 1000) as f64 / 1000.0 - 0.5;
            pos.push(DVec2::new(
                (i as f64 + 0.5 + 0.2 * jx) * dx,
                (j as f64 + 0.5 + 0.2 * jy) * dx,
            ));
        }
    }
    (
        pos,
        Domain::new(DVec2::ZERO, DVec2::ONE, [true, true]).unwrap(),
        dx,
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("neighbour_build");
    g.sample_size(20);
    for &ns in &[100usize, 200, 400] {
        let (mut pos, d, dx) = lattice(ns);
        let perm = spatial_order(&pos, 2.6 * dx);
        pos = perm.iter().map(|&k| pos[k as usize]).collect();
        g.bench_function(format!("cell_list/{}", ns * ns), |b| {
            b.iter(|| build(&pos, &pos, &d, Cutoff::Uniform(2.6 * dx), true).unwrap())
        });
        g.bench_function(format!("spatial_order/{}", ns * ns), |b| {
            b.iter(|| spatial_order(&pos, 2.6 * dx))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
