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

/// Whether `name` is one of [`write_atomic`]'s temporary files: `.NAME.tmpPID`, with a
/// non-empty `NAME` and a decimal `PID`.
pub fn is_writer_temporary(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.') else {
        return false;
    };
    let Some((target, pid)) = rest.rsplit_once(".tmp") else {
        return false;
    };
    !target.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
}

/// How deep below the state directory the writer's files go (`campaigns/ID/dataset.json`).
const STATE_DEPTH: usize = 3;

/// Removes the temporary files [`write_atomic`] left behind when its process was killed
/// mid-write, in `root` and the directories below it (down to the state directory's depth,
/// symbolic links not followed). Only regular files named as the writer names them are
/// touched. Returns the removed paths. Call at start-up, before anything writes.
pub fn remove_stale_temporaries(root: &Path) -> Result<Vec<PathBuf>, StoreIoError> {
    let mut removed = Vec::new();
    remove_below(root, STATE_DEPTH, &mut removed)?;
    Ok(removed)
}

fn remove_below(dir: &Path, depth: usize, removed: &mut Vec<PathBuf>) -> Result<(), StoreIoError> {
    let entries = fs::read_dir(dir).map_err(|e| StoreIoError::new("list", dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| StoreIoError::new("list", dir, e))?;
        let path = entry.path();
        // `file_type` does not follow symbolic links.
        let kind = entry
            .file_type()
            .map_err(|e| StoreIoError::new("inspect", &path, e))?;
        if kind.is_dir() && depth > 1 {
            remove_below(&path, depth - 1, removed)?;
        } else if kind.is_file() && entry.file_name().to_str().is_some_and(is_writer_temporary) {
            fs::remove_file(&path).map_err(|e| StoreIoError::new("remove", &path, e))?;
            removed.push(path);
        }
    }
    Ok(())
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
    fn start_up_removes_only_the_writers_own_stale_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let campaign = dir.path().join("campaigns").join("000001-default");
        fs::create_dir_all(&campaign).unwrap();
        let stale = [
            campaign.join(".dataset.json.tmp4242"),
            dir.path().join(".active.json.tmp7"),
        ];
        let kept = [
            campaign.join("dataset.json"),
            campaign.join(".dataset.json.tmp"),
            campaign.join(".dataset.json.tmp12x"),
            campaign.join("dataset.json.tmp12"),
            campaign.join("..tmp12"),
            dir.path().join(".notes"),
        ];
        for p in stale.iter().chain(&kept) {
            fs::write(p, b"x").unwrap();
        }
        // A directory of the writer's pattern (the fault tests' blocker) is not a file.
        fs::create_dir(campaign.join(".campaign.json.tmp9")).unwrap();
        let mut removed = remove_stale_temporaries(dir.path()).unwrap();
        removed.sort();
        let mut want = stale.to_vec();
        want.sort();
        assert_eq!(removed, want);
        for p in &stale {
            assert!(!p.exists(), "{p:?}");
        }
        for p in &kept {
            assert!(p.exists(), "{p:?}");
        }
        assert!(campaign.join(".campaign.json.tmp9").is_dir());
    }

    #[test]
    fn the_pattern_is_the_writers() {
        assert!(is_writer_temporary(".dataset.json.tmp123"));
        assert!(is_writer_temporary(".a.tmp.tmp1"));
        for name in [
            "dataset.json.tmp1",
            ".tmp1",
            "..tmp",
            ".x.tmp",
            ".x.tmp-1",
            ".x.tmp1 ",
            "",
        ] {
            assert!(!is_writer_temporary(name), "{name:?}");
        }
    }

    #[test]
    fn failure_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("missing-dir").join("a.json");
        let e = write_atomic(&p, b"x").unwrap_err();
        assert!(e.to_string().contains("missing-dir"), "{e}");
    }
}
