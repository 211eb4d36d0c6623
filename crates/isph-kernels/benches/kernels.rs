use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use isph_kernels::{Kernel, KernelChoice};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel_eval");
    for &n in &[10_000usize, 40_000, 160_000] {
        // ~20 neighbours per particle: the pair count of one operator sweep
        let pairs = n * 20;
        let rs: Vec<f64> = (0..pairs).map(|i| 2.6 * (i % 997) as f64 / 997.0).collect();
        g.throughput(Throughput::Elements(pairs as u64));
        for k in [
            KernelChoice::WendlandC2,
            KernelChoice::CubicSpline,
            KernelChoice::QuinticSpline,
        ] {
            g.bench_function(format!("{k:?}/{n}"), |b| {
                b.iter(|| {
                    let mut s = 0.0;
                    for &r in &rs {
                        s += k.w(r, 1.3) + k.dw_dr(r, 1.3);
                    }
                    black_box(s)
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
