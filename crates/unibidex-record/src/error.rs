//! Errors of the recorder, the dataset writer and the raw-log readers.

use std::path::PathBuf;

/// Everything that can go wrong while recording, reading or exporting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// An export was stopped (a signal) before its first episode was written.
    #[error("stopped before the first episode was written: nothing exported")]
    Interrupted,
    /// A file operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done.
        op: &'static str,
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The disk (or the configured write budget) is full.
    #[error(
        "no space left while writing {path}: recording stopped; every episode saved before is intact"
    )]
    StorageFull {
        /// The file that could not be written.
        path: PathBuf,
    },
    /// The dataset at the path was written by another format version.
    #[error(
        "dataset {path} has codebase_version {found:?}, this writer produces {expected:?}; refusing to mix versions (record into a new directory)"
    )]
    VersionMismatch {
        /// The dataset root.
        path: PathBuf,
        /// The version found in `meta/info.json`.
        found: String,
        /// The version this crate writes.
        expected: &'static str,
    },
    /// The dataset at the path has different features or a different frame rate.
    #[error(
        "dataset {path} has a different {what} than this recorder ({detail}); refusing to append (record into a new directory)"
    )]
    FeatureMismatch {
        /// The dataset root.
        path: PathBuf,
        /// `"feature set"` or `"fps"`.
        what: &'static str,
        /// Which keys or values differ.
        detail: String,
    },
    /// A file of the dataset is malformed.
    #[error("malformed dataset file {path}: {detail}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        detail: String,
    },
    /// Parquet encoding or decoding failed.
    #[error("parquet {path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// Building an Arrow batch failed.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow_schema::ArrowError),
    /// The MCAP raw log could not be written or read.
    #[error("mcap {path}: {detail}")]
    Mcap {
        /// The log file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
    /// A configuration value is invalid.
    #[error("invalid recorder configuration: {0}")]
    Config(String),
    /// The video encoder is missing or failed.
    #[error("video: {0}")]
    Encoder(String),
    /// The recorder's writer thread is gone.
    #[error("the recorder's writer thread has stopped")]
    WriterGone,
}

/// Result alias of this crate.
pub type Result<T, E = RecordError> = std::result::Result<T, E>;

impl RecordError {
    /// Wraps an I/O error, turning "no space left" / "quota exceeded" into
    /// [`RecordError::StorageFull`].
    pub fn io(op: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        let path = path.into();
        if is_storage_full(&source) {
            RecordError::StorageFull { path }
        } else {
            RecordError::Io { op, path, source }
        }
    }

    /// Wraps a parquet error, recognising a full disk underneath it.
    pub fn parquet(path: impl Into<PathBuf>, source: parquet::errors::ParquetError) -> Self {
        let path = path.into();
        if let parquet::errors::ParquetError::External(inner) = &source
            && let Some(io) = inner.downcast_ref::<std::io::Error>()
            && is_storage_full(io)
        {
            return RecordError::StorageFull { path };
        }
        if source.to_string().contains("No space left") {
            return RecordError::StorageFull { path };
        }
        RecordError::Parquet { path, source }
    }

    /// `true` when the error means the storage is full.
    pub fn is_storage_full(&self) -> bool {
        matches!(self, RecordError::StorageFull { .. })
    }
}

/// `true` when an I/O error means the disk (or a quota) is full.
pub fn is_storage_full(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    ) || e.raw_os_error() == Some(28)
}
