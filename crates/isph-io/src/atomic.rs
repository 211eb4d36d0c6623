//! Atomic file replacement.

use crate::IoError;
use std::cell::Cell;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Bytes this thread may still write through [`atomic_write`]
    /// ([`simulate_free_space`]; None: no limit).
    static FREE_SPACE: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Fault injection: make [`atomic_write`] on this thread behave as on a
/// disk with `bytes` of free space (None, the default: no limit). A file
/// that does not fit fails as a full disk does (`ErrorKind::StorageFull`,
/// the temporary file removed, the target untouched); one that fits uses
/// up its size. For tests of the code paths of a full disk; the limit
/// belongs to the calling thread only.
pub fn simulate_free_space(bytes: Option<u64>) {
    FREE_SPACE.with(|f| f.set(bytes));
}

/// The free space left under [`simulate_free_space`] on this thread.
pub fn simulated_free_space() -> Option<u64> {
    FREE_SPACE.with(Cell::get)
}

/// Charge `len` bytes written for `path` against [`simulate_free_space`].
fn use_space(path: &Path, len: u64) -> Result<(), IoError> {
    FREE_SPACE.with(|f| match f.get() {
        Some(free) if len > free => Err(IoError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                format!("no space left on device (simulated: {len} bytes to write, {free} free)"),
            ),
        )),
        Some(free) => {
            f.set(Some(free - len));
            Ok(())
        }
        None => Ok(()),
    })
}

/// Prefix of every temporary file created by [`atomic_write`]; such files
/// start with a dot and end in `.tmp`, so they never match the snapshot or
/// checkpoint name patterns.
pub const TEMP_PREFIX: &str = ".";
/// Suffix of every temporary file created by [`atomic_write`].
pub const TEMP_SUFFIX: &str = ".tmp";

fn temp_path(path: &Path) -> Result<(PathBuf, PathBuf), IoError> {
    let name = path
        .file_name()
        .ok_or_else(|| IoError::invalid(path, "target path has no file name"))?
        .to_string_lossy()
        .into_owned();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(
        "{TEMP_PREFIX}{name}.{}.{n}{TEMP_SUFFIX}",
        std::process::id()
    ));
    Ok((dir, tmp))
}

/// Write a file atomically.
///
/// `write` fills a buffered writer on a fresh temporary file in the same
/// directory as `path`; the file is then flushed and fsynced, renamed over
/// `path`, and the directory is fsynced. A reader therefore sees either the
/// old file or the complete new one under `path`, never a partial one. On
/// any error the temporary file is removed and `path` is left untouched.
pub fn atomic_write<F>(path: &Path, write: F) -> Result<(), IoError>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<(), IoError>,
{
    let (dir, tmp) = temp_path(path)?;
    let result = (|| {
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| IoError::io(&tmp, e))?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        w.flush().map_err(|e| IoError::io(&tmp, e))?;
        let file = w
            .into_inner()
            .map_err(|e| IoError::io(&tmp, e.into_error()))?;
        let len = file.metadata().map_err(|e| IoError::io(&tmp, e))?.len();
        use_space(path, len)?;
        file.sync_all().map_err(|e| IoError::io(&tmp, e))?;
        drop(file);
        fs::rename(&tmp, path).map_err(|e| IoError::io(path, e))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
        return result;
    }
    sync_dir(&dir)
}

/// Atomically replace `path` with `bytes` (see [`atomic_write`]).
pub fn atomic_write_bytes(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    atomic_write(path, |w| {
        w.write_all(bytes).map_err(|e| IoError::io(path, e))
    })
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> Result<(), IoError> {
    let d = File::open(dir).map_err(|e| IoError::io(dir, e))?;
    d.sync_all().map_err(|e| IoError::io(dir, e))
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> Result<(), IoError> {
    // Directories cannot be opened for fsync on this platform; the rename
    // itself is still atomic.
    Ok(())
}
