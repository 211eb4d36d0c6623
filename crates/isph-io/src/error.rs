use std::path::PathBuf;

/// Errors raised by the file formats of this crate.
///
/// Every variant names the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// An operating-system I/O operation failed (open, write, fsync, rename,
    /// directory listing).
    #[error("I/O error on {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The HDF5 layer failed to encode or decode the file.
    #[error("HDF5 error on {path}: {source}")]
    Hdf5 {
        path: PathBuf,
        #[source]
        source: hdf5_pure::Error,
    },
    /// The file parsed but its content is inconsistent: checksum mismatch,
    /// missing dataset or attribute, wrong shape, unknown enum value, ...
    /// A truncated or bit-flipped checkpoint ends up here or in
    /// [`IoError::Hdf5`].
    #[error("corrupt or invalid file {path}: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// The data handed to a writer cannot be stored (inconsistent particle
    /// columns, bad array name, compression level out of range, ...).
    #[error("cannot write {path}: {reason}")]
    InvalidInput { path: PathBuf, reason: String },
    /// A JSON document (the `.vtkhdf.series` index) could not be encoded or
    /// decoded.
    #[error("JSON error on {path}: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
}

impl IoError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        IoError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn hdf5(path: &std::path::Path, source: hdf5_pure::Error) -> Self {
        IoError::Hdf5 {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn corrupt(path: &std::path::Path, reason: impl Into<String>) -> Self {
        IoError::Corrupt {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }
    pub(crate) fn invalid(path: &std::path::Path, reason: impl Into<String>) -> Self {
        IoError::InvalidInput {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }

    /// The file this error concerns.
    pub fn path(&self) -> &std::path::Path {
        match self {
            IoError::Io { path, .. }
            | IoError::Hdf5 { path, .. }
            | IoError::Corrupt { path, .. }
            | IoError::InvalidInput { path, .. }
            | IoError::Json { path, .. } => path,
        }
    }
}
