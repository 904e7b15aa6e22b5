//! File writing for the recorder: atomic replacement (temp file + rename) and an optional byte
//! budget that behaves like a full disk when exhausted.

use crate::error::{RecordError, Result};
use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A shared limit on the bytes the recorder may write. When it is exhausted every further write
/// fails with [`io::ErrorKind::StorageFull`], exactly like a full disk. `None` inside means
/// unlimited. Clones share the same counter.
#[derive(Debug, Clone, Default)]
pub struct ByteBudget {
    remaining: Option<Arc<AtomicU64>>,
}

impl ByteBudget {
    /// No limit.
    pub fn unlimited() -> Self {
        Self { remaining: None }
    }

    /// At most `bytes` bytes in total.
    pub fn limited(bytes: u64) -> Self {
        Self {
            remaining: Some(Arc::new(AtomicU64::new(bytes))),
        }
    }

    /// Bytes still allowed (`None` = unlimited).
    pub fn remaining(&self) -> Option<u64> {
        self.remaining.as_ref().map(|r| r.load(Ordering::Relaxed))
    }

    /// Takes `n` bytes from the budget, or fails with `StorageFull` when fewer remain.
    fn take(&self, n: usize) -> io::Result<()> {
        let Some(rem) = &self.remaining else {
            return Ok(());
        };
        let n = n as u64;
        rem.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| r.checked_sub(n))
            .map(|_| ())
            .map_err(|_| {
                rem.store(0, Ordering::Relaxed);
                io::Error::new(
                    io::ErrorKind::StorageFull,
                    "No space left on device (write budget)",
                )
            })
    }
}

/// A writer that charges every byte to a [`ByteBudget`].
#[derive(Debug)]
pub struct BudgetedWriter<W> {
    inner: W,
    budget: ByteBudget,
}

impl<W> BudgetedWriter<W> {
    /// Wraps `inner`.
    pub fn new(inner: W, budget: ByteBudget) -> Self {
        Self { inner, budget }
    }

    /// The wrapped writer.
    pub fn get_mut(&mut self) -> &mut W {
        &mut self.inner
    }
}

impl<W: Write> Write for BudgetedWriter<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.budget.take(buf.len())?;
        self.inner.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl<W: io::Seek> io::Seek for BudgetedWriter<W> {
    fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// The temporary name used while `path` is being replaced: a hidden file next to it whose name
/// does not end in `.parquet` / `.json`, so no loader ever picks it up.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// The name a replaced file is kept under until the replacement is committed.
pub fn backup_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.bak"))
}

/// Creates `dir` and its parents.
pub fn create_dir_all(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| RecordError::io("create directory", dir, e))
}

/// Writes a file atomically: `fill` writes the content into a temporary file next to `path`,
/// which is synced and then renamed over `path`. On any error the temporary file is removed and
/// `path` is left as it was.
pub fn write_atomic(
    path: &Path,
    budget: &ByteBudget,
    fill: impl FnOnce(&mut BudgetedWriter<io::BufWriter<File>>) -> Result<()>,
) -> Result<()> {
    if let Some(parent) = path.parent() {
        create_dir_all(parent)?;
    }
    let tmp = temp_path(path);
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| RecordError::io("create", &tmp, e))?;
        let mut w =
            BudgetedWriter::new(io::BufWriter::with_capacity(1 << 16, file), budget.clone());
        fill(&mut w)?;
        w.flush().map_err(|e| RecordError::io("write", &tmp, e))?;
        w.get_mut()
            .get_ref()
            .sync_data()
            .map_err(|e| RecordError::io("sync", &tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| RecordError::io("rename", path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomic(path: &Path, budget: &ByteBudget, bytes: &[u8]) -> Result<()> {
    write_atomic(path, budget, |w| {
        w.write_all(bytes)
            .map_err(|e| RecordError::io("write", path, e))
    })
}

/// What creating `dir` would create: its topmost ancestor (or itself) that does not exist yet,
/// `None` when `dir` exists. Removing it undoes a `create_dir_all(dir)` completely.
pub fn first_missing_ancestor(dir: &Path) -> Option<PathBuf> {
    if dir.exists() {
        return None;
    }
    let mut top = dir.to_path_buf();
    while let Some(parent) = top.parent() {
        if parent.as_os_str().is_empty() || parent.exists() {
            break;
        }
        top = parent.to_path_buf();
    }
    Some(top)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_exhaustion_is_storage_full_and_leaves_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        write_bytes_atomic(&p, &ByteBudget::unlimited(), b"old").unwrap();
        let budget = ByteBudget::limited(10);
        let err = write_bytes_atomic(&p, &budget, &[0u8; 100]).unwrap_err();
        assert!(err.is_storage_full(), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert!(!temp_path(&p).exists());
    }
}
