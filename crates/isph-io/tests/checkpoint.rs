mod common;

use common::{listing, sample, tmp_dir};
use isph_io::{
    checkpoint_file_name, latest_checkpoint, latest_checkpoint_loaded, parse_checkpoint_file_name,
    read_checkpoint, write_checkpoint, write_snapshot, Checkpoint, FieldSelection, IoError,
    SnapshotMeta,
};
use std::collections::BTreeMap;
use std::path::Path;

fn checkpoint(n: usize, step: u64) -> Checkpoint {
    let mut ps = sample(n);
    if n > 2 {
        // Awkward bit patterns must survive exactly.
        ps.p[0] = f64::from_bits(0x7ff8_0000_dead_beef); // NaN with payload
        ps.p[1] = -0.0;
        ps.m[2] = f64::from_bits(1); // smallest subnormal
        ps.vel[1].x = f64::NEG_INFINITY;
    }
    let mut extra = BTreeMap::new();
    extra.insert("inlet_phase".to_string(), vec![0.1, 0.2 + 1e-16, -3.0]);
    extra.insert("empty".to_string(), vec![]);
    extra.insert(
        "buffer state".to_string(),
        (0..50).map(|i| i as f64 / 7.0).collect(),
    );
    Checkpoint {
        particles: ps,
        time: 0.1 + 0.2,
        step,
        last_dt: 1.0 / 3.0 * 1e-3,
        controller_state: "{\"force\": 1.2345678901234567, \"integral\": -0.5}".into(),
        extra,
        config: "(case: \"poiseuille\", nx: 40, note: \"ünïcødé\")".into(),
        code_version: "0.1.0".into(),
    }
}

/// Field-by-field bitwise equality (PartialEq on f64 fails for NaN).
fn assert_bitwise(a: &Checkpoint, b: &Checkpoint) {
    let (pa, pb) = (&a.particles, &b.particles);
    let b64 = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let v2 = |v: &[isph_core::DVec2]| {
        v.iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
            .collect::<Vec<_>>()
    };
    assert_eq!(pa.id, pb.id);
    assert_eq!(pa.kind, pb.kind);
    assert_eq!(v2(&pa.pos), v2(&pb.pos));
    assert_eq!(v2(&pa.vel), v2(&pb.vel));
    assert_eq!(b64(&pa.p), b64(&pb.p));
    assert_eq!(b64(&pa.m), b64(&pb.m));
    assert_eq!(b64(&pa.h), b64(&pb.h));
    assert_eq!(b64(&pa.rho), b64(&pb.rho));
    assert_eq!(pa.next_id(), pb.next_id());
    assert_eq!(a.time.to_bits(), b.time.to_bits());
    assert_eq!(a.last_dt.to_bits(), b.last_dt.to_bits());
    assert_eq!(a.step, b.step);
    assert_eq!(a.controller_state, b.controller_state);
    assert_eq!(a.config, b.config);
    assert_eq!(a.code_version, b.code_version);
    assert_eq!(
        a.extra.keys().collect::<Vec<_>>(),
        b.extra.keys().collect::<Vec<_>>()
    );
    for (k, v) in &a.extra {
        assert_eq!(b64(v), b64(&b.extra[k]), "extra {k}");
    }
}

#[test]
fn checkpoint_round_trip_is_bitwise() {
    let dir = tmp_dir("ck-rt");
    for n in [0, 1, 5, 20_001] {
        let c = checkpoint(n, 7);
        let p = dir.join(checkpoint_file_name(n as u64));
        write_checkpoint(&p, &c).unwrap();
        let back = read_checkpoint(&p).unwrap();
        assert_bitwise(&c, &back);
        assert_eq!(back.particles.next_id(), c.particles.next_id());
    }
    // Only the final files, no temporaries.
    assert_eq!(
        listing(&dir),
        vec![
            "checkpoint_0000000000.h5",
            "checkpoint_0000000001.h5",
            "checkpoint_0000000005.h5",
            "checkpoint_0000020001.h5"
        ]
    );
}

#[test]
fn overwrite_is_atomic_and_leaves_no_temp_files() {
    let dir = tmp_dir("ck-atomic");
    let p = dir.join(checkpoint_file_name(3));
    for i in 0..5 {
        let c = checkpoint(10 + i, 3);
        write_checkpoint(&p, &c).unwrap();
        assert_bitwise(&c, &read_checkpoint(&p).unwrap());
        assert_eq!(listing(&dir), vec!["checkpoint_0000000003.h5"]);
    }
    // A failing write (bad input) leaves the previous file intact.
    let mut bad = checkpoint(4, 3);
    bad.extra.insert("a/b".into(), vec![1.0]);
    assert!(matches!(
        write_checkpoint(&p, &bad),
        Err(IoError::InvalidInput { .. })
    ));
    assert_eq!(read_checkpoint(&p).unwrap().particles.len(), 14);
    let mut bad = checkpoint(4, 3);
    bad.particles.h.push(1.0);
    assert!(matches!(
        write_checkpoint(&p, &bad),
        Err(IoError::InvalidInput { .. })
    ));
    assert_eq!(listing(&dir), vec!["checkpoint_0000000003.h5"]);
}

fn expect_err(p: &Path) -> IoError {
    match read_checkpoint(p) {
        Ok(_) => panic!("corrupt file {} read without error", p.display()),
        Err(e) => {
            assert!(
                matches!(e, IoError::Hdf5 { .. } | IoError::Corrupt { .. }),
                "{e}"
            );
            assert_eq!(e.path(), p);
            e
        }
    }
}

#[test]
fn truncated_checkpoint_is_a_typed_error() {
    let dir = tmp_dir("ck-trunc");
    let good = dir.join("good.h5");
    let c = checkpoint(300, 1);
    write_checkpoint(&good, &c).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let bad = dir.join("bad.h5");
    let len = bytes.len();
    let mut cuts: Vec<usize> = vec![
        0,
        1,
        7,
        8,
        47,
        48,
        100,
        512,
        len / 3,
        len / 2,
        len - 8,
        len - 1,
    ];
    cuts.extend((0..len).step_by(97));
    for cut in cuts {
        std::fs::write(&bad, &bytes[..cut]).unwrap();
        expect_err(&bad);
    }
    assert!(matches!(
        read_checkpoint(&dir.join("nope.h5")),
        Err(IoError::Io { .. })
    ));
}

#[test]
fn corrupted_checkpoint_is_detected() {
    let dir = tmp_dir("ck-flip");
    let good = dir.join("good.h5");
    let c = checkpoint(40, 1);
    write_checkpoint(&good, &c).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let bad = dir.join("bad.h5");

    // Flips inside the particle payload must be caught by the checksum.
    let needle = c.particles.rho[5].to_le_bytes();
    let at = bytes
        .windows(8)
        .position(|w| w == needle)
        .expect("rho payload present");
    for (i, mask) in [(0, 0x01u8), (3, 0x80), (7, 0x40)] {
        let mut b = bytes.clone();
        b[at + i] ^= mask;
        std::fs::write(&bad, &b).unwrap();
        let e = expect_err(&bad);
        assert!(matches!(e, IoError::Corrupt { .. }), "{e}");
    }

    // A flip anywhere in the file must never panic, and must either be an
    // error or leave the decoded content unchanged (bytes HDF5 never reads).
    let mut errors = 0;
    for pos in 0..bytes.len() {
        let mut b = bytes.clone();
        b[pos] ^= 0x5a;
        std::fs::write(&bad, &b).unwrap();
        match read_checkpoint(&bad) {
            Err(IoError::Hdf5 { .. } | IoError::Corrupt { .. }) => errors += 1,
            Err(e) => panic!("unexpected error kind at byte {pos}: {e}"),
            Ok(back) => assert_bitwise(&c, &back),
        }
    }
    assert!(errors > bytes.len() * 9 / 10, "{errors} of {}", bytes.len());

    // A valid HDF5 file that is not a checkpoint.
    let snap = dir.join("snap.vtkhdf");
    let meta = SnapshotMeta {
        time: 0.0,
        step: 0,
        case_name: "x",
        code_version: "x",
        config: "x",
    };
    write_snapshot(&snap, &c.particles, &meta, &FieldSelection::default(), None).unwrap();
    assert!(matches!(
        read_checkpoint(&snap),
        Err(IoError::Corrupt { .. })
    ));
}

#[test]
fn latest_checkpoint_skips_corrupt_newest() {
    let dir = tmp_dir("ck-latest");
    assert_eq!(latest_checkpoint(&dir), None);
    assert_eq!(latest_checkpoint(&dir.join("missing")), None);
    for step in [10, 20, 30] {
        write_checkpoint(&dir.join(checkpoint_file_name(step)), &checkpoint(8, step)).unwrap();
    }
    assert_eq!(
        latest_checkpoint(&dir),
        Some(dir.join("checkpoint_0000000030.h5"))
    );
    // Newest is truncated, a leftover temporary and a foreign file are ignored.
    let newest = dir.join(checkpoint_file_name(30));
    let bytes = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(dir.join(".checkpoint_0000000040.h5.123.0.tmp"), &bytes).unwrap();
    std::fs::write(dir.join("checkpoint_latest.h5"), &bytes).unwrap();
    let (p, c) = latest_checkpoint_loaded(&dir).unwrap();
    assert_eq!(p, dir.join("checkpoint_0000000020.h5"));
    assert_eq!(c.step, 20);
    // Steps beyond 10 digits still sort numerically.
    write_checkpoint(
        &dir.join(checkpoint_file_name(12_345_678_901)),
        &checkpoint(2, 1),
    )
    .unwrap();
    assert_eq!(
        latest_checkpoint(&dir),
        Some(dir.join("checkpoint_12345678901.h5"))
    );
    assert_eq!(
        parse_checkpoint_file_name("checkpoint_0000000020.h5"),
        Some(20)
    );
    assert_eq!(parse_checkpoint_file_name("checkpoint_.h5"), None);
    assert_eq!(parse_checkpoint_file_name("checkpoint_12a.h5"), None);
}
