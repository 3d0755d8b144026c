//! Every `verify` the daemon made, kept in the state directory as
//! `verifications/<unix seconds>-<calibration>.json` (one file each, written atomically, format
//! `scpcal.verification/1`): the trend's input, and what the PLC interface reads as the last
//! verdict and estimated change ([`latest`]). Poses are `trans-rz-ry-rx`
//! (`T = Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx)`), mm and degrees.

use crate::core::verify::trend::TrendPoint;
use crate::core::verify::VerifyTest;
use crate::daemon::atomic::{create_dir_durable, write_atomic, StoreIoError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One stored verification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerificationRecord {
    /// `scpcal.verification/1`
    pub format: String,
    pub calibration: String,
    pub unix_s: u64,
    /// The same instant in milliseconds (absent in records written before it was kept):
    /// the trend's time axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unix_ms: Option<u64>,
    pub poses: usize,
    pub max_deviation_mm: f64,
    pub threshold_mm: f64,
    /// The test, `null` when it could not be made (`test_error` says why).
    pub test: Option<VerifyTest>,
    pub test_error: Option<String>,
    /// The sensor's temperature, °C, when the sensor reports one (`null` otherwise).
    pub sensor_temperature_c: Option<f64>,
}

impl VerificationRecord {
    pub const FORMAT: &'static str = "scpcal.verification/1";
}

/// The directory of the records.
pub fn dir(state_dir: &Path) -> PathBuf {
    state_dir.join("verifications")
}

/// Stores one record (atomically: a reader sees the whole file or none).
pub fn save(state_dir: &Path, record: &VerificationRecord) -> Result<PathBuf, StoreIoError> {
    let dir = dir(state_dir);
    create_dir_durable(&dir)?;
    let safe: String = record
        .calibration
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    // Seconds first (the older names sort with these), milliseconds, and a counter for two
    // records in the same millisecond.
    let ms = record.unix_ms.map_or(0, |ms| ms % 1000);
    let mut path = dir.join(format!("{:012}.{ms:03}-{safe}.json", record.unix_s));
    let mut n = 1;
    while path.exists() {
        n += 1;
        path = dir.join(format!("{:012}.{ms:03}-{safe}-{n}.json", record.unix_s));
    }
    let mut json = serde_json::to_vec_pretty(record)
        .map_err(|e| StoreIoError::new("encode", &path, std::io::Error::other(e)))?;
    json.push(b'\n');
    write_atomic(&path, &json)?;
    Ok(path)
}

/// Every readable record, oldest first; a file that does not parse is skipped with a warning
/// (it names the file), never a panic.
pub fn load_all(state_dir: &Path) -> Vec<VerificationRecord> {
    let Ok(entries) = std::fs::read_dir(dir(state_dir)) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    let mut records: Vec<VerificationRecord> = paths
        .iter()
        .filter_map(|p| {
            let read = std::fs::read(p).ok()?;
            match serde_json::from_slice::<VerificationRecord>(&read) {
                Ok(r) => Some(r),
                Err(e) => {
                    tracing::warn!(path = %p.display(), "not a verification record: {e}");
                    None
                }
            }
        })
        .collect();
    // Stable: records of the same instant keep their files' order.
    records.sort_by_key(VerificationRecord::at_ms);
    records
}

impl VerificationRecord {
    /// When it was made, Unix milliseconds (the seconds alone for an older record).
    pub fn at_ms(&self) -> u64 {
        self.unix_ms.unwrap_or(self.unix_s.saturating_mul(1000))
    }
}

/// The newest record: the last verdict and estimated change.
pub fn latest(state_dir: &Path) -> Option<VerificationRecord> {
    load_all(state_dir).pop()
}

/// The records of one calibration as the trend's series.
pub fn trend_points(records: &[VerificationRecord], calibration: &str) -> Vec<TrendPoint> {
    records
        .iter()
        .filter(|r| r.calibration == calibration)
        .filter_map(|r| {
            let t = r.test.as_ref()?;
            let c = |p: &crate::core::pose::Pose6| std::array::from_fn(|i| p.component(i));
            Some(TrendPoint {
                unix_s: r.at_ms() as f64 / 1000.0,
                change: c(&t.change),
                change_std: c(&t.change_std),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_in_time_order_and_bad_files_are_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let record = |t: u64| VerificationRecord {
            format: VerificationRecord::FORMAT.into(),
            calibration: "cal-000001".into(),
            unix_s: t,
            unix_ms: None,
            poses: 3,
            max_deviation_mm: 0.1,
            threshold_mm: 1.0,
            test: None,
            test_error: Some("none".into()),
            sensor_temperature_c: None,
        };
        save(dir.path(), &record(200)).unwrap();
        save(dir.path(), &record(100)).unwrap();
        std::fs::write(super::dir(dir.path()).join("zz.json"), b"{not json").unwrap();
        let all = load_all(dir.path());
        assert_eq!(all.iter().map(|r| r.unix_s).collect::<Vec<_>>(), [100, 200]);
        assert_eq!(latest(dir.path()).unwrap().unix_s, 200);
        assert!(
            trend_points(&all, "cal-000001").is_empty(),
            "no test, no point"
        );
    }
}
