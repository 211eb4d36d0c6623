#![allow(dead_code)]
use isph_core::{DVec2, ParticleInit, ParticleKind, Particles};
use std::path::PathBuf;

/// A fresh, empty directory under the target tmp dir.
pub fn tmp_dir(name: &str) -> PathBuf {
    let base = std::env::var_os("CARGO_TARGET_TMPDIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let d = base.join(format!("isph-io-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `n` particles with awkward values (non-round floats, every kind, a
/// removed prefix so that ids do not start at 0).
pub fn sample(n: usize) -> Particles {
    let mut ps = Particles::new();
    for i in 0..n + 2 {
        let x = i as f64;
        ps.push(ParticleInit {
            kind: match i % 3 {
                0 => ParticleKind::Fluid,
                1 => ParticleKind::InletBuffer,
                _ => ParticleKind::OutletBuffer,
            },
            pos: DVec2::new((x * 0.731).sin() / 3.0, 1.0 / (x + 7.0)),
            vel: DVec2::new(-x * 1e-7 / 3.0, std::f64::consts::PI * x),
            p: 1e5 / (x + 1.0) - 3.3,
            m: 0.1f64.powi(i as i32 % 5) / 7.0,
            h: 0.013 * (1.0 + x / 11.0),
            rho: 1000.0 + (x * 0.1).cos(),
        });
    }
    let mut keep = vec![true; n + 2];
    keep[0] = false;
    keep[3.min(n + 1)] = false;
    ps.retain_mask(&keep)
        .expect("mask built from the same particle set");
    ps
}

/// Files in `dir`, sorted.
pub fn listing(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}
