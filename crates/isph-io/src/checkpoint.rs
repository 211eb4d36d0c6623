//! Bit-exact restart checkpoints.

use crate::atomic::atomic_write;
use crate::IoError;
use hdf5_pure::{make_f64_type, make_u64_type, make_u8_type, AttrValue, FileBuilder, GroupBuilder};
use isph_core::{DVec2, ParticleKind, Particles};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Value of the root attribute `format`.
pub const CHECKPOINT_FORMAT: &str = "isph-checkpoint";
/// Value of the root attribute `format_version`.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 1;

/// Everything needed to continue a run exactly where it stopped.
///
/// All floating-point values round-trip bit for bit (they are stored as
/// raw IEEE-754 little-endian doubles); the particle id counter
/// ([`Particles::next_id`]) is restored too.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Checkpoint {
    /// All particle columns and the id counter.
    pub particles: Particles,
    /// Simulation time at the end of step `step`.
    pub time: f64,
    /// Number of completed steps.
    pub step: u64,
    /// The last time step taken.
    pub last_dt: f64,
    /// Serialised controller state (the driver's own JSON/RON text, e.g.
    /// the relaxed driving force).
    pub controller_state: String,
    /// Further named f64 arrays (open-boundary buffer state, ...). Names
    /// must be valid HDF5 link names: non-empty, not `.`, no `/`.
    pub extra: BTreeMap<String, Vec<f64>>,
    /// Full resolved case configuration text.
    pub config: String,
    /// Version string of the code that wrote the checkpoint.
    pub code_version: String,
}

/// Conventional checkpoint file name: `checkpoint_<step:010>.h5`.
pub fn checkpoint_file_name(step: u64) -> String {
    format!("checkpoint_{step:010}.h5")
}

/// Parse a checkpoint file name back to its step (`checkpoint_<digits>.h5`).
pub fn parse_checkpoint_file_name(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("checkpoint_")?.strip_suffix(".h5")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Canonical payload digest (CRC-32) over every value the checkpoint
/// holds, in a fixed order, little-endian.
fn checksum(c: &Checkpoint) -> u32 {
    let ps = &c.particles;
    let mut h = crc32fast::Hasher::new();
    let mut put = |b: &[u8]| h.update(b);
    put(CHECKPOINT_FORMAT.as_bytes());
    put(&(ps.len() as u64).to_le_bytes());
    put(&ps.next_id().to_le_bytes());
    put(&c.time.to_bits().to_le_bytes());
    put(&c.step.to_le_bytes());
    put(&c.last_dt.to_bits().to_le_bytes());
    let mut buf: Vec<u8> = Vec::with_capacity(ps.len() * 16);
    let mut col = |put: &mut dyn FnMut(&[u8]), f: &dyn Fn(&mut Vec<u8>)| {
        buf.clear();
        f(&mut buf);
        put(&(buf.len() as u64).to_le_bytes());
        put(&buf);
    };
    col(&mut put, &|b| {
        b.extend(ps.id.iter().flat_map(|v| v.to_le_bytes()))
    });
    col(&mut put, &|b| b.extend(ps.kind.iter().map(|&k| k as u8)));
    col(&mut put, &|b| {
        b.extend(
            ps.pos
                .iter()
                .flat_map(|v| [v.x, v.y])
                .flat_map(f64::to_le_bytes),
        )
    });
    col(&mut put, &|b| {
        b.extend(
            ps.vel
                .iter()
                .flat_map(|v| [v.x, v.y])
                .flat_map(f64::to_le_bytes),
        )
    });
    for v in [&ps.p, &ps.m, &ps.h, &ps.rho] {
        col(&mut put, &|b| {
            b.extend(v.iter().flat_map(|x| x.to_le_bytes()))
        });
    }
    for s in [&c.controller_state, &c.config, &c.code_version] {
        put(&(s.len() as u64).to_le_bytes());
        put(s.as_bytes());
    }
    put(&(c.extra.len() as u64).to_le_bytes());
    for (name, data) in &c.extra {
        put(&(name.len() as u64).to_le_bytes());
        put(name.as_bytes());
        col(&mut put, &|b| {
            b.extend(data.iter().flat_map(|x| x.to_le_bytes()))
        });
    }
    h.finalize()
}

fn f64_ds(g: &mut GroupBuilder, name: &str, data: &[f64], cols: u64) {
    let ds = g.create_dataset(name);
    if data.is_empty() {
        if cols == 0 {
            ds.with_dtype(make_f64_type()).with_shape(&[0]);
        } else {
            ds.with_dtype(make_f64_type()).with_shape(&[0, cols]);
        }
    } else {
        ds.with_f64_data(data);
        if let Some(rows) = (data.len() as u64).checked_div(cols) {
            ds.with_shape(&[rows, cols]);
        }
    }
}

fn u8_ds(g: &mut GroupBuilder, name: &str, data: &[u8]) {
    let ds = g.create_dataset(name);
    if data.is_empty() {
        ds.with_dtype(make_u8_type()).with_shape(&[0]);
    } else {
        ds.with_u8_data(data);
    }
}

fn valid_link_name(name: &str) -> bool {
    !name.is_empty() && name != "." && !name.contains('/') && !name.contains('\0')
}

/// Write a checkpoint atomically (temporary file, fsync, rename, directory
/// fsync).
///
/// Layout (HDF5, readable with h5py):
///
/// ```text
/// /  @format = "isph-checkpoint", @format_version u32 = 1,
///    @time f64, @step u64, @last_dt f64, @next_id u64, @n_particles u64,
///    @checksum_crc32 u32 (CRC-32 over all values below and above)
///   particles/ id [N] u64, kind [N] u8, pos [N,2] f64, vel [N,2] f64,
///              p, m, h, rho [N] f64
///   controller_state [len] u8  (UTF-8 bytes)
///   config           [len] u8  (UTF-8 bytes)
///   code_version     [len] u8  (UTF-8 bytes)
///   extra/<name>     [len] f64
/// ```
pub fn write_checkpoint(path: &Path, c: &Checkpoint) -> Result<(), IoError> {
    let ps = &c.particles;
    ps.validate()
        .map_err(|e| IoError::invalid(path, e.to_string()))?;
    if let Some(bad) = c.extra.keys().find(|k| !valid_link_name(k)) {
        return Err(IoError::invalid(
            path,
            format!("extra array name {bad:?} is not a valid HDF5 link name"),
        ));
    }
    let sum = checksum(c);
    let mut fb = FileBuilder::new();
    fb.set_attr("format", AttrValue::String(CHECKPOINT_FORMAT.into()));
    fb.set_attr("format_version", AttrValue::U32(CHECKPOINT_FORMAT_VERSION));
    fb.set_attr("time", AttrValue::F64(c.time));
    fb.set_attr("step", AttrValue::U64(c.step));
    fb.set_attr("last_dt", AttrValue::F64(c.last_dt));
    fb.set_attr("next_id", AttrValue::U64(ps.next_id()));
    fb.set_attr("n_particles", AttrValue::U64(ps.len() as u64));
    fb.set_attr("checksum_crc32", AttrValue::U32(sum));

    let mut g = fb.create_group("particles");
    {
        let ds = g.create_dataset("id");
        if ps.id.is_empty() {
            ds.with_dtype(make_u64_type()).with_shape(&[0]);
        } else {
            ds.with_u64_data(&ps.id);
        }
    }
    let kinds: Vec<u8> = ps.kind.iter().map(|&k| k as u8).collect();
    u8_ds(&mut g, "kind", &kinds);
    let pos: Vec<f64> = ps.pos.iter().flat_map(|v| [v.x, v.y]).collect();
    f64_ds(&mut g, "pos", &pos, 2);
    let vel: Vec<f64> = ps.vel.iter().flat_map(|v| [v.x, v.y]).collect();
    f64_ds(&mut g, "vel", &vel, 2);
    f64_ds(&mut g, "p", &ps.p, 0);
    f64_ds(&mut g, "m", &ps.m, 0);
    f64_ds(&mut g, "h", &ps.h, 0);
    f64_ds(&mut g, "rho", &ps.rho, 0);
    fb.add_group(g.finish());

    let mut root_strings = fb.create_group("text");
    u8_ds(
        &mut root_strings,
        "controller_state",
        c.controller_state.as_bytes(),
    );
    u8_ds(&mut root_strings, "config", c.config.as_bytes());
    u8_ds(&mut root_strings, "code_version", c.code_version.as_bytes());
    fb.add_group(root_strings.finish());

    let mut ex = fb.create_group("extra");
    for (name, data) in &c.extra {
        f64_ds(&mut ex, name, data, 0);
    }
    fb.add_group(ex.finish());

    atomic_write(path, |w| {
        fb.finish_to(w).map_err(|e| IoError::hdf5(path, e))
    })
}

/// Read and verify a checkpoint written by [`write_checkpoint`].
///
/// Any truncation or corruption is reported as [`IoError::Hdf5`] (the file
/// does not parse) or [`IoError::Corrupt`] (missing/mis-shaped data, bad
/// enum value, or checksum mismatch); this function does not panic on bad
/// input.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    crate::guard(path, || decode(path, bytes))
}

fn decode(path: &Path, bytes: Vec<u8>) -> Result<Checkpoint, IoError> {
    let h5 = |e| IoError::hdf5(path, e);
    let f = hdf5_pure::File::from_bytes(bytes).map_err(h5)?;
    let attrs: HashMap<String, AttrValue> = f.root().attrs().map_err(h5)?;
    let attr = |k: &str| {
        attrs
            .get(k)
            .ok_or_else(|| IoError::corrupt(path, format!("missing root attribute {k}")))
    };
    let format = attr("format")?.as_str().unwrap_or_default();
    if format != CHECKPOINT_FORMAT {
        return Err(IoError::corrupt(
            path,
            format!("not an isph checkpoint (format = {format:?})"),
        ));
    }
    let version = attr("format_version")?.as_u64();
    if version != Some(u64::from(CHECKPOINT_FORMAT_VERSION)) {
        return Err(IoError::corrupt(
            path,
            format!("unsupported checkpoint format_version {version:?}"),
        ));
    }
    let get_f64 = |k: &str| {
        attr(k)?
            .as_f64()
            .ok_or_else(|| IoError::corrupt(path, format!("attribute {k} is not f64")))
    };
    let get_u64 = |k: &str| {
        attr(k)?
            .as_u64()
            .ok_or_else(|| IoError::corrupt(path, format!("attribute {k} is not an integer")))
    };
    let time = get_f64("time")?;
    let last_dt = get_f64("last_dt")?;
    let step = get_u64("step")?;
    let next_id = get_u64("next_id")?;
    let n = usize::try_from(get_u64("n_particles")?)
        .map_err(|_| IoError::corrupt(path, "n_particles does not fit usize"))?;
    let stored_sum = get_u64("checksum_crc32")?;

    let check_shape = |name: &str, ds: &hdf5_pure::Dataset, want: &[u64]| {
        let shape = ds.shape().map_err(h5)?;
        if shape != want {
            return Err(IoError::corrupt(
                path,
                format!("dataset {name} has shape {shape:?}, expected {want:?}"),
            ));
        }
        Ok(())
    };
    let n64 = n as u64;
    let open = |name: &str, want: &[u64]| {
        let ds = f.dataset(name).map_err(h5)?;
        check_shape(name, &ds, want)?;
        Ok::<_, IoError>(ds)
    };
    let read_f64 = |name: &str, want: &[u64]| open(name, want)?.read_f64().map_err(h5);
    let read_vec2 = |name: &str| {
        let flat = read_f64(name, &[n64, 2])?;
        Ok::<_, IoError>(
            flat.chunks_exact(2)
                .map(|c| DVec2::new(c[0], c[1]))
                .collect::<Vec<_>>(),
        )
    };
    let read_text = |name: &str| {
        let ds = f.dataset(name).map_err(h5)?;
        let shape = ds.shape().map_err(h5)?;
        if shape.len() != 1 {
            return Err(IoError::corrupt(path, format!("{name} is not 1-D")));
        }
        let raw = ds.read_u8().map_err(h5)?;
        String::from_utf8(raw).map_err(|_| IoError::corrupt(path, format!("{name} is not UTF-8")))
    };

    let id = open("particles/id", &[n64])?.read_u64().map_err(h5)?;
    let kind_raw = open("particles/kind", &[n64])?.read_u8().map_err(h5)?;
    let mut kind = Vec::with_capacity(n);
    for k in kind_raw {
        kind.push(match k {
            0 => ParticleKind::Fluid,
            1 => ParticleKind::InletBuffer,
            2 => ParticleKind::OutletBuffer,
            other => {
                return Err(IoError::corrupt(
                    path,
                    format!("unknown particle kind {other}"),
                ))
            }
        });
    }
    let mut ps = Particles::new();
    ps.id = id;
    ps.kind = kind;
    ps.pos = read_vec2("particles/pos")?;
    ps.vel = read_vec2("particles/vel")?;
    ps.p = read_f64("particles/p", &[n64])?;
    ps.m = read_f64("particles/m", &[n64])?;
    ps.h = read_f64("particles/h", &[n64])?;
    ps.rho = read_f64("particles/rho", &[n64])?;
    ps.validate()
        .map_err(|e| IoError::corrupt(path, e.to_string()))?;
    ps.set_next_id(next_id);
    if ps.next_id() != next_id {
        return Err(IoError::corrupt(
            path,
            format!("next_id {next_id} is not above every particle id"),
        ));
    }

    let extra_group = f.group("extra").map_err(h5)?;
    let mut extra = BTreeMap::new();
    for name in extra_group.datasets().map_err(h5)? {
        let ds = extra_group.dataset(&name).map_err(h5)?;
        if ds.shape().map_err(h5)?.len() != 1 {
            return Err(IoError::corrupt(path, format!("extra/{name} is not 1-D")));
        }
        extra.insert(name, ds.read_f64().map_err(h5)?);
    }

    let c = Checkpoint {
        particles: ps,
        time,
        step,
        last_dt,
        controller_state: read_text("text/controller_state")?,
        extra,
        config: read_text("text/config")?,
        code_version: read_text("text/code_version")?,
    };
    let sum = checksum(&c);
    if u64::from(sum) != stored_sum {
        return Err(IoError::corrupt(
            path,
            format!("checksum mismatch: stored {stored_sum:#010x}, computed {sum:#010x}"),
        ));
    }
    Ok(c)
}

/// Checkpoint files (`checkpoint_<digits>.h5`) in `dir`, sorted by step,
/// newest first. Temporary files of interrupted writes are not listed.
pub fn list_checkpoints(dir: &Path) -> Result<Vec<(u64, PathBuf)>, IoError> {
    let rd = std::fs::read_dir(dir).map_err(|e| IoError::io(dir, e))?;
    let mut found = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| IoError::io(dir, e))?;
        let name = entry.file_name();
        if let Some(step) = name.to_str().and_then(parse_checkpoint_file_name) {
            found.push((step, entry.path()));
        }
    }
    found.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| b.1.cmp(&a.1)));
    Ok(found)
}

/// The newest checkpoint in `dir` that reads and verifies cleanly, loaded.
/// Corrupt or truncated newer files are skipped.
pub fn latest_checkpoint_loaded(dir: &Path) -> Option<(PathBuf, Checkpoint)> {
    list_checkpoints(dir)
        .ok()?
        .into_iter()
        .find_map(|(_, p)| read_checkpoint(&p).ok().map(|c| (p, c)))
}

/// Path of the newest checkpoint in `dir` that reads and verifies cleanly
/// (see [`latest_checkpoint_loaded`] to avoid reading it twice).
pub fn latest_checkpoint(dir: &Path) -> Option<PathBuf> {
    latest_checkpoint_loaded(dir).map(|(p, _)| p)
}
