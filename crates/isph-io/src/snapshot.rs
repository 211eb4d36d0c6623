//! VTKHDF PolyData snapshots and the `.vtkhdf.series` index.

use crate::atomic::{atomic_write, atomic_write_bytes};
use crate::IoError;
use hdf5_pure::{
    make_f64_type, make_i64_type, AttrValue, DatasetBuilder, FileBuilder, GroupBuilder,
};
use isph_core::Particles;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// VTKHDF format version written to `/VTKHDF@Version`.
pub const VTKHDF_VERSION: [i64; 2] = [2, 2];

/// Largest `config` string stored as an attribute of `/isph`; longer ones
/// go to the dataset `/isph/config` (HDF5 header messages are limited to
/// 64 KiB).
pub const CONFIG_ATTR_MAX: usize = 60_000;

/// Rows per chunk for compressed datasets.
const CHUNK_ROWS: u64 = 1 << 16;

/// Run metadata stored with every snapshot (group `/isph`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapshotMeta<'a> {
    /// Simulation time of the snapshot.
    pub time: f64,
    /// Time-step index.
    pub step: u64,
    /// Name of the case.
    pub case_name: &'a str,
    /// Version string of the code that wrote the file.
    pub code_version: &'a str,
    /// Full resolved case configuration (any text: RON, JSON, ...).
    pub config: &'a str,
}

/// Which `PointData` arrays a snapshot contains. `Default` selects all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct FieldSelection {
    /// `velocity`: N×3 f64 (z = 0).
    pub velocity: bool,
    /// `pressure`: N f64.
    pub pressure: bool,
    /// `mass`: N f64.
    pub mass: bool,
    /// `h`: N f64 smoothing length.
    pub h: bool,
    /// `density`: N f64.
    pub density: bool,
    /// `kind`: N i32 ([`isph_core::ParticleKind`] as its `u8` value).
    pub kind: bool,
    /// `id`: N i64.
    pub id: bool,
}

impl Default for FieldSelection {
    fn default() -> Self {
        Self::all()
    }
}

impl FieldSelection {
    /// Every array.
    pub const fn all() -> Self {
        Self {
            velocity: true,
            pressure: true,
            mass: true,
            h: true,
            density: true,
            kind: true,
            id: true,
        }
    }
    /// No `PointData` arrays at all (points only).
    pub const fn none() -> Self {
        Self {
            velocity: false,
            pressure: false,
            mass: false,
            h: false,
            density: false,
            kind: false,
            id: false,
        }
    }
}

/// Arrays of a snapshot beyond the particle fields: the zone of each point
/// and the outlines of solid bodies. `Default`: none.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SnapshotExtras<'a> {
    /// `PointData/zone` (`[N]` i32): the segment whose zone a fluid particle
    /// belongs to, −1 for none (far from every body, buffers).
    pub zone: Option<&'a [i32]>,
    /// Closed outlines in world coordinates, one per body: written to
    /// `/isph/body_outline` (`[M, 3]` f64, all vertices, body after body) and
    /// `/isph/body_outline_offsets` (`[B + 1]` i64; body `b`'s vertices are rows
    /// `offsets[b]..offsets[b+1]`). Nothing is written when empty.
    pub outlines: &'a [Vec<isph_core::DVec2>],
}

/// Apply the optional deflate filter to a dataset with `n` rows of
/// `cols` components (`cols == 0`: rank 1).
fn compress(ds: &mut DatasetBuilder, n: usize, cols: u64, level: Option<u8>) {
    if let Some(level) = level {
        if n > 0 {
            let rows = (n as u64).min(CHUNK_ROWS);
            if cols == 0 {
                ds.with_chunks(&[rows]);
            } else {
                ds.with_chunks(&[rows, cols]);
            }
            ds.with_shuffle().with_deflate(u32::from(level));
        }
    }
}

fn f64_dataset(g: &mut GroupBuilder, name: &str, data: &[f64], level: Option<u8>) {
    let ds = g.create_dataset(name);
    if data.is_empty() {
        ds.with_dtype(make_f64_type()).with_shape(&[0]);
    } else {
        ds.with_f64_data(data);
        compress(ds, data.len(), 0, level);
    }
}

fn vec3_dataset(g: &mut GroupBuilder, name: &str, xy: &[isph_core::DVec2], level: Option<u8>) {
    let ds = g.create_dataset(name);
    if xy.is_empty() {
        ds.with_dtype(make_f64_type()).with_shape(&[0, 3]);
    } else {
        let flat: Vec<f64> = xy.iter().flat_map(|v| [v.x, v.y, 0.0]).collect();
        ds.with_f64_data(&flat).with_shape(&[xy.len() as u64, 3]);
        compress(ds, xy.len(), 3, level);
    }
}

fn i64_dataset(g: &mut GroupBuilder, name: &str, data: &[i64], level: Option<u8>) {
    let ds = g.create_dataset(name);
    if data.is_empty() {
        ds.with_dtype(make_i64_type()).with_shape(&[0]);
    } else {
        ds.with_i64_data(data);
        compress(ds, data.len(), 0, level);
    }
}

/// A VTKHDF topology group (`Vertices`, `Lines`, ...) with `n` one-point
/// cells (`n == 0` for an empty group).
fn topology(parent: &mut GroupBuilder, name: &str, n: usize, level: Option<u8>) {
    let mut g = parent.create_group(name);
    g.create_dataset("NumberOfCells").with_i64_data(&[n as i64]);
    g.create_dataset("NumberOfConnectivityIds")
        .with_i64_data(&[n as i64]);
    let offsets: Vec<i64> = (0..=n as i64).collect();
    i64_dataset(&mut g, "Offsets", &offsets, level);
    let conn: Vec<i64> = (0..n as i64).collect();
    i64_dataset(&mut g, "Connectivity", &conn, level);
    parent.add_group(g.finish());
}

/// Write one particle snapshot as a VTKHDF 2.2 `PolyData` file, atomically.
///
/// `compression`: `None` stores contiguous datasets; `Some(level)` with
/// `level` in `0..=9` chunks the per-particle arrays and applies the HDF5
/// shuffle + deflate filters (readable by any HDF5 build with zlib,
/// including ParaView's and h5py's).
///
/// Layout (all integers i64 unless noted):
///
/// ```text
/// /VTKHDF                      @Version = [2, 2], @Type = "PolyData" (fixed ASCII)
///   NumberOfPoints  [1]        = N
///   Points          [N,3] f64  (x, y, 0)
///   Vertices/ NumberOfCells [1] = N, NumberOfConnectivityIds [1] = N,
///             Offsets [N+1] = 0..=N, Connectivity [N] = 0..N
///   Lines/ Polygons/ Strips/   same datasets, zero cells (Offsets = [0])
///   PointData/ velocity [N,3] f64, pressure, mass, h, density [N] f64,
///              kind [N] i32, id [N] i64          (subset per FieldSelection)
///              zone [N] i32                      (write_snapshot_with only)
/// /isph                        @time f64, @step u64, @case_name, @code_version,
///                              @config (UTF-8 strings; config longer than
///                              CONFIG_ATTR_MAX goes to dataset /isph/config)
///   body_outline [M,3] f64, body_outline_offsets [B+1]   (write_snapshot_with only)
/// ```
pub fn write_snapshot(
    path: &Path,
    ps: &Particles,
    meta: &SnapshotMeta,
    fields: &FieldSelection,
    compression: Option<u8>,
) -> Result<(), IoError> {
    write_snapshot_with(
        path,
        ps,
        meta,
        fields,
        compression,
        &SnapshotExtras::default(),
    )
}

/// [`write_snapshot`] with the arrays of `extras` (a zone per point, body
/// outlines; see [`SnapshotExtras`]). A zone array must have one entry per
/// point.
pub fn write_snapshot_with(
    path: &Path,
    ps: &Particles,
    meta: &SnapshotMeta,
    fields: &FieldSelection,
    compression: Option<u8>,
    extras: &SnapshotExtras,
) -> Result<(), IoError> {
    ps.validate()
        .map_err(|e| IoError::invalid(path, e.to_string()))?;
    if let Some(level) = compression {
        if level > 9 {
            return Err(IoError::invalid(
                path,
                format!("deflate level {level} out of range 0..=9"),
            ));
        }
    }
    let n = ps.len();
    let level = compression;
    if let Some(z) = extras.zone {
        if z.len() != n {
            return Err(IoError::invalid(
                path,
                format!("zone has {} entries for {n} points", z.len()),
            ));
        }
    }

    let mut fb = FileBuilder::new();
    let mut vtk = fb.create_group("VTKHDF");
    vtk.set_attr("Version", AttrValue::I64Array(VTKHDF_VERSION.to_vec()));
    vtk.set_attr("Type", AttrValue::AsciiString("PolyData".into()));
    vtk.create_dataset("NumberOfPoints")
        .with_i64_data(&[n as i64]);
    vec3_dataset(&mut vtk, "Points", &ps.pos, level);
    topology(&mut vtk, "Vertices", n, level);
    for name in ["Lines", "Polygons", "Strips"] {
        topology(&mut vtk, name, 0, level);
    }

    let mut pd = vtk.create_group("PointData");
    if fields.velocity {
        vec3_dataset(&mut pd, "velocity", &ps.vel, level);
    }
    if fields.pressure {
        f64_dataset(&mut pd, "pressure", &ps.p, level);
    }
    if fields.mass {
        f64_dataset(&mut pd, "mass", &ps.m, level);
    }
    if fields.h {
        f64_dataset(&mut pd, "h", &ps.h, level);
    }
    if fields.density {
        f64_dataset(&mut pd, "density", &ps.rho, level);
    }
    if fields.kind {
        let kind: Vec<i32> = ps.kind.iter().map(|&k| i32::from(k as u8)).collect();
        let ds = pd.create_dataset("kind");
        if kind.is_empty() {
            ds.with_dtype(hdf5_pure::make_i32_type()).with_shape(&[0]);
        } else {
            ds.with_i32_data(&kind);
            compress(ds, n, 0, level);
        }
    }
    if fields.id {
        let mut ids = Vec::with_capacity(n);
        for &id in &ps.id {
            let v = i64::try_from(id)
                .map_err(|_| IoError::invalid(path, format!("particle id {id} exceeds i64")))?;
            ids.push(v);
        }
        i64_dataset(&mut pd, "id", &ids, level);
    }
    if let Some(z) = extras.zone {
        let ds = pd.create_dataset("zone");
        if z.is_empty() {
            ds.with_dtype(hdf5_pure::make_i32_type()).with_shape(&[0]);
        } else {
            ds.with_i32_data(z);
            compress(ds, n, 0, level);
        }
    }
    vtk.add_group(pd.finish());
    fb.add_group(vtk.finish());

    let mut isph = fb.create_group("isph");
    isph.set_attr("time", AttrValue::F64(meta.time));
    isph.set_attr("step", AttrValue::U64(meta.step));
    isph.set_attr("case_name", AttrValue::String(meta.case_name.into()));
    isph.set_attr("code_version", AttrValue::String(meta.code_version.into()));
    if meta.config.len() <= CONFIG_ATTR_MAX {
        isph.set_attr("config", AttrValue::String(meta.config.into()));
    } else {
        isph.create_dataset("config")
            .with_u8_data(meta.config.as_bytes());
    }
    if !extras.outlines.is_empty() {
        let all: Vec<isph_core::DVec2> = extras.outlines.iter().flatten().copied().collect();
        vec3_dataset(&mut isph, "body_outline", &all, None);
        let mut offsets = vec![0i64];
        for o in extras.outlines {
            offsets.push(offsets[offsets.len() - 1] + o.len() as i64);
        }
        i64_dataset(&mut isph, "body_outline_offsets", &offsets, None);
    }
    fb.add_group(isph.finish());

    atomic_write(path, |w| {
        fb.finish_to(w).map_err(|e| IoError::hdf5(path, e))
    })
}

/// Metadata read back from a snapshot's `/isph` group.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotInfo {
    pub time: f64,
    pub step: u64,
    pub case_name: String,
    pub code_version: String,
    pub config: String,
    /// `NumberOfPoints`.
    pub n_points: u64,
}

/// Read the metadata of a snapshot written by [`write_snapshot`].
pub fn read_snapshot_info(path: &Path) -> Result<SnapshotInfo, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    crate::guard(path, || {
        let f = hdf5_pure::File::from_bytes(bytes).map_err(|e| IoError::hdf5(path, e))?;
        let g = f.group("isph").map_err(|e| IoError::hdf5(path, e))?;
        let attrs = g.attrs().map_err(|e| IoError::hdf5(path, e))?;
        let get_str = |k: &str| {
            attrs
                .get(k)
                .and_then(AttrValue::as_str)
                .map(str::to_owned)
                .ok_or_else(|| IoError::corrupt(path, format!("missing attribute /isph@{k}")))
        };
        let time = attrs
            .get("time")
            .and_then(AttrValue::as_f64)
            .ok_or_else(|| IoError::corrupt(path, "missing attribute /isph@time"))?;
        let step = attrs
            .get("step")
            .and_then(AttrValue::as_u64)
            .ok_or_else(|| IoError::corrupt(path, "missing attribute /isph@step"))?;
        let config = match get_str("config") {
            Ok(s) => s,
            Err(_) => {
                let raw = f
                    .dataset("isph/config")
                    .and_then(|d| d.read_u8())
                    .map_err(|e| IoError::hdf5(path, e))?;
                String::from_utf8(raw)
                    .map_err(|_| IoError::corrupt(path, "/isph/config is not UTF-8"))?
            }
        };
        let np = f
            .dataset("VTKHDF/NumberOfPoints")
            .and_then(|d| d.read_u64())
            .map_err(|e| IoError::hdf5(path, e))?;
        let n_points = *np
            .first()
            .ok_or_else(|| IoError::corrupt(path, "empty NumberOfPoints"))?;
        Ok(SnapshotInfo {
            time,
            step,
            case_name: get_str("case_name")?,
            code_version: get_str("code_version")?,
            config,
            n_points,
        })
    })
}

/// Conventional snapshot file name for a step: `snap_<step:06>.vtkhdf`.
pub fn snapshot_file_name(step: u64) -> String {
    format!("snap_{step:06}.vtkhdf")
}

/// One entry of a [`SeriesIndex`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesEntry {
    /// File name, relative to the directory of the `.series` file.
    pub name: String,
    /// Simulation time.
    pub time: f64,
}

/// The ParaView file-series index (`<name>.vtkhdf.series`), a JSON document
/// `{"file-series-version": "1.0", "files": [{"name": "...", "time": t}, ...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesIndex {
    #[serde(rename = "file-series-version")]
    version: String,
    #[serde(rename = "files")]
    entries: Vec<SeriesEntry>,
}

impl Default for SeriesIndex {
    fn default() -> Self {
        Self::new()
    }
}

impl SeriesIndex {
    /// An empty index.
    pub fn new() -> Self {
        Self {
            version: "1.0".into(),
            entries: Vec::new(),
        }
    }

    /// Append a file.
    pub fn push(&mut self, name: impl Into<String>, time: f64) {
        self.entries.push(SeriesEntry {
            name: name.into(),
            time,
        });
    }

    /// The entries in order.
    pub fn entries(&self) -> &[SeriesEntry] {
        &self.entries
    }

    /// Drop every entry later than `time` (used on restart from a
    /// checkpoint, before new snapshots are appended).
    pub fn truncate_after(&mut self, time: f64) {
        self.entries.retain(|e| e.time <= time);
    }

    /// Write the index as JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        let mut text = serde_json::to_string_pretty(self).map_err(|e| IoError::Json {
            path: path.to_path_buf(),
            source: e,
        })?;
        text.push('\n');
        atomic_write_bytes(path, text.as_bytes())
    }

    /// Read an index written by [`SeriesIndex::write`] (or by ParaView tools).
    pub fn read(path: &Path) -> Result<Self, IoError> {
        let text = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
        serde_json::from_slice(&text).map_err(|e| IoError::Json {
            path: path.to_path_buf(),
            source: e,
        })
    }
}
