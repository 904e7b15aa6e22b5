//! A small multi-file transaction: every file an episode save replaces is first renamed to a
//! hidden backup; if any write fails, the backups are renamed back (renames need no free space),
//! so the dataset on disk is exactly what it was before the save. After a crash, the backups
//! left behind are restored by [`restore_backups`] when the dataset is next opened.

use crate::error::{RecordError, Result};
use crate::storage::backup_path;
use std::path::{Path, PathBuf};

/// The files replaced so far by one save.
#[derive(Debug, Default)]
pub struct Txn {
    /// `(path, had_previous_version)`, in write order.
    touched: Vec<(PathBuf, bool)>,
}

impl Txn {
    /// Moves the current version of `path` (if any) aside; call before writing `path`.
    pub fn replace(&mut self, path: &Path) -> Result<()> {
        let existed = path.exists();
        if existed {
            let bak = backup_path(path);
            std::fs::rename(path, &bak).map_err(|e| RecordError::io("back up", path, e))?;
        }
        self.touched.push((path.to_path_buf(), existed));
        Ok(())
    }

    /// Undoes every replacement: new files are removed, backups renamed back.
    pub fn rollback(self) {
        for (path, existed) in self.touched.into_iter().rev() {
            let _ = std::fs::remove_file(&path);
            if existed && let Err(e) = std::fs::rename(backup_path(&path), &path) {
                tracing::error!(path = %path.display(), "could not restore backup: {e}");
            }
        }
    }

    /// Keeps the new versions: removes the backups, the one of `last` after all the others.
    pub fn commit(self, last: &Path) {
        let (tail, head): (Vec<_>, Vec<_>) = self.touched.into_iter().partition(|(p, _)| p == last);
        for (path, existed) in head.into_iter().chain(tail) {
            if existed {
                let _ = std::fs::remove_file(backup_path(&path));
            }
        }
    }
}

/// Restores every backup and removes every temporary file left under `dir` by an interrupted
/// save. Returns the number of files restored.
pub fn restore_backups(dir: &Path) -> Result<usize> {
    let mut restored = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            restored += restore_backups(&p)?;
            continue;
        }
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(orig) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".bak")) {
            let target = p.with_file_name(orig);
            std::fs::rename(&p, &target).map_err(|e| RecordError::io("restore", &target, e))?;
            tracing::warn!(file = %target.display(), "restored the version before an interrupted save");
            restored += 1;
        } else if name.starts_with('.') && name.ends_with(".tmp") {
            let _ = std::fs::remove_file(&p);
        }
    }
    Ok(restored)
}
