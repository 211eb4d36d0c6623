//! Write sample files for the Python reader tests
//! (`crates/isph-io/tests/python/test_readers.py`).
//!
//! Usage: `cargo run -p isph-io --example write_samples -- DIR`
//!
//! Writes into DIR:
//! * `snap_000000.vtkhdf`, `snap_000010.vtkhdf` (uncompressed),
//!   `snap_000020.vtkhdf` (deflate level 4) and `snaps.vtkhdf.series`;
//! * `snap_fields.vtkhdf` with only `pressure` and `id` point data;
//! * `checkpoint_0000000020.h5`.
//!
//! Sample values (particle i of N = 7, step s, time t = s / 100):
//! kind = i % 3, pos = (0.1 i + t, -0.05 i), vel = (i, -2 i), p = 1000 + i,
//! m = 0.25 (1 + i), h = 0.02 + 0.001 i, rho = 1000 - i. The particles
//! are created with ids 0..N+3 and the first three are then removed, so
//! ids are 3..N+3 and next_id = N + 3.

use isph_core::{DVec2, ParticleInit, ParticleKind, Particles};
use isph_io::{
    checkpoint_file_name, snapshot_file_name, write_checkpoint, write_snapshot, Checkpoint,
    FieldSelection, SeriesIndex, SnapshotMeta,
};
use std::collections::BTreeMap;
use std::path::PathBuf;

const N: usize = 7;

fn particles(t: f64) -> Particles {
    let mut ps = Particles::new();
    for _ in 0..3 {
        ps.push(ParticleInit {
            kind: ParticleKind::Fluid,
            pos: DVec2::ZERO,
            vel: DVec2::ZERO,
            p: 0.0,
            m: 1.0,
            h: 1.0,
            rho: 1.0,
        });
    }
    for i in 0..N {
        let x = i as f64;
        ps.push(ParticleInit {
            kind: match i % 3 {
                0 => ParticleKind::Fluid,
                1 => ParticleKind::InletBuffer,
                _ => ParticleKind::OutletBuffer,
            },
            pos: DVec2::new(0.1 * x + t, -0.05 * x),
            vel: DVec2::new(x, -2.0 * x),
            p: 1000.0 + x,
            m: 0.25 * (1.0 + x),
            h: 0.02 + 0.001 * x,
            rho: 1000.0 - x,
        });
    }
    let mut keep = vec![true; N + 3];
    keep[..3].fill(false);
    ps.retain_mask(&keep)
        .expect("mask built from the same particle set");
    ps
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(std::env::args().nth(1).ok_or("usage: write_samples DIR")?);
    std::fs::create_dir_all(&dir)?;
    let config = "(case: \"sample\", dx: 0.01, rho0: 1000.0)";
    let mut series = SeriesIndex::new();
    for (step, compression) in [(0u64, None), (10, None), (20, Some(4u8))] {
        let t = step as f64 / 100.0;
        let ps = particles(t);
        let name = snapshot_file_name(step);
        let meta = SnapshotMeta {
            time: t,
            step,
            case_name: "sample",
            code_version: "isph-io-test 0.1.0",
            config,
        };
        write_snapshot(
            &dir.join(&name),
            &ps,
            &meta,
            &FieldSelection::default(),
            compression,
        )?;
        series.push(name, t);
    }
    series.write(&dir.join("snaps.vtkhdf.series"))?;

    let fields = FieldSelection {
        pressure: true,
        id: true,
        ..FieldSelection::none()
    };
    let meta = SnapshotMeta {
        time: 0.0,
        step: 0,
        case_name: "sample",
        code_version: "isph-io-test 0.1.0",
        config,
    };
    write_snapshot(
        &dir.join("snap_fields.vtkhdf"),
        &particles(0.0),
        &meta,
        &fields,
        None,
    )?;

    let mut extra = BTreeMap::new();
    extra.insert("inlet_phase".to_string(), vec![0.5, 1.5, -2.25]);
    let ck = Checkpoint {
        particles: particles(0.2),
        time: 0.2,
        step: 20,
        last_dt: 1.0e-3,
        controller_state: "{\"force\":1.25}".into(),
        extra,
        config: config.into(),
        code_version: "isph-io-test 0.1.0".into(),
    };
    write_checkpoint(&dir.join(checkpoint_file_name(20)), &ck)?;
    println!("wrote samples to {}", dir.display());
    Ok(())
}
