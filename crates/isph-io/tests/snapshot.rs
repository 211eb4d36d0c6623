mod common;

use common::{listing, sample, tmp_dir};
use hdf5_pure::{AttrValue, File};
use isph_io::{
    read_snapshot_info, snapshot_file_name, write_snapshot, FieldSelection, IoError, SeriesIndex,
    SnapshotMeta, CONFIG_ATTR_MAX,
};

fn meta<'a>(config: &'a str) -> SnapshotMeta<'a> {
    SnapshotMeta {
        time: 0.125 + 1e-17,
        step: 42,
        case_name: "poiseuille",
        code_version: "0.1.0+test",
        config,
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn check_snapshot(path: &std::path::Path, ps: &isph_core::Particles, compressed: bool) {
    let n = ps.len();
    let f = File::open(path).unwrap();
    let vtk = f.group("VTKHDF").unwrap();
    let attrs = vtk.attrs().unwrap();
    assert_eq!(attrs["Version"].to_i64s().unwrap(), vec![2, 2]);
    assert_eq!(attrs["Type"], AttrValue::AsciiString("PolyData".into()));
    assert_eq!(
        f.dataset("VTKHDF/NumberOfPoints")
            .unwrap()
            .read_i64()
            .unwrap(),
        vec![n as i64]
    );
    let pts = f.dataset("VTKHDF/Points").unwrap();
    assert_eq!(pts.shape().unwrap(), vec![n as u64, 3]);
    let want: Vec<f64> = ps.pos.iter().flat_map(|v| [v.x, v.y, 0.0]).collect();
    assert_eq!(bits(&pts.read_f64().unwrap()), bits(&want));
    assert_eq!(!pts.filters().is_empty(), compressed && n > 0);

    let rd = |p: &str| f.dataset(p).unwrap().read_i64().unwrap();
    assert_eq!(rd("VTKHDF/Vertices/NumberOfCells"), vec![n as i64]);
    assert_eq!(
        rd("VTKHDF/Vertices/NumberOfConnectivityIds"),
        vec![n as i64]
    );
    assert_eq!(
        rd("VTKHDF/Vertices/Offsets"),
        (0..=n as i64).collect::<Vec<_>>()
    );
    assert_eq!(
        rd("VTKHDF/Vertices/Connectivity"),
        (0..n as i64).collect::<Vec<_>>()
    );
    for t in ["Lines", "Polygons", "Strips"] {
        assert_eq!(rd(&format!("VTKHDF/{t}/NumberOfCells")), vec![0]);
        assert_eq!(rd(&format!("VTKHDF/{t}/NumberOfConnectivityIds")), vec![0]);
        assert_eq!(rd(&format!("VTKHDF/{t}/Offsets")), vec![0]);
        assert!(rd(&format!("VTKHDF/{t}/Connectivity")).is_empty());
    }

    let pd = |name: &str| f.dataset(&format!("VTKHDF/PointData/{name}")).unwrap();
    let vel = pd("velocity");
    assert_eq!(vel.shape().unwrap(), vec![n as u64, 3]);
    let want: Vec<f64> = ps.vel.iter().flat_map(|v| [v.x, v.y, 0.0]).collect();
    assert_eq!(bits(&vel.read_f64().unwrap()), bits(&want));
    for (name, col) in [
        ("pressure", &ps.p),
        ("mass", &ps.m),
        ("h", &ps.h),
        ("density", &ps.rho),
    ] {
        assert_eq!(bits(&pd(name).read_f64().unwrap()), bits(col), "{name}");
    }
    let kinds: Vec<i32> = ps.kind.iter().map(|&k| k as i32).collect();
    assert_eq!(pd("kind").read_i32().unwrap(), kinds);
    let ids: Vec<i64> = ps.id.iter().map(|&i| i as i64).collect();
    assert_eq!(pd("id").read_i64().unwrap(), ids);

    let isph = f.group("isph").unwrap().attrs().unwrap();
    assert_eq!(
        isph["time"].as_f64().unwrap().to_bits(),
        (0.125f64 + 1e-17).to_bits()
    );
    assert_eq!(isph["step"].as_u64(), Some(42));
    assert_eq!(isph["case_name"].as_str(), Some("poiseuille"));
    assert_eq!(isph["code_version"].as_str(), Some("0.1.0+test"));
    assert_eq!(isph["config"].as_str(), Some("(dx: 0.01)"));
}

#[test]
fn snapshot_round_trip_uncompressed_and_compressed() {
    let dir = tmp_dir("snap");
    let ps = sample(100_003);
    let fields = FieldSelection::default();
    let a = dir.join(snapshot_file_name(42));
    write_snapshot(&a, &ps, &meta("(dx: 0.01)"), &fields, None).unwrap();
    check_snapshot(&a, &ps, false);
    let b = dir.join("compressed.vtkhdf");
    write_snapshot(&b, &ps, &meta("(dx: 0.01)"), &fields, Some(6)).unwrap();
    check_snapshot(&b, &ps, true);
    assert!(std::fs::metadata(&b).unwrap().len() < std::fs::metadata(&a).unwrap().len());
    let info = read_snapshot_info(&a).unwrap();
    assert_eq!(info.n_points, ps.len() as u64);
    assert_eq!(info.step, 42);
    assert_eq!(info.config, "(dx: 0.01)");
    assert_eq!(
        listing(&dir),
        vec!["compressed.vtkhdf", "snap_000042.vtkhdf"]
    );
}

#[test]
fn snapshot_small_and_empty() {
    let dir = tmp_dir("snap-small");
    for n in [0, 1, 5] {
        let ps = sample(n);
        let p = dir.join(format!("s{n}.vtkhdf"));
        for c in [None, Some(1)] {
            write_snapshot(&p, &ps, &meta("(dx: 0.01)"), &FieldSelection::default(), c).unwrap();
            check_snapshot(&p, &ps, c.is_some());
        }
    }
}

#[test]
fn snapshot_field_selection() {
    let dir = tmp_dir("snap-fields");
    let ps = sample(10);
    let p = dir.join("s.vtkhdf");
    let fields = FieldSelection {
        velocity: true,
        kind: true,
        ..FieldSelection::none()
    };
    write_snapshot(&p, &ps, &meta("x"), &fields, None).unwrap();
    let f = File::open(&p).unwrap();
    let mut names = f.group("VTKHDF/PointData").unwrap().datasets().unwrap();
    names.sort();
    assert_eq!(names, vec!["kind", "velocity"]);
    write_snapshot(&p, &ps, &meta("x"), &FieldSelection::none(), None).unwrap();
    let f = File::open(&p).unwrap();
    assert!(f
        .group("VTKHDF/PointData")
        .unwrap()
        .datasets()
        .unwrap()
        .is_empty());
}

#[test]
fn snapshot_long_config_goes_to_dataset() {
    let dir = tmp_dir("snap-config");
    let long: String = "abcdefghij\n".repeat(CONFIG_ATTR_MAX / 5);
    let p = dir.join("s.vtkhdf");
    write_snapshot(
        &p,
        &sample(3),
        &meta(&long),
        &FieldSelection::default(),
        None,
    )
    .unwrap();
    assert_eq!(read_snapshot_info(&p).unwrap().config, long);
}

#[test]
fn snapshot_rejects_bad_input() {
    let dir = tmp_dir("snap-bad");
    let p = dir.join("s.vtkhdf");
    let mut ps = sample(4);
    let e = write_snapshot(&p, &ps, &meta("x"), &FieldSelection::default(), Some(10)).unwrap_err();
    assert!(matches!(e, IoError::InvalidInput { .. }), "{e}");
    ps.p.pop();
    let e = write_snapshot(&p, &ps, &meta("x"), &FieldSelection::default(), None).unwrap_err();
    assert!(matches!(e, IoError::InvalidInput { .. }), "{e}");
    assert_eq!(e.path(), p.as_path());
    let e = write_snapshot(
        &dir.join("missing/s.vtkhdf"),
        &sample(2),
        &meta("x"),
        &FieldSelection::default(),
        None,
    )
    .unwrap_err();
    assert!(matches!(e, IoError::Io { .. }), "{e}");
    assert!(listing(&dir).is_empty(), "{:?}", listing(&dir));
}

#[test]
fn series_index_json() {
    let dir = tmp_dir("series");
    let mut s = SeriesIndex::new();
    s.push("snap_000000.vtkhdf", 0.0);
    s.push("snap_000010.vtkhdf", 0.1);
    s.push("snap_000020.vtkhdf", 0.2);
    let p = dir.join("run.vtkhdf.series");
    s.write(&p).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    assert_eq!(v["file-series-version"], "1.0");
    assert_eq!(v["files"][1]["name"], "snap_000010.vtkhdf");
    assert_eq!(v["files"][1]["time"], 0.1);
    let mut back = SeriesIndex::read(&p).unwrap();
    assert_eq!(back, s);
    back.truncate_after(0.1);
    assert_eq!(back.entries().len(), 2);
    assert_eq!(listing(&dir), vec!["run.vtkhdf.series"]);
    std::fs::write(&p, b"{not json").unwrap();
    assert!(matches!(SeriesIndex::read(&p), Err(IoError::Json { .. })));
}

#[test]
fn snapshot_zone_and_body_outline() {
    use isph_io::{write_snapshot_with, SnapshotExtras};
    let dir = tmp_dir("snap-zone");
    let ps = sample(10);
    let p = dir.join("s.vtkhdf");
    let zone: Vec<i32> = (0..10).map(|i| if i % 3 == 0 { -1 } else { i }).collect();
    let outlines = vec![
        vec![
            isph_core::DVec2::new(0.0, 0.0),
            isph_core::DVec2::new(1.0, 0.0),
            isph_core::DVec2::new(0.0, 1.0),
        ],
        vec![
            isph_core::DVec2::new(2.0, 0.0),
            isph_core::DVec2::new(3.0, 0.0),
            isph_core::DVec2::new(3.0, 1.0),
            isph_core::DVec2::new(2.0, 1.0),
        ],
    ];
    let extras = SnapshotExtras {
        zone: Some(&zone),
        outlines: &outlines,
    };
    write_snapshot_with(
        &p,
        &ps,
        &meta("x"),
        &FieldSelection::none(),
        Some(4),
        &extras,
    )
    .unwrap();
    let f = File::open(&p).unwrap();
    let z = f
        .dataset("VTKHDF/PointData/zone")
        .unwrap()
        .read_i32()
        .unwrap();
    assert_eq!(z, zone);
    let o = f.dataset("isph/body_outline").unwrap().read_f64().unwrap();
    assert_eq!(o.len(), 7 * 3);
    assert_eq!(&o[9..12], &[2.0, 0.0, 0.0]);
    let off = f
        .dataset("isph/body_outline_offsets")
        .unwrap()
        .read_i64()
        .unwrap();
    assert_eq!(off, vec![0, 3, 7]);
    // a zone array of the wrong length is refused, nothing written
    let q = dir.join("t.vtkhdf");
    let short = SnapshotExtras {
        zone: Some(&zone[..9]),
        outlines: &[],
    };
    assert!(
        write_snapshot_with(&q, &ps, &meta("x"), &FieldSelection::none(), None, &short).is_err()
    );
    assert!(!q.exists());
    // without extras there is neither a zone nor an outline
    write_snapshot(&p, &ps, &meta("x"), &FieldSelection::all(), None).unwrap();
    let f = File::open(&p).unwrap();
    assert!(f.dataset("VTKHDF/PointData/zone").is_err());
    assert!(f.dataset("isph/body_outline").is_err());
}
