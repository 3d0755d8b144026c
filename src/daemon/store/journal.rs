//! The campaign journal on disk (`campaigns/<id>/samples.jsonl`, `protocol/journal.md`): one
//! line appended and flushed per sample, where the dataset used to be rewritten whole.
//!
//! The one file of the state directory that is appended to rather than replaced: its header is
//! written atomically (so it is whole or absent), every sample line goes out in one `write`
//! and is flushed with `fdatasync` before the call returns. A crash can only leave the last
//! line torn; [`Store::read_journal`] drops such a tail and cuts the file back to its last
//! complete line before anything appends again. Poses in the lines (`flange_pose_reported`)
//! are `trans-rz-ry-rx`, mm and degrees.

use super::{Store, StoreError};
use crate::daemon::atomic::{write_atomic, StoreIoError};
use crate::format::journal::{self, Journal, JournalHeader, JOURNAL_FILE, MAX_JOURNAL_BYTES};
use std::fs::OpenOptions;
use std::io::{Read, Write};
use std::path::PathBuf;

impl Store {
    /// The campaign's journal file.
    pub fn journal_path(&self, id: &str) -> PathBuf {
        self.campaign_dir(id).join(JOURNAL_FILE)
    }

    /// Appends one encoded sample line ([`journal::encode_sample`]) durably, creating the
    /// journal with its header first if the campaign has none yet.
    pub fn append_sample(&self, id: &str, line: &str) -> Result<(), StoreError> {
        let path = self.journal_path(id);
        let open = || OpenOptions::new().append(true).open(&path);
        let mut file = match open() {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                write_atomic(&path, JournalHeader::new(id).to_line().as_bytes())?;
                open().map_err(|e| StoreIoError::new("open", &path, e))?
            }
            Err(e) => return Err(StoreIoError::new("open", &path, e).into()),
        };
        file.write_all(line.as_bytes())
            .map_err(|e| StoreIoError::new("append to", &path, e))?;
        file.sync_data()
            .map_err(|e| StoreIoError::new("sync", &path, e))?;
        Ok(())
    }

    /// The campaign's journal, `None` when it has none (no sample yet, or a campaign of an
    /// earlier version, whose samples are in `dataset.json`). A torn last line is dropped and
    /// cut off the file (flushed), so the next append starts a line of its own; the returned
    /// journal says so in [`Journal::torn`].
    pub fn read_journal(&self, id: &str) -> Result<Option<Journal>, StoreError> {
        let path = self.journal_path(id);
        let file = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreIoError::new("read", &path, e).into()),
        };
        let mut bytes = Vec::new();
        file.take(MAX_JOURNAL_BYTES as u64 + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| StoreIoError::new("read", &path, e))?;
        let corrupt = |message: String| StoreError::Corrupt {
            path: path.clone(),
            message,
        };
        let read = journal::decode(&bytes).map_err(|e| corrupt(e.to_string()))?;
        if read.header.campaign != id {
            return Err(corrupt(format!(
                "the header names campaign `{}`",
                read.header.campaign.chars().take(80).collect::<String>()
            )));
        }
        if read.torn.is_some() {
            let file = OpenOptions::new()
                .write(true)
                .open(&path)
                .map_err(|e| StoreIoError::new("open", &path, e))?;
            file.set_len(read.complete_len as u64)
                .map_err(|e| StoreIoError::new("truncate", &path, e))?;
            file.sync_all()
                .map_err(|e| StoreIoError::new("sync", &path, e))?;
        }
        Ok(Some(read))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::dataset::{PointsFile, SampleFile, Yz};

    fn sample(id: &str) -> SampleFile {
        let yz = Yz([0.0, 200.0]);
        SampleFile {
            id: id.into(),
            placement: "A".into(),
            joints: vec![0.0; 6],
            points: PointsFile {
                a: yz,
                bp: yz,
                b: yz,
                cp: yz,
                c: yz,
            },
            timestamp: None,
            sensor_frame: Some(7),
            sensor_temperatures: None,
            flange_pose_reported: None,
            raw_profile: None,
        }
    }

    #[test]
    fn appends_read_back_and_a_torn_tail_is_cut_before_the_next_append() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let c = store.create_campaign("x", "", vec![]).unwrap();
        assert!(store.read_journal(&c.id).unwrap().is_none());
        for id in ["A-01", "A-02"] {
            let line = journal::encode_sample(&sample(id)).unwrap();
            store.append_sample(&c.id, &line).unwrap();
        }
        let path = store.journal_path(&c.id);
        let whole = std::fs::read(&path).unwrap();
        // A crash in the middle of the third line's write.
        let third = journal::encode_sample(&sample("A-03")).unwrap();
        let mut torn = whole.clone();
        torn.extend_from_slice(&third.as_bytes()[..third.len() / 2]);
        std::fs::write(&path, &torn).unwrap();
        let read = store.read_journal(&c.id).unwrap().unwrap();
        assert_eq!(read.samples.len(), 2);
        assert_eq!(read.torn.as_ref().map(|t| t.line), Some(4));
        assert_eq!(std::fs::read(&path).unwrap(), whole, "cut back to line 3");
        store.append_sample(&c.id, &third).unwrap();
        let read = store.read_journal(&c.id).unwrap().unwrap();
        let ids: Vec<&str> = read.samples.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids, ["A-01", "A-02", "A-03"]);
        assert!(read.torn.is_none());
    }

    #[test]
    fn a_journal_of_another_campaign_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let a = store.create_campaign("a", "", vec![]).unwrap();
        let b = store.create_campaign("b", "", vec![]).unwrap();
        let line = journal::encode_sample(&sample("A-01")).unwrap();
        store.append_sample(&a.id, &line).unwrap();
        std::fs::copy(store.journal_path(&a.id), store.journal_path(&b.id)).unwrap();
        let e = store.read_journal(&b.id).unwrap_err().to_string();
        assert!(e.contains("samples.jsonl") && e.contains(&a.id), "{e}");
    }
}
