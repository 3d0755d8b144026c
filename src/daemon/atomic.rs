//! Crash-safe file replacement.
//!
//! Every file the daemon persists is replaced, never edited in place: the new content goes to a
//! temporary file in the same directory, is flushed to the disk, renamed over the old name, and
//! the directory entry itself is flushed. After a power loss a reader finds either the old file
//! or the new one, whole.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// A persistence failure, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{action} {path}: {source}")]
pub struct StoreIoError {
    pub action: &'static str,
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

impl StoreIoError {
    pub fn new(action: &'static str, path: &Path, source: io::Error) -> Self {
        StoreIoError {
            action,
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Replaces `path` with `contents` atomically and durably.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), StoreIoError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| StoreIoError::new("write", path, io::Error::other("not a file path")))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .map_err(|e| StoreIoError::new("create", &tmp, e))?;
        f.write_all(contents)
            .map_err(|e| StoreIoError::new("write", &tmp, e))?;
        f.sync_all()
            .map_err(|e| StoreIoError::new("sync", &tmp, e))?;
        fs::rename(&tmp, path).map_err(|e| StoreIoError::new("rename onto", path, e))?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Flushes a directory's entries (a rename is durable only once its directory is).
pub fn sync_dir(dir: &Path) -> Result<(), StoreIoError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| StoreIoError::new("sync directory", dir, e))
}

/// Creates a directory (and parents) and makes the new entry durable.
pub fn create_dir_durable(dir: &Path) -> Result<(), StoreIoError> {
    fs::create_dir_all(dir).map_err(|e| StoreIoError::new("create directory", dir, e))?;
    if let Some(parent) = dir.parent() {
        if !parent.as_os_str().is_empty() {
            sync_dir(parent)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second, longer").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"second, longer");
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn failure_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("missing-dir").join("a.json");
        let e = write_atomic(&p, b"x").unwrap_err();
        assert!(e.to_string().contains("missing-dir"), "{e}");
    }
}
