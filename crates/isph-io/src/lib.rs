//! # isph-io
//!
//! File formats of the isph workspace. Only the driver performs I/O; this
//! crate provides the formats and the reading/writing functions it calls.
//! Everything is written with the pure-Rust HDF5 implementation
//! [`hdf5_pure`] (no C library) and every file is replaced **atomically**
//! ([`atomic_write`]: temporary file in the same directory, fsync, rename,
//! directory fsync), so a reader never sees a half-written file under its
//! final name.
//!
//! ## Snapshots: VTKHDF 2.2 `PolyData` ([`write_snapshot`])
//!
//! Opened directly by ParaView / VTK's `vtkHDFReader`. Each particle is a
//! point with one vertex cell:
//!
//! ```text
//! /VTKHDF                       @Version = [2, 2] (int64), @Type = "PolyData"
//!                               (fixed-length ASCII string)
//!   NumberOfPoints   [1] i64    = N
//!   Points           [N,3] f64  (x, y, 0)
//!   Vertices/  NumberOfCells [1] = N, NumberOfConnectivityIds [1] = N,
//!              Offsets [N+1] i64 = 0..=N, Connectivity [N] i64 = 0..N
//!   Lines/ Polygons/ Strips/    zero cells: counts 0, Offsets = [0],
//!                               Connectivity = []
//!   PointData/ velocity [N,3] f64, pressure/mass/h/density [N] f64,
//!              kind [N] i32, id [N] i64   (subset chosen by FieldSelection)
//! /isph                         @time f64, @step u64, @case_name, @code_version,
//!                               @config (UTF-8 strings)
//! ```
//!
//! Optional compression: shuffle + deflate (levels 0–9) on chunked
//! per-particle datasets. A series of snapshots is indexed by a
//! `.vtkhdf.series` JSON file ([`SeriesIndex`]):
//! `{"file-series-version": "1.0", "files": [{"name": "snap_000010.vtkhdf", "time": 0.1}, ...]}`.
//!
//! ## Checkpoints: HDF5 ([`write_checkpoint`] / [`read_checkpoint`])
//!
//! ```text
//! /  @format = "isph-checkpoint", @format_version = 1, @time, @step,
//!    @last_dt, @next_id, @n_particles, @checksum_crc32
//!   particles/  id u64 [N], kind u8 [N], pos f64 [N,2], vel f64 [N,2],
//!               p, m, h, rho f64 [N]
//!   text/       controller_state, config, code_version: UTF-8 bytes (u8 [len])
//!   extra/      <name> f64 [len]   (free-form named arrays)
//! ```
//!
//! All values round-trip bit for bit. The CRC-32 in `@checksum_crc32`
//! covers every value in a canonical order; together with HDF5's own
//! metadata checksums and shape checks, a truncated or corrupted file is
//! reported as an [`IoError`], never a panic. Files are named
//! `checkpoint_<step:010>.h5` ([`checkpoint_file_name`]);
//! [`latest_checkpoint`] finds the newest one that verifies.
//!
//! ## Example
//!
//! A snapshot and a checkpoint of three particles, written to a temporary
//! directory and read back:
//!
//! ```rust
//! use isph_core::{DVec2, ParticleInit, ParticleKind, Particles};
//! use isph_io::{
//!     checkpoint_file_name, latest_checkpoint_loaded, read_snapshot_info, snapshot_file_name,
//!     write_checkpoint, write_snapshot, Checkpoint, FieldSelection, SnapshotMeta,
//! };
//!
//! let dir = std::env::temp_dir().join(format!("isph-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let mut ps = Particles::new();
//! for i in 0..3 {
//!     let x = i as f64;
//!     ps.push(ParticleInit {
//!         kind: ParticleKind::Fluid,
//!         pos: DVec2::new(0.1 * x, 1.0 / 3.0),
//!         vel: DVec2::new(x.sin(), -1e-300),
//!         p: std::f64::consts::PI * x,
//!         m: 0.01,
//!         h: 0.015,
//!         rho: 1.0,
//!     });
//! }
//!
//! // snapshot (VTKHDF, deflate level 4)
//! let snap = dir.join(snapshot_file_name(7));
//! let meta = SnapshotMeta {
//!     time: 0.25,
//!     step: 7,
//!     case_name: "demo",
//!     code_version: "0.1.0",
//!     config: "Case(name: \"demo\")",
//! };
//! write_snapshot(&snap, &ps, &meta, &FieldSelection::all(), Some(4)).unwrap();
//! let info = read_snapshot_info(&snap).unwrap();
//! assert_eq!((info.n_points, info.step, info.time), (3, 7, 0.25));
//! assert_eq!(info.config, meta.config);
//!
//! // checkpoint: every value comes back bit for bit, the id counter too
//! let ck = Checkpoint {
//!     particles: ps,
//!     time: 0.25,
//!     step: 7,
//!     last_dt: 1e-3,
//!     controller_state: "{}".into(),
//!     config: meta.config.into(),
//!     code_version: "0.1.0".into(),
//!     ..Checkpoint::default()
//! };
//! write_checkpoint(&dir.join(checkpoint_file_name(7)), &ck).unwrap();
//! let (path, back) = latest_checkpoint_loaded(&dir).unwrap();
//! assert!(path.ends_with("checkpoint_0000000007.h5"));
//! assert_eq!(back, ck);
//! assert_eq!(back.particles.next_id(), 3);
//! assert_eq!(back.particles.vel[1].y.to_bits(), (-1e-300f64).to_bits());
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

mod atomic;
mod checkpoint;
mod error;
mod snapshot;

pub use atomic::{
    atomic_write, atomic_write_bytes, simulate_free_space, simulated_free_space, TEMP_PREFIX,
    TEMP_SUFFIX,
};
pub use checkpoint::{
    checkpoint_file_name, latest_checkpoint, latest_checkpoint_loaded, list_checkpoints,
    parse_checkpoint_file_name, read_checkpoint, write_checkpoint, Checkpoint, CHECKPOINT_FORMAT,
    CHECKPOINT_FORMAT_VERSION,
};
pub use error::IoError;
pub use snapshot::{
    read_snapshot_info, snapshot_file_name, write_snapshot, write_snapshot_with, FieldSelection,
    SeriesEntry, SeriesIndex, SnapshotExtras, SnapshotInfo, SnapshotMeta, CONFIG_ATTR_MAX,
    VTKHDF_VERSION,
};

/// Run a decoder over untrusted bytes, turning a panic inside the HDF5
/// parser into [`IoError::Corrupt`] (defence in depth: malformed input must
/// never abort the driver).
pub(crate) fn guard<T>(
    path: &std::path::Path,
    f: impl FnOnce() -> Result<T, IoError>,
) -> Result<T, IoError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(IoError::corrupt(
                path,
                format!("HDF5 decoder panicked: {msg}"),
            ))
        }
    }
}
